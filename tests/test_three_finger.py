"""The three-finger point-contact grasp (docs/robots.md "Beyond the paper: three fingers"): model,
initial state, and the same systems serving it through their grasp-type parameter."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from diagrams.world.plant import THREE_FINGERS, add_plant, set_initial_state
from diagrams.apps.run import simulate
from diagrams.world.validation import load_runs
from models import generate_models


@pytest.fixture(scope="module")
def scenario():
    return load_runs(None, ["three_finger_position_only"])[0][1]


@pytest.fixture(scope="module")
def hand(scenario):
    builder = DiagramBuilder()
    world = add_plant(builder, THREE_FINGERS, scenario.bushing)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = world.plant.GetMyMutableContextFromRoot(ctx)
    init = scenario.initial_state
    init.preload_weight = False
    set_initial_state(world, pc, init)
    return world, pc


def test_fingertips_touch_the_sphere_and_bushings_are_point_contacts(hand):
    world, pc = hand
    plant = world.plant
    h = generate_models.three_finger_object_height()
    r = generate_models.SPHERE["radius"]
    for k, a in enumerate(generate_models.FINGER_ANGLES_DEG):
        p = plant.GetFrameByName(f"f{k + 1}_tip").CalcPoseInWorld(pc).translation()
        a = np.deg2rad(a)
        np.testing.assert_allclose(p, [r * np.cos(a), r * np.sin(a), h], atol=1e-9)
    for b in world.bushings:
        np.testing.assert_array_equal(b.torque_stiffness_constants(), 0.0)
        np.testing.assert_array_equal(b.torque_damping_constants(), 0.0)
        np.testing.assert_allclose(b.CalcBushingSpatialForceOnFrameC(pc).get_coeffs(), 0,
                                   atol=1e-6)
    assert plant.num_positions(world.robot) == 12  # 4 joints per finger: redundant


def test_explicit_and_numerical_E_give_the_same_trajectories(scenario):
    """Eq. (13) and the SVD annihilator span the same row space, so the closed loop must not
    depend on which one the controller uses."""
    logs = []
    for method in ["explicit", "numerical"]:
        sc = load_runs(None, ["three_finger_position_only"])[0][1]
        sc.annihilator = method
        logs.append(simulate(sc, duration_s=0.25, progress=False).log)
    a, b = logs
    assert len(a["t"]) == len(b["t"]) > 400
    np.testing.assert_allclose(a["arm_state"], b["arm_state"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(a["interaction_force_measured"], b["interaction_force_measured"],
                               atol=1e-6, rtol=0)
    # and the run is not trivial: the fingers move and the squeeze builds up
    assert np.ptp(a["arm_state"][:, 0]) > 1e-3
    assert a["interaction_force_measured"][-1].min() > 4.0


def test_squeeze_internal_forces_have_no_net_wrench_and_the_given_squeezes(rng):
    """squeeze_internal_forces against eq. (15) written out here and the net wrench."""
    from diagrams.world.plant import squeeze_internal_forces

    p = rng.normal(size=(3, 3))
    f_star = np.array([1.0, 2.5, 4.0])
    f = squeeze_internal_forces(p, f_star)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(sum(np.cross(p[i], f[i]) for i in range(3)), 0.0, atol=1e-12)
    k = 0
    for i in range(3):
        for j in range(i + 1, 3):
            u = (p[j] - p[i]) / np.linalg.norm(p[j] - p[i])
            assert (f[i] - f[j]) @ u == pytest.approx(f_star[k], abs=1e-12)
            k += 1


@pytest.mark.parametrize("name", ["three_finger_position_only", "paper_position_only"])
def test_preload_squeeze_starts_squeezed_with_the_weight_still_carried(name):
    """initial_state.preload_squeeze_N: the bushings' measured forces (Drake's, through the
    HandWrenchSensor's eq. (15)) give the preloaded squeezes, and their net wrench on the
    object is the weight preload's (the object still in static equilibrium)."""
    import dataclasses

    from diagrams.scenario.fields import robot_of
    from diagrams.world.plant import bushing_wrenches_on_object
    from systems.closed_chain import hand_flags
    from systems.math.squeeze import interaction_forces

    sc = load_runs(None, [name])[0][1]
    builder = DiagramBuilder()
    world = add_plant(builder, robot_of(sc), sc.bushing)
    ctx = builder.Build().CreateDefaultContext()
    pc = world.plant.GetMyMutableContextFromRoot(ctx)
    set_initial_state(world, pc, sc.initial_state)
    W0 = bushing_wrenches_on_object(world, pc)
    q0 = world.plant.GetPositions(pc).copy()
    n = len(world.bushings)
    f_star = [5.0] * (n * (n - 1) // 2) if n == 3 else [12.0]
    set_initial_state(world, pc, dataclasses.replace(sc.initial_state,
                                                     preload_squeeze_N=f_star))
    W = bushing_wrenches_on_object(world, pc)
    p = np.array([b.frameA().CalcPoseInWorld(pc).translation() for b in world.bushings])
    hand = hand_flags(tuple(world.grasp.contact_types))
    f = np.concatenate([w[3:] if not h else np.concatenate([w[3:], w[:3]])
                        for w, h in zip(W, hand)])
    f_ij, _, _ = interaction_forces(f, p, hand)
    f_ij0, _, _ = interaction_forces(np.concatenate(
        [w[3:] if not h else np.concatenate([w[3:], w[:3]]) for w, h in zip(W0, hand)]),
        p, hand)
    np.testing.assert_allclose(f_ij - f_ij0, f_star, atol=1e-7)
    np.testing.assert_allclose(W[:, 3:].sum(axis=0), W0[:, 3:].sum(axis=0), atol=1e-7)
    np.testing.assert_allclose(W[:, :3], W0[:, :3], atol=1e-7)  # moments unchanged
    dq = np.abs(world.plant.GetPositions(pc) - q0)
    assert 0 < dq.max() < np.deg2rad(2.0)  # the joints moved, a little
