"""FusedControllerTick: the controller's per-tick computations in one compiled call a tick,
for speed (`stack: fused` in a ControllerConfig, `controller_stack: fused` in a scenario).
Same results as the modular diagram (tests/test_control_stack.py compares every logged
signal).

It runs systems.tick.controller_tick, which calls the same functions of systems/math and
systems/multibody, in the same order, as the modular systems do. With `kinematics: drake`
an ArmKinematics system (Drake's own calls) feeds it the kinematics buffer instead of the
compiled tree kinematics (systems/object_impedance_controller.py wires it).

State: the squeeze PI's integral z (when it has integral gains), updated once per period
with SqueezeParams.integral_next exactly as InteractionForcePI does; with a fault monitor
its MONITOR_STATE; with the object-state filter (estimator: ekf) its FILTER_STATE, the
next tick's prior that the tick computes (as ObjectStateFilter keeps it).

Ports (names, units and frames as the modular systems'):
- input ``arm_state_measured`` [q; v] (rad, rad/s), ``hand_wrench_measured`` (m: the F/T
  readings, frame N, about each contact point), ``object_pose_desired`` [p; quat wxyz],
  ``joint_position_desired`` (rad); with `kinematics: drake` also ``arm_kinematics``
  (abstract ArmKinematicsData);
- output ``joint_torque_commanded`` and the other telemetry signals (layout.TELEMETRY,
  `telemetry_slices`), and ``telemetry``: all of them in one vector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems.closed_chain import status_error
from systems.controller_config import ControllerConfig
from systems.faults import check_finite
from systems.math import layout as L
from systems.math.sensor_monitor import monitor_latches, monitor_update
from systems.math.status import FILTER_DIVERGED, OK, SENSOR_FAULT_STOP
from systems.multibody.tree_kinematics import CompiledTreeKinematics
from systems import tick as T
from systems.signals import ArmKinematicsData, GraspEstimate


def pack(layout: L.Layout, values: dict, dims: dict, dtype=float):
    """(one flat array holding `values` by name in `layout` bound to dims, the bound
    layout). Every field must be given, and only those: a KeyError names the difference."""
    missing, extra = set(layout.names) - set(values), set(values) - set(layout.names)
    if missing or extra:
        raise KeyError(f"packing {layout.name!r}: missing {sorted(missing)}, unknown "
                       f"{sorted(extra)}")
    bound = layout.bind(**dims)
    buf = np.zeros(bound.size, dtype=dtype)
    for name in layout.names:
        view = bound.view(buf, name)
        if view.size:  # an absent part (size 0) may be given as any empty array
            view[...] = values[name]
    return buf, bound


def telemetry_layout(cfg: ControllerConfig) -> L.BoundLayout:
    """The telemetry vector of a controller of this configuration (layout.TELEMETRY)."""
    return L.TELEMETRY.bind(m=cfg.wrench_size, pairs=cfg.squeeze.target.shape[0],
                            nv=cfg.num_joints, n=cfg.num_contacts,
                            monitored=int(cfg.monitor is not None))


@dataclass(frozen=True)
class TickModel:
    """controller_tick's packed parameters and the layouts of its buffers."""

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
    kin_given: bool
    monitor: L.BoundLayout | None  # the monitor's state (MONITOR_STATE), if it has one
    filter_state: L.BoundLayout | None = None  # the object filter's (FILTER_STATE), if any

    @staticmethod
    def pack(cfg: ControllerConfig, tree: CompiledTreeKinematics | None,
             kin_layout: L.BoundLayout) -> "TickModel":
        """The tick's parameters from `cfg`; `tree` None when the kinematics come in."""
        c, s, types, mon = cfg.control, cfg.squeeze, cfg.contact_types, cfg.monitor
        filt = cfg.object_filter
        filtered = int(filt is not None)
        n, m, nv = len(types), cfg.wrench_size, c.nv
        monitored = int(mon is not None)
        mon_layout = None if mon is None else mon.state_layout(nv)
        pairs = s.target.shape[0]
        est = L.GRASP_ESTIMATE.bind(n=n, m=m)
        ctrl = L.CONTROL_OUTPUT.bind(nv=nv)
        squeeze = s.command_layout
        tree_mf = np.zeros(0) if tree is None else tree.mf
        tree_mi = np.zeros(0, np.int64) if tree is None else tree.mi
        floats = dict(
            tree_mf=tree_mf, p_OC=cfg.p_OC, R_OC=cfg.R_OC, mass=cfg.object_mass_kg,
            p_OG=cfg.com_in_object_m, gravity=cfg.gravity, k_P=s.k_P, k_I=s.k_I,
            target=s.target, row_P=s.row_P, row_I=s.row_I, other_target=s.other_target,
            M_o_inv=c.M_o_inv, F_star=c.F_star, B_o=c.B_o, K_o=c.K_o, SpS=c.SpS,
            S_perp=c.S_perp, B_j=c.B_j, K_j=c.K_j, M_j_inv=c.M_j_inv, limit=c.limit,
            lambda2=c.lambda2, jump_limit=np.zeros(0) if mon is None else mon.jump_limit,
            filter=np.zeros(0) if filt is None else filt.packed)
        P_f, fb = pack(T.TICK_FLOATS, floats, dict(
            tree_mf=tree_mf.size, n=n, pairs=pairs, m=m, other=s.other_target.size,
            k=c.S_perp.shape[1], nv=nv, monitored=monitored,
            filter=0 if filt is None else filt.packed.size))
        flags, _ = pack(T.FLAGS, dict(
            nv=nv, k=c.S_perp.shape[1], internal=s.internal, projector_only=s.projector_only,
            has_M_j=c.has_M_j, has_limit=c.has_limit, mode=c.mode, weighted=c.weighted,
            priority_limits=c.priority_limits, kin_given=tree is None, monitor=monitored,
            policy=0 if mon is None else mon.policy,
            hold_ticks=0 if mon is None else mon.hold_ticks, ekf=filtered), {}, np.int64)
        ints = dict(tree_mi=tree_mi, hand=c.hand, flags=flags, kin_offsets=kin_layout.offsets,
                    est_offsets=est.offsets, ctrl_offsets=ctrl.offsets,
                    squeeze_offsets=squeeze.offsets,
                    monitor_rows=np.zeros(0) if mon is None else mon.rows,
                    monitor_offsets=np.zeros(0) if mon is None else mon_layout.offsets,
                    filter_offsets=np.zeros(0) if filt is None else filt.offsets,
                    filter_state_offsets=np.zeros(0) if filt is None
                    else filt.state_layout.offsets)
        P_i, ib = pack(T.TICK_INTS, ints, dict(
            tree_mi=tree_mi.size, n=n, monitored=monitored, filtered=filtered,
            filter_offsets=0 if filt is None else filt.offsets.size), dtype=np.int64)
        out = T.TICK_OUTPUT.bind(kin=kin_layout.size, est=est.size, squeeze=squeeze.size,
                                 ctrl=ctrl.size, m=m, n=n, nv=nv, monitored=monitored,
                                 filter_state=0 if filt is None else filt.state_layout.size)
        telemetry = telemetry_layout(cfg)
        return TickModel(P_f, fb.offsets, P_i, ib.offsets, out, kin_layout, est, ctrl,
                         squeeze, telemetry,
                         _telemetry_index(telemetry, out, kin_layout, est, ctrl, squeeze),
                         tree is None, mon_layout,
                         None if filt is None else filt.state_layout)


