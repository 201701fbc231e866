"""Closed-chain kinematics of a multi-contact grasp (paper Sections III-V), plain numpy.

Conventions (the paper's, kept throughout the math):
- object twist ydot = [v; w]: linear velocity of the reference point O, then angular
  velocity, both in the ground frame N;
- wrenches are [force; moment]; the moment is about O for the object wrench F and about
  the contact point for a hand torque t_i;
- r_i is the vector from O to contact i, in ground coordinates;
- xdot stacks, contact by contact, the constrained velocities: [v_i; w_i] for a hand
  (6 constraints), v_i for a finger (point contact, 3 constraints).
Drake's spatial vectors are [angular; linear]; conversion happens at the Drake boundary
(systems/arm_kinematics.py, systems/hand_wrench_sensor.py), never here.

Nothing here knows about Drake: these functions are what the LeafSystems call and what the
tests check alone.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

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
    return sum(CONTACT_SIZE[t] for t in contact_types)


@functools.lru_cache(maxsize=64)
def _layout(contact_types):
    """Row indices of each contact's linear and angular constraints in a stacked vector:
    (lin (n x 3), ang (hands x 3), hand contact numbers)."""
    lin, ang, hands = [], [], []
    row = 0
    for i, t in enumerate(contact_types):
        lin.append(range(row, row + 3))
        row += 3
        if t == HAND:
            ang.append(range(row, row + 3))
            hands.append(i)
            row += 3
    return (np.array(lin, dtype=np.intp), np.array(ang, dtype=np.intp).reshape(-1, 3),
            np.array(hands, dtype=np.intp))


def _cross(a, b) -> np.ndarray:
    """a x b for 3-vectors (np.cross is slow on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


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


def grasp_matrix(r, contact_types) -> np.ndarray:
    """Grasp matrix G of eq. (4): xdot = G ydot for a rigid grasp.

    A linear row block is [I3, -r_i^x] (v_i = v + w x r_i); an angular block is [0, I3].
    """
    types = tuple(contact_types)
    r = _as_contacts(r, len(types))
    template, flat = _grasp_template(types)
    G = template.copy()
    # -r^x = [[0, z, -y], [-z, 0, x], [y, -x, 0]] in each linear block's angular columns.
    G.flat[flat] = (r[:, _SKEW_COMPONENTS] * _SKEW_SIGNS).ravel()
    return G


_SKEW_COMPONENTS = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGNS = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])


@functools.lru_cache(maxsize=64)
def _grasp_template(types):
    """G's constant identity blocks, and the flat indices of its -r_i^x entries."""
    lin, ang, _ = _layout(types)
    G = np.zeros((num_constraints(types), 6))
    G[lin, np.arange(3)] = 1.0
    if len(ang):
        G[ang, 3 + np.arange(3)] = 1.0
    offsets = [(0, 4), (0, 5), (1, 3), (1, 5), (2, 3), (2, 4)]
    flat = np.array([[(rows[0] + dr) * 6 + c for dr, c in offsets] for rows in lin]).ravel()
    G.setflags(write=False)
    return G, flat


def velocity_product(w, r, contact_types, v_rel=None, a_rel=None, alpha_rel=None):
    """h of eq. (4), the rows of (3) that do not multiply ydd.

    Linear rows: w x (w x r_i) + 2 w x v_rel_i + a_rel_i; angular rows: alpha_rel_i.
    v_rel, a_rel, alpha_rel are (n, 3) arrays (zeros when omitted).
    """
    types = tuple(contact_types)
    w = np.asarray(w, dtype=float)
    r = _as_contacts(r, len(types))
    n = len(types)
    lin, ang, hands = _layout(types)
    # w x (w x r) = w (w . r) - r (w . w); w x v = v @ skew(w)^T
    h_lin = np.outer(r @ w, w) - (w @ w) * r
    if v_rel is not None:
        h_lin += 2.0 * (_as_contacts(v_rel, n, "v_rel") @ skew(w).T)
    if a_rel is not None:
        h_lin += _as_contacts(a_rel, n, "a_rel")
    h = np.zeros(num_constraints(types))
    h[lin] = h_lin
    if alpha_rel is not None and len(ang):
        h[ang] = _as_contacts(alpha_rel, n, "alpha_rel")[hands]
    return h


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


