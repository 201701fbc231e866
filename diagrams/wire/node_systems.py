"""The controller node's own systems on the wire side of its ObjectImpedanceController
(diagrams/wire/controller_node.py wires them): `WireDecoder`, the Panda status and F/T
messages to the controller's ports (arm state, hand wrenches with their freshness);
`WireReferences`, the reference channel to q* and y*; `CommandEncoder`, the torque to the
Panda's torque-mode command (without gravity: the driver adds it)."""

from __future__ import annotations


import numpy as np
from drake import lcmt_force_torque, lcmt_panda_command, lcmt_panda_status, lcmt_scope
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from diagrams.wire.channels import (
    WireLayout,
    check_ft,
    check_reference,
    check_status,
    command_message,
    frozen,
    ft_wrench,
    us,
)
from systems.multibody.plant_scratch import declare_plant_scratch

WIRE_FRESH, WIRE_STALE, WIRE_REFUSED = 0, 1, 2


def _is_empty_status(msg) -> bool:
    return msg.num_joints == 0 and len(msg.joint_position) == 0 and msg.utime == 0


class WireDecoder(LeafSystem):
    """The wire's messages as the controller's input signals (module docstring).

    Inputs: ``lcmt_panda_status_<ARM>``, ``lcmt_force_torque_<ARM>`` (abstract). Outputs:
    ``arm_state_measured`` (2 nv), ``hand_wrench_measured`` (6 per hand),
    ``hand_wrench_fresh`` (per hand), ``wire_status`` (per status channel, then per F/T
    channel: 0 fresh, 1 stale, 2 refused). State: the last good values, updated every
    wire tick."""

    def __init__(self, layout: WireLayout, period_s: float):
        super().__init__()
        self._layout = L = layout
        self._period = float(period_s)
        n, nv = L.num_arms, L.num_joints
        self.status_inputs = [self.DeclareAbstractInputPort(
            f"lcmt_panda_status_{arm}", AbstractValue.Make(frozen(lcmt_panda_status)()))
            for arm in L.arms]
        self.ft_inputs = [self.DeclareAbstractInputPort(
            f"lcmt_force_torque_{arm}", AbstractValue.Make(frozen(lcmt_force_torque)()))
            for arm in L.arms]
        self._held = self.DeclareDiscreteState(2 * nv + 6 * n)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        reads = {self.xd_ticket(), self.time_ticket()} | {
            p.ticket() for p in self.status_inputs + self.ft_inputs}
        self._decoded = self.DeclareCacheEntry("decoded", ValueProducer(
            allocate=lambda: AbstractValue.Make(None), calc=self._decode), reads)
        deps = {self._decoded.ticket()}
        self.arm_state_output = self.DeclareVectorOutputPort(
            "arm_state_measured", 2 * nv, lambda c, o: o.SetFromVector(
                self._decoded.Eval(c)[0][:2 * nv]), prerequisites_of_calc=deps)
        self.hand_wrench_output = self.DeclareVectorOutputPort(
            "hand_wrench_measured", 6 * n, lambda c, o: o.SetFromVector(
                self._decoded.Eval(c)[0][2 * nv:]), prerequisites_of_calc=deps)
        self.fresh_output = self.DeclareVectorOutputPort(
            "hand_wrench_fresh", n, lambda c, o: o.SetFromVector(self._decoded.Eval(c)[1]),
            prerequisites_of_calc=deps)
        self.wire_status_output = self.DeclareVectorOutputPort(
            "wire_status", 2 * n, lambda c, o: o.SetFromVector(self._decoded.Eval(c)[2]),
            prerequisites_of_calc=deps)

    def initial_values(self, q0):
        """Sets nothing: the first tick's messages are required (ControllerLoop waits)."""

    def _decode(self, context, value):
        L = self._layout
        n, nv = L.num_arms, L.num_joints
        x = context.get_discrete_state(self._held).value().copy()
        t = context.get_time()
        half = 0.5 * self._period
        wire = np.zeros(2 * n)
        for a in range(n):
            msg = self.status_inputs[a].Eval(context)
            j = L.joints(a)
            if _is_empty_status(msg):
                wire[a] = WIRE_STALE
                continue
            if check_status(msg):
                wire[a] = WIRE_REFUSED
                continue
            x[:nv][j] = msg.joint_position
            x[nv:2 * nv][j] = msg.joint_velocity
            wire[a] = WIRE_FRESH if msg.utime * 1e-6 > t - half else WIRE_STALE
        for a in range(n):
            msg = self.ft_inputs[a].Eval(context)
            if check_ft(msg):
                wire[n + a] = WIRE_REFUSED
                continue
            x[2 * nv + 6 * a: 2 * nv + 6 * a + 6] = ft_wrench(msg)
            # A sample of this tick or a newer one (the next tick's may already be in when
            # the controller is late) is fresh.
            wire[n + a] = WIRE_FRESH if msg.timestamp * 1e-6 > t - half else WIRE_STALE
        fresh = (wire[n:] == WIRE_FRESH).astype(float)
        if np.any(wire[:n] != WIRE_FRESH):
            fresh[:] = 0.0
        value.set_value((x, fresh, wire))

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._held).SetFromVector(self._decoded.Eval(context)[0])