# Each telemetry field by name -> (its field of the tick output, the sub-layout there, the
# sub-fields); None: the whole field.
_TELEMETRY_SOURCE = {
    "hand_wrench_measured": (T.O_WRENCH_IN, None, None),
    "object_pose_estimated": (T.O_EST, "est", ("p_NO", "quaternion")),
    "object_velocity_estimated": (T.O_EST, "est", ("ydot",)),
    "interaction_force_measured": (T.O_SQ, "squeeze", ("f_ij",)),
    "object_external_wrench_estimated": (T.O_F, None, None),
    "joint_torque_commanded": (T.O_CTRL, "ctrl", ("tau",)),
    "torque_saturated": (T.O_CTRL, "ctrl", ("saturated",)),
    "contact_positions": (T.O_KIN, "kin", ("p_contacts",)),
    "sensor_fault_status": (T.O_STATUS, None, None),
    "sensor_fault_action": (T.O_ACTION, None, None)}


def _telemetry_index(telemetry, out, kin, est, ctrl, squeeze):
    """For each entry of the telemetry vector, its index in the tick output buffer."""
    inner_layouts = dict(kin=kin, est=est, ctrl=ctrl, squeeze=squeeze)
    parts = []
    for name in telemetry.names:
        outer, inner, fields = _TELEMETRY_SOURCE[name]
        a, _ = out.slices[outer]
        if inner is None:
            parts.append(np.arange(*out.slices[outer]))
        else:
            layout = inner_layouts[inner]
            parts += [a + np.arange(*layout.slices[layout.index(f)]) for f in fields]
    index = np.concatenate(parts)
    if index.size != telemetry.size:
        raise AssertionError(f"telemetry index of {index.size} entries for a telemetry of "
                             f"{telemetry.size}")
    return index


