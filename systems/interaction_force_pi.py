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

import functools
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from systems.leaf_system import WitnessFreeLeafSystem
from systems.declared import FORCE_GAIN_MAX, TORQUE_GAIN_MAX, Flag, Range, Shape, spec
from systems.closed_chain import (
    contact_pairs,
    hand_flags,
    num_constraints,
    stack_contacts,
    status_error,
)
from systems.math.squeeze import (
    integral_next,
    interaction_forces,
    internal_other_coordinates,
    internal_wrench_command,
    squeeze_command,
)
from systems.math.layout import SQUEEZE_COMMAND, BoundLayout
from systems.math.status import OK
from systems.signals import GraspEstimate


@dataclass
class InternalWrenchGains:
    """The optional PI on the internal wrench other than the squeeze."""

    enabled: bool = spec(default=False, unit="-", bound=Flag(),
                         doc="also regulate every internal direction other than the squeeze")
    k_P_force: float = spec(default=0.2, unit="(m/s^2)/N",
                            bound=Range(0.0, FORCE_GAIN_MAX),
                            doc="P gain on the force rows")
    k_P_torque: float = spec(default=20.0, unit="(rad/s^2)/(N m)",
                             bound=Range(0.0, TORQUE_GAIN_MAX),
                             doc="P gain on the torque rows (k_P_force x the bushings' "
                                 "force/torque stiffness ratio 1e4 / 1e2)")
    k_I_force: float = spec(default=0.0, unit="(m/s^3)/N", bound=Range(0.0, FORCE_GAIN_MAX),
                            doc="I gain on the force rows")
    k_I_torque: float = spec(default=0.0, unit="(rad/s^3)/(N m)",
                             bound=Range(0.0, TORQUE_GAIN_MAX), doc="I gain on the torque rows")
    other_target: list[float] = spec(
        default_factory=list, unit="N, N m", bound=Shape(),
        doc="targets of the internal components other than the squeeze (empty: all zero; "
            "else one per component)")


@dataclass(frozen=True)
class SqueezeParams:
    """Everything math.squeeze.squeeze_command needs besides the signals (public, so the
    fused stack passes the same numbers)."""

    hand: np.ndarray
    k_P: float
    k_I: float
    target: np.ndarray
    internal: bool
    row_P: np.ndarray
    row_I: np.ndarray
    other_target: np.ndarray
    projector_only: bool
    period_s: float
    integral_limit: float

    @property
    def integrates(self) -> bool:
        """Whether the command reads the integral state (integral gains, or targets or
        integral gains on the other internal components): only then is it updated."""
        return self.k_I != 0 or (self.internal and not self.projector_only)

    @property
    def num_integral_states(self) -> int:
        """Size of the integral state: the squeeze pairs, then the other internal
        components when the internal-wrench PI is on. It starts at zero."""
        return self.target.shape[0] + (self.other_target.shape[0] if self.internal else 0)

    @functools.cached_property
    def command_layout(self) -> BoundLayout:
        n_other = self.other_target.shape[0] if self.internal and not self.projector_only \
            else 0
        return SQUEEZE_COMMAND.bind(pairs=self.target.shape[0], n=self.hand.shape[0],
                                    other_used=n_other)

    def command_into(self, f, est: GraspEstimate, z, out, layout: BoundLayout):
        """One sample into out (layout: command_layout); raises on coinciding contacts."""
        status = squeeze_command(f, est.buffer, est.layout.offsets, self.hand, self.k_P,
                                 self.k_I, self.target, z, out, layout.offsets)
        if status == OK and self.internal:
            status = internal_wrench_command(
                f, est.buffer, est.layout.offsets, self.hand, self.row_P, self.row_I,
                self.other_target, z, self.projector_only, out, layout.offsets)
        if status != OK:
            raise status_error(status, est.r, est.p_NO + est.r)

    def command(self, f, est: GraspEstimate, z):
        """(f_ij, a_rel (n, 3), alpha_rel (n, 3), c) of one sample."""
        layout = self.command_layout
        out = layout.new()
        self.command_into(np.ascontiguousarray(f, float), est, np.asarray(z, float), out,
                          layout)
        v = layout.views(out)
        return v["f_ij"], v["a_rel"], v["alpha_rel"], v["c"]

    def integral_next(self, z, f_ij, c):
        """z after one period (forward Euler, clipped): the squeeze errors, then (basis
        path only) the other components' errors."""
        out = np.empty(z.shape[0])
        integral_next(z, f_ij, c, self.target, self.other_target, self.projector_only,
                      self.period_s, self.integral_limit, out)
        return out


