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

from systems.leaf_system import WitnessFreeLeafSystem
from systems.math.estimation import estimate_external_wrench
from systems.signals import GraspEstimate


class WrenchEstimator(WitnessFreeLeafSystem):
    """Eq. (18), the quasi-static external wrench on the object (module docstring)."""

    def __init__(self, num_constraints, object_mass_kg, com_in_object_m=(0.0, 0.0, 0.0),
                 gravity=(0.0, 0.0, -9.81)):
        super().__init__()
        if not np.isfinite(object_mass_kg) or object_mass_kg < 0:
            raise ValueError(f"object_mass_kg must be finite and >= 0, got {object_mass_kg}")
        self._mass = float(object_mass_kg)
        self._p_OG = np.ascontiguousarray(com_in_object_m, float)
        self._g = np.ascontiguousarray(gravity, float)
        if self._p_OG.shape != (3,) or self._g.shape != (3,):
            raise ValueError(f"com_in_object_m and gravity must be 3-vectors, got "
                             f"{self._p_OG.shape} and {self._g.shape}")
        self.hand_wrench_input = self.DeclareVectorInputPort(
            "hand_wrench_measured", num_constraints)
        self.grasp_estimate_input = self.DeclareAbstractInputPort(
            "grasp_estimate", AbstractValue.Make(GraspEstimate.empty(("hand", "hand"))))
        self.external_wrench_output = self.DeclareVectorOutputPort(
            "object_external_wrench_estimated", 6, self._calc,
            prerequisites_of_calc={self.hand_wrench_input.ticket(),
                                   self.grasp_estimate_input.ticket()})

    @property
    def object_mass_kg(self) -> float:
        """The object mass this estimator believes (the m of eq. 18)."""
        return self._mass

    def estimate(self, est: GraspEstimate, f) -> np.ndarray:
        """F of (18) for one sample."""
        F = np.empty(6)
        estimate_external_wrench(est.buffer, est.layout.offsets, f, self._mass, self._p_OG,
                                 self._g, F)
        return F

    def _calc(self, context, output):
        output.SetFromVector(self.estimate(self.grasp_estimate_input.Eval(context),
                                           self.hand_wrench_input.Eval(context)))
