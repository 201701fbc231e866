"""ControlStack: every custom per-tick computation of the experiment in one LeafSystem, for
speed (`controller_stack: fused` in a scenario).

It runs, in this order and by calling the component systems' own methods (so the same
compiled kernels and the same reference paths), what the modular diagram spreads over seven
systems and about sixteen Python port callbacks a tick:

    HandWrenchSensor.raw (+ filter)    f, the measured contact wrenches
    ArmKinematics.compute              J, Jdot qdot, M, c, contact poses (eq. 5, 16)
    ObjectStateEstimator.compute       object pose and velocity (19)
    WrenchEstimator.estimate           F (18)
    InteractionForcePI.command         f_ij, a_rel, alpha_rel (15)
    ClosedChainImpedanceController     tau (20)-(22)

In pydrake each port callback costs several microseconds whatever it computes, so with
sixteen of them the wiring costs more than the math; here one cache entry computes the
tick and every output port reads it. The modular diagram stays the reference (the paper's
structure, one system per equation, what `diagrams/experiment.py` builds by default);
tests/test_control_stack.py checks that both give the same trajectories.

State: the PI's integral (when it has integral gains) and the wrench filter's state (when
the sensor filters), updated once per period exactly as in the component systems.

Ports (same names, units and frames as the components'):
- input ``plant_state`` (the simulated plant's [q; v], for the wrench sensor),
  ``arm_state_measured``, ``object_pose_desired``, ``joint_position_desired``.
- output ``joint_torque_commanded``, ``hand_wrench_measured``, ``object_pose_estimated``,
  ``object_velocity_estimated``, ``interaction_force_measured``,
  ``object_external_wrench_estimated``, ``torque_saturated``, ``contact_positions``, and
  ``telemetry``: those eight concatenated (slices in `telemetry_slices`), which the
  experiment logs with one logger.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems import control_kernels as ck
from systems.arm_kinematics import ArmKinematicsData
from systems.closed_chain_impedance_controller import ControlOutput
from systems.faults import check_finite
from systems.object_state_estimator import GraspEstimate
from systems.plant_scratch import declare_plant_scratch


@dataclass
class Tick:
    """One tick's signals."""

    f: np.ndarray  # measured contact wrenches
    kin: object  # ArmKinematicsData
    est: object  # GraspEstimate
    F: np.ndarray  # external wrench estimate (18)
    f_ij: np.ndarray
    a_rel: np.ndarray
    alpha_rel: np.ndarray
    control: object  # ControlOutput
    raw: np.ndarray  # the unfiltered sensor reading (for the filter update)
    out: np.ndarray | None = None  # tick_kernel's buffer, when it computed the tick


