"""What a run shows a person: diagram_controller.dot (the diagram without its loggers,
diagrams/results/diagram_graph.py) and the Meshcat camera and floor of replay.html
(diagrams/results/view.py). Neither needs Graphviz nor a browser."""

import copy
import re

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams

from diagrams.results.diagram_graph import controller_graphviz
from diagrams.experiment.build import build_diagram
from diagrams.world.validation import load_runs
from diagrams.results.view import camera_pose, frame_camera, scene_bounds

CONTROLLER_SYSTEMS = ["arm_kinematics", "hand_wrench_sensor", "object_state_estimator",
                      "wrench_estimator", "interaction_force_pi", "controller"]


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost"))


@pytest.fixture(scope="module")
def scenario():
    return load_runs(names=["paper_position_only"])[0][1]


def _nodes(dot):
    """node id -> the system name in its label."""
    return dict(re.findall(r"^\s*(s\d+) \[shape=none.*?<B>([^<]+)</B>", dot, flags=re.M))


@pytest.mark.parametrize("stack", ["modular", "fused"])
def test_controller_dot_has_no_loggers_and_every_controller_system(scenario, meshcat, stack):
    sc = copy.deepcopy(scenario)
    sc.controller_stack = stack
    meshcat.Delete()
    exp = build_diagram(sc, meshcat=meshcat)
    full = exp.diagram.GetGraphvizString(max_depth=1)
    assert "VectorLogSink" in full and "logged_signals" in full  # what the view leaves out
    dot = controller_graphviz(exp.diagram)
    assert dot.startswith("digraph ") and dot.rstrip().endswith("}")
    assert dot.count("{") == dot.count("}")
    names = set(_nodes(dot).values())
    assert "VectorLogSink" not in dot and not any(n.startswith("log_") for n in names)
    assert "logged_signals" not in names
    assert "MeshcatVisualizer" not in dot and "scene_graph" not in names
    wanted = {"plant", "joint_position_desired", "object_pose_desired", "hand_wrench_sensor",
              "object_impedance_controller"}
    assert wanted <= names, wanted - names
    # the boundary: the controller's parts are inside its one box, never beside it
    assert not set(CONTROLLER_SYSTEMS[2:]) & names
    # every edge joins two drawn nodes at ports that their labels declare
    nodes = _nodes(dot)
    edges = re.findall(r"^\s*(s\d+):y(\d+):e -> (s\d+):u(\d+):w", dot, flags=re.M)
    assert len(edges) >= 5
    for src, out, dst, inp in edges:
        assert src in nodes and dst in nodes
        assert f'PORT="y{out}"' in dot and f'PORT="u{inp}"' in dot
    # the torque reaches the plant, and the controller reads both references
    plant = next(k for k, v in nodes.items() if v == "plant")
    assert any(dst == plant for _, _, dst, _ in edges)
    for ref in ("joint_position_desired", "object_pose_desired"):
        key = next(k for k, v in nodes.items() if v == ref)
        assert any(src == key for src, _, _, _ in edges)
    # only connected ports are listed: far fewer than Drake's drawing
    assert dot.count("PORT=") < full.count("PORT=") / 2
    assert "joint_torque_commanded" in dot
    # the robot's ports of the controller, and inside it (Drake's depth-2 export, the
    # run's diagram.dot) the modular stack's own systems
    for port in ("arm_state_measured", "hand_wrench_measured", "joint_position_desired"):
        assert port in dot, port
    inner = exp.diagram.GetGraphvizString(max_depth=2)
    for system in (CONTROLLER_SYSTEMS[2:] if stack == "modular" else
                   ["fused_controller_tick"]):
        assert system in inner, system


def test_camera_frames_the_robot_and_the_floor_is_below(scenario, meshcat):
    meshcat.Delete()
    exp = build_diagram(scenario)
    context = exp.diagram.CreateDefaultContext()
    exp.initialize(context)
    lower, upper = scene_bounds(exp, context)
    # the two-hand scene: torso at the origin, object at (0, 0.5, -0.4)
    assert lower[2] < -0.35 and upper[1] >= 0.45
    set_ = frame_camera(meshcat, exp, context)
    assert set_["floor_z"] < lower[2]
    camera, target = set_["camera"], set_["target"]
    np.testing.assert_allclose(target, 0.5 * (lower + upper))
    view = camera - target
    assert view[2] > 0 and view[0] > 0 and view[1] > 0  # front-right and above
    # the whole box is within the camera's vertical field of view (75 deg)
    radius = 0.5 * np.linalg.norm(upper - lower)
    assert np.degrees(np.arcsin(radius / np.linalg.norm(view))) < 37.5
    html = meshcat.StaticHtml()
    assert "set_target" in html
    np.testing.assert_allclose(camera_pose(lower, upper)[0], camera)