def annihilator_numerical(G, S_perp, tol=1e-10) -> np.ndarray:
    """A full-row-rank E with E G S_perp = 0 (eq. 8), from the SVD of G S_perp.

    Rows are an orthonormal basis of the left null space of G S_perp. For full pose
    (S_perp empty) E is the identity of the constraint size.
    """
    m = G.shape[0]
    if S_perp.shape[1] == 0:
        return np.eye(m)
    A = G @ S_perp
    U, sv, _ = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(sv > tol * max(sv[0], 1.0)))
    return U[:, rank:].T.copy()


def _check_not_collinear(r, what):
    """Raises ClosedChainError if all the points r (n >= 3) lie on one line."""
    d = r[1:] - r[0]
    # collinear iff every d_k x d_j vanishes (relative to |d_k| |d_j|)
    spans = [np.linalg.norm(_cross(d[a], d[b])) / max(
        np.linalg.norm(d[a]) * np.linalg.norm(d[b]), 1e-300)
        for a in range(len(d)) for b in range(a + 1, len(d))]
    if not spans or max(spans) <= 1e-9:
        raise ClosedChainError(
                f"{what}: finger contacts {', '.join(str(k + 1) for k in range(len(r)))} at "
            f"{np.round(r, 6).tolist()} are collinear;"
                " a three-finger grasp needs contacts that span a plane"
            )


_I3, _Z3 = np.eye(3), np.zeros((3, 3))
# Section IV A and B (the r_i^x blocks of IV B are filled in per call).
_E_TWO_HANDS_ORIENTATION = np.block(
    [[_I3, _Z3, -_I3, _Z3], [_Z3, _I3, _Z3, _Z3], [_Z3, _Z3, _Z3, _I3]])
_E_TWO_HANDS_POSITION = np.block(
    [[_I3, _Z3, _Z3, _Z3], [_Z3, _Z3, _I3, _Z3], [_Z3, _I3, _Z3, -_I3]])


def annihilator_explicit(grasp, task: str, r=None) -> np.ndarray:
    """The explicit annihilators of Section IV.

    full pose: identity; two hands: IV A (orientation only), IV B (position only);
    three fingers: IV C (orientation only), IV D eq. (12)-(13) (position only).
    r (n x 3) is needed for the position-only forms.
    """
    types = contact_types_of(grasp)
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    if task == "full_pose":
        return np.eye(num_constraints(types))
    if types == GRASP_TYPES["two_hands"]:
        if task == "orientation_only":
            return _E_TWO_HANDS_ORIENTATION.copy()
        if task == "position_only":
            r = _as_contacts(r, 2)
            E = _E_TWO_HANDS_POSITION.copy()
            E[0:3, 3:6] = skew(r[0])
            E[3:6, 9:12] = skew(r[1])
            return E
    if types == GRASP_TYPES["three_fingers"]:
        if task == "orientation_only":
            return np.block([[I3, -I3, Z3], [I3, Z3, -I3]])
        if task == "position_only":
            r = _as_contacts(r, 3)
            return _three_finger_position_only(r)
    raise ClosedChainError(
        f"no explicit annihilator for grasp {types} and task {task!r}; "
        "use the numerical one (annihilator='numerical')"
    )


