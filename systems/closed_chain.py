"""Closed-chain kinematics of a multi-contact grasp (paper Sections III-V): the public API.

Conventions (the paper's, kept throughout the math):
- object twist ydot = [v; w]: linear velocity of the reference point O, then angular
  velocity, both in the ground frame N;
- wrenches are [force; moment]; the moment is about O for the object wrench F and about
  the contact point for a hand torque t_i;
- r_i is the vector from O to contact i, in ground coordinates;
- xdot stacks, contact by contact, the constrained velocities: [v_i; w_i] for a hand
  (6 constraints), v_i for a finger (point contact, 3 constraints).
Drake's spatial vectors are [angular; linear]; conversion happens at the Drake boundary
(systems/multibody/), never here.

Nothing here knows about Drake. The per-tick equations are implemented once, compiled, in
systems/math/; the functions here take and check numpy arrays (shapes, contact counts,
degenerate geometry, with messages that name the bad value) and call those
implementations, so a user's script, the LeafSystems and the tests all run the same code.
Setup-time choices (grasp and task types, the selection matrices S, S^+, S_perp) live here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from systems.math import annihilator as _ann
from systems.math import grasp as _grasp
from systems.math import squeeze as _squeeze
from systems.math.status import MESSAGES, OK

HAND = "hand"
FINGER = "finger"
CONTACT_SIZE = {HAND: 6, FINGER: 3}

GRASP_TYPES = {
    "two_hands": (HAND, HAND),
    "three_fingers": (FINGER, FINGER, FINGER),
}
TASK_TYPES = ("full_pose", "position_only", "orientation_only", "custom")


class ClosedChainError(ValueError):
    """A grasp, task or contact geometry the closed-chain transformation cannot use."""


def contact_types_of(grasp: str | tuple) -> tuple:
    """Contact types of a named grasp ('two_hands', 'three_fingers') or a tuple of types."""
    if isinstance(grasp, str):
        if grasp not in GRASP_TYPES:
            raise ClosedChainError(
                f"unknown grasp type {grasp!r}; expected one of {sorted(GRASP_TYPES)}"
            )
        return GRASP_TYPES[grasp]
    types = tuple(grasp)
    for t in types:
        if t not in CONTACT_SIZE:
            raise ClosedChainError(
                f"unknown contact type {t!r}; expected {HAND!r} or {FINGER!r}"
            )
    if len(types) < 2:
        raise ClosedChainError(f"a grasp needs at least 2 contacts, got {len(types)}")
    return types


def num_constraints(contact_types) -> int:
    """m: 6 constraint rows per hand, 3 per finger."""
    return sum(CONTACT_SIZE[t] for t in contact_types)


def skew(r) -> np.ndarray:
    """r^x, the matrix with skew(r) @ a == cross(r, a)."""
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _as_contacts(r, n_expected=None, name="r") -> np.ndarray:
    r = np.asarray(r, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3:
        raise ClosedChainError(f"{name} must have shape (n, 3), got {r.shape}")
    if n_expected is not None and r.shape[0] != n_expected:
        raise ClosedChainError(
            f"{name} has {r.shape[0]} contacts, the grasp has {n_expected}"
        )
    return r


def _as_vector(x, n, name) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape != (n,):
        raise ClosedChainError(f"{name} must have shape ({n},), got {x.shape}")
    return x


def _as_shaped(A, shape, name) -> np.ndarray:
    A = np.ascontiguousarray(A, dtype=float)
    if A.ndim != len(shape) or any(s is not None and a != s for a, s in zip(A.shape, shape)):
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise ClosedChainError(f"{name} must have shape {want}, got {A.shape}")
    return A


def hand_flags(contact_types) -> np.ndarray:
    """One boolean per contact: True for a hand (6 constraints), False for a finger (3)."""
    return np.array([t == HAND for t in contact_types], dtype=np.bool_)


def _vectors(x, n, name):
    return _as_contacts(x, n, name) if x is not None else np.zeros((n, 3))


def grasp_matrix(r, contact_types) -> np.ndarray:
    """Grasp matrix G of eq. (4): xdot = G ydot for a rigid grasp.

    A linear row block is [I3, -r_i^x] (v_i = v + w x r_i); an angular block is [0, I3].
    """
    types = tuple(contact_types)
    r = np.ascontiguousarray(_as_contacts(r, len(types)))
    return _grasp.grasp_matrix(r, hand_flags(types))


def velocity_product(w, r, contact_types, v_rel=None, a_rel=None, alpha_rel=None):
    """h of eq. (4), the rows of (3) that do not multiply ydd.

    Linear rows: w x (w x r_i) + 2 w x v_rel_i + a_rel_i; angular rows: alpha_rel_i.
    v_rel, a_rel, alpha_rel are (n, 3) arrays (zeros when omitted).
    """
    types = tuple(contact_types)
    n = len(types)
    r = _as_contacts(r, n)
    w = _as_vector(w, 3, "w")
    return _grasp.velocity_product(
        w, np.ascontiguousarray(r), _vectors(v_rel, n, "v_rel"),
        _vectors(a_rel, n, "a_rel"), _vectors(alpha_rel, n, "alpha_rel"), hand_flags(types))


@dataclass(frozen=True)
class TaskSelection:
    """The primary task's selection of object DOFs (Section III C, eq. 6).

    S is p x 6 with full row rank; S_plus its pseudo-inverse; S_perp a 6 x (6 - p)
    orthonormal basis of the null space of S.
    """

    name: str
    S: np.ndarray
    S_plus: np.ndarray
    S_perp: np.ndarray

    @property
    def p(self) -> int:
        return self.S.shape[0]


def task_selection(task: str, S=None) -> TaskSelection:
    """The selection matrices for 'full_pose', 'position_only', 'orientation_only', or
    'custom' with a user-given p x 6 S of full row rank (Section IV, items 1-3)."""
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    if task == "full_pose":
        S = np.eye(6)
        return TaskSelection(task, S, S.copy(), np.zeros((6, 0)))
    if task == "position_only":
        S = np.hstack([I3, Z3])
        return TaskSelection(task, S, S.T.copy(), np.vstack([Z3, I3]))
    if task == "orientation_only":
        S = np.hstack([Z3, I3])
        return TaskSelection(task, S, S.T.copy(), np.vstack([I3, Z3]))
    if task != "custom":
        raise ClosedChainError(
            f"unknown task type {task!r}; expected one of {list(TASK_TYPES)}"
        )
    if S is None:
        raise ClosedChainError("task 'custom' needs a selection matrix S (p x 6)")
    S = np.asarray(S, dtype=float)
    if S.ndim != 2 or S.shape[1] != 6 or not 1 <= S.shape[0] <= 6:
        raise ClosedChainError(f"S must be p x 6 with 1 <= p <= 6, got shape {S.shape}")
    if not np.all(np.isfinite(S)):
        raise ClosedChainError(f"S must be finite, got {S.tolist()}")
    U, sv, Vt = np.linalg.svd(S)
    if sv[-1] <= 1e-9 * max(sv[0], 1.0):
        raise ClosedChainError(
            f"S must have full row rank {S.shape[0]}; its singular values are {sv.tolist()}"
        )
    S_plus = np.linalg.pinv(S)
    S_perp = Vt[S.shape[0]:].T.copy()
    return TaskSelection("custom", S, S_plus, S_perp)


def _as_matrix(A) -> np.ndarray:
    return np.ascontiguousarray(A, dtype=float)


def annihilator_numerical(G, S_perp) -> np.ndarray:
    """A full-row-rank E with E G S_perp = 0 (eq. 8), from the SVD of G S_perp.

    Rows are an orthonormal basis of the left null space of G S_perp. For full pose
    (S_perp empty) E is the identity of the constraint size.
    """
    G = _as_shaped(G, (None, 6), "G")
    S_perp = _as_shaped(S_perp, (6, None), "S_perp")
    if S_perp.shape[1] == 0:
        return np.eye(G.shape[0])
    return _ann.numerical_annihilator(G, S_perp)


def _collinear_error(r, what):
    return ClosedChainError(
        f"{what}: finger contacts {', '.join(str(k + 1) for k in range(len(r)))} at "
        f"{np.round(r, 6).tolist()} are collinear; a three-finger grasp needs contacts "
        "that span a plane")


def check_not_collinear(r, what):
    """Raises ClosedChainError if all the points r (n >= 3) lie on one line: the test of
    eq. (13)'s math.annihilator.fingers_position_params, on every triple (0, j, k)."""
    r = np.ascontiguousarray(r, float)
    for j in range(1, len(r)):
        for k in range(j + 1, len(r)):
            status = _ann.fingers_position_params(r[[0, j, k]])[-1]
            if status != _ann.COLLINEAR_CONTACTS:
                return
    raise _collinear_error(r, what)


