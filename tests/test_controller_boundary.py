"""The controller as one system with a robot's ports (systems/object_impedance_controller.py):
its ports, what it reads of the world (nothing but them), its one configuration, and the
fused tick's layouts packed and unpacked by name."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from diagrams.experiment.controller import controller_config
from diagrams.experiment.build import add_experiment
from diagrams.world.validation import load_runs
from systems import tick as T
from systems.control_stack import FusedControllerTick, TickModel, pack
from systems.math import layout as L
from systems.object_impedance_controller import INPUTS, ObjectImpedanceController

TELEMETRY_NAMES = ["hand_wrench_measured", "object_pose_estimated",
                   "object_velocity_estimated", "interaction_force_measured",
                   "object_external_wrench_estimated", "joint_torque_commanded",
                   "torque_saturated", "contact_positions"]


def _experiment(name, **changes):
    [(_, sc)] = load_runs(names=[name])
    sc = dataclasses.replace(sc, **changes)
    builder = DiagramBuilder()
    exp = add_experiment(builder, sc)
    exp.diagram = builder.Build()
    return exp


@pytest.fixture(scope="module")
def configs():
    """name -> ControllerConfig of shipped scenarios with different features."""
    out = {}
    for name in ("paper_position_only", "paper_sensor_dropout", "three_finger_position_only",
                 "paper_position_only_internal_wrench"):
        out[name] = _experiment(name).controller_config
    return out


@pytest.mark.parametrize("stack", ["modular", "fused"])
def test_the_controller_has_exactly_a_robots_ports(configs, stack):
    for name, cfg in configs.items():
        ctrl = ObjectImpedanceController(cfg.with_stack(stack))
        inputs = [ctrl.get_input_port(i).get_name() for i in range(ctrl.num_input_ports())]
        assert inputs == list(INPUTS), name
        sizes = {p: ctrl.GetInputPort(p).size() for p in inputs}
        nv, n = cfg.num_joints, cfg.num_contacts
        assert sizes == {"arm_state_measured": 2 * nv, "hand_wrench_measured": cfg.wrench_size,
                         "hand_wrench_fresh": n, "joint_position_desired": nv,
                         "object_pose_desired": 7}, name
        outputs = [ctrl.get_output_port(i).get_name() for i in range(ctrl.num_output_ports())]
        monitor = ["sensor_fault_status", "sensor_fault_action"] if cfg.monitor else []
        assert outputs == TELEMETRY_NAMES + monitor + ["telemetry"], name
        assert ctrl.joint_torque_output.size() == nv


@pytest.mark.parametrize("stack", ["modular", "fused"])
def test_no_controller_system_reads_the_world(stack):
    """The world plant's state, the object's state and the bushings reach the controller
    only through the robot's sensors: every wire into the controller comes from a world
    sensor, a reference source or the plant's robot state port."""
    exp = _experiment("paper_sensor_dropout", controller_stack=stack)
    ctrl = exp.controller
    plant = exp.world.plant
    allowed = {exp.systems[k] for k in ("hand_wrench_sensor", "sensor_fault_injector",
                                         "joint_position_desired", "object_pose_desired")}
    for (dst, _), (src, out) in exp.diagram.connection_map().items():
        if dst is not ctrl:
            continue
        if src is plant:  # the arm state only, never the full state or the object's
            port = plant.get_output_port(int(out))
            assert port.get_name().endswith("_state") and port.size() == 2 * len(exp.q0), \
                port.get_name()
            assert port is not plant.get_state_output_port()
        else:
            assert src in allowed or src.get_name() in ("robot_state_selector",), src.get_name()


def test_one_config_serves_both_stacks(configs):
    """Both stacks are built from the same ControllerConfig and from nothing else: the
    modular systems hold its parameter objects, the fused tick packs the same numbers."""
    cfg = configs["paper_position_only"]
    modular = ObjectImpedanceController(cfg.with_stack("modular"))
    assert modular.parts["controller"].params is cfg.control
    assert modular.parts["interaction_force_pi"].params is cfg.squeeze
    fused = ObjectImpedanceController(cfg.with_stack("fused"))
    tick = fused.parts["fused_controller_tick"]
    floats = T.TICK_FLOATS.bind(**_float_dims(tick.model, cfg)).views(tick.model.P_f)
    np.testing.assert_array_equal(floats["K_o"], cfg.control.K_o)
    np.testing.assert_array_equal(floats["target"], cfg.squeeze.target)


def _float_dims(model: TickModel, cfg):
    s, c = cfg.squeeze, cfg.control
    return dict(tree_mf=int(model.fo[2 * T.F_TREE_MF + 1] - model.fo[2 * T.F_TREE_MF]),
                n=cfg.num_contacts, pairs=s.target.shape[0], m=cfg.wrench_size,
                other=s.other_target.size, k=c.S_perp.shape[1], nv=c.nv,
                monitored=int(cfg.monitor is not None),
                filter=0 if cfg.object_filter is None else cfg.object_filter.packed.size)