def squeeze_params(contact_types, target_N, k_P, k_I=0.0, integral_limit_N_s=np.inf,
                   period_s=5e-4, internal: InternalWrenchGains | None = None) -> SqueezeParams:
    """The checked parameters of the squeeze servo (and of the internal-wrench PI)."""
    types = tuple(contact_types)
    n, m = len(types), num_constraints(types)
    n_pairs = len(contact_pairs(n))
    n_other = max(m - 6 - n_pairs, 0)
    target = np.broadcast_to(np.asarray(target_N, float), (n_pairs,)).copy()
    for name, value in (("k_P", k_P), ("k_I", k_I)):
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be finite and >= 0, got {value}")
    if not integral_limit_N_s > 0:
        raise ValueError(f"integral_limit_N_s must be > 0, got {integral_limit_N_s}")
    if not period_s > 0:
        raise ValueError(f"period_s must be > 0, got {period_s}")
    internal = internal if internal is not None and internal.enabled else None
    row_P = row_I = other = np.zeros(m)
    projector_only = True
    if internal is not None:
        for name in ("k_P_force", "k_P_torque", "k_I_force", "k_I_torque"):
            v = getattr(internal, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"internal_wrench.{name} must be finite and >= 0, got {v}")
        other = np.zeros(n_other) if not internal.other_target else np.asarray(
            internal.other_target, float)
        if other.shape != (n_other,):
            raise ValueError(f"internal_wrench.other_target must hold {n_other} "
                             f"values (one per other internal direction), got "
                             f"{list(internal.other_target)}")
        linear = stack_contacts(np.ones((n, 3)), np.zeros((n, 3)), types) > 0
        row_P = np.where(linear, internal.k_P_force, internal.k_P_torque)
        row_I = np.where(linear, internal.k_I_force, internal.k_I_torque)
        projector_only = (not np.any(other) and internal.k_I_force == 0
                          and internal.k_I_torque == 0)
    return SqueezeParams(
        hand=hand_flags(types), k_P=float(k_P), k_I=float(k_I), target=target,
        internal=internal is not None and bool(n_other), row_P=row_P, row_I=row_I,
        other_target=np.asarray(other, float), projector_only=projector_only,
        period_s=float(period_s), integral_limit=float(integral_limit_N_s))