def _three_finger_position_only(r) -> np.ndarray:
    """Eq. (12)-(13): E for three point contacts, position-only task."""
    _check_not_collinear(r, "three-finger position-only E (eq. 13)")
    order = (0, 1, 2)
    # (12) needs r1 x r2 != 0: renumber the contacts if the first pair is parallel.
    for cand in [(0, 1, 2), (0, 2, 1), (1, 2, 0)]:
        c = _cross(r[cand[0]], r[cand[1]])
        if np.linalg.norm(c) > 1e-9 * max(
            np.linalg.norm(r[cand[0]]) * np.linalg.norm(r[cand[1]]), 1e-300
        ):
            order = cand
            break
    else:
        raise ClosedChainError(
            f"three-finger position-only E (eq. 13): every pair of contact vectors r_i "
            f"{np.round(r, 6).tolist()} is parallel (the contacts are collinear with O)"
        )
    r1, r2, r3 = r[order[0]], r[order[1]], r[order[2]]
    c = _cross(r1, r2)
    alpha, beta, gamma = np.linalg.solve(np.column_stack([r1, r2, c]), r3)
    I3 = np.eye(3)
    z = np.zeros(3)
    # Columns of (13) for contacts (1, 2, 3) in the renumbered order.
    rows_top = np.array(
        [np.concatenate([r1, z, z]), np.concatenate([z, r2, z]), np.concatenate([r2, r1, z])]
    )
    rows_bottom = np.hstack([alpha * I3 - gamma * skew(r2), beta * I3 + gamma * skew(r1), -I3])
    E_perm = np.vstack([rows_top, rows_bottom])
    # Undo the renumbering: column block k of E_perm belongs to contact order[k].
    E = np.zeros((6, 9))
    for k, contact in enumerate(order):
        E[:, 3 * contact:3 * contact + 3] = E_perm[:, 3 * k:3 * k + 3]
    return E


def annihilator(grasp, task: TaskSelection, G, r, method="explicit") -> np.ndarray:
    """E for this grasp and task: the explicit form where Section IV has one and
    method == 'explicit', the numerical one otherwise."""
    if method not in ("explicit", "numerical"):
        raise ClosedChainError(
            f"unknown annihilator method {method!r}; expected 'explicit' or 'numerical'"
        )
    if method == "explicit" and task.name in ("full_pose", "position_only", "orientation_only"):
        types = contact_types_of(grasp)
        if task.name == "full_pose" or types in GRASP_TYPES.values():
            return annihilator_explicit(types, task.name, r)
    return annihilator_numerical(G, task.S_perp)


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
    """Eq. (10) from E, J, Jdot qdot, G, the task's S and h."""
    return ClosedChain(
        E=E,
        J_hat=E @ J,
        Jdot_v_hat=E @ Jdot_v,
        G_hat=E @ G @ (task.S_plus @ task.S),
        h_hat=E @ h,
    )


def rigid_body_fit(G, xdot):
    """Least-squares object twist of eq. (19), ydot = G^+ xdot, and the residual
    xdot - G ydot (the contacts' velocities relative to a rigid object)."""
    Gt = G.T
    try:
        ydot = np.linalg.solve(Gt @ G, Gt @ xdot)
    except np.linalg.LinAlgError:  # G without full column rank (e.g. two point contacts)
        ydot = np.linalg.lstsq(G, xdot, rcond=None)[0]
    return ydot, xdot - G @ ydot


def split_contacts(x, contact_types):
    """Per-contact linear parts (n x 3) and angular parts (n x 3, zero for fingers) of a
    stacked constraint-space vector."""
    types = tuple(contact_types)
    lin, ang, hands = _layout(types)
    x = np.asarray(x)
    angular = np.zeros((len(types), 3))
    if len(ang):
        angular[hands] = x[ang]
    return x[lin], angular


def stack_contacts(lin, ang, contact_types):
    """Inverse of split_contacts."""
    types = tuple(contact_types)
    lin_idx, ang_idx, hands = _layout(types)
    out = np.zeros(num_constraints(types))
    out[lin_idx] = lin
    if len(ang_idx):
        out[ang_idx] = np.asarray(ang)[hands]
    return out


def contact_pairs(n):
    """The contact pairs (i, j), i < j, 0-based, whose interaction forces (15) are regulated."""
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def interaction_forces(f_lin, p, pairs):
    """Eq. (15): f_ij = (f_i - f_j) . u_ij, u_ij the unit vector from contact i to j.

    f_lin (n x 3): forces that the contacts apply ON the object; f_ij > 0 is squeeze.
    Returns (f_ij array, u_ij array of shape (pairs, 3)).
    """
    i, j = pairs if isinstance(pairs, PairIndex) else pair_index(pairs)
    p, f_lin = np.asarray(p, float), np.asarray(f_lin, float)
    u = p[j] - p[i]
    norms = np.sqrt(np.einsum("ij,ij->i", u, u))
    if norms.min() <= 1e-9:
        k = int(np.argmin(norms))
        raise ClosedChainError(
            f"contacts {i[k] + 1} and {j[k] + 1} coincide at {p[i[k]]}")
    u = u / norms[:, None]
    f = np.einsum("ij,ij->i", f_lin[i] - f_lin[j], u)
    return f, u


