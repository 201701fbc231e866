"""The robot described in a scenario (diagrams/world/robot.py), on the shipped Franka Panda pair
(scenarios/panda.yaml): the plants it builds, the compiled kinematics and bushing law against
Drake's own calls, the welds with a pose (bases at y = -+0.35 m, fingers locked open 4 cm)
against the URDF's numbers, the initial grasp, the refusals of bad descriptions by the
command line, and a short closed-loop run on both controller stacks.

The Panda comes from the extra `robots` (example-robot-data); its tests skip only when that
is not installed."""

import copy
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder

from diagrams.world.model_files import registry_packages
from diagrams.world.plant import (
    add_plant,
    controller_joint_names,
    make_controller_plant,
    object_grasp_model,
    object_pose,
    set_initial_state,
)
from diagrams.world.robot import RobotDescriptionError
from diagrams.scenario.fields import robot_of
from diagrams.world.validation import (
    CONTACT_GAP_M,
    ScenarioError,
    initial_contact_gaps,
    load_runs,
    validate,
)
from systems.closed_chain import HAND
from systems.multibody.bushing_law import CompiledBushingLaw
from systems.multibody.drake_reference import arm_kinematics, bushing_wrenches_on_object
from systems.multibody.tree_kinematics import CompiledTreeKinematics
from tests.test_multibody import PARAMS, _assert_same
from tests.test_validation import _run

ROOT = pathlib.Path(__file__).resolve().parent.parent
PANDA_YAML = ROOT / "scenarios" / "panda.yaml"
SCENARIO = "panda_position_only"
ARMS = ("right", "left")
JOINTS = [f"{arm}::panda_joint{k}" for arm in ARMS for k in range(1, 8)]
BASE_Y = {"right": -0.35, "left": 0.35}  # scenarios/panda.yaml's base_position_m
FINGER_OPEN_M = 0.04  # its locked_joints
# panda.urdf: panda_finger_joint1 / 2 at xyz (0, 0, 0.0584) in panda_hand, axes +y / -y;
# at q = 0 the flange (panda_link8) is at (0.088, 0, 0.333 + 0.316 + 0.384 - 0.107) with its
# z axis down, panda_hand turned -45 deg about it, panda_hand_tcp 0.1034 m along it.
FINGER_IN_HAND = {"panda_leftfinger": [0.0, FINGER_OPEN_M, 0.0584],
                  "panda_rightfinger": [0.0, -FINGER_OPEN_M, 0.0584]}
P_HAND_AT_ZERO = np.array([0.088, 0.0, 0.926])
P_TCP_AT_ZERO = np.array([0.088, 0.0, 0.926 - 0.1034])
R_HAND_AT_ZERO = np.diag([1.0, -1.0, -1.0]) @ RotationMatrix.MakeZRotation(-np.pi / 4).matrix()

needs_panda = pytest.mark.skipif("example-robot-data" not in registry_packages(),
                                 reason='example-robot-data not installed; '
                                        'pip install -e ".[robots]"')


def _load_panda():
    (name, sc), = load_runs(PANDA_YAML, [SCENARIO])
    return name, sc


@pytest.fixture(scope="module")
def panda():
    """(scenario, its description, the world with PARAMS bushings, the controller plant)."""
    _, sc = _load_panda()
    description = robot_of(sc)
    world = add_plant(DiagramBuilder(), description, PARAMS)
    return sc, description, world, make_controller_plant(description)


def _instances(plant):
    return [ModelInstanceIndex(i) for i in range(plant.num_model_instances())]


def _hands(world):
    return [t == HAND for t in world.grasp.contact_types]


def _contact_frames(world, plant):
    return [plant.GetFrameByName(n) for n in world.grasp.robot_contact_frames]


def _random_q(plant, rng):
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
    return rng.uniform(lo, hi)