def closed_chain_error(status: int, r, what: str = "three-finger position-only E (eq. 13)"):
    """The ClosedChainError for a status of the compiled closed-chain functions."""
    r = np.asarray(r)
    if status == _ann.COLLINEAR_CONTACTS:
        return _collinear_error(r, what)
    if status == _ann.PARALLEL_CONTACT_VECTORS:
        return ClosedChainError(
            f"{what}: every pair of contact vectors r_i {np.round(r, 6).tolist()} is "
            "parallel (the contacts are collinear with O)")
    return ClosedChainError(f"{what}: {MESSAGES.get(status, f'status {status}')}")


def _apply(mode, r, G, S_perp, A):
    out, status = _ann.apply_annihilator(mode, _as_matrix(r), _as_matrix(G),
                                         _as_matrix(S_perp), _as_matrix(A))
    if status != OK:
        raise closed_chain_error(status, r)
    return out


def annihilator_explicit(grasp, task: str, r=None) -> np.ndarray:
    """The explicit annihilators of Section IV, as a matrix (the controller applies them as
    row operations without forming E; this is the same function applied to I).

    full pose: identity; two hands: IV A (orientation only), IV B (position only);
    three fingers: IV C (orientation only), IV D eq. (12)-(13) (position only).
    r (n x 3) is needed for the position-only forms.
    """
    types = contact_types_of(grasp)
    m = num_constraints(types)
    if task == "full_pose":
        return np.eye(m)
    mode = _ann.EXPLICIT_FORMS.get((types, task))
    if mode is None:
        raise ClosedChainError(
            f"no explicit annihilator for grasp {types} and task {task!r}; "
            "use the numerical one (annihilator='numerical')")
    r = np.zeros((len(types), 3)) if r is None else _as_contacts(r, len(types))
    return _apply(mode, r, np.zeros((m, 6)), np.zeros((6, 0)), np.eye(m))


