"""ControlStack: the controller's per-tick computations in one compiled call a tick, for
speed (`controller_stack: fused` in a scenario). Same results as the modular diagram
(tests/test_control_stack.py compares every logged signal).

It is a small Diagram, composed by wiring as Drake's InverseDynamicsController is:

    [HandWrenchSensor] --f--> FusedControllerTick --> tau and the logged signals

FusedControllerTick runs systems.tick.controller_tick, which calls the same functions of
systems/math and systems/multibody, in the same order, as the modular systems do. With a
noiseless, unfiltered sensor and the compiled bushing law it measures f itself inside that
call (no sensor system: the one-call fast path); otherwise a HandWrenchSensor (noise, bias,
filter, or Drake's bushing calls) feeds it.

State: the squeeze PI's integral z (when it has integral gains), updated once per period
with SqueezeParams.integral_next exactly as InteractionForcePI does.

Ports (names, units and frames as the component systems'):
- input ``plant_state`` (the simulated plant's [q; v], for the wrench sensing),
  ``arm_state_measured``, ``object_pose_desired``, ``joint_position_desired``;
- output ``joint_torque_commanded``, ``hand_wrench_measured``, ``object_pose_estimated``,
  ``object_velocity_estimated``, ``interaction_force_measured``,
  ``object_external_wrench_estimated``, ``torque_saturated``, ``contact_positions``, and
  ``telemetry``: those eight concatenated in layout.TELEMETRY (`telemetry_slices`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, ValueProducer

from systems.closed_chain import status_error
from systems.closed_chain_impedance_controller import ControlParams
from systems.faults import check_finite
from systems.hand_wrench_sensor import HandWrenchSensor, SensorNoise
from systems.interaction_force_pi import SqueezeParams
from systems.math import layout as L
from systems.math.status import BUSHING_OUT_OF_RANGE, OK
from systems.multibody.bushing_law import BushingOutOfRange, CompiledBushingLaw
from systems.multibody.tree_kinematics import CompiledTreeKinematics
from systems import tick as T
from systems.signals import GraspEstimate


@dataclass
class ControlStackConfig:
    """What the fused stack needs: the arguments of the component systems."""

    plant: object  # the simulated MultibodyPlant (robot + object + bushings)
    bushings: list
    controller_plant: object  # the arm-only plant (the controller's model)
    contact_frame_names: list
    contact_types: tuple
    p_OC: np.ndarray
    R_OC: np.ndarray
    object_mass_kg: float  # believed
    com_in_object_m: np.ndarray
    gravity: np.ndarray
    squeeze: SqueezeParams
    control: ControlParams
    period_s: float
    noise: SensorNoise | None = None
    bushing_backend: str = "compiled"
    kinematics_backend: str = "compiled"


def _flags(cfg: ControlStackConfig, sensed, law):
    c, s = cfg.control, cfg.squeeze
    values = dict(nv=c.nv, k=c.S_perp.shape[1], internal=s.internal,
                  projector_only=s.projector_only, has_M_j=c.has_M_j, has_limit=c.has_limit,
                  mode=c.mode, weighted=c.weighted, priority_limits=c.priority_limits,
                  sensed=sensed,
                  obj_q=law.obj_q if law else 0, obj_v=law.obj_v if law else 0)
    return np.array([int(values[k]) for k in T.FLAGS], dtype=np.int64)


def _pack(layout: L.Layout, values: dict, dims: dict, dtype=float):
    """One flat array holding `values` in `layout` (bound to dims), and the bound layout."""
    bound = layout.bind(**dims)
    buf = np.zeros(bound.size, dtype=dtype)
    for name in layout.names:
        bound.view(buf, name)[...] = values[name]
    return buf, bound


@dataclass(frozen=True)
class TickModel:
    """controller_tick's packed parameters and layouts."""

    P_f: np.ndarray
    fo: np.ndarray
    P_i: np.ndarray
    io: np.ndarray
    out: L.BoundLayout
    kin: L.BoundLayout
    est: L.BoundLayout
    ctrl: L.BoundLayout
    squeeze: L.BoundLayout
    telemetry: L.BoundLayout
    telemetry_index: np.ndarray  # out's entries of each telemetry entry
    sensed: bool
    law: CompiledBushingLaw | None

    @staticmethod
    def pack(cfg: ControlStackConfig, tree: CompiledTreeKinematics, law) -> "TickModel":
        c, s, types = cfg.control, cfg.squeeze, cfg.contact_types
        n, m, nv = len(types), tree.m, c.nv
        pairs = s.target.shape[0]
        kin, est = tree.kinematics_layout, L.GRASP_ESTIMATE.bind(n=n, m=m)
        ctrl = L.CONTROL_OUTPUT.bind(nv=nv)
        squeeze = s.command_layout
        none = law is None
        floats = dict(
            tree_mf=tree.mf, p_OC=cfg.p_OC, R_OC=cfg.R_OC, mass=cfg.object_mass_kg,
            p_OG=cfg.com_in_object_m, gravity=cfg.gravity, k_P=s.k_P, k_I=s.k_I,
            target=s.target, row_P=s.row_P, row_I=s.row_I, other_target=s.other_target,
            M_o_inv=c.M_o_inv, F_star=c.F_star, B_o=c.B_o, K_o=c.K_o, SpS=c.SpS,
            S_perp=c.S_perp, B_j=c.B_j, K_j=c.K_j, M_j_inv=c.M_j_inv, limit=c.limit,
            lambda2=c.lambda2, law_mf=np.zeros(0) if none else law.tree.mf,
            law_p_OC=np.zeros((0, 3)) if none else law.p_OC,
            law_R_OC=np.zeros((0, 3, 3)) if none else law.R_OC,
            law_constants=np.zeros((0, 12)) if none else law.constants)
        law_n = 0 if none else law.p_OC.shape[0]
        P_f, fb = _pack(T.TICK_FLOATS, floats, dict(
            tree_mf=tree.mf.size, n=n, pairs=pairs, m=m, other=s.other_target.size,
            k=c.S_perp.shape[1], nv=nv, law_mf=floats["law_mf"].size, law_n=law_n))
        ints = dict(tree_mi=tree.mi, hand=c.hand, flags=_flags(cfg, law is not None, law),
                    kin_offsets=kin.offsets, est_offsets=est.offsets, ctrl_offsets=ctrl.offsets,
                    squeeze_offsets=squeeze.offsets,
                    law_robot_idx=np.zeros(0) if none else law.robot_idx,
                    law_mi=np.zeros(0) if none else law.tree.mi,
                    law_hand=np.zeros(0) if none else law.hand)
        P_i, ib = _pack(T.TICK_INTS, ints, dict(
            tree_mi=tree.mi.size, n=n, law_x=ints["law_robot_idx"].size,
            law_mi=ints["law_mi"].size, law_n=law_n), dtype=np.int64)
        out = T.TICK_OUTPUT.bind(kin=kin.size, est=est.size, squeeze=squeeze.size,
                                 ctrl=ctrl.size, m=m,
                                 law_kin=law.kin_size if law is not None else 0)
        telemetry = L.TELEMETRY.bind(m=m, pairs=pairs, nv=nv, n=n)
        return TickModel(P_f, fb.offsets, P_i, ib.offsets, out, kin, est, ctrl, squeeze,
                         telemetry, _telemetry_index(out, kin, est, ctrl, squeeze),
                         law is not None, law)