class FusedControllerTick(LeafSystem):
    """systems.tick.controller_tick as a LeafSystem: one cache entry computes the tick,
    every output port reads it (ports: module docstring)."""

    def __init__(self, cfg: ControllerConfig):
        super().__init__()
        kin_layout = L.ARM_KINEMATICS.bind(n=cfg.num_contacts, m=cfg.wrench_size,
                                           nv=cfg.num_joints)
        tree = None
        if cfg.kinematics == "compiled":
            plant = cfg.controller_plant
            frames = [plant.GetFrameByName(name) for name in cfg.contact_frame_names]
            tree = CompiledTreeKinematics.from_plant(plant, frames, cfg.control.hand)
        self._model = model = TickModel.pack(cfg, tree, kin_layout)
        self._cfg = cfg
        a = model.out.slices[T.O_CTRL][0]
        t = model.ctrl.slices[model.ctrl.index("tau")]
        self._tau = slice(a + t[0], a + t[1])
        self._f_in = model.out.slice("f_in")
        self._kin = model.out.slice("kin")
        nq = cfg.num_joints
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", 2 * nq)
        self.hand_wrench_input = self.DeclareVectorInputPort("hand_wrench_measured",
                                                             cfg.wrench_size)
        self.object_pose_desired_input = self.DeclareVectorInputPort("object_pose_desired", 7)
        self.joint_position_desired_input = self.DeclareVectorInputPort(
            "joint_position_desired", nq)
        inputs = [self.arm_state_input, self.hand_wrench_input,
                  self.object_pose_desired_input, self.joint_position_desired_input]
        self.hand_wrench_fresh_input = None
        if model.monitor is not None:
            self.hand_wrench_fresh_input = self.DeclareVectorInputPort(
                "hand_wrench_fresh", cfg.num_contacts)
            inputs.append(self.hand_wrench_fresh_input)
        self.arm_kinematics_input = None
        if model.kin_given:
            self.arm_kinematics_input = self.DeclareAbstractInputPort(
                "arm_kinematics", AbstractValue.Make(
                    ArmKinematicsData.empty(cfg.contact_types, nq)))
            inputs.append(self.arm_kinematics_input)
        reads = {p.ticket() for p in inputs}
        s = cfg.squeeze
        self._z0 = np.zeros(s.num_integral_states)
        self._z = None
        self._xm = None
        self._none = np.zeros(0)
        if s.integrates:
            self._z = self.DeclareDiscreteState(self._z0.size)
            reads.add(self.discrete_state_ticket(self._z))
        self._xf = None
        if model.filter_state is not None:
            self._filter_next = model.out.slice("filter_next")
            self._xf = self.DeclareDiscreteState(cfg.object_filter.initial_state())
            reads.add(self.discrete_state_ticket(self._xf))
        if model.monitor is not None:
            spare = model.monitor.new()
            self._unlatched = tuple(spare[model.monitor.slice(k)]
                                    for k in ("y", "q", "a", "alpha"))
            self._xm = self.DeclareDiscreteState(model.monitor.size)
            reads.add(self.discrete_state_ticket(self._xm))
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        if self._z is not None or self._xm is not None or self._xf is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(cfg.period_s, 0.0, self._update)
        self._tick = self.DeclareCacheEntry(
            "one controller tick", ValueProducer(
                allocate=lambda: AbstractValue.Make(None), calc=self._calc_tick), reads)
        self._declare_outputs()

    @property
    def model(self) -> TickModel:
        return self._model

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
        out[self._f_in] = self.hand_wrench_input.Eval(context)
        if mdl.kin_given:
            out[self._kin] = self.arm_kinematics_input.Eval(context).buffer
        pose_des = self.object_pose_desired_input.Eval(context)
        q_des = self.joint_position_desired_input.Eval(context)
        fresh = xm = self._none
        if self._xm is not None:
            fresh = self.hand_wrench_fresh_input.Eval(context)
            xm = context.get_discrete_state(self._xm).value()
        xf = self._none if self._xf is None else context.get_discrete_state(self._xf).value()
        status = T.controller_tick(x_arm, fresh, pose_des, q_des, self._integral(context), xm,
                                   xf, mdl.P_f, mdl.fo, mdl.P_i, mdl.io, out, mdl.out.offsets)
        if status == FILTER_DIVERGED:
            self._cfg.object_filter.raise_if_diverged(status, out[self._filter_next],
                                                      context.get_time())
        if status == SENSOR_FAULT_STOP:
            self._cfg.monitor.raise_if_stopped(
                out[mdl.out.slice("stop")].astype(np.int64),
                out[mdl.out.slice("status")].astype(np.int64), context.get_time())
        if status != OK:
            est = GraspEstimate.wrap(out[mdl.out.slice("est")], mdl.est)
            raise status_error(status, est.r, est.p_NO + est.r)
        tau = out[self._tau]
        if not math.isfinite(np.add.reduce(tau)):
            # NaN propagates to tau: name the input that carried it.
            for port, v in ((self.arm_state_input, x_arm),
                            (self.hand_wrench_input, out[self._f_in]),
                            (self.object_pose_desired_input, pose_des),
                            (self.joint_position_desired_input, q_des)):
                check_finite(port.get_name(), context, v)
            check_finite("joint_torque_commanded", context, tau)
        value.set_value(out)

    def _update(self, context, discrete_state):
        out = self._tick.Eval(context)
        if self._z is not None:
            sq = self._model.squeeze.views(out[self._model.out.slice("squeeze")])
            discrete_state.get_mutable_vector(self._z).SetFromVector(
                self._cfg.squeeze.integral_next(self._integral(context), sq["f_ij"], sq["c"]))
        if self._xm is not None:
            self._update_monitor(context, out, context.get_discrete_state(self._xm).value(),
                                 discrete_state)
        if self._xf is not None:
            discrete_state.get_mutable_vector(self._xf).SetFromVector(out[self._filter_next])

    def _initialize(self, context, discrete_state):
        # As SensorFaultMonitor: from the zero state (no good sample, no hold).
        self._update_monitor(context, self._tick.Eval(context),
                             self._model.monitor.new(), discrete_state)

    def _update_monitor(self, context, out, xm, discrete_state):
        """math.sensor_monitor.monitor_update from this tick's check and latch values."""
        mdl, p = self._model, self._cfg.monitor
        o = mdl.out
        status = out[o.slice("status")].astype(np.int64)
        latch = self._unlatched
        if monitor_latches(status, xm, mdl.monitor.offsets, p.policy):
            # monitor_update reads the latch values at the latching tick only
            est = mdl.est.views(out[o.slice("est")])
            sq = mdl.squeeze.views(out[o.slice("squeeze")])
            latch = (np.concatenate([est["p_NO"], est["quaternion"]]),
                     np.ascontiguousarray(mdl.kin.views(out[o.slice("kin")])["q"]),
                     sq["a_rel"].ravel(), sq["alpha_rel"].ravel())
        monitor_update(out[o.slice("f_in")], status, xm, mdl.monitor.offsets, p.rows,
                       p.policy, *latch,
                       discrete_state.get_mutable_vector(self._xm).get_mutable_value())