def annihilator(grasp, task: TaskSelection, G, r, method="explicit") -> np.ndarray:
    """E for this grasp and task: the explicit form where Section IV has one and
    method == 'explicit', the numerical one otherwise (annihilator_mode decides)."""
    types = contact_types_of(grasp)
    try:
        mode = _ann.annihilator_mode(types, task.name, task.S_perp.shape[1], method)
    except ValueError as e:
        raise ClosedChainError(str(e)) from None
    m = num_constraints(types)
    if mode == _ann.IDENTITY:
        return np.eye(m)
    return _apply(mode, r, G, task.S_perp, np.eye(m))


@dataclass
class ClosedChain:
    """The closed-chain quantities of eq. (10): J^ = E J, (E Jdot) qdot, G^ = E G S^+ S,
    h^ = E h, so that (11) reads J^ qdd + (E Jdot) qdot = G^ ydd + h^."""

    E: np.ndarray
    J_hat: np.ndarray
    Jdot_v_hat: np.ndarray
    G_hat: np.ndarray
    h_hat: np.ndarray


def closed_chain(E, J, Jdot_v, G, task: TaskSelection, h) -> ClosedChain:
    """Eq. (10) as matrix products from a given E (the definition; the controller uses
    math.annihilator.closed_chain_terms, which never forms E, and the tests check the two
    agree)."""
    return ClosedChain(E=E, J_hat=E @ J, Jdot_v_hat=E @ Jdot_v,
                       G_hat=E @ G @ (task.S_plus @ task.S), h_hat=E @ h)


def rigid_body_fit(G, xdot):
    """Least-squares object twist of eq. (19), ydot = G^+ xdot, and the residual
    xdot - G ydot (the contacts' velocities relative to a rigid object)."""
    G = _as_shaped(G, (None, 6), "G")
    return _grasp.rigid_body_fit(G, _as_vector(xdot, G.shape[0], "xdot"))


def split_contacts(x, contact_types):
    """Per-contact linear parts (n x 3) and angular parts (n x 3, zero for fingers) of a
    stacked constraint-space vector."""
    types = tuple(contact_types)
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape != (num_constraints(types),):
        raise ClosedChainError(f"x must have shape ({num_constraints(types)},), got {x.shape}")
    lin, ang = np.empty((len(types), 3)), np.empty((len(types), 3))
    _grasp.split_contacts_into(x, hand_flags(types), lin, ang)
    return lin, ang


def stack_contacts(lin, ang, contact_types):
    """Inverse of split_contacts."""
    types = tuple(contact_types)
    n = len(types)
    return _grasp.stack_contacts(_vectors(lin, n, "lin"), _vectors(ang, n, "ang"),
                                 hand_flags(types))


def contact_pairs(n):
    """The contact pairs (i, j), i < j, 0-based, whose interaction forces (15) are regulated
    (the order every function here and in systems/math uses)."""
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def interaction_forces(f_lin, p, pairs=None):
    """Eq. (15): f_ij = (f_i - f_j) . u_ij, u_ij the unit vector from contact i to j, for
    every pair in contact_pairs order.

    f_lin (n x 3): forces that the contacts apply ON the object; f_ij > 0 is squeeze.
    Returns (f_ij array, u_ij array of shape (pairs, 3)).
    """
    p = _as_contacts(p, None, "p")
    n = p.shape[0]
    f_lin = _as_contacts(f_lin, n, "f_lin")
    if pairs is not None and [tuple(q) for q in pairs] != contact_pairs(n):
        raise ClosedChainError(f"pairs must be contact_pairs({n}) = {contact_pairs(n)}, "
                               f"got {list(pairs)}")
    fingers = np.zeros(n, dtype=np.bool_)
    f_ij, u, status = _squeeze.interaction_forces(np.ascontiguousarray(f_lin).ravel(),
                                                  np.ascontiguousarray(p), fingers)
    if status != OK:
        raise coincident_contacts_error(p)
    return f_ij, u


