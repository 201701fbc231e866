"""Regulating the whole internal wrench (docs/reproduction.md "Beyond the paper: regulating the whole
internal wrench"): the projection, and the closed loop."""

import numpy as np
import pytest

from diagrams.apps.run import simulate
from diagrams.scenario.fields import load_scenario
from systems.closed_chain import (
    contact_pairs,
    grasp_matrix,
    interaction_forces,
    internal_other_basis,
    internal_wrench,
    squeeze_directions,
    split_contacts,
)

TWO = ("hand", "hand")


@pytest.mark.parametrize("types", [TWO, ("finger",) * 3, ("hand", "finger", "finger")])
def test_other_basis_spans_null_GT_beside_the_squeezes(types, rng):
    for _ in range(5):
        r = rng.normal(size=(len(types), 3)) * 0.2
        G = grasp_matrix(r, types)
        pairs = contact_pairs(len(types))
        _, u = interaction_forces(np.zeros((len(types), 3)), r, pairs)
        s = squeeze_directions(u, pairs, types)
        O = internal_other_basis(G, s, types)
        m = G.shape[0]
        assert O.shape == (m, m - 6 - np.linalg.matrix_rank(s))
        np.testing.assert_allclose(G.T @ O, 0, atol=1e-10)  # internal
        np.testing.assert_allclose(s @ O, 0, atol=1e-10)  # not a squeeze
        np.testing.assert_allclose(O.T @ O, np.eye(O.shape[1]), atol=1e-10)
        # squeezes and others together span null(G^T): any internal wrench decomposes
        f = internal_wrench(G, rng.normal(size=m))
        basis = np.hstack([s.T, O])
        coeff = np.linalg.lstsq(basis, f, rcond=None)[0]
        np.testing.assert_allclose(basis @ coeff, f, atol=1e-10)


def test_squeeze_is_a_component_of_the_internal_wrench(rng):
    r = np.array([[0.2, 0, 0], [-0.2, 0, 0]])
    G = grasp_matrix(r, TWO)
    f = rng.normal(size=12)
    f_lin, _ = split_contacts(f, TWO)
    f12, u = interaction_forces(f_lin, r, [(0, 1)])
    s = squeeze_directions(u, [(0, 1)], TWO)[0]
    # The squeeze f12 / sqrt(2) is the coordinate of the internal wrench along s.
    assert s @ internal_wrench(G, f) == pytest.approx(f12[0] / np.sqrt(2))


def _run(enabled, target=None, duration=1.0):
    sc = load_scenario("paper_position_only")
    sc.internal_wrench.enabled = enabled
    if target is not None:
        sc.internal_wrench.other_target = target
    return simulate(sc, duration_s=duration, progress=False)


def test_perturbed_internal_component_returns_to_its_target():
    """Start the paper's experiment with the first non-squeeze component (a shear between
    the hands) 1 N off its target: with the option on it settles there, the other
    components stay near zero, and the squeeze, the object and the joints are unaffected."""
    target = [1.0, 0.0, 0.0, 0.0, 0.0]
    on = _run(True, target)
    c = on.log["internal_wrench_other"]
    assert c[-1, 0] == pytest.approx(1.0, abs=0.02)
    np.testing.assert_allclose(c[-1, 1:], 0.0, atol=0.02)
    assert on.log["interaction_force_measured"][-1, 0] == pytest.approx(20.0, abs=0.1)
    assert on.summary["object_position_drift_max_m"] < 5e-3
    # Without the option the same components are not regulated: they sit far from zero.
    off = _run(False)
    assert np.abs(off.log["internal_wrench_other"][-1]).max() > 0.3


def test_projector_path_equals_basis_path(rng):
    """With zero targets the PI uses the projector O O^T instead of building O: the same
    command, since O O^T does not depend on the choice of basis."""
    from systems.closed_chain import internal_other_projector

    for _ in range(5):
        r = rng.normal(size=(2, 3)) * 0.2
        G = grasp_matrix(r, TWO)
        _, u = interaction_forces(np.zeros((2, 3)), r, [(0, 1)])
        s = squeeze_directions(u, [(0, 1)], TWO)
        O = internal_other_basis(G, s, TWO)
        f = rng.normal(size=12)
        np.testing.assert_allclose(internal_other_projector(G, s) @ f, O @ (O.T @ f),
                                   atol=1e-12)


def test_closed_loop_same_with_either_path():
    """The fast (projector) and general (basis) paths give the same closed loop."""
    fast = _run(True, duration=0.3)
    slow_sc = load_scenario("paper_position_only")
    slow_sc.internal_wrench.enabled = True
    slow_sc.internal_wrench.other_target = [0.0] * 5
    slow_sc.internal_wrench.k_I_force = 1e-300  # forces the basis path, no effect
    slow = simulate(slow_sc, duration_s=0.3, progress=False)
    np.testing.assert_allclose(fast.log["arm_state"], slow.log["arm_state"], atol=1e-8)
