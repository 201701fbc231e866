"""ExternalWrenchSource: a step of external wrench on the object (simulation side only).

Outputs the list of ExternallyAppliedSpatialForce that the plant's
``applied_spatial_force`` input takes: from start_time_s to start_time_s + duration_s, the
wrench [force (N); moment about the object origin O (N m)] expressed in the world frame or
in the object's body frame; nothing otherwise. The controller never reads this: it sees the
push only through the hand force/torque sensors (eq. 18).

Ports:
- input  ``plant_state`` (only read when frame == 'object', for the object's orientation).
- output ``object_wrench_applied``: list of ExternallyAppliedSpatialForce (abstract).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce

from systems.leaf_system import WitnessFreeLeafSystem
from systems.multibody.plant_scratch import declare_plant_scratch

FRAMES = ("world", "object")


class ExternalWrenchSource(WitnessFreeLeafSystem):
    """A scripted external wrench on a body over a time window (module docstring)."""

    def __init__(self, plant, body, wrench, start_time_s, duration_s=np.inf, frame="world"):
        super().__init__()
        wrench = np.asarray(wrench, float)
        if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
            raise ValueError(f"external wrench must be 6 finite numbers, got {wrench.tolist()}")
        if frame not in FRAMES:
            raise ValueError(f"unknown wrench frame {frame!r}; expected one of {FRAMES}")
        self._plant, self._body = plant, body
        self._wrench = wrench
        self._t0, self._t1 = float(start_time_s), float(start_time_s) + float(duration_s)
        self._frame = frame
        self.plant_state_input = self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self._scratch = declare_plant_scratch(self, plant, self.plant_state_input,
                                              "plant_state")
        prereq = {self.time_ticket()}
        if frame == "object":
            prereq.add(self._scratch.ticket())
        self.wrench_output = self.DeclareAbstractOutputPort(
            "object_wrench_applied",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc, prerequisites_of_calc=prereq)

    def wrench_in_world(self, t, R_WB=None) -> np.ndarray:
        """[force; moment] in world at time t (zeros outside the window)."""
        if not (self._t0 <= t < self._t1):
            return np.zeros(6)
        if self._frame == "world":
            return self._wrench.copy()
        return np.concatenate([R_WB @ self._wrench[:3], R_WB @ self._wrench[3:]])

    def _calc(self, context, output):
        t = context.get_time()
        R_WB = None
        if self._frame == "object" and self._t0 <= t < self._t1:
            pc = self._scratch.Eval(context)
            R_WB = self._plant.EvalBodyPoseInWorld(pc, self._body).rotation().matrix()
        w = self.wrench_in_world(t, R_WB)
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body.index()
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(w[3:], w[:3])
        output.set_value([force])