def test_pack_places_every_field_by_name():
    """pack() puts each named value where the bound layout's view of that name reads it,
    for every field of every tick layout, and refuses a missing or unknown name."""
    rng = np.random.default_rng(0)
    dims = dict(tree_mf=5, n=2, pairs=1, m=12, other=5, k=3, nv=14, monitored=1, filter=4)
    for layout, dtype in ((T.TICK_FLOATS, float), (L.TELEMETRY, float)):
        bound = layout.bind(**dims)
        values = {name: rng.standard_normal(shape) for name, shape in
                  zip(bound.names, bound.shapes)}
        buf, b2 = pack(layout, values, dims, dtype)
        assert b2 is bound
        for name in layout.names:  # unpacked by name
            np.testing.assert_array_equal(bound.view(buf, name), values[name], err_msg=name)
    with pytest.raises(KeyError, match="missing"):
        pack(T.TICK_FLOATS, {"mass": 1.0}, dims)
    flags = {name: i + 1 for i, name in enumerate(T.FLAGS.names)}
    buf, _ = pack(T.FLAGS, flags, {}, np.int64)
    for name, value in flags.items():  # the compiled code reads flag k at FL_* = k
        assert buf[T.FLAGS.index(name)] == value


def test_indices_are_derived_by_name():
    """Every compile-time index of the tick is the position of the field it is named
    after, and indices() refuses a list that misses a field."""
    pairs = [(T.F_MASS, T.TICK_FLOATS, "mass"), (T.F_JUMP, T.TICK_FLOATS, "jump_limit"),
             (T.FL_KIN_GIVEN, T.FLAGS, "kin_given"), (T.FL_HOLD_TICKS, T.FLAGS, "hold_ticks"),
             (T.I_MON, T.TICK_INTS, "monitor_offsets"), (T.O_WRENCH_IN, T.TICK_OUTPUT, "f_in"),
             (T.F_FILTER, T.TICK_FLOATS, "filter"), (T.FL_EKF, T.FLAGS, "ekf"),
             (T.I_FILTER_STATE, T.TICK_INTS, "filter_state_offsets"),
             (T.O_FILTER_NEXT, T.TICK_OUTPUT, "filter_next"),
             (L.EST_QUAT, L.GRASP_ESTIMATE, "quaternion"), (L.CTRL_SAT, L.CONTROL_OUTPUT,
                                                               "saturated")]
    for index, layout, name in pairs:
        assert layout.names[index] == name
    with pytest.raises(KeyError, match="missing"):
        L.CONTROL_OUTPUT.indices("tau", "qdd")


@pytest.mark.parametrize("name", ["paper_position_only", "paper_sensor_dropout",
                                  "three_finger_position_only"])
def test_telemetry_by_name_is_the_same_on_both_stacks(configs, name):
    """With the same fixed inputs, each named telemetry output equals its slice of the
    telemetry vector, and both stacks give the same values by name."""
    cfg = configs[name]
    exp = _experiment(name)
    ctx = exp.diagram.CreateDefaultContext()
    exp.initialize(ctx)
    inner = exp.controller.GetMyContextFromRoot(ctx)
    fixed = {p: exp.controller.GetInputPort(p).Eval(inner) for p in INPUTS
             if p != "hand_wrench_fresh" or cfg.monitor is not None}
    fixed.setdefault("hand_wrench_fresh", np.ones(cfg.num_contacts))
    values = {}
    for stack in ("modular", "fused"):
        ctrl = ObjectImpedanceController(cfg.with_stack(stack))
        c = ctrl.CreateDefaultContext()
        for port, value in fixed.items():
            ctrl.GetInputPort(port).FixValue(c, value)
        tel = ctrl.telemetry_output.Eval(c)
        values[stack] = {}
        for field, (a, b) in ctrl.telemetry_slices.items():
            named = ctrl.GetOutputPort(field).Eval(c)
            np.testing.assert_array_equal(tel[a:b], named, err_msg=f"{stack} {field}")
            values[stack][field] = named
    assert values["modular"].keys() == values["fused"].keys()
    for field in values["modular"]:
        np.testing.assert_allclose(values["fused"][field], values["modular"][field],
                                   rtol=0, atol=1e-10, err_msg=field)
    assert np.abs(values["modular"]["joint_torque_commanded"]).max() > 1e-3  # not all zero


def test_what_needs_what_is_one_table_checked_before_building():
    """Every row of diagrams/scenario/options.py REQUIREMENTS has its check; a combination that
    cannot work is refused by validation naming the field; the combinations only one stack
    used to run now validate on both."""
    from diagrams.scenario.options import REQUIREMENTS
    from diagrams.world.validation import REQUIREMENT_CHECKS, ScenarioError, validate

    assert {r.check for r in REQUIREMENTS} <= set(REQUIREMENT_CHECKS)
    [(_, sc)] = load_runs(names=["paper_position_only"])
    bad = dataclasses.replace(sc, torque_limit_mode="priority", torque_limit_N_m=None,
                              torque_limits_N_m={})
    with pytest.raises(ScenarioError, match=r"torque_limit_mode = 'priority'.*torque limit"):
        validate(bad, "bad")
    [(_, faults)] = load_runs(names=["paper_sensor_dropout"])
    for stack in ("modular", "fused"):
        validate(dataclasses.replace(faults, controller_stack=stack, kinematics="drake",
                                     bushing_model="drake"), "both")
