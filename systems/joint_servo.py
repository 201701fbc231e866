"""JointServo: an arm's own joint position servo (its firmware, on the world side), so that
a controller that commands joint positions and velocities (`controller: admittance`)
drives the same simulated plant as a torque controller:

    tau = K_p (q_c - q) + K_d (qdot_c - v) + g(q) + tau_ff,   clipped at +-tau_max

g(q) the arm's gravity torques of its own model (the robot plant without the object: the
object's weight is the controller's business), per-joint gains K_p = w^2 m_i,
K_d = 2 zeta w m_i with w = 2 pi f and m_i the joint-space inertia diagonal M_ii at the
start (fixed gains, as firmware has), tau_max the scenario's torque limits (none: no clip).

Ports: input ``joint_state_commanded`` ([q_c (rad); qdot_c (rad/s)], 2 nq),
``arm_state`` ([q; v] of the encoders, 2 nq), ``joint_torque_feedforward`` (nq, N m);
output ``joint_torque`` (nq, N m).
"""

from __future__ import annotations

import math

import numpy as np

from systems.leaf_system import WitnessFreeLeafSystem
from systems.multibody.plant_scratch import declare_plant_scratch


def servo_gains(robot_plant, q0, frequency_hz: float, damping_ratio: float):
    """(K_p, K_d) per joint from M_ii(q0) of `robot_plant` (module docstring)."""
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise ValueError(f"servo_gains: frequency_hz = {frequency_hz!r}; expected > 0")
    if not (math.isfinite(damping_ratio) and damping_ratio > 0):
        raise ValueError(f"servo_gains: damping_ratio = {damping_ratio!r}; expected > 0")
    ctx = robot_plant.CreateDefaultContext()
    robot_plant.SetPositions(ctx, np.asarray(q0, float))
    m = np.diag(robot_plant.CalcMassMatrix(ctx)).copy()
    w = 2.0 * math.pi * frequency_hz
    return w * w * m, 2.0 * damping_ratio * w * m


class JointServo(WitnessFreeLeafSystem):
    """The joint PD with gravity compensation (module docstring)."""

    def __init__(self, robot_plant, K_p, K_d, torque_limit=None):
        super().__init__()
        nq = robot_plant.num_positions()
        if robot_plant.num_velocities() != nq:
            raise ValueError(f"JointServo: a robot plant with nq = {nq} != nv = "
                             f"{robot_plant.num_velocities()}")
        self._plant = robot_plant
        self.K_p = np.broadcast_to(np.asarray(K_p, float), (nq,)).copy()
        self.K_d = np.broadcast_to(np.asarray(K_d, float), (nq,)).copy()
        if np.any(self.K_p < 0) or np.any(self.K_d < 0):
            raise ValueError(f"JointServo: gains must be >= 0, got K_p {self.K_p.tolist()}, "
                             f"K_d {self.K_d.tolist()}")
        self.limit = (np.full(nq, np.inf) if torque_limit is None
                      else np.broadcast_to(np.asarray(torque_limit, float), (nq,)).copy())
        self._nq = nq
        self.joint_state_commanded_input = self.DeclareVectorInputPort(
            "joint_state_commanded", 2 * nq)
        self.arm_state_input = self.DeclareVectorInputPort("arm_state", 2 * nq)
        self.feedforward_input = self.DeclareVectorInputPort("joint_torque_feedforward", nq)
        self._scratch = declare_plant_scratch(self, robot_plant, self.arm_state_input,
                                              "arm_state")
        self.torque_output = self.DeclareVectorOutputPort("joint_torque", nq, self._calc)

    def _calc(self, context, output):
        nq = self._nq
        cmd = self.joint_state_commanded_input.Eval(context)
        x = self.arm_state_input.Eval(context)
        pc = self._scratch.Eval(context)
        g = -self._plant.CalcGravityGeneralizedForces(pc)  # the torque that holds the arm
        tau = (self.K_p * (cmd[:nq] - x[:nq]) + self.K_d * (cmd[nq:] - x[nq:]) + g
               + self.feedforward_input.Eval(context))
        output.SetFromVector(np.clip(tau, -self.limit, self.limit))
