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

Beyond the paper (off by default): regulating the whole internal wrench. The internal
wrenches are null(G^T) (Section V): m - 6 directions (6 for two hands, 3 for three
fingers). (15) servoes only the squeeze directions s_ij; the others (shear and twist between
hands) are left to drift. With O (m x k) an orthonormal basis of null(G^T) minus span(s_ij)
(closed_chain.internal_other_basis), the other internal components are c = O^T f, and

    x_rel = D_P O (c* - c) + D_I O integral(c* - c) dt

is a relative acceleration in constraint space: its linear rows add to a_rel_i, its angular
rows are the alpha_rel_i of (3), both entering h. Why it works: a relative motion dx of the
contacts changes the bushing wrench on the object by K_b dx (K_b > 0, per row), so
dc = O^T K_b D O (c* - c) dt^2-like: with D_P = k_P_force on force rows and k_P_torque on
torque rows chosen so that K_b D_P is the same on every row (k_P_torque = k_P_force *
k_force / k_torque), O^T K_b D_P O is a positive multiple of I and every other component
is driven to its target, decoupled from the squeeze (O is orthogonal to s_ij). The loop has
the squeeze loop's structure: acceleration command, contact compliance, P gain; its damping
comes from the bushing damping.

Ports:
- input  ``hand_wrench_measured``: f (N, N m), paper ordering.
- input  ``grasp_estimate``: GraspEstimate (abstract), for the contact points p_O + r_i.
- output ``interaction_force_measured``: f_ij per pair (N).
- output ``contact_relative_acceleration_commanded``: a_rel_i, 3 per contact (m/s^2, N).
- output ``contact_relative_angular_acceleration_commanded``: alpha_rel_i, 3 per contact
  (rad/s^2, N); zero unless the internal-wrench option is on.
- output ``internal_wrench_other_measured``: c = O^T f, the internal components other than
  the squeeze (N or N m; empty when the grasp has none).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from systems.closed_chain import (
    contact_pairs,
    interaction_forces,
    internal_other_basis,
    internal_other_projector,
    num_constraints,
    pair_index,
    split_contacts,
    squeeze_directions,
    stack_contacts,
)
from systems.control_kernels import interaction_kernel, run
from systems.object_state_estimator import GraspEstimate


@dataclass
class InternalWrenchGains:
    """The optional PI on the internal wrench other than the squeeze (issue 8)."""

    enabled: bool = False
    k_P_force: float = 0.2  # (m/s^2)/N on force rows
    k_P_torque: float = 20.0  # (rad/s^2)/(N m) on torque rows: k_P_force * 1e4 / 1e2
    k_I_force: float = 0.0
    k_I_torque: float = 0.0
    other_target: list[float] = field(default_factory=list)  # empty: all zero