def status_error(status: int, r, p) -> ValueError:
    """The exception for a refusal of the compiled per-tick functions (the one mapping
    from systems/math/status.py's codes): r the contact vectors, p the contact points."""
    if status == _squeeze.COINCIDENT_CONTACTS:
        return coincident_contacts_error(p)
    if status in (_ann.COLLINEAR_CONTACTS, _ann.PARALLEL_CONTACT_VECTORS):
        return closed_chain_error(status, r)
    return ValueError(MESSAGES.get(status, f"status {status}"))


def coincident_contacts_error(p) -> ClosedChainError:
    """The error for two contact points that coincide (no u_ij in eq. 15)."""
    p = np.asarray(p)
    for i, j in contact_pairs(len(p)):
        if np.linalg.norm(p[j] - p[i]) <= 1e-9:
            return ClosedChainError(f"contacts {i + 1} and {j + 1} coincide at {p[i]}")
    return ClosedChainError(MESSAGES[_squeeze.COINCIDENT_CONTACTS])


def squeeze_directions(u, pairs, contact_types):
    """Unit vectors in constraint (wrench) space along which each pair's squeeze acts:
    f_ij = sqrt(2) * s_ij . f. Each lies in the null space of G^T (Section V)."""
    types = tuple(contact_types)
    if [tuple(q) for q in pairs] != contact_pairs(len(types)):
        raise ClosedChainError(f"pairs must be contact_pairs({len(types)})")
    u = _as_shaped(u, (len(pairs), 3), "u")
    return _squeeze.squeeze_directions(u, hand_flags(types))


def internal_wrench(G, f):
    """The internal part of the contact wrenches f: its projection onto the null space of
    G^T (Section V), f_int = (I - G (G^T G)^-1 G^T) f, so that G^T f_int = 0."""
    G = _as_shaped(G, (None, 6), "G")
    return _squeeze.internal_projector(G) @ _as_vector(f, G.shape[0], "f")


def internal_other_projector(G, squeeze):
    """The orthogonal projector O O^T onto the internal directions other than the squeezes
    (independent of how the basis O is chosen)."""
    G = _as_shaped(G, (None, 6), "G")
    squeeze = _as_shaped(squeeze, (None, G.shape[0]), "squeeze")
    return _squeeze.internal_other_projector(G, squeeze)


def internal_other_components(G, f, u, pairs, contact_types):
    """The internal wrench with its squeeze components (15) removed: what (15) leaves
    unregulated (shear and twist between hands). Per-contact [force; torque] stacked."""
    s = squeeze_directions(u, pairs, contact_types)
    G = _as_shaped(G, (num_constraints(contact_types), 6), "G")
    return internal_other_projector(G, s) @ _as_vector(f, G.shape[0], "f")


def span_basis(vectors, tol=1e-9) -> np.ndarray:
    """An orthonormal basis (columns) of the span of the rows of `vectors`, rank-revealing
    (SVD): dependent or nearly dependent rows do not inflate it."""
    return _squeeze.span_basis(_as_matrix(vectors), tol)


def internal_other_basis(G, squeeze, contact_types):
    """An orthonormal basis O (m x k) of the internal directions other than the squeezes:
    null(G^T) minus span(squeeze directions), k = m - 6 - (number of independent squeezes),
    by Gram-Schmidt over the constraint-space unit vectors in order (deterministic)."""
    m = num_constraints(contact_types)
    G = _as_shaped(G, (m, 6), "G")
    squeeze = _as_shaped(squeeze, (None, m), "squeeze")
    return _squeeze.internal_other_basis(G, squeeze)


def internal_other_coordinates(G, f, u, contact_types) -> np.ndarray:
    """c = O^T f: the coordinates of the measured wrenches on internal_other_basis, what the
    internal-wrench PI regulates (the compiled math.squeeze.internal_other_coordinates)."""
    types = tuple(contact_types)
    m = num_constraints(types)
    G = _as_shaped(G, (m, 6), "G")
    u = _as_shaped(u, (len(contact_pairs(len(types))), 3), "u")
    return _squeeze.internal_other_coordinates(G, u, hand_flags(types), _as_vector(f, m, "f"))