def _telemetry_index(out, kin, est, ctrl, squeeze):
    """For each entry of layout.TELEMETRY, its index in the tick output buffer: each
    telemetry field by name -> (its field of the tick output, the sub-field there)."""
    source = {
        "hand_wrench_measured": (T.O_WRENCH, None, None),
        "object_pose_estimated": (T.O_EST, est, ("p_NO", "quaternion")),
        "object_velocity_estimated": (T.O_EST, est, ("ydot",)),
        "interaction_force_measured": (T.O_SQ, squeeze, ("f_ij",)),
        "object_external_wrench_estimated": (T.O_F, None, None),
        "joint_torque_commanded": (T.O_CTRL, ctrl, ("tau",)),
        "torque_saturated": (T.O_CTRL, ctrl, ("saturated",)),
        "contact_positions": (T.O_KIN, kin, ("p_contacts",))}
    parts = []
    for name in L.TELEMETRY.names:
        outer, inner, fields = source[name]
        a, b = out.slices[outer]
        if inner is None:
            parts.append(np.arange(a, b))
        else:
            parts += [a + np.arange(*inner.slices[inner.index(f)]) for f in fields]
    return np.concatenate(parts)


class FusedControllerTick(LeafSystem):
    """systems.tick.controller_tick as a LeafSystem: one cache entry computes the tick,
    every output port reads it (ports: module docstring; ``hand_wrench_measured`` is an
    input when the stack has a sensor system, else measured here from ``plant_state``)."""

    def __init__(self, cfg: ControlStackConfig, model: TickModel):
        super().__init__()
        self._model = model
        self._cfg = cfg
        a = model.out.slices[T.O_CTRL][0]
        t = model.ctrl.slices[model.ctrl.index("tau")]
        self._tau = slice(a + t[0], a + t[1])
        nq = cfg.control.nv
        if model.sensed:
            self.plant_state_input = self.DeclareVectorInputPort(
                "plant_state", cfg.plant.num_multibody_states())
            self.hand_wrench_input = None
        else:
            self.hand_wrench_input = self.DeclareVectorInputPort(
                "hand_wrench_measured",
                model.telemetry.shapes[model.telemetry.index("hand_wrench_measured")][0])
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", 2 * nq)
        self.object_pose_desired_input = self.DeclareVectorInputPort("object_pose_desired", 7)
        self.joint_position_desired_input = self.DeclareVectorInputPort(
            "joint_position_desired", nq)
        inputs = [self.arm_state_input, self.object_pose_desired_input,
                  self.joint_position_desired_input,
                  self.plant_state_input if model.sensed else self.hand_wrench_input]
        reads = {p.ticket() for p in inputs}
        s = cfg.squeeze
        self._z0 = np.zeros(s.num_integral_states)
        self._z = None
        if s.integrates:
            self._z = self.DeclareDiscreteState(self._z0.size)
            self.DeclarePeriodicDiscreteUpdateEvent(cfg.period_s, 0.0, self._update)
            reads.add(self.discrete_state_ticket(self._z))
        self.has_update = self._z is not None
        self._tick = self.DeclareCacheEntry(
            "one controller tick", ValueProducer(
                allocate=lambda: AbstractValue.Make(None), calc=self._calc_tick), reads)
        self._declare_outputs()

    def _declare_outputs(self):
        deps = {self._tick.ticket()}
        tel = self._model.telemetry
        index = self._model.telemetry_index
        self.telemetry_slices = {name: tel.slices[k] for k, name in enumerate(tel.names)}
        for k, name in enumerate(tel.names):
            a, b = tel.slices[k]
            idx = index[a:b]
            port = self.DeclareVectorOutputPort(
                name, b - a, lambda c, o, idx=idx: o.SetFromVector(self._tick.Eval(c)[idx]),
                prerequisites_of_calc=deps)
            setattr(self, f"{name}_output", port)
        self.telemetry_output = self.DeclareVectorOutputPort(
            "telemetry", tel.size,
            lambda c, o: o.SetFromVector(self._tick.Eval(c)[index]),
            prerequisites_of_calc=deps)

    def _integral(self, context):
        return self._z0 if self._z is None else context.get_discrete_state(self._z).value()

    def _calc_tick(self, context, value):
        mdl = self._model
        out = np.empty(mdl.out.size)
        x_arm = self.arm_state_input.Eval(context)
        if mdl.sensed:
            x_plant = self.plant_state_input.Eval(context)
        else:
            x_plant = x_arm  # unused
            out[mdl.out.slice("f")] = check_finite(
                "hand_wrench_measured", context, self.hand_wrench_input.Eval(context))
        pose_des = self.object_pose_desired_input.Eval(context)
        q_des = self.joint_position_desired_input.Eval(context)
        status = T.controller_tick(x_plant, x_arm, pose_des, q_des, self._integral(context),
                                   mdl.P_f, mdl.fo, mdl.P_i, mdl.io, out, mdl.out.offsets)
        if status != OK:
            raise self._error(status, out, context.get_time())
        tau = out[self._tau]
        if not math.isfinite(np.add.reduce(tau)):
            # NaN propagates to tau: name the input that carried it.
            names = ["arm_state_measured", "object_pose_desired", "joint_position_desired"]
            for name, v in zip(names, (x_arm, pose_des, q_des)):
                check_finite(name, context, v)
            if mdl.sensed:
                check_finite("plant_state", context, x_plant)
                check_finite("hand_wrench_measured", context, out[mdl.out.slice("f")])
            check_finite("joint_torque_commanded", context, tau)
        value.set_value(out)

    def _error(self, status, out, time):
        """The exception for a refusal of controller_tick (the modular systems' errors)."""
        mdl = self._model
        if status == BUSHING_OUT_OF_RANGE:
            f = out[mdl.out.slice("f")]
            return BushingOutOfRange(mdl.law.bushing_names[mdl.law.failed_bushing(f)],
                                     status, time)
        est = GraspEstimate.wrap(out[mdl.out.slice("est")], mdl.est)
        return status_error(status, est.r, est.p_NO + est.r)

    def _update(self, context, discrete_state):
        sq = self._model.squeeze.views(self._tick.Eval(context)[self._model.out.slice("squeeze")])
        discrete_state.get_mutable_vector(self._z).SetFromVector(
            self._cfg.squeeze.integral_next(self._integral(context), sq["f_ij"], sq["c"]))