# -------------------------------------------------------------------------- the model
@needs_panda
def test_panda_pair_builds_the_world_and_the_controller_plant(panda):
    sc, description, world, robot = panda
    plant = world.plant
    # 14 driven joints and a free box: nq = 14 + 7, nv = 14 + 6
    assert (plant.num_positions(), plant.num_velocities()) == (14 + 7, 14 + 6)
    assert world.object_body.is_floating_base_body() and world.object_body.default_mass() == 1.5
    assert (robot.num_positions(), robot.num_velocities()) == (14, 14)
    assert robot.num_actuators() == 14 and robot.num_constraints() == 0
    for p in (plant, robot):  # the fingers are locked: welds, not joints
        kinds = [p.get_joint(j).type_name() for j in p.GetJointIndices()]
        assert "prismatic" not in kinds
        assert all(k in ("revolute", "weld", "quaternion_floating") for k in kinds), kinds
        assert kinds.count("revolute") == 14
    # scoped names, in the controller plant's position order, the same in the world
    names = controller_joint_names(robot, description)
    assert names == JOINTS
    for i, name in enumerate(names):
        model, local = name.split("::")
        joint = robot.GetJointByName(local, robot.GetModelInstanceByName(model))
        assert joint.type_name() == "revolute" and joint.position_start() == i
    assert world.joint_names == names
    assert [j.name() for j in world.joints] == [n.split("::")[1] for n in names]
    assert [plant.GetModelInstanceName(j.model_instance()) for j in world.joints] == \
        [n.split("::")[0] for n in names]
    # two hand contacts, each on its arm's panda_hand_tcp, by names unique in the plant
    assert world.grasp.contact_types == (HAND, HAND)
    assert len(set(world.grasp.robot_contact_frames)) == 2
    context = robot.CreateDefaultContext()
    for arm, name in zip(ARMS, world.grasp.robot_contact_frames):
        assert sum(robot.HasFrameNamed(name, i) for i in _instances(robot)) == 1, name
        frame = robot.GetFrameByName(name)
        assert frame.body().name() == "panda_hand_tcp"
        assert robot.GetModelInstanceName(frame.body().model_instance()) == arm
        tcp = robot.GetFrameByName("panda_hand_tcp", robot.GetModelInstanceByName(arm))
        assert frame.CalcPose(context, tcp).IsNearlyIdentity(1e-15)


# ------------------------------------------------------------------------ kinematics
@needs_panda
def test_compiled_kinematics_equals_drake_on_the_panda(panda):
    """Contact poses, J, Jdot v, M and c at random states, joints within their limits."""
    _, _, world, robot = panda
    frames, hands = _contact_frames(world, robot), _hands(world)
    tree = CompiledTreeKinematics.from_plant(robot, frames, hands)
    assert (tree.m, tree.nv) == (12, 14)
    context = robot.CreateDefaultContext()
    rng = np.random.default_rng(11)
    for _ in range(20):
        q, v = _random_q(robot, rng), rng.uniform(-2.0, 2.0, 14)
        robot.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        _assert_same(tree.compute(q, v), arm_kinematics(robot, context, frames, hands),
                     rtol=1e-9)


@needs_panda
def test_welds_with_a_pose_bases_and_locked_fingers(panda):
    """The base welds (y = -+0.35 m) and the locked fingers (0.04 m along their axes): the
    compiled poses equal Drake's CalcPoseInWorld and the URDF's numbers, at q = 0 and at
    random states."""
    _, _, world, robot = panda
    frames, labels = [], []
    for arm in ARMS:
        inst = robot.GetModelInstanceByName(arm)
        for name in ("panda_link0", "panda_hand", *FINGER_IN_HAND, "panda_hand_tcp"):
            frames.append(robot.GetFrameByName(name, inst))
            labels.append((arm, name))
    frames += _contact_frames(world, robot)
    labels += [(arm, "contact") for arm in ARMS]
    tree = CompiledTreeKinematics.from_plant(robot, frames, [True] * len(frames))
    context = robot.CreateDefaultContext()
    rng = np.random.default_rng(5)
    for k in range(6):
        q = np.zeros(14) if k == 0 else _random_q(robot, rng)
        robot.SetPositions(context, q)
        p, R = tree.compute(q, np.zeros(14))[:2]
        pose = {}
        for i, (frame, label) in enumerate(zip(frames, labels)):
            X = frame.CalcPoseInWorld(context)
            np.testing.assert_allclose(p[i], X.translation(), rtol=0, atol=1e-12,
                                       err_msg=str(label))
            np.testing.assert_allclose(R[i], X.rotation().matrix(), rtol=0, atol=1e-12,
                                       err_msg=str(label))
            pose[label] = p[i], R[i]
        for arm in ARMS:
            base = np.array([0.0, BASE_Y[arm], 0.0])
            np.testing.assert_allclose(pose[arm, "panda_link0"][0], base, atol=1e-15)
            np.testing.assert_allclose(pose[arm, "panda_link0"][1], np.eye(3), atol=1e-15)
            p_hand, R_hand = pose[arm, "panda_hand"]
            for finger, offset in FINGER_IN_HAND.items():
                p_f, R_f = pose[arm, finger]
                np.testing.assert_allclose(R_hand.T @ (p_f - p_hand), offset, atol=1e-12,
                                           err_msg=f"{arm} {finger}")
                np.testing.assert_allclose(R_hand.T @ R_f, np.eye(3), atol=1e-12)
            np.testing.assert_allclose(pose[arm, "contact"][0], pose[arm, "panda_hand_tcp"][0],
                                       atol=1e-15)
            if k == 0:
                np.testing.assert_allclose(p_hand, base + P_HAND_AT_ZERO, atol=1e-12)
                np.testing.assert_allclose(R_hand, R_HAND_AT_ZERO, atol=1e-12)
                np.testing.assert_allclose(pose[arm, "contact"][0], base + P_TCP_AT_ZERO,
                                           atol=1e-12)


