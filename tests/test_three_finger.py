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
