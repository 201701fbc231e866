"""InteractionForcePI: the squeeze servo of eq. (15), one PI per contact pair.

    f_ij = (f_i - f_j) . u_ij                                               (15)
    a_rel_i = (k_P + k_I \\int dt)(f_ij* - f_ij) u_ij

u_ij is the unit vector from contact i to contact j (estimated contact points, frame N),
f_i the measured force ON the object, so f_ij > 0 is squeeze. (15) is applied to both
members of a pair: contact j gets the same law with u_ji = -u_ij and f_ji = f_ij, so each
pair's command moves both contacts toward each other; with three fingers a contact sums the
commands of its two pairs. The relative accelerations a_rel_i enter h (eq. 3-4) and so the
commanded joint accelerations: the loop closes through the contact compliance.

The integral z_ij of (f_ij* - f_ij) is a discrete state, updated once per controller period
h (forward Euler, z <- clip(z + h e, -limit, +limit)). k_I = 0 in the paper.

Ports:
- input  ``hand_wrench_measured``: f (N, N m), paper ordering.
- input  ``grasp_estimate``: GraspEstimate (abstract), for the contact points p_O + r_i.
- output ``interaction_force_measured``: f_ij per pair (N).
- output ``contact_relative_acceleration_commanded``: a_rel_i, 3 per contact (m/s^2, N).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems.closed_chain import (
    contact_pairs,
    interaction_forces,
    num_constraints,
    pair_index,
    split_contacts,
)
from systems.object_state_estimator import GraspEstimate


class InteractionForcePI(LeafSystem):
    def __init__(self, contact_types, target_N, k_P, k_I=0.0, integral_limit_N_s=np.inf,
                 period_s=5e-4):
        super().__init__()
        self._types = tuple(contact_types)
        self._pairs = contact_pairs(len(self._types))
        self._pair_index = pair_index(self._pairs)
        target = np.broadcast_to(np.asarray(target_N, float), (len(self._pairs),)).copy()
        for name, value in (("k_P", k_P), ("k_I", k_I)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not integral_limit_N_s > 0:
            raise ValueError(f"integral_limit_N_s must be > 0, got {integral_limit_N_s}")
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self._target = target
        self._kP, self._kI = float(k_P), float(k_I)
        self._limit = float(integral_limit_N_s)
        self._h = float(period_s)
        n_pairs = len(self._pairs)
        self.hand_wrench_input = self.DeclareVectorInputPort(
            "hand_wrench_measured", num_constraints(self._types))
        self.grasp_estimate_input = self.DeclareAbstractInputPort(
            "grasp_estimate", AbstractValue.Make(GraspEstimate(*([None] * 7))))
        self._integral = self.DeclareDiscreteState(n_pairs)
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)
        # f_ij and u_ij, shared by both outputs and the update.
        self._forces_cache = self.DeclareCacheEntry(
            "interaction forces (15)",
            ValueProducer(allocate=lambda: AbstractValue.Make((None, None)),
                          calc=lambda c, v: v.set_value(self._compute_forces(c))),
            {self.hand_wrench_input.ticket(), self.grasp_estimate_input.ticket()})
        reads = {self._forces_cache.ticket()}
        self.interaction_force_output = self.DeclareVectorOutputPort(
            "interaction_force_measured", n_pairs, self._calc_force,
            prerequisites_of_calc=reads)
        self.relative_acceleration_output = self.DeclareVectorOutputPort(
            "contact_relative_acceleration_commanded", 3 * len(self._types),
            self._calc_acceleration,
            prerequisites_of_calc=reads | {self.xd_ticket()})

    @property
    def pairs(self):
        return self._pairs

    @property
    def target_N(self):
        return self._target.copy()

    def _compute_forces(self, context):
        est = self.grasp_estimate_input.Eval(context)
        f_lin, _ = split_contacts(self.hand_wrench_input.Eval(context), self._types)
        return interaction_forces(f_lin, est.p_NO + est.r, self._pair_index)

    def _forces(self, context):
        return self._forces_cache.Eval(context)

    def _calc_force(self, context, output):
        output.SetFromVector(self._forces(context)[0])

    def _calc_acceleration(self, context, output):
        f, u = self._forces(context)
        z = context.get_discrete_state(self._integral).value()
        gain = self._kP * (self._target - f) + self._kI * z
        push = gain[:, None] * u
        a = np.zeros((len(self._types), 3))
        first, second = self._pair_index
        np.add.at(a, first, push)
        np.add.at(a, second, -push)
        output.SetFromVector(a.ravel())

    def _update(self, context, discrete_state):
        f, _ = self._forces(context)
        z = context.get_discrete_state(self._integral).value()
        z_next = np.clip(z + self._h * (self._target - f), -self._limit, self._limit)
        discrete_state.get_mutable_vector(self._integral).SetFromVector(z_next)