class ControlStack(Diagram):
    """The fused controller (module docstring): FusedControllerTick, fed by a
    HandWrenchSensor unless the tick measures the wrenches itself."""

    def __init__(self, cfg: ControlStackConfig):
        super().__init__()
        if cfg.kinematics_backend != "compiled":
            raise ValueError(f"controller_stack: fused runs the compiled tree kinematics; "
                             f"kinematics: {cfg.kinematics_backend!r} needs "
                             "controller_stack: modular")
        frames = [cfg.controller_plant.GetFrameByName(n) for n in cfg.contact_frame_names]
        tree = CompiledTreeKinematics.from_plant(cfg.controller_plant, frames, cfg.control.hand)
        noise = cfg.noise or SensorNoise()
        sensed = (cfg.bushing_backend == "compiled" and not noise.enabled
                  and noise.wrench_filter_cutoff_hz <= 0)
        law = CompiledBushingLaw.from_world(cfg.plant, cfg.bushings, cfg.controller_plant,
                                            cfg.control.hand) if sensed else None
        self.model = TickModel.pack(cfg, tree, law)
        builder = DiagramBuilder()
        tick = builder.AddNamedSystem("fused_controller_tick", FusedControllerTick(cfg, self.model))
        self.tick = tick
        if sensed:
            builder.ExportInput(tick.plant_state_input, "plant_state")
        else:
            sensor = builder.AddNamedSystem("hand_wrench_sensor", HandWrenchSensor(
                cfg.plant, cfg.bushings, cfg.contact_types, cfg.noise, cfg.period_s,
                cfg.controller_plant, backend=cfg.bushing_backend))
            builder.ExportInput(sensor.plant_state_input, "plant_state")
            builder.Connect(sensor.hand_wrench_output, tick.hand_wrench_input)
        self.has_update = tick.has_update
        self.telemetry_slices = tick.telemetry_slices
        for name in ("arm_state_measured", "object_pose_desired", "joint_position_desired"):
            builder.ExportInput(tick.GetInputPort(name), name)
        outputs = list(tick.telemetry_slices) + ["telemetry"]
        for name in outputs:
            builder.ExportOutput(tick.GetOutputPort(name), name)
        builder.BuildInto(self)
        self.arm_state_input = self.GetInputPort("arm_state_measured")
        self.object_pose_desired_input = self.GetInputPort("object_pose_desired")
        self.joint_position_desired_input = self.GetInputPort("joint_position_desired")
        self.plant_state_input = self.GetInputPort("plant_state")
        for name in outputs:
            setattr(self, f"{name}_output", self.GetOutputPort(name))
        self.joint_torque_output = self.joint_torque_commanded_output
