"""WrenchEstimator: the quasi-static external wrench on the object, eq. (18).

    F = -G^T f - m g^,   g^ = [g; r_G x g]                                  (18)

from the object equation of motion (14), F_ma = F + G^T f + m g^, with the inertial term
F_ma dropped. f holds the measured contact forces/torques ON the object (HandWrenchSensor),
G = G(r_i) the grasp matrix of the estimated grasp, m and r_G the mass and centre of mass
the controller believes (parameters: they may differ from the true object), g gravity.
F = [force (N); moment about O (N m)] in the ground frame N.

Ports:
- input  ``hand_wrench_measured``: f (N, N m), paper ordering.
- input  ``grasp_estimate``: GraspEstimate (abstract), for G, R_NO.
- output ``object_external_wrench_estimated``: F, 6.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from systems.control_kernels import wrench_kernel
from systems.object_state_estimator import GraspEstimate


def external_wrench(G, f, mass, r_G, gravity):
    """Eq. (18) for one sample; r_G is O -> centre of mass in N."""
    (x, y, z), (gx, gy, gz) = r_G, gravity
    g_hat = np.array([gx, gy, gz, y * gz - z * gy, z * gx - x * gz, x * gy - y * gx])
    return -(G.T @ f) - mass * g_hat


class WrenchEstimator(LeafSystem):
    def __init__(self, num_constraints, object_mass_kg, com_in_object_m=(0.0, 0.0, 0.0),
                 gravity=(0.0, 0.0, -9.81)):
        super().__init__()
        if not np.isfinite(object_mass_kg) or object_mass_kg < 0:
            raise ValueError(f"object_mass_kg must be finite and >= 0, got {object_mass_kg}")
        self._mass = float(object_mass_kg)
        self._p_OG = np.asarray(com_in_object_m, float)
        self._g = np.asarray(gravity, float)
        self._params = np.concatenate([[self._mass], self._p_OG, self._g]).astype(float)
        self.hand_wrench_input = self.DeclareVectorInputPort(
            "hand_wrench_measured", num_constraints)
        self.grasp_estimate_input = self.DeclareAbstractInputPort(
            "grasp_estimate", AbstractValue.Make(GraspEstimate(*([None] * 7))))
        self.external_wrench_output = self.DeclareVectorOutputPort(
            "object_external_wrench_estimated", 6, self._calc,
            prerequisites_of_calc={self.hand_wrench_input.ticket(),
                                   self.grasp_estimate_input.ticket()})

    def estimate(self, est, f) -> np.ndarray:
        """F of (18) for one sample (the kernel on a buffer-backed estimate)."""
        if est.buffer is not None:
            out = np.empty(6)
            wrench_kernel(f, est.buffer, self._params, out)
            return out
        return external_wrench(est.G, f, self._mass, est.R_NO @ self._p_OG, self._g)

    def _calc(self, context, output):
        output.SetFromVector(self.estimate(self.grasp_estimate_input.Eval(context),
                                           self.hand_wrench_input.Eval(context)))