class InteractionForcePI(WitnessFreeLeafSystem):
    """Eq. (15) per contact pair, plus the optional internal-wrench PI (module docstring)."""

    def __init__(self, contact_types, target_N, k_P, k_I=0.0, integral_limit_N_s=np.inf,
                 period_s=5e-4, internal: InternalWrenchGains | None = None, *,
                 params: SqueezeParams | None = None):
        super().__init__()
        self._types = tuple(contact_types)
        self._pairs = contact_pairs(len(self._types))
        n_pairs, m = len(self._pairs), num_constraints(self._types)
        # null(G^T) has m - 6 dimensions; the squeezes take n_pairs of them.
        self._n_other = max(m - 6 - n_pairs, 0)
        self.params = params if params is not None else squeeze_params(
            self._types, target_N, k_P, k_I, integral_limit_N_s, period_s, internal)
        if self.params.hand.shape[0] != len(self._types):
            raise ValueError(f"SqueezeParams for {self.params.hand.shape[0]} contacts given "
                             f"to a PI of {len(self._types)}")
        self._declare_ports(m)

    @classmethod
    def from_params(cls, contact_types, params: SqueezeParams) -> "InteractionForcePI":
        """The PI of already checked parameters (a ControllerConfig's)."""
        return cls(contact_types, params.target, params.k_P, params=params)

    def _declare_ports(self, m):
        p = self.params
        self.hand_wrench_input = self.DeclareVectorInputPort("hand_wrench_measured", m)
        self.grasp_estimate_input = self.DeclareAbstractInputPort(
            "grasp_estimate", AbstractValue.Make(GraspEstimate.empty(self._types)))
        self._integral = self.DeclareDiscreteState(p.num_integral_states)
        # Without integral gains the command does not read the integral: then it is not
        # integrated, which saves a discrete update and a recomputation every tick.
        if p.integrates:
            self.DeclarePeriodicDiscreteUpdateEvent(p.period_s, 0.0, self._update)
        # f_ij, a_rel, alpha_rel, c of this sample (layout.SQUEEZE_COMMAND): one cache
        # entry for every output.
        self._layout = p.command_layout
        self._command = self.DeclareCacheEntry(
            "interaction forces (15) and relative accelerations",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._compute),
            {self.hand_wrench_input.ticket(), self.grasp_estimate_input.ticket()}
            | ({self.xd_ticket()} if p.integrates else set()))
        deps = {self._command.ticket()}

        def port(name, field):
            sl = self._layout.slice(field)
            return self.DeclareVectorOutputPort(
                name, sl.stop - sl.start,
                lambda c, o: o.SetFromVector(self._command.Eval(c)[sl]),
                prerequisites_of_calc=deps)

        self.interaction_force_output = port("interaction_force_measured", "f_ij")
        self.relative_acceleration_output = port(
            "contact_relative_acceleration_commanded", "a_rel")
        self.relative_angular_acceleration_output = port(
            "contact_relative_angular_acceleration_commanded", "alpha_rel")
        self.internal_other_output = self.DeclareVectorOutputPort(
            "internal_wrench_other_measured", self._n_other, self._calc_other,
            prerequisites_of_calc={self.hand_wrench_input.ticket(),
                                   self.grasp_estimate_input.ticket()})

    @property
    def integrates(self) -> bool:
        """Whether the integral state is updated (only with integral gains)."""
        return self.params.integrates

    @property
    def pairs(self):
        return self._pairs

    @property
    def target_N(self):
        return self.params.target.copy()

    @property
    def num_integral_states(self) -> int:
        """Size of the integral state (SqueezeParams.num_integral_states)."""
        return self.params.num_integral_states

    def _compute(self, context, value):
        out = np.empty(self._layout.size)
        self.params.command_into(self.hand_wrench_input.Eval(context),
                                 self.grasp_estimate_input.Eval(context),
                                 context.get_discrete_state(self._integral).value(), out,
                                 self._layout)
        value.set_value(out)

    def other_components(self, f_all, est) -> np.ndarray:
        """c = O^T f: the internal components other than the squeeze (empty if the grasp
        has none); math.squeeze.internal_other_coordinates."""
        if self._n_other == 0:
            return np.zeros(0)
        p = est.p_NO + est.r
        f_all = np.ascontiguousarray(f_all, float)
        _, u, status = interaction_forces(f_all, p, self.params.hand)
        if status != OK:
            raise status_error(status, est.r, p)
        return internal_other_coordinates(np.ascontiguousarray(est.G), u, self.params.hand,
                                          f_all)

    def _calc_other(self, context, output):
        output.SetFromVector(self.other_components(self.hand_wrench_input.Eval(context),
                                                   self.grasp_estimate_input.Eval(context)))

    def _update(self, context, discrete_state):
        out = self._command.Eval(context)
        f_ij, c = out[self._layout.slice("f_ij")], out[self._layout.slice("c")]
        z = context.get_discrete_state(self._integral).value()
        discrete_state.get_mutable_vector(self._integral).SetFromVector(
            self.params.integral_next(z, f_ij, c))