# ----------------------------------------------------------------------- bushing law
@needs_panda
def test_bushing_law_equals_drake_near_the_initial_state(panda):
    """The compiled bushing wrenches against Drake's bushings (PARAMS: a different
    stiffness and damping per axis) at random small perturbations of the initial joint
    angles and box pose, with random velocities."""
    sc, _, world, robot = panda
    plant, hands = world.plant, _hands(world)
    law = CompiledBushingLaw.from_world(plant, world.bushings, robot, hands)
    context = plant.CreateDefaultContext()
    set_initial_state(world, context, sc.initial_state)
    q0 = plant.GetPositions(context)
    X_WO0 = plant.GetFreeBodyPose(context, world.object_body)
    rng = np.random.default_rng(2025)
    largest = 0.0
    for _ in range(20):
        q = q0.copy()
        for joint in world.joints:
            q[joint.position_start()] += rng.uniform(-0.03, 0.03)
        plant.SetPositions(context, q)
        dX = RigidTransform(RollPitchYaw(rng.uniform(-0.05, 0.05, 3)),
                            rng.uniform(-0.005, 0.005, 3))
        plant.SetFreeBodyPose(context, world.object_body, X_WO0 @ dX)
        plant.SetVelocities(context, rng.uniform(-0.5, 0.5, plant.num_velocities()))
        drake = bushing_wrenches_on_object(world.bushings, hands, context)
        ours = law.wrenches(plant.GetPositionsAndVelocities(context))
        np.testing.assert_allclose(ours, drake, rtol=0,
                                   atol=1e-9 * max(1.0, np.abs(drake).max()))
        largest = max(largest, np.abs(drake).max())
    assert largest > 10.0  # the bushings were stretched: the comparison is not of zeros


# ---------------------------------------------------------------------- initial grasp
def _hand_gap(world, robot, q_deg: dict, initial):
    """(distance m, angle deg) of each hand from its object contact frame, by the compiled
    kinematics and the object model (not the validation's Drake plant)."""
    frames = _contact_frames(world, robot)
    tree = CompiledTreeKinematics.from_plant(robot, frames, _hands(world))
    q = np.deg2rad([q_deg.get(n, 0.0) for n in JOINTS])
    p, R = tree.compute(q, np.zeros(14))[:2]
    p_OC, R_OC = object_grasp_model(world.plant, world.grasp)
    X_WO = object_pose(initial)
    out = []
    for i in range(len(frames)):
        d = np.linalg.norm(X_WO.multiply(p_OC[i]) - p[i])
        R_AC = R[i].T @ X_WO.rotation().matrix() @ R_OC[i]
        axis = np.array([R_AC[2, 1] - R_AC[1, 2], R_AC[0, 2] - R_AC[2, 0],
                         R_AC[1, 0] - R_AC[0, 1]])  # 2 sin(angle) times the axis
        angle = np.degrees(np.arctan2(np.linalg.norm(axis) / 2, (np.trace(R_AC) - 1) / 2))
        out.append((d, angle))
    return out