class InteractionForcePI(LeafSystem):
    def __init__(self, contact_types, target_N, k_P, k_I=0.0, integral_limit_N_s=np.inf,
                 period_s=5e-4, internal: InternalWrenchGains | None = None):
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
        self._internal = internal if internal is not None and internal.enabled else None
        m = num_constraints(self._types)
        # null(G^T) has m - 6 dimensions; the squeezes take n_pairs of them.
        self._n_other = max(m - 6 - n_pairs, 0)
        if self._internal is not None:
            g = self._internal
            for name in ("k_P_force", "k_P_torque", "k_I_force", "k_I_torque"):
                v = getattr(g, name)
                if not np.isfinite(v) or v < 0:
                    raise ValueError(f"internal_wrench.{name} must be finite and >= 0, got {v}")
            target = np.zeros(self._n_other) if not g.other_target else np.asarray(
                g.other_target, float)
            if target.shape != (self._n_other,):
                raise ValueError(f"internal_wrench.other_target must hold {self._n_other} "
                                 f"values (one per other internal direction), got "
                                 f"{list(g.other_target)}")
            self._other_target = target
            ones_lin = stack_contacts(np.ones((len(self._types), 3)),
                                      np.zeros((len(self._types), 3)), self._types)
            self._row_P = np.where(ones_lin > 0, g.k_P_force, g.k_P_torque)
            self._row_I = np.where(ones_lin > 0, g.k_I_force, g.k_I_torque)
            self._projector_only = (not np.any(target) and g.k_I_force == 0
                                    and g.k_I_torque == 0)
        n_state = n_pairs + (self._n_other if self._internal is not None else 0)
        self._integral = self.DeclareDiscreteState(n_state)
        # Without integral gains the command does not depend on the integral: then it is not
        # integrated (it would stay unread) and the command does not depend on it, which saves
        # a discrete update and a recomputation of the command every tick.
        self._reads_integral = self._kI != 0 or (
            self._internal is not None and bool(self._n_other) and not self._projector_only)
        if self._reads_integral:
            self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)
        # The compiled kernel covers the paper's law and the internal-wrench projector path;
        # the basis path (targets or integral on the other components) is plain numpy.
        n = len(self._types)
        self._use_kernel = self._internal is None or self._projector_only or not self._n_other
        self._kernel_dims = np.array(
            [n, m] + [t == "hand" for t in self._types]
            + [self._internal is not None and bool(self._n_other)], dtype=np.int64)
        self._kernel_params = np.concatenate([
            [self._kP, self._kI], self._target,
            self._row_P if self._internal is not None else np.zeros(m)]).astype(float)
        # f_ij and u_ij (the reference path's), shared by its outputs and the update.
        self._forces_cache = self.DeclareCacheEntry(
            "interaction forces (15)",
            ValueProducer(allocate=lambda: AbstractValue.Make((None, None)),
                          calc=lambda c, v: v.set_value(self._compute_forces(c))),
            {self.hand_wrench_input.ticket(), self.grasp_estimate_input.ticket()})
        reads = {self._forces_cache.ticket()}
        self._other_cache = self.DeclareCacheEntry(
            "internal wrench other than the squeeze",
            ValueProducer(allocate=lambda: AbstractValue.Make((None, None)),
                          calc=lambda c, v: v.set_value(self._compute_other(c))),
            reads)
        # (f_ij, a_rel, alpha_rel) of this sample: one cache entry for all three outputs.
        self._command = self.DeclareCacheEntry(
            "interaction forces (15) and relative accelerations",
            ValueProducer(allocate=lambda: AbstractValue.Make((None, None, None)),
                          calc=lambda c, v: v.set_value(self._compute_all(c))),
            {self.hand_wrench_input.ticket(), self.grasp_estimate_input.ticket()}
            | ({self.xd_ticket()} if self._reads_integral else set()))
        self.interaction_force_output = self.DeclareVectorOutputPort(
            "interaction_force_measured", n_pairs,
            lambda c, o: o.SetFromVector(self._command.Eval(c)[0]),
            prerequisites_of_calc={self._command.ticket()})
        self.relative_acceleration_output = self.DeclareVectorOutputPort(
            "contact_relative_acceleration_commanded", 3 * len(self._types),
            lambda c, o: o.SetFromVector(self._command.Eval(c)[1]),
            prerequisites_of_calc={self._command.ticket()})
        self.relative_angular_acceleration_output = self.DeclareVectorOutputPort(
            "contact_relative_angular_acceleration_commanded", 3 * len(self._types),
            lambda c, o: o.SetFromVector(self._command.Eval(c)[2]),
            prerequisites_of_calc={self._command.ticket()})
        self.internal_other_output = self.DeclareVectorOutputPort(
            "internal_wrench_other_measured", self._n_other,
            lambda c, o: o.SetFromVector(self._other_cache.Eval(c)[0]),
            prerequisites_of_calc={self._other_cache.ticket()})

    @property
    def integrates(self) -> bool:
        """Whether the integral state is updated (only with integral gains)."""
        return self._reads_integral

    @property
    def pairs(self):
        return self._pairs

    @property
    def target_N(self):
        return self._target.copy()

    def _inputs(self, context):
        return (self.hand_wrench_input.Eval(context), self.grasp_estimate_input.Eval(context),
                context.get_discrete_state(self._integral).value())

    def _compute_forces(self, context):
        f_all, est, _ = self._inputs(context)
        return self.forces(f_all, est)

    def _forces(self, context):
        return self._forces_cache.Eval(context)

    def forces(self, f_all, est):
        """(f_ij, u_ij) of (15) from the measured wrenches and the estimated contacts."""
        f_lin, _ = split_contacts(f_all, self._types)
        return interaction_forces(f_lin, est.p_NO + est.r, self._pair_index)

    def _compute_all(self, context):
        return self.command(*self._inputs(context))

    def command(self, f_all, est, z):
        """(f_ij, a_rel, alpha_rel) for one sample: the kernel on a buffer-backed estimate,
        else (or if the kernel declines the sample, e.g. coinciding contacts) the reference."""
        if self._use_kernel and est.buffer is not None:
            n_pairs, n = len(self._pairs), len(self._types)
            out = np.empty(n_pairs + 6 * n)
            if run(interaction_kernel, f_all, est.buffer, self._kernel_dims,
                   self._kernel_params, z, out):
                return out[:n_pairs], out[n_pairs:n_pairs + 3 * n], out[n_pairs + 3 * n:]
        f, u = self.forces(f_all, est)
        a, alpha = self.command_reference(f_all, est, z, f, u)
        return f, a, alpha

    def _compute_other(self, context):
        f_all, est, _ = self._inputs(context)
        return self.other_components(f_all, est, self._forces(context)[1])

    def other_components(self, f_all, est, u):
        """(c, O): the other internal components and their basis (empty if none)."""
        if self._n_other == 0:
            return np.zeros(0), None
        s = squeeze_directions(u, self._pairs, self._types)
        O = internal_other_basis(est.G, s, self._types)
        return O.T @ f_all, O

    def command_reference(self, f_all, est, z, f, u):
        """(a_rel, alpha_rel) in plain numpy (the reference of interaction_kernel)."""
        n_pairs = len(self._pairs)
        gain = self._kP * (self._target - f) + self._kI * z[:n_pairs]
        push = gain[:, None] * u
        a = np.zeros((len(self._types), 3))
        first, second = self._pair_index
        np.add.at(a, first, push)
        np.add.at(a, second, -push)
        alpha = np.zeros((len(self._types), 3))
        if self._internal is not None and self._n_other and self._projector_only:
            # Zero targets and no integral: O (0 - O^T f) = -(O O^T) f, with the projector
            # O O^T computed directly (same command, no basis construction per tick).
            P = internal_other_projector(est.G, squeeze_directions(u, self._pairs, self._types))
            x = -self._row_P * (P @ f_all)
            lin, ang = split_contacts(x, self._types)
            a += lin
            alpha += ang
        elif self._internal is not None and self._n_other:
            c, O = self.other_components(f_all, est, u)
            x = self._row_P * (O @ (self._other_target - c)) + self._row_I * (O @ z[n_pairs:])
            lin, ang = split_contacts(x, self._types)
            a += lin
            alpha += ang
        return a.ravel(), alpha.ravel()

    def integral_next(self, f_all, est, z, f):
        """z after one period (forward Euler, clipped), given this sample's f_ij."""
        e = self._target - f
        if self._internal is not None and self._n_other:
            # The other components' integral only matters with k_I (basis path).
            e = np.concatenate([e, np.zeros(self._n_other) if self._projector_only else
                                self._other_target - self.other_components(
                                    f_all, est, self.forces(f_all, est)[1])[0]])
        return np.clip(z + self._h * e, -self._limit, self._limit)

    def _update(self, context, discrete_state):
        f_all, est, z = self._inputs(context)
        z_next = self.integral_next(f_all, est, z, self._command.Eval(context)[0])
        discrete_state.get_mutable_vector(self._integral).SetFromVector(z_next)
