"""FusedControllerTick: the controller's per-tick computations in one compiled call a tick,
for speed (`stack: fused` in a ControllerConfig, `controller_stack: fused` in a scenario).
Same results as the modular diagram (tests/test_control_stack.py compares every logged
signal).

It runs systems.tick.controller_tick, which calls the same functions of systems/math and
systems/multibody, in the same order, as the modular systems do. With `kinematics: drake`
an ArmKinematics system (Drake's own calls) feeds it the kinematics buffer instead of the
compiled tree kinematics (systems/object_impedance_controller.py wires it).

State: the squeeze PI's integral z (when it has integral gains) is computed for the next
period inside the compiled call (math.squeeze.integral_next, as InteractionForcePI's update
calls it) and held between ticks by a C++ ZeroOrderHold, from the Selector's
``squeeze_integral_next`` back to the tick's ``squeeze_integral`` input (wired by
object_impedance_controller): no Python update for it. With a fault monitor the tick holds
its MONITOR_STATE; with the object-state filter (estimator: ekf) its FILTER_STATE, the
next tick's prior that the tick computes (as ObjectStateFilter keeps it).

Ports (names, units and frames as the modular systems'):
- input ``tick_inputs``: side by side (`input_names`, `input_sizes`; the Multiplexer of
  `tick_inputs_multiplexer` in front) ``arm_state_measured`` [q; v] (rad, rad/s),
  ``hand_wrench_measured`` (m: the F/T readings, frame N, about each contact point),
  ``object_pose_desired`` [p; quat wxyz], ``joint_position_desired`` (rad), and with a
  monitor ``hand_wrench_fresh``, and with an integrating PI ``squeeze_integral`` (the
  ZeroOrderHold's z); with `kinematics: drake` also ``arm_kinematics`` (abstract
  ArmKinematicsData);
- output ``tick_buffer``: the whole tick (TICK_OUTPUT of systems/tick.py), written in place
  by the compiled call. `tick_selector` builds the C++ Selector that cuts from it
  ``joint_torque_commanded`` and the other telemetry signals (layout.TELEMETRY,
  `telemetry_slices`) and ``telemetry``, all of them in one vector: the torque and the
  loggers then cost no Python callback (one a tick in all, and the discrete update when
  a monitor or the filter runs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.primitives import Multiplexer, Selector, SelectorParams

from systems.leaf_system import WitnessFreeLeafSystem
from systems.closed_chain import status_error
from systems.controller_config import ControllerConfig
from systems.faults import check_finite
from systems.math import layout as L
from systems.math.sensor_monitor import monitor_latches, monitor_update
from systems.math.status import FILTER_DIVERGED, NOT_FINITE, OK, SENSOR_FAULT_STOP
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


# The tick's own feedback: the PI integral (15) of the next tick, cut from the tick buffer
# by the Selector, held by a ZeroOrderHold and fed back on this input of the Multiplexer.
INTEGRAL_INPUT = "squeeze_integral"
INTEGRAL_NEXT_OUTPUT = "squeeze_integral_next"


def tick_selector(tick: "FusedControllerTick") -> Selector:
    """A Selector (C++) from the tick's ``tick_buffer`` to one output per non-empty
    telemetry signal (named as layout.TELEMETRY) and ``telemetry``, all of them."""
    index, tel = tick.model.telemetry_index, tick.model.telemetry

    def picks(idx):
        return [SelectorParams.OutputSelection(input_port_index=0, input_offset=int(i))
                for i in idx]

    outputs = [SelectorParams.OutputPortParams(name=name, selections=picks(index[a:b]))
               for name, (a, b) in zip(tel.names, tel.slices) if b > a]
    outputs.append(SelectorParams.OutputPortParams(name="telemetry", selections=picks(index)))
    if tick.has_integral:
        outputs.append(SelectorParams.OutputPortParams(
            name=INTEGRAL_NEXT_OUTPUT, selections=picks(range(*tick.z_next_slice.indices(
                tick.model.out.size)))))
    return Selector(SelectorParams(inputs=[SelectorParams.InputPortParams(
        name="tick_buffer", size=tick.model.out.size)], outputs=outputs))


def tick_inputs_multiplexer(tick: "FusedControllerTick") -> Multiplexer:
    """The Multiplexer (C++) whose output is the tick's ``tick_inputs``: one input port per
    robot signal, in the tick's `input_names` order."""
    return Multiplexer(list(tick.input_sizes))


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
            filter=np.zeros(0) if filt is None else filt.packed,
            integral_period=s.period_s, integral_limit=s.integral_limit)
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
                                 filter_state=0 if filt is None else filt.state_layout.size,
                                 z=s.num_integral_states)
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