@needs_panda
def test_shipped_initial_grasp_has_the_hands_on_the_box(panda):
    sc, description, world, robot = panda
    gaps = initial_contact_gaps(description, sc.initial_state)
    ours = _hand_gap(world, robot, sc.initial_state.joint_positions_deg, sc.initial_state)
    assert len(gaps) == 2
    for (d, angle), (d2, angle2) in zip(gaps, ours):
        assert d < 1e-6 and angle < 1e-4, gaps
        assert d2 == pytest.approx(d, abs=1e-12) and angle2 == pytest.approx(angle, abs=1e-9)


@needs_panda
def test_a_changed_initial_joint_angle_is_refused_with_the_gap_in_mm(panda):
    _, _, world, robot = panda
    _, sc = _load_panda()
    sc.initial_state.joint_positions_deg["right::panda_joint4"] += 5.0
    (d1, _), (d2, _) = _hand_gap(world, robot, sc.initial_state.joint_positions_deg,
                                 sc.initial_state)
    assert d1 > 10 * CONTACT_GAP_M and d2 < 1e-6  # the right hand moved, the left did not
    gaps = initial_contact_gaps(robot_of(sc), sc.initial_state)
    assert abs(gaps[0][0] - d1) < 1e-9 and gaps[1][0] < 1e-6
    with pytest.raises(ScenarioError) as e:
        validate(sc, "moved_elbow")
    message = str(e.value)
    assert message.startswith("scenario 'moved_elbow': initial_state = "), message
    assert f"contact 1: {1e3 * d1:.1f} mm" in message, message
    assert "initial_state.joint_positions_deg" in message


# ------------------------------------------------------- bad descriptions, refused
HUMANOID = """\
robot:
  models: [{{file: "{file}"}}]
  contacts: [{{frame: right_contact, type: hand, object_frame: contact_1}},
             {{frame: left_contact, type: hand, object_frame: contact_2}}]
  object: {{file: object_bar.sdf}}
"""
TINY_SDF = """\
<?xml version="1.0"?>
<sdf version="1.9">
  <model name="tiny">
    <link name="base"><inertial><mass>1</mass></inertial></link>
    <link name="arm"><pose>0 0 0.1 0 0 0</pose><inertial><mass>1</mass></inertial></link>
    <link name="hand"><pose>0 0 0.2 0 0 0</pose><inertial><mass>1</mass></inertial></link>
    <joint name="shoulder" type="revolute"><parent>base</parent><child>arm</child>
      <axis><xyz>0 0 1</xyz></axis></joint>
    <joint name="wrist" type="{kind}"><parent>arm</parent><child>hand</child>
      <axis><xyz>1 0 0</xyz></axis><axis2><xyz>0 1 0</xyz></axis2></joint>
  </model>
</sdf>
"""
TINY = """\
robot:
  models: [{{file: "{file}", base_frame: base}}]
  driven_joints: {driven}
  contacts: [{{frame: hand, type: hand, object_frame: contact_1}}]
"""


def _humanoid_with(file):
    """A humanoid-based scenario whose model file is `file` (a callable of tmp_path: a file
    it writes there)."""
    def write(tmp_path):
        spec = file(tmp_path) if callable(file) else file
        config = tmp_path / "robot.yaml"
        config.write_text(HUMANOID.format(file=spec))
        return ["--config", str(config)]
    return write


def _write(name, text):
    def write(tmp_path):
        (tmp_path / name).write_text(textwrap.dedent(text))
        return str(tmp_path / name)
    return write


def _tiny(kind, driven):
    def write(tmp_path):
        model = tmp_path / f"tiny_{kind}.sdf"
        model.write_text(TINY_SDF.format(kind=kind))
        config = tmp_path / "tiny.yaml"
        config.write_text(TINY.format(file=model, driven=driven))
        return ["--config", str(config)]
    return write


def _panda_with(old, new):
    """scenarios/panda.yaml with one (unique) piece of text replaced; runs SCENARIO."""
    def write(tmp_path):
        text = PANDA_YAML.read_text()
        assert text.count(old) == 1, f"{old!r} is not unique in {PANDA_YAML}"
        config = tmp_path / "panda.yaml"
        config.write_text(text.replace(old, new))
        return ["--config", str(config), "--scenario", SCENARIO]
    return write


