"""JointStateSensor: the joint encoders and their velocity estimate, with optional noise.

    q_measured = q,   qdot_measured = qdot + n,   n ~ N(0, sigma^2) per joint

drawn once per controller tick k = round(t / period) from a generator seeded by
(seed, k, 1), so a run is reproducible and the noise needs no state.

Ports:
- input  ``arm_state_true``: [q (rad); qdot (rad/s)] of the robot.
- output ``arm_state_measured``: the same with noisy velocities.
"""

import numpy as np

from systems.leaf_system import WitnessFreeLeafSystem
from systems.faults import check_finite


class JointStateSensor(WitnessFreeLeafSystem):
    """Joint encoders with optional velocity noise (module docstring)."""

    def __init__(self, num_joints, velocity_std_rad_per_s, seed=0, period_s=5e-4):
        super().__init__()
        if not (np.isfinite(velocity_std_rad_per_s) and velocity_std_rad_per_s >= 0):
            raise ValueError(f"velocity_std_rad_per_s must be finite and >= 0, got "
                             f"{velocity_std_rad_per_s}")
        self._n, self._std, self._seed, self._period = (
            num_joints, float(velocity_std_rad_per_s), int(seed), period_s)
        self.arm_state_input = self.DeclareVectorInputPort("arm_state_true", 2 * num_joints)
        self.arm_state_output = self.DeclareVectorOutputPort(
            "arm_state_measured", 2 * num_joints, self._calc,
            prerequisites_of_calc={self.arm_state_input.ticket(), self.time_ticket()})

    def _calc(self, context, output):
        x = check_finite("arm_state_true", context, self.arm_state_input.Eval(context)).copy()
        tick = int(round(context.get_time() / self._period))
        rng = np.random.default_rng((self._seed, tick, 1))
        x[self._n:] += self._std * rng.standard_normal(self._n)
        output.SetFromVector(x)
