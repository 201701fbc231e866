"""JointServo: an arm's own joint position servo (its firmware, on the world side), so that
a controller that commands joint positions and velocities (`controller: admittance`)
drives the same simulated plant as a torque controller:

    tau = K_p (q_c - q) + K_d (qdot_c - v) + g(q) + tau_ff,   clipped at +-tau_max

g(q) the arm's gravity torques of its own model (the robot plant without the object: the
object's weight is the controller's business), w = 2 pi f, tau_max the scenario's torque
limits (none: no clip), fixed gains (as firmware has) from the joint-space inertia M(q0) at
the start, by one of two servo models (`servo_gains`, scenario field
`admittance.servo_inertia`):

- ``matrix``: K_p = w^2 M(q0), K_d = 2 zeta w M(q0) (the PD decoupled by the arm's inertia):
  at q0 the free arm's joint errors obey e'' + 2 zeta w e' + w^2 e = 0, every mode at w;
- ``diagonal``: per joint K_p = w^2 M_ii, K_d = 2 zeta w M_ii (a decentralised PD). On an
  arm with strongly coupled joints the modes' rates are those of M^-1 diag(M_ii), far above
  w: on the Panda (joints 1 and 3 nearly parallel, M_11 = 1.72 but 1/(M^-1)_11 = 0.077
  kg m^2) h eig(M^-1 K_d) reaches 4.4 at the 0.5 ms step, beyond the explicit step's
  limit of 2, and the servo chatters at the Nyquist rate on its torque limits.

The torque is applied explicitly by the discrete plant (v+ = v + h M^-1 tau, q+ = q + h v+),
so the servo is stable at the step h only if that update's spectral radius on the free arm
at q0 (`servo_spectral_radius`) is below 1; validation refuses a servo that is not.

Ports: input ``joint_state_commanded`` ([q_c (rad); qdot_c (rad/s)], 2 nq),
``arm_state`` ([q; v] of the encoders, 2 nq), ``joint_torque_feedforward`` (nq, N m);
output ``joint_torque`` (nq, N m).
"""

from __future__ import annotations

import math

import numpy as np

from systems.leaf_system import WitnessFreeLeafSystem
from systems.multibody.plant_scratch import declare_plant_scratch


SERVO_INERTIA = ("diagonal", "matrix")


def mass_matrix_at(robot_plant, q0) -> np.ndarray:
    """M(q0) of `robot_plant`."""
    ctx = robot_plant.CreateDefaultContext()
    robot_plant.SetPositions(ctx, np.asarray(q0, float))
    return robot_plant.CalcMassMatrix(ctx)


def servo_gains(robot_plant, q0, frequency_hz: float, damping_ratio: float,
                inertia: str = "diagonal"):
    """(K_p, K_d) from M(q0) of `robot_plant` (module docstring): per joint (vectors) for
    inertia 'diagonal', (nq, nq) matrices for 'matrix'."""
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise ValueError(f"servo_gains: frequency_hz = {frequency_hz!r}; expected > 0")
    if not (math.isfinite(damping_ratio) and damping_ratio > 0):
        raise ValueError(f"servo_gains: damping_ratio = {damping_ratio!r}; expected > 0")
    if inertia not in SERVO_INERTIA:
        raise ValueError(f"servo_gains: inertia = {inertia!r}; expected one of "
                         f"{list(SERVO_INERTIA)}")
    M = mass_matrix_at(robot_plant, q0)
    m = np.diag(M).copy() if inertia == "diagonal" else M
    w = 2.0 * math.pi * frequency_hz
    return w * w * m, 2.0 * damping_ratio * w * m


def servo_spectral_radius(M, K_p, K_d, h: float) -> float:
    """The spectral radius of the servo's error update at the plant's step h on the free
    arm of inertia M (the plant applies the torque explicitly): v+ = v - h M^-1 (K_p e +
    K_d v), e+ = e + h v+. Below 1: the servo is stable at h (module docstring)."""
    n = M.shape[0]
    K_p = np.diag(K_p) if np.ndim(K_p) == 1 else np.asarray(K_p)
    K_d = np.diag(K_d) if np.ndim(K_d) == 1 else np.asarray(K_d)
    P, D = np.linalg.solve(M, K_p), np.linalg.solve(M, K_d)
    I = np.eye(n)
    A = np.block([[I - h * h * P, h * (I - h * D)], [-h * P, I - h * D]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))


class JointServo(WitnessFreeLeafSystem):
    """The joint PD with gravity compensation (module docstring)."""

    def __init__(self, robot_plant, K_p, K_d, torque_limit=None):
        super().__init__()
        nq = robot_plant.num_positions()
        if robot_plant.num_velocities() != nq:
            raise ValueError(f"JointServo: a robot plant with nq = {nq} != nv = "
                             f"{robot_plant.num_velocities()}")
        self._plant = robot_plant
        # per-joint gains (vectors, or scalars for all) or (nq, nq) gain matrices
        self._matrix = np.ndim(K_p) == 2
        if self._matrix != (np.ndim(K_d) == 2):
            raise ValueError("JointServo: K_p and K_d must both be matrices or both vectors")
        shape = (nq, nq) if self._matrix else (nq,)
        self.K_p = np.broadcast_to(np.asarray(K_p, float), shape).copy()
        self.K_d = np.broadcast_to(np.asarray(K_d, float), shape).copy()
        if self._matrix:
            for name, K in (("K_p", self.K_p), ("K_d", self.K_d)):
                if not (np.allclose(K, K.T) and np.all(np.linalg.eigvalsh(0.5 * (K + K.T))
                                                       >= 0)):
                    raise ValueError(f"JointServo: a gain matrix must be symmetric positive "
                                     f"semidefinite; {name} is not")
        elif np.any(self.K_p < 0) or np.any(self.K_d < 0):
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
        if self._matrix:
            tau = (self.K_p @ (cmd[:nq] - x[:nq]) + self.K_d @ (cmd[nq:] - x[nq:]) + g
                   + self.feedforward_input.Eval(context))
        else:
            tau = (self.K_p * (cmd[:nq] - x[:nq]) + self.K_d * (cmd[nq:] - x[nq:]) + g
                   + self.feedforward_input.Eval(context))
        output.SetFromVector(np.clip(tau, -self.limit, self.limit))