class FusedControllerTick(WitnessFreeLeafSystem):
    """systems.tick.controller_tick as a LeafSystem: its one output ``tick_buffer``
    (TICK_OUTPUT) is the whole tick; `tick_selector` cuts the telemetry ports from it."""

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
        # The robot's signals arrive side by side in one input (a C++ Multiplexer in front,
        # `tick_inputs_multiplexer`): one port evaluation a tick instead of five.
        sizes = [("arm_state_measured", 2 * nq), ("hand_wrench_measured", cfg.wrench_size),
                 ("object_pose_desired", 7), ("joint_position_desired", nq)]
        if model.monitor is not None:
            sizes.append(("hand_wrench_fresh", cfg.num_contacts))
        s = cfg.squeeze
        self._z0 = np.zeros(s.num_integral_states)
        if s.integrates:
            # The PI integral (15) is held between ticks by a C++ ZeroOrderHold of the
            # tick's z_next (object_impedance_controller._add_fused): no Python update
            # callback a tick for it.
            sizes.append((INTEGRAL_INPUT, s.num_integral_states))
        self.input_names = tuple(name for name, _ in sizes)
        self.input_sizes = tuple(size for _, size in sizes)
        starts = np.cumsum((0,) + self.input_sizes)
        self._in = tuple(slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:]))
        self.tick_inputs_input = self.DeclareVectorInputPort("tick_inputs", int(starts[-1]))
        inputs = [self.tick_inputs_input]
        self.arm_kinematics_input = None
        if model.kin_given:
            self.arm_kinematics_input = self.DeclareAbstractInputPort(
                "arm_kinematics", AbstractValue.Make(
                    ArmKinematicsData.empty(cfg.contact_types, nq)))
            inputs.append(self.arm_kinematics_input)
        reads = {p.ticket() for p in inputs}
        self._z = self.input_names.index(INTEGRAL_INPUT) if s.integrates else None
        self.z_next_slice = model.out.slice("z_next")
        self._xm = None
        self._none = np.zeros(0)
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
        if self._xm is not None or self._xf is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(cfg.period_s, 0.0, self._update)
        # One Python callback a tick: the whole tick buffer is this one output, written in
        # place by the compiled call; the telemetry ports are C++ selections of it
        # (`tick_selector`), so no further Python runs for the torque or the loggers.
        self.tick_output = self.DeclareVectorOutputPort(
            "tick_buffer", model.out.size, self._calc_tick, prerequisites_of_calc=reads)
        self.telemetry_slices = {name: model.telemetry.slices[k]
                                 for k, name in enumerate(model.telemetry.names)}

    @property
    def has_integral(self) -> bool:
        """Whether the tick reads the PI integral (15) on its INTEGRAL_INPUT (the squeeze
        integrates), which its stack holds in a ZeroOrderHold of INTEGRAL_NEXT_OUTPUT."""
        return self._z is not None

    @property
    def model(self) -> TickModel:
        return self._model


    def tick_arguments(self, context, out) -> tuple:
        """The arguments of systems.tick.controller_tick at `context`, with `out` (a
        TICK_OUTPUT buffer) as its output: the received wrenches (and kinematics) put in
        place. What this system's own tick passes; a benchmark can repeat the call."""
        # Runs every plant step: plain indexing (see docs/performance.md).
        mdl = self._model
        u = self.tick_inputs_input.Eval(context)
        s = self._in
        out[self._f_in] = u[s[1]]
        if mdl.kin_given:
            out[self._kin] = self.arm_kinematics_input.Eval(context).buffer
        fresh = xm = self._none
        if self._xm is not None:
            fresh = u[s[4]]
            xm = context.get_discrete_state(self._xm).value()
        xf = self._none if self._xf is None else context.get_discrete_state(self._xf).value()
        z = self._z0 if self._z is None else u[s[self._z]]
        return (u[s[0]], fresh, u[s[2]], u[s[3]], z, xm, xf, mdl.P_f, mdl.fo, mdl.P_i, mdl.io,
                out, mdl.out.offsets)

    def _calc_tick(self, context, output):
        mdl = self._model
        out = output.get_mutable_value()
        status = T.controller_tick(*self.tick_arguments(context, out))
        if status == FILTER_DIVERGED:
            self._cfg.object_filter.raise_if_diverged(status, out[self._filter_next],
                                                      context.get_time())
        if status == SENSOR_FAULT_STOP:
            self._cfg.monitor.raise_if_stopped(
                out[mdl.out.slice("stop")].astype(np.int64),
                out[mdl.out.slice("status")].astype(np.int64), context.get_time())
        if status == NOT_FINITE:
            # NaN propagates to tau: name the input that carried it.
            u = self.tick_inputs_input.Eval(context)
            for name, k in zip(self.input_names, self._in):
                check_finite(name, context, u[k])
            check_finite("joint_torque_commanded", context, out[self._tau])
        if status != OK:
            est = GraspEstimate.wrap(out[mdl.out.slice("est")], mdl.est)
            raise status_error(status, est.r, est.p_NO + est.r)

    def _update(self, context, discrete_state):
        out = self.tick_output.Eval(context)
        if self._xm is not None:
            self._update_monitor(context, out, context.get_discrete_state(self._xm).value(),
                                 discrete_state)
        if self._xf is not None:
            discrete_state.get_mutable_vector(self._xf).SetFromVector(out[self._filter_next])

    def _initialize(self, context, discrete_state):
        # As SensorFaultMonitor: from the zero state (no good sample, no hold).
        self._update_monitor(context, self.tick_output.Eval(context),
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