class PairIndex(tuple):
    """(first contacts, second contacts) of a pair list as index arrays; pass it instead of
    the pair list to skip the conversion on a hot path."""


@functools.lru_cache(maxsize=64)
def _pair_index(pairs):
    return PairIndex((np.array([a for a, _ in pairs], dtype=np.intp),
                      np.array([b for _, b in pairs], dtype=np.intp)))


def pair_index(pairs) -> PairIndex:
    return _pair_index(tuple(tuple(p) for p in pairs))


def squeeze_directions(u, pairs, contact_types):
    """Unit vectors in constraint (wrench) space along which each pair's squeeze acts:
    f_ij = sqrt(2) * s_ij . f. Each lies in the null space of G^T (Section V)."""
    m = num_constraints(contact_types)
    n = len(contact_types)
    out = np.zeros((len(pairs), m))
    for k, (i, j) in enumerate(pairs):
        lin = np.zeros((n, 3))
        lin[i] = u[k]
        lin[j] = -u[k]
        out[k] = stack_contacts(lin, np.zeros((n, 3)), contact_types) / np.sqrt(2.0)
    return out


def internal_wrench(G, f):
    """The internal part of the contact wrenches f: its projection onto the null space of
    G^T (Section V), f_int = (I - G (G^T G)^-1 G^T) f, so that G^T f_int = 0."""
    return f - G @ np.linalg.solve(G.T @ G, G.T @ f)


def internal_other_components(G, f, u, pairs, contact_types):
    """The internal wrench with its squeeze components (15) removed: what (15) leaves
    unregulated (shear and twist between hands). Per-contact [force; torque] stacked."""
    f_int = internal_wrench(G, f)
    # The squeeze directions of three or more contacts are not orthogonal (and with four or
    # more, not independent): remove f_int's projection onto their span.
    # The basis is re-projected onto null(G^T): for nearly dependent directions its columns
    # carry rounding of order eps / (smallest kept singular value) outside that space.
    Q = span_basis(squeeze_directions(u, pairs, contact_types))
    return internal_wrench(G, f_int - Q @ (Q.T @ f_int))


def internal_other_projector(G, squeeze):
    """The orthogonal projector O O^T onto the internal directions other than the squeezes,
    (I - G (G^T G)^-1 G^T) - Q Q^T with Q an orthonormal basis of the squeeze directions; it
    does not depend on how the basis O is chosen."""
    m = G.shape[0]
    P = np.eye(m) - G @ np.linalg.solve(G.T @ G, G.T)
    if len(squeeze):
        PQ = P @ span_basis(squeeze)  # back onto null(G^T), as in internal_other_components
        P = P - PQ @ PQ.T
    return P


def span_basis(vectors, tol=1e-9) -> np.ndarray:
    """An orthonormal basis (columns) of the span of the rows of `vectors`, rank-revealing
    (SVD): dependent or nearly dependent rows do not inflate it."""
    U, sv, _ = np.linalg.svd(np.asarray(vectors, float).T, full_matrices=False)
    return U[:, sv > tol * max(sv[0], 1.0)] if len(sv) else U[:, :0]


def internal_other_basis(G, squeeze, contact_types):
    """An orthonormal basis O (m x k) of the internal directions other than the squeezes:
    null(G^T) minus span(squeeze directions), k = m - 6 - (number of independent squeezes).

    Deterministic and readable: Gram-Schmidt over the constraint-space unit vectors in
    order (contact 1's force x, y, z, then its torque x, y, z, then contact 2's, ...), each
    first projected onto that subspace; for two hands the five directions are, near the
    paper's pose, the shear forces along y and z, then the twist and bending moments.
    """
    m = num_constraints(contact_types)
    P = internal_other_projector(G, squeeze)
    k = int(round(np.trace(P)))
    basis = []
    for e in np.eye(m):
        v = P @ e
        for b in basis:
            v = v - (b @ v) * b
        norm = np.linalg.norm(v)
        if norm > 1e-6:
            basis.append(v / norm)
        if len(basis) == k:
            break
    return np.array(basis).T.reshape(m, k)