class ControlStack(LeafSystem):
    def __init__(self, plant, controller_plant, sensor, kinematics, estimator,
                 wrench_estimator, pi, controller, period_s):
        super().__init__()
        self._sensor, self._kin, self._estimator = sensor, kinematics, estimator
        self._wrench, self._pi, self._controller = wrench_estimator, pi, controller
        nq = controller_plant.num_positions()
        self._nq = nq
        n = len(pi.pairs)
        m = sensor.hand_wrench_output.size()
        self.plant_state_input = self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_measured",
                                                           kinematics.arm_state_input.size())
        self.object_pose_desired_input = self.DeclareVectorInputPort("object_pose_desired", 7)
        self.joint_position_desired_input = self.DeclareVectorInputPort(
            "joint_position_desired", nq)
        self._plant_scratch = declare_plant_scratch(self, plant, self.plant_state_input,
                                                    "plant_state")
        self._arm_scratch = (declare_plant_scratch(self, controller_plant,
                                                   self.arm_state_input, "arm_state_measured")
                             if kinematics.uses_scratch else None)
        reads = {self._plant_scratch.ticket(), self.arm_state_input.ticket(),
                 self.object_pose_desired_input.ticket(),
                 self.joint_position_desired_input.ticket()}
        if self._arm_scratch is not None:
            reads.add(self._arm_scratch.ticket())
        if sensor.time_dependent:
            reads.add(self.time_ticket())
        self._z = None
        self._z0 = pi.CreateDefaultContext().get_discrete_state(0).value().copy()
        if pi.integrates:
            self._z = self.DeclareDiscreteState(self._z0.size)
            reads.add(self.discrete_state_ticket(self._z))
        self._y = None
        if sensor.filtered:
            self._y = self.DeclareDiscreteState(m)
            self.DeclareInitializationDiscreteUpdateEvent(self._init_filter)
            reads.add(self.discrete_state_ticket(self._y))
        self.has_update = self._z is not None or self._y is not None
        if self.has_update:
            self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self._packed = self._pack_tick_kernel()
        self._m = m
        self._sensed = None
        if (self._packed is not None and sensor._model is not None
                and not sensor.time_dependent and not sensor.filtered):
            self._sensed = ck.pack_sensor(sensor._model) + (sensor._model.kin_size,)
        self._k = kinematics.contact_positions_output.size()  # contact positions, 3 n
        self._tel_index = self._telemetry_index() if self._packed is not None else None
        self._tick = self.DeclareCacheEntry(
            "one controller tick", ValueProducer(
                allocate=lambda: AbstractValue.Make(None), calc=self._calc_tick), reads)
        deps = {self._tick.ticket()}

        def port(name, size, get):
            return self.DeclareVectorOutputPort(
                name, size, lambda c, o: o.SetFromVector(get(self._tick.Eval(c))),
                prerequisites_of_calc=deps)

        self.joint_torque_output = port("joint_torque_commanded", nq, lambda t: t.control.tau)
        self.hand_wrench_output = port("hand_wrench_measured", m, lambda t: t.f)
        self.object_pose_output = port(
            "object_pose_estimated", 7,
            lambda t: np.concatenate([t.est.p_NO, self._quaternion(t.est)]))
        self.object_velocity_output = port("object_velocity_estimated", 6,
                                           lambda t: t.est.ydot)
        self.interaction_force_output = port("interaction_force_measured", n,
                                             lambda t: t.f_ij)
        self.external_wrench_output = port("object_external_wrench_estimated", 6,
                                           lambda t: t.F)
        self.torque_saturated_output = port("torque_saturated", 1,
                                            lambda t: [float(t.control.saturated)])
        k = self._k
        self.contact_positions_output = port("contact_positions", k,
                                             lambda t: t.kin.buffer[:k])
        # All of the above in one vector, for one logger instead of eight (each output
        # callback costs several microseconds a tick): TELEMETRY names its slices.
        sizes = [("hand_wrench_measured", m), ("object_pose_estimated", 7),
                 ("object_velocity_estimated", 6), ("interaction_force_measured", n),
                 ("object_external_wrench_estimated", 6), ("joint_torque_commanded", nq),
                 ("torque_saturated", 1), ("contact_positions", k)]
        self.telemetry_slices, start = {}, 0
        for name, size in sizes:
            self.telemetry_slices[name] = (start, start + size)
            start += size
        self.telemetry_output = self.DeclareVectorOutputPort(
            "telemetry", start, self._calc_telemetry, prerequisites_of_calc=deps)

    def _pack_tick_kernel(self):
        """tick_kernel's packed parameters, or None if a component has no kernel here (a
        robot the tree kinematics cannot model, the PI's basis path)."""
        kin, est, w, pi, ctrl = (self._kin, self._estimator, self._wrench, self._pi,
                                 self._controller)
        if kin._tree is None or not pi._use_kernel:
            return None
        n, m, nq = len(pi._types), est._m, self._nq
        packed = ck.pack_tick(kin._tree.mi, kin._tree.mf, est._dims, est._p_OC, est._R_OC,
                              w._params, pi._kernel_dims, pi._kernel_params,
                              ctrl._kernel_dims, ctrl._kernel_params, ck.kin_size(n, m, nq),
                              ck.est_size(n, m), len(pi.pairs), n, nq)
        return packed + (ck.kin_layout(n, m, nq), ck.est_layout(n, m), n, len(pi.pairs))

    def _tick_compiled(self, x, f, pose_des, q_des, z, raw):
        """The whole tick in one tick_kernel call, or None (then the component path)."""
        P_i, P_f, size, slices, kin_layout, est_layout, n, n_pairs = self._packed
        out = np.empty(size)
        if not ck.run(ck.tick_kernel, x, f, pose_des, q_des, z, P_i, P_f, out):
            return None
        return self._wrap_tick(out, f, raw)

    def _wrap_tick(self, out, f, raw):
        P_i, P_f, size, slices, kin_layout, est_layout, n, n_pairs = self._packed
        (k0, k1), (e0, e1), (F0, F1), (p0, p1), (c0, c1) = slices
        p, R, J, Jdv, M, c, q, v = kin_layout
        kin = ArmKinematicsData.from_buffer(out[k0:k1], (q, v, p, R, J, Jdv, M, c))
        est = GraspEstimate.from_buffer(out[e0:e1], est_layout)
        nq = self._nq
        ctrl = out[c0:c1]
        control = ControlOutput(ctrl[:nq], ctrl[nq:2 * nq], ctrl[2 * nq:2 * nq + 6],
                                ctrl[2 * nq + 6:2 * nq + 12], bool(ctrl[-1]))
        pi = out[p0:p1]
        return Tick(f, kin, est, out[F0:F1], pi[:n_pairs], pi[n_pairs:n_pairs + 3 * n],
                    pi[n_pairs + 3 * n:], control, raw, out)

    @staticmethod
    def _quaternion(est):
        if est.quaternion is not None:
            return est.quaternion
        from pydrake.math import RotationMatrix

        return RotationMatrix(est.R_NO).ToQuaternion().wxyz()

    def _telemetry_index(self):
        """Indices into tick_kernel's buffer of every telemetry entry after f."""
        P_i, P_f, size, slices, kin_layout, est_layout, n, n_pairs = self._packed
        (k0, _), (e0, _), (F0, F1), (p0, _), (c0, c1) = slices
        est = {name: (e0 + a, e0 + b) for name, (a, b, _) in zip(GraspEstimate.FIELDS,
                                                                  est_layout)}
        nq = self._nq
        parts = [est["p_NO"], est["quaternion"], est["ydot"], (p0, p0 + n_pairs), (F0, F1),
                 (c0, c0 + nq), (c1 - 1, c1), (k0, k0 + self._k)]
        return np.concatenate([np.arange(a, b) for a, b in parts])

    def _calc_telemetry(self, context, output):
        t = self._tick.Eval(context)
        if t.out is not None:
            output.SetFromVector(np.concatenate((t.f, t.out[self._tel_index])))
            return
        output.SetFromVector(np.concatenate([
            t.f, t.est.p_NO, self._quaternion(t.est), t.est.ydot, t.f_ij, t.F, t.control.tau,
            [float(t.control.saturated)], t.kin.buffer[:self._k]]))

    def _calc_tick(self, context, value):
        if self._sensed is not None:
            # Noiseless, unfiltered sensor: sensing and the tick in one compiled call. A
            # refusal (including a non-finite input, which reaches tau) takes the path below,
            # which names the bad signal.
            S_i, S_f, kin_size = self._sensed
            z = (context.get_discrete_state(self._z).value() if self._z is not None
                 else self._z0)
            out = np.empty(self._packed[2])
            f = np.empty(self._m)
            if ck.run(ck.sensed_tick_kernel, self.plant_state_input.Eval(context),
                      self.arm_state_input.Eval(context),
                      self.object_pose_desired_input.Eval(context),
                      self.joint_position_desired_input.Eval(context), z,
                      self._packed[0], self._packed[1], S_i, S_f, out, f,
                      np.empty(kin_size)):
                value.set_value(self._wrap_tick(out, f, f))
                return
        sensor = self._sensor
        x_plant = check_finite("plant_state", context, self.plant_state_input.Eval(context))
        raw = sensor.raw_at(x_plant, context.get_time(),
                            lambda: self._plant_scratch.Eval(context))
        f = raw if self._y is None else sensor.filter_step(
            context.get_discrete_state(self._y).value(), raw)
        check_finite("hand_wrench_measured", context, f)
        x = check_finite("arm_state_measured", context, self.arm_state_input.Eval(context))
        z = (context.get_discrete_state(self._z).value() if self._z is not None
             else self._z0)
        pose_des = self.object_pose_desired_input.Eval(context)
        q_des = self.joint_position_desired_input.Eval(context)
        if self._packed is not None:
            tick = self._tick_compiled(x, f, pose_des, q_des, z, raw)
            if tick is not None:
                check_finite("joint_torque_commanded", context, tick.control.tau)
                value.set_value(tick)
                return
        kin = self._kin.compute(x, None if self._arm_scratch is None
                                else self._arm_scratch.Eval(context))
        est = self._estimator.compute(kin)
        F = self._wrench.estimate(est, f)
        f_ij, a_rel, alpha_rel = self._pi.command(f, est, z)
        ctrl = self._controller
        out = ctrl._compute_compiled(kin, est, F, f, a_rel, pose_des, q_des, alpha_rel)
        if out is None:
            for name, v in (("object_external_wrench_estimated", F),
                            ("contact_relative_acceleration_commanded", a_rel),
                            ("contact_relative_angular_acceleration_commanded", alpha_rel),
                            ("object_pose_desired", pose_des),
                            ("joint_position_desired", q_des)):
                check_finite(name, context, v)
            out = ctrl.compute_reference(kin, est, F, f, a_rel, pose_des, q_des, alpha_rel)
        check_finite("joint_torque_commanded", context, out.tau)
        value.set_value(Tick(f, kin, est, F, f_ij, a_rel, alpha_rel, out, raw))

    def _update(self, context, discrete_state):
        tick = self._tick.Eval(context)
        if self._z is not None:
            z = context.get_discrete_state(self._z).value()
            discrete_state.get_mutable_vector(self._z).SetFromVector(
                self._pi.integral_next(tick.f, tick.est, z, tick.f_ij))
        if self._y is not None:
            discrete_state.get_mutable_vector(self._y).SetFromVector(tick.f)

    def _init_filter(self, context, discrete_state):
        x_plant = self.plant_state_input.Eval(context)
        raw = self._sensor.raw_at(x_plant, context.get_time(),
                                  lambda: self._plant_scratch.Eval(context))
        discrete_state.get_mutable_vector(self._y).SetFromVector(raw)