GARBAGE_URDF = "<robot name='garbage'><link name='a'>\n<joint name=\n"
BROKEN_URDF = """\
<?xml version="1.0"?>
<robot name="broken">
  <link name="a"/>
  <joint name="j" type="revolute"><parent link="nowhere"/><child link="a"/>
    <axis xyz="0 0 1"/></joint>
</robot>
"""
# (case id, writes the scenario into tmp_path and returns the CLI arguments, words the one
# line on stderr must hold)
BAD_ROBOTS = [
    pytest.param(_humanoid_with("no_such_robot.sdf"),
                 ["robot.models[0].file", "no_such_robot.sdf", "does not exist"],
                 id="model_file_missing"),
    pytest.param(_humanoid_with(_write("garbage.urdf", GARBAGE_URDF)),
                 ["robot.models[0].file", "garbage.urdf", "not well-formed XML"],
                 id="model_file_not_xml"),
    pytest.param(_humanoid_with(_write("broken.urdf", BROKEN_URDF)),
                 ["robot.models[0].file", "broken.urdf", "does not parse", "nowhere"],
                 id="model_file_does_not_parse"),
    pytest.param(_humanoid_with("package://no_such_package/urdf/robot.urdf"),
                 ["robot.models[0].file", "unknown package 'no_such_package'",
                  "example-robot-data"],
                 id="unknown_package"),
    pytest.param(_panda_with("right::panda_joint7, left::panda_joint1",
                             "right::panda_joint9, left::panda_joint1"),
                 ["robot.driven_joints", "'right::panda_joint9'", "a joint of the robot",
                  "right::panda_joint7"],
                 id="unknown_driven_joint", marks=needs_panda),
    pytest.param(_tiny("ball", "[shoulder, wrist]"),
                 ["robot.driven_joints", "'wrist'", "a revolute or prismatic joint", "ball"],
                 id="driven_ball_joint"),
    pytest.param(_tiny("universal", "[]"),
                 ["robot.driven_joints", "'wrist'", "a revolute or prismatic joint",
                  "'universal'"],
                 id="driven_universal_joint"),
    pytest.param(_tiny("universal", "[shoulder]"),
                 ["robot.driven_joints", "'wrist'", "cannot be locked"],
                 id="locked_universal_joint"),
    pytest.param(_panda_with("{frame: right::panda_hand_tcp,", "{frame: contact_1,"),
                 ["robot.contacts[0].frame", "'contact_1'", "a frame or body of the robot"],
                 id="contact_frame_of_the_object", marks=needs_panda),
    pytest.param(_panda_with("{frame: left::panda_hand_tcp,", "{frame: left::panda_hand_tpc,"),
                 ["robot.contacts[1].frame", "'left::panda_hand_tpc'",
                  "a frame or body of the robot"],
                 id="contact_frame_typo", marks=needs_panda),
    pytest.param(_panda_with("{frame: right::panda_hand_tcp,", "{frame: panda_hand_tcp,"),
                 ["robot.contacts[0].frame", "'panda_hand_tcp'", "unique", "model::name"],
                 id="contact_frame_ambiguous", marks=needs_panda),
    pytest.param(_panda_with("type: hand, object_frame: contact_2}",
                             "type: hand, object_frame: contact_3}"),
                 ["robot.contacts[1].object_frame", "'contact_3'", "object_box.sdf"],
                 id="unknown_object_frame", marks=[needs_panda]),
    pytest.param(_panda_with("object: {file: object_box.sdf, body: object}",
                             "object: {file: object_box.sdf, body: box}"),
                 ["robot.object.body", "'box'"],
                 id="unknown_object_body", marks=[needs_panda]),
    pytest.param(_panda_with("object: {file: object_box.sdf,", "object: {file: no_box.sdf,"),
                 ["robot.object.file", "no_box.sdf", "does not exist"],
                 id="object_file_missing", marks=[needs_panda]),
    pytest.param(_panda_with("{frame: right::panda_hand_tcp, type: hand",
                             "{frame: right::panda_hand_tcp, type: foot"),
                 ["robot.contacts[0].type", "'foot'", "'finger', 'hand'"],
                 id="unknown_contact_type", marks=needs_panda),
    pytest.param(_panda_with("base_position_m: [0.0, 0.35, 0.0]",
                             "base_position_m: [0.0, 0.40, 0.0]"),
                 ["initial_state", "contact 2: 50.0 mm", "within 1 mm"],
                 id="hands_do_not_reach", marks=needs_panda),
    pytest.param(_panda_with("name: left,", "name: right,"),
                 ["robot.models[1].name", "'right'", "not used twice"],
                 id="duplicate_model_name", marks=needs_panda),
]