class WireReferences(LeafSystem):
    """q* and y*: the scenario's references sampled at the wire ticks (a table built from
    the scenario's own reference sources), replaced from its arrival by a good message on
    OBJECT_IMPEDANCE_REFERENCE (lcmt_scope: [q* (nv, rad); y* (7)]).

    Input ``lcmt_scope_reference`` (abstract); outputs ``joint_position_desired`` (nv),
    ``object_pose_desired`` (7)."""

    def __init__(self, nv: int, table: np.ndarray, period_s: float):
        super().__init__()
        self._nv, self._table, self._period = nv, np.asarray(table, float), float(period_s)
        self.reference_input = self.DeclareAbstractInputPort(
            "lcmt_scope_reference", AbstractValue.Make(frozen(lcmt_scope)()))
        deps = {self.time_ticket(), self.reference_input.ticket()}
        self.joint_position_desired_output = self.DeclareVectorOutputPort(
            "joint_position_desired", nv, lambda c, o: o.SetFromVector(self.value(c)[:nv]),
            prerequisites_of_calc=deps)
        self.object_pose_desired_output = self.DeclareVectorOutputPort(
            "object_pose_desired", 7, lambda c, o: o.SetFromVector(self.value(c)[nv:]),
            prerequisites_of_calc=deps)

    def value(self, context) -> np.ndarray:
        msg = self.reference_input.Eval(context)
        if msg.size and not check_reference(msg, self._nv):
            return np.asarray(msg.value, float)
        k = min(int(round(context.get_time() / self._period)), len(self._table) - 1)
        return self._table[max(k, 0)]


class CommandEncoder(LeafSystem):
    """The commands: per arm lcmt_panda_command (torque mode, utime = now) with
    tau - g_ctrl(q), g_ctrl = -tau_g of the controller plant at the measured q.

    Inputs ``joint_torque_commanded`` (nv), ``arm_state_measured`` (2 nv); outputs
    ``lcmt_panda_command_<ARM>`` (abstract) and ``joint_torque_without_gravity`` (nv)."""

    def __init__(self, layout: WireLayout, controller_plant):
        super().__init__()
        self._layout, self._plant = layout, controller_plant
        nv = layout.num_joints
        self.torque_input = self.DeclareVectorInputPort("joint_torque_commanded", nv)
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured", 2 * nv)
        self._scratch = declare_plant_scratch(self, controller_plant, self.arm_state_input,
                                              "arm_state_measured")
        reads = {self.torque_input.ticket(), self._scratch.ticket()}
        self._tau = self.DeclareCacheEntry("torque without gravity", ValueProducer(
            allocate=lambda: AbstractValue.Make(None), calc=self._calc), reads)
        deps = {self._tau.ticket(), self.time_ticket()}
        self.command_outputs = []
        for a, arm in enumerate(layout.arms):
            self.command_outputs.append(self.DeclareAbstractOutputPort(
                f"lcmt_panda_command_{arm}", lambda: AbstractValue.Make(frozen(lcmt_panda_command)()),
                lambda c, v, a=a: v.set_value(command_message(
                    us(c.get_time()), self._tau.Eval(c)[self._layout.joints(a)])),
                prerequisites_of_calc=deps))
        self.without_gravity_output = self.DeclareVectorOutputPort(
            "joint_torque_without_gravity", nv,
            lambda c, o: o.SetFromVector(self._tau.Eval(c)), prerequisites_of_calc=deps)

    def gravity_compensation(self, context) -> np.ndarray:
        return -self._plant.CalcGravityGeneralizedForces(self._scratch.Eval(context))

    def _calc(self, context, value):
        value.set_value(self.torque_input.Eval(context) - self.gravity_compensation(context))
