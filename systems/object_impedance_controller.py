"""ObjectImpedanceController: the whole controller of the paper as one Drake system with
exactly the ports a robot offers, built from one ControllerConfig.

    arm_state_measured ----+--> estimates (19), (18) --> squeeze PI (15) --+
    hand_wrench_measured --+    [F/T fault monitor]                        +--> law (20)-(22)
    hand_wrench_fresh -----+                                               |    + torque limits
    joint_position_desired, object_pose_desired ---------------------------+
                                                  --> joint_torque_commanded, telemetry

It reads nothing of a simulation: no plant state, no bushing, no true object. A simulated
world (diagrams/experiment/build.py), a process on the robot's wire or a user's own diagram
connect the same ports.

Two implementations behind the same ports (`ControllerConfig.stack`), composed by wiring
as Drake's InverseDynamicsController is (a Diagram built with `BuildInto`):
- ``"modular"``: one LeafSystem per equation (ArmKinematics, ObjectStateEstimator,
  WrenchEstimator, InteractionForcePI, ClosedChainImpedanceController, and with a monitor
  SensorFaultMonitor), wired port to port: the paper's structure; with an object-state
  filter (``estimator: ekf``) one ObjectStateFilter in place of the two estimators;
- ``"fused"``: FusedControllerTick, the same functions in one compiled call a tick (with
  ``kinematics: drake`` an ArmKinematics of Drake's calls feeds it).

Ports (SI units; spatial vectors [linear; angular], the paper's order):
- input ``arm_state_measured``: [q (rad); v (rad/s)] of the driven joints, 2 nv;
- input ``hand_wrench_measured``: per contact the wrench the F/T sensor reports, the one
  the hand applies ON the object: force (N) and, for a hand, the moment about the
  contact point (N m), both expressed in the ground frame N; 6 per hand, 3 per finger, in
  the contact order;
- input ``hand_wrench_fresh``: per contact 1.0 for a new F/T sample this tick, 0.0 for a
  repeated one (the driver's sequence counter); read only by the fault monitor;
- input ``joint_position_desired``: q* (rad), nv; ``object_pose_desired``: y* = [p (m);
  quaternion wxyz], 7;
- output ``joint_torque_commanded``: tau (N m), nv, without any term a robot's firmware
  adds itself (gravity is compensated inside tau: see c of eq. 16);
- telemetry outputs (the signals the experiment logs, layout.TELEMETRY):
  ``hand_wrench_measured`` (the input as received), ``object_pose_estimated``,
  ``object_velocity_estimated`` (19), ``interaction_force_measured`` (15),
  ``object_external_wrench_estimated`` (18), ``torque_saturated``, ``contact_positions``,
  and with a monitor ``sensor_fault_status``, ``sensor_fault_action``; ``telemetry``: all
  of them in one vector (`telemetry_slices`).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Multiplexer, PassThrough, ZeroOrderHold

from systems.arm_kinematics import ArmKinematics
from systems.closed_chain_impedance_controller import ClosedChainImpedanceController
from systems.control_stack import (
    INTEGRAL_INPUT,
    INTEGRAL_NEXT_OUTPUT,
    FusedControllerTick,
    telemetry_layout,
    tick_inputs_multiplexer,
    tick_selector,
)
from systems.controller_config import ControllerConfig
from systems.interaction_force_pi import InteractionForcePI
from systems.object_state_estimator import ObjectStateEstimator
from systems.object_state_filter import ObjectStateFilter
from systems.sensor_faults import SensorFaultMonitor
from systems.wrench_estimator import WrenchEstimator

INPUTS = ("arm_state_measured", "hand_wrench_measured", "hand_wrench_fresh",
          "joint_position_desired", "object_pose_desired")


def _law(cfg: ControllerConfig):
    """The modular stack's control law of `cfg.law`: the paper's (20)-(22) or the
    task-priority QP (the same ports), or the object admittance (the same inputs; its
    command is ``joint_state_commanded`` for the robot's joint servo)."""
    if cfg.law == "admittance":
        from systems.object_admittance_controller import ObjectAdmittanceController
        return ObjectAdmittanceController.from_params(cfg.contact_types, cfg.control,
                                                      cfg.admittance)
    if cfg.law == "qp":
        from systems.task_priority_qp_controller import TaskPriorityQPController
        return TaskPriorityQPController.from_params(cfg.contact_types, cfg.control, cfg.qp)
    return ClosedChainImpedanceController.from_params(cfg.contact_types, cfg.task,
                                                      cfg.control)


def _modular_parts(cfg: ControllerConfig) -> dict:
    """The modular stack's LeafSystems of `cfg`, named, not yet in a builder."""
    types = cfg.contact_types
    if cfg.object_filter is None:  # estimator: fit, (19) and (18)
        estimators = dict(
            estimator=ObjectStateEstimator(cfg.p_OC, cfg.R_OC, types),
            wrench_estimator=WrenchEstimator(cfg.wrench_size, cfg.object_mass_kg,
                                             cfg.com_in_object_m, cfg.gravity))
    else:  # estimator: ekf, both from one filter
        estimators = dict(object_state_filter=ObjectStateFilter(cfg.p_OC, cfg.R_OC, types,
                                                                cfg.object_filter))
    parts = dict(
        arm_kinematics=ArmKinematics(cfg.controller_plant, cfg.contact_frame_names, types,
                                     backend=cfg.kinematics),
        **estimators,
        interaction_force_pi=InteractionForcePI.from_params(types, cfg.squeeze),
        controller=_law(cfg))
    names = dict(estimator="object_state_estimator")
    for key, system in parts.items():
        system.set_name(names.get(key, key))
    return parts


def _add_modular(builder: DiagramBuilder, cfg: ControllerConfig) -> tuple[dict, dict, dict]:
    """The modular stack in `builder`: (its systems, input name -> the input ports it
    feeds, telemetry name -> OutputPort)."""
    parts = _modular_parts(cfg)
    for system in parts.values():
        builder.AddSystem(system)
    kin, pi, law = (parts[k] for k in ("arm_kinematics", "interaction_force_pi", "controller"))
    # The estimates the others read: (19) and (18), or the filter's.
    estimator = parts.get("estimator") or parts["object_state_filter"]
    wrench_est = parts.get("wrench_estimator") or parts["object_state_filter"]
    wrench_in = builder.AddNamedSystem("hand_wrench_received", PassThrough(cfg.wrench_size))
    parts["hand_wrench_received"] = wrench_in
    connect = builder.Connect
    inputs = {"arm_state_measured": [kin.arm_state_input],
              "hand_wrench_measured": [wrench_in.get_input_port()],
              "hand_wrench_fresh": [], "joint_position_desired": [], "object_pose_desired": []}
    connect(kin.arm_kinematics_output, estimator.arm_kinematics_input)
    wrench = wrench_in.get_output_port()
    squeeze = (pi.relative_acceleration_output, pi.relative_angular_acceleration_output)
    references = (law.joint_position_desired_input, law.object_pose_desired_input)
    telemetry = {}
    if cfg.monitor is not None:
        # The controller's check of every F/T sample: the estimators, the PI and the law
        # see the checked wrenches, the law the references and squeeze command the monitor
        # passes (or holds).
        monitor = builder.AddNamedSystem("sensor_fault_monitor", SensorFaultMonitor.from_params(
            cfg.contact_types, cfg.num_joints, cfg.monitor))
        parts["sensor_fault_monitor"] = monitor
        connect(wrench, monitor.hand_wrench_input)
        inputs["hand_wrench_fresh"].append(monitor.fresh_input)
        inputs["arm_state_measured"].append(monitor.arm_state_input)
        connect(estimator.object_pose_output, monitor.object_pose_estimated_input)
        connect(squeeze[0], monitor.relative_acceleration_input)
        connect(squeeze[1], monitor.relative_angular_acceleration_input)
        connect(monitor.joint_position_desired_output, references[0])
        connect(monitor.object_pose_desired_output, references[1])
        wrench = monitor.hand_wrench_output
        squeeze = (monitor.relative_acceleration_output,
                   monitor.relative_angular_acceleration_output)
        references = (monitor.joint_position_desired_input, monitor.object_pose_desired_input)
        telemetry.update(sensor_fault_status=monitor.status_output,
                         sensor_fault_action=monitor.action_output)
    inputs["joint_position_desired"].append(references[0])
    inputs["object_pose_desired"].append(references[1])
    for sink in (wrench_est.hand_wrench_input, pi.hand_wrench_input, law.hand_wrench_input):
        connect(wrench, sink)
    grasp_sinks = (pi.grasp_estimate_input, law.grasp_estimate_input)
    if wrench_est is not estimator:  # (18) reads the fit's grasp estimate
        grasp_sinks = (wrench_est.grasp_estimate_input,) + grasp_sinks
    for sink in grasp_sinks:
        connect(estimator.grasp_estimate_output, sink)
    connect(kin.arm_kinematics_output, law.arm_kinematics_input)
    connect(wrench_est.external_wrench_output, law.external_wrench_input)
    connect(squeeze[0], law.relative_acceleration_input)
    connect(squeeze[1], law.relative_angular_acceleration_input)
    telemetry.update(
        hand_wrench_measured=wrench_in.get_output_port(),
        object_pose_estimated=estimator.object_pose_output,
        object_velocity_estimated=estimator.object_velocity_output,
        interaction_force_measured=pi.interaction_force_output,
        object_external_wrench_estimated=wrench_est.external_wrench_output,
        joint_torque_commanded=law.joint_torque_output,
        torque_saturated=law.torque_saturated_output,
        contact_positions=kin.contact_positions_output)
    return parts, inputs, telemetry


def _add_fused(builder: DiagramBuilder, cfg: ControllerConfig) -> tuple[dict, dict, dict]:
    """The fused stack in `builder` (same return values as _add_modular)."""
    tick = builder.AddNamedSystem("fused_controller_tick", FusedControllerTick(cfg))
    mux = builder.AddNamedSystem("tick_inputs", tick_inputs_multiplexer(tick))
    builder.Connect(mux.get_output_port(), tick.tick_inputs_input)
    parts = {"fused_controller_tick": tick, "tick_inputs": mux}
    inputs = {name: [] for name in INPUTS}
    for k, name in enumerate(tick.input_names):
        if name != INTEGRAL_INPUT:
            inputs[name].append(mux.get_input_port(k))
    if tick.arm_kinematics_input is not None:  # kinematics: drake
        kin = builder.AddNamedSystem("arm_kinematics", ArmKinematics(
            cfg.controller_plant, cfg.contact_frame_names, cfg.contact_types,
            backend=cfg.kinematics))
        parts["arm_kinematics"] = kin
        inputs["arm_state_measured"].append(kin.arm_state_input)
        builder.Connect(kin.arm_kinematics_output, tick.arm_kinematics_input)
    selector = builder.AddNamedSystem("tick_selector", tick_selector(tick))
    parts["tick_selector"] = selector
    builder.Connect(tick.tick_output, selector.get_input_port(0))
    telemetry = {selector.get_output_port(k).get_name(): selector.get_output_port(k)
                 for k in range(selector.num_output_ports())}
    if tick.has_integral:
        # The PI integral (15): z_next of this tick, held until the next (the same periodic
        # update as InteractionForcePI's, in C++); zero at the start, as there.
        z_next = telemetry.pop(INTEGRAL_NEXT_OUTPUT)
        hold = builder.AddNamedSystem("squeeze_integral", ZeroOrderHold(
            cfg.period_s, z_next.size()))
        parts["squeeze_integral"] = hold
        builder.Connect(z_next, hold.get_input_port())
        builder.Connect(hold.get_output_port(),
                        mux.get_input_port(tick.input_names.index(INTEGRAL_INPUT)))
    return parts, inputs, telemetry


_ADD_STACK = {"modular": _add_modular, "fused": _add_fused}


class ObjectImpedanceController(Diagram):
    """The controller with a robot's ports (module docstring), built from `config`.

    Attributes: ``config``; ``parts`` (name -> the systems inside: for "modular" the
    component LeafSystems, for "fused" the FusedControllerTick); the input ports
    ``arm_state_input``, ``hand_wrench_input``, ``hand_wrench_fresh_input``,
    ``joint_position_desired_input``, ``object_pose_desired_input``; the output ports
    ``joint_torque_output``, ``telemetry_output`` and ``<name>_output`` per telemetry
    signal; ``telemetry_slices`` (name -> (start, stop) in ``telemetry``)."""

    def __init__(self, config: ControllerConfig):
        super().__init__()
        self.config = config
        builder = DiagramBuilder()
        self.parts, inputs, telemetry = _ADD_STACK[config.stack](builder, config)
        for name in INPUTS:
            sinks = inputs[name]
            if not sinks:
                # A robot offers it; this configuration does not read it.
                sink = builder.AddNamedSystem(f"{name}_unused", PassThrough(
                    config.num_contacts)).get_input_port()
                sinks = [sink]
            builder.ExportInput(sinks[0], name)
            for sink in sinks[1:]:
                builder.ConnectInput(name, sink)
        layout = telemetry_layout(config)
        names = [n for k, n in enumerate(layout.names)
                 if layout.slices[k][1] > layout.slices[k][0]]
        for name in names:
            builder.ExportOutput(telemetry[name], name)
        vector = telemetry.get("telemetry")  # the fused tick's own: one callback
        if vector is None:
            mux = builder.AddNamedSystem("telemetry", Multiplexer(
                [telemetry[n].size() for n in names]))
            for k, name in enumerate(names):
                builder.Connect(telemetry[name], mux.get_input_port(k))
            vector = mux.get_output_port()
        builder.ExportOutput(vector, "telemetry")
        if config.law == "admittance":  # the joint command of a position interface
            builder.ExportOutput(self.parts["controller"].joint_state_commanded_output,
                                 "joint_state_commanded")
        builder.BuildInto(self)
        self.telemetry_slices = {n: layout.slices[layout.index(n)] for n in names}
        self.arm_state_input = self.GetInputPort("arm_state_measured")
        self.hand_wrench_input = self.GetInputPort("hand_wrench_measured")
        self.hand_wrench_fresh_input = self.GetInputPort("hand_wrench_fresh")
        self.joint_position_desired_input = self.GetInputPort("joint_position_desired")
        self.object_pose_desired_input = self.GetInputPort("object_pose_desired")
        for name in names:
            setattr(self, f"{name}_output", self.GetOutputPort(name))
        self.joint_torque_output = self.GetOutputPort("joint_torque_commanded")
        self.telemetry_output = self.GetOutputPort("telemetry")
        # controller 'admittance': [q_c; qdot_c] for the robot's joint servo (else None)
        self.joint_state_commanded_output = (self.GetOutputPort("joint_state_commanded")
                                             if config.law == "admittance" else None)

    @property
    def num_joints(self) -> int:
        return self.config.num_joints


def estimated_object_pose(config: ControllerConfig, q) -> tuple[np.ndarray, np.ndarray]:
    """(R_NO, p_NO): the object pose the controller of `config` estimates at rest at the
    joint positions q (its own model, eq. 19's fit; not the true object), e.g. for the
    initial reference y*(0). With the object-state filter's compliant grasp model
    (estimator: ekf) the fit moved by the sag that model believes under the object's
    weight (ObjectFilterParams.rest_sag): the filter reads the object there, behind the
    contacts, so a reference at the fit would lift the object by the sag."""
    kin = ArmKinematics(config.controller_plant, config.contact_frame_names,
                        config.contact_types, backend=config.kinematics)
    estimator = ObjectStateEstimator(config.p_OC, config.R_OC, config.contact_types)
    context = kin.CreateDefaultContext()
    q = np.asarray(q, float)
    kin.arm_state_input.FixValue(context, np.concatenate([q, np.zeros(q.size)]))
    est = estimator.compute(kin.arm_kinematics_output.Eval(context))
    p_NO = np.array(est.p_NO)
    if config.object_filter is not None:  # estimator: ekf; its grasp model's rest pose
        p_NO = p_NO + config.object_filter.rest_sag(len(config.contact_types))
    return np.array(est.R_NO), p_NO