@pytest.mark.parametrize("write, words", BAD_ROBOTS)
def test_bad_robot_description_is_refused_clearly(tmp_path, capsys, write, words):
    argv = write(tmp_path)
    status, err, out = _run(tmp_path, argv, capsys)
    assert status == 2, err
    assert err.startswith("error: scenario ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    assert not out.exists(), "a refused scenario must write nothing"


@needs_panda
def test_the_command_line_refuses_a_panda_description_with_one_error_line(tmp_path):
    """The real command line (Drake's log reaches stderr there, not in pytest): one error
    line, last; besides it at most one line of Drake parser warnings per model file, not
    one per unsupported element per parse (the Panda URDF has 7 and each run parses it
    several times)."""
    argv = _panda_with("name: left,", "name: right,")(tmp_path)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_experiment.py"), *argv,
                           "--out", str(tmp_path / "r"), "--no-replay", "--no-progress"],
                          capture_output=True, text=True, cwd=ROOT)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert lines and lines[-1].startswith("error: scenario 'panda_position_only': "
                                          "robot.models[1].name = 'right'"), proc.stderr
    assert "Traceback" not in proc.stderr
    others = lines[:-1]
    assert all(line.startswith("WARNING:drake:") for line in others), proc.stderr
    assert len(others) == len(set(others)) <= 2, proc.stderr  # panda.urdf, object_box.sdf
    assert not (tmp_path / "r").exists()


# ------------------------------------------------------------------ closed loop
STEPPED = {"right::panda_joint4": +1, "left::panda_joint2": -1}  # the steps' directions


@pytest.fixture(scope="module")
def panda_runs():
    """The first 0.3 s of SCENARIO on the modular and the fused controller stack."""
    from diagrams.apps.run import simulate

    name, sc = _load_panda()
    sc.output.replay = False
    sc.output.figures = False
    runs = {}
    for stack in ("modular", "fused"):
        s = copy.deepcopy(sc)
        s.controller_stack = stack
        runs[stack] = simulate(s, name=name, duration_s=0.3, progress=False)
    return sc, runs


@needs_panda
def test_panda_closed_loop_holds_the_box_and_steps_the_joints(panda_runs):
    sc, runs = panda_runs
    r = runs["modular"]
    log = r.log
    assert not r.summary["diverged"], r.summary["diverged_reason"]
    assert log["t"][-1] == pytest.approx(0.3) and np.all(np.isfinite(log["arm_state"]))
    assert r.summary["joint_names"] == JOINTS
    # the squeeze: near its 20 N target at the end
    target = sc.interaction_force_target_N[0]
    assert target == 20.0
    assert abs(log["interaction_force_measured"][-1, 0] - target) < 1.0
    # the box: held, its centre drifting less than 5 mm
    p = log["object_state_true"][:, 4:7]
    np.testing.assert_allclose(p[0], sc.initial_state.object_position_m, atol=2e-3)
    assert np.linalg.norm(p - p[0], axis=1).max() < 5e-3
    # the stepped joints: on their way to the targets, not past them
    q = np.degrees(log["arm_state"][:, :14])
    for name, sign in STEPPED.items():
        i = JOINTS.index(name)
        start, end, goal = q[0, i], q[-1, i], sc.joint_targets_deg[name]
        assert start == pytest.approx(sc.initial_state.joint_positions_deg[name], abs=1e-6)
        assert sign * (goal - start) > 0
        assert sign * (end - start) > 5.0, (name, start, end)
        assert sign * (end - goal) < 1.0, (name, end, goal)


@needs_panda
def test_panda_fused_stack_follows_the_same_trajectory(panda_runs):
    _, runs = panda_runs
    modular, fused = runs["modular"].log, runs["fused"].log
    assert not runs["fused"].summary["diverged"]
    np.testing.assert_array_equal(modular["t"], fused["t"])
    np.testing.assert_allclose(fused["arm_state"][:, :14], modular["arm_state"][:, :14],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(fused["interaction_force_measured"],
                               modular["interaction_force_measured"], rtol=0, atol=1e-6)
