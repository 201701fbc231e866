"""Bad input (docs/scenarios.md "Scenarios: configure a run without touching code"): every case gets
one clear message naming the field, the bad value and what was expected; run_experiment.py
exits with status 2, prints no traceback and writes nothing."""

import subprocess
import sys
import textwrap

import pytest

from scripts import run_experiment

# (case id, YAML text of one scenario at the file's top level, words the message must hold)
CASES = [
    ("unknown_key", "not_a_field: 1", ["not_a_field", "unknown"]),
    ("unknown_nested_key", "gains: {k_Q: 1.0}", ["k_Q", "unknown"]),
    ("wrong_type", "duration_s: ten", ["duration_s"]),
    ("unknown_grasp", "grasp: two_paws", ["grasp", "two_paws", "two_hands"]),
    ("unknown_task", "task: wiggle", ["task", "wiggle", "position_only"]),
    ("custom_without_S", "task: custom", ["selection_matrix", "p x 6"]),
    ("S_wrong_shape", "task: custom\nselection_matrix: [[1, 0, 0]]", ["selection_matrix", "p x 6"]),
    ("S_rank_deficient", "task: custom\nselection_matrix: [[1,0,0,0,0,0],[2,0,0,0,0,0]]",
     ["selection_matrix", "full row rank"]),
    ("S_without_custom", "selection_matrix: [[1,0,0,0,0,0]]", ["selection_matrix", "custom"]),
    ("M_o_not_symmetric", "gains: {M_o: [[1,1,0,0,0,0],[0,1,0,0,0,0],[0,0,1,0,0,0],"
     "[0,0,0,1,0,0],[0,0,0,0,1,0],[0,0,0,0,0,1]]}", ["gains.M_o", "symmetric"]),
    ("M_o_not_positive_definite", "gains: {M_o: [[1,0,0,0,0,0],[0,1,0,0,0,0],[0,0,1,0,0,0],"
     "[0,0,0,1,0,0],[0,0,0,0,1,0],[0,0,0,0,0,0]]}", ["gains.M_o", "positive definite"]),
    ("B_o_not_positive_definite", "gains: {B_o: [[-30,0,0,0,0,0],[0,30,0,0,0,0],"
     "[0,0,30,0,0,0],[0,0,0,3,0,0],[0,0,0,0,3,0],[0,0,0,0,0,3]]}",
     ["gains.B_o", "positive definite"]),
    ("K_o_indefinite", "gains: {K_o: [[200,0,0,0,0,0],[0,200,0,0,0,0],[0,0,200,0,0,0],"
     "[0,0,0,-5,0,0],[0,0,0,0,5,0],[0,0,0,0,0,5]]}", ["gains.K_o", "semi-definite"]),
    ("M_o_wrong_shape", "gains: {M_o: [[1,0],[0,1]]}", ["gains.M_o", "(6, 6)"]),
    ("F_star_not_finite", "gains: {F_star: [.nan, 0, 0, 0, 0, 0]}", ["gains.F_star", "finite"]),
    ("F_star_wrong_length", "gains: {F_star: [0, 0, 0]}", ["gains.F_star", "(6,)"]),
    ("k_P_negative", "gains: {k_P: -0.2}", ["gains.k_P", "-0.2", ">= 0"]),
    ("k_I_infinite", "gains: {k_I: .inf}", ["gains.k_I", "finite"]),
    ("controller_stack_unknown", "controller_stack: turbo",
     ["controller_stack", "turbo", "'modular' or 'fused'"]),
    ("B_j_all_zero", "gains: {B_j_all: 0.0}", ["gains.B_j_all", "> 0"]),
    ("K_j_unknown_joint", "gains: {K_j: {q15: 600}}", ["gains.K_j.q15", "joint name"]),
    ("K_j_negative", "gains: {K_j: {q1: -600}}", ["gains.K_j.q1", ">= 0"]),
    ("M_j_unknown", "gains: {M_j: identity}", ["gains.M_j", "identity"]),
    ("joint_target_unknown_joint", "joint_targets_deg: {elbow: 30}",
     ["joint_targets_deg.elbow", "joint name"]),
    ("initial_joint_unknown", "initial_state: {joint_positions_deg: {q0: 1}}",
     ["initial_state.joint_positions_deg.q0", "joint name"]),
    ("duration_negative", "duration_s: -1.0", ["duration_s", "> 0"]),
    # The bound is one range (>= 1 Hz), so a zero rate is refused with it, not as "> 0".
    ("rate_zero", "controller_rate_hz: 0.0",
     ["controller_rate_hz = 0.0", ">= 1 and <= 1e+06 Hz"]),
    ("time_step_negative", "plant: {time_step: -0.001}",
     ["plant.time_step = -0.001", ">= 1e-06 and <= 0.1 s"]),  # one range, not "> 0" first
    ("rate_not_a_multiple", "controller_rate_hz: 1500.0", ["controller_rate_hz", "multiple"]),
    ("bushing_stiffness_zero", "bushing: {force_stiffness_N_per_m: [0, 1e4, 1e4]}",
     ["bushing.force_stiffness_N_per_m", "> 0"]),
    ("bushing_damping_negative", "bushing: {torque_damping_N_m_s_per_rad: [1, -1, 1]}",
     ["bushing.torque_damping_N_m_s_per_rad", ">= 0"]),
    ("bushing_wrong_length", "bushing: {force_damping_N_s_per_m: [200, 200]}",
     ["bushing.force_damping_N_s_per_m", "(3,)"]),
    ("object_mass_negative", "object_mass_kg: -2.0", ["object_mass_kg", "> 0"]),
    ("controller_mass_zero", "controller_object_mass_kg: 0.0",
     ["controller_object_mass_kg", "> 0"]),
    ("torque_limit_negative", "torque_limit_N_m: -5.0", ["torque_limit_N_m", "> 0"]),
    ("wrench_wrong_length", "external_wrench: {wrench: [1, 2, 3]}",
     ["external_wrench.wrench", "(6,)"]),
    ("wrench_unknown_frame", "external_wrench: {frame: hand}",
     ["external_wrench.frame", "hand", "world"]),
    ("force_target_count", "interaction_force_target_N: [20, 20]",
     ["interaction_force_target_N", "one force per contact pair (1)"]),
    ("S_ragged", "task: custom\nselection_matrix: [[1,0,0,0,0,0],[0,1,0]]",
     ["selection_matrix", "every row 6 numbers"]),
    ("internal_target_length", "internal_wrench: {enabled: true, other_target: [1.0]}",
     ["internal_wrench.other_target", "(5,)"]),
    ("internal_gain_negative", "internal_wrench: {k_P_torque: -1.0}",
     ["internal_wrench.k_P_torque", ">= 0"]),
    ("seed_negative", "sensor_noise: {seed: -1}", ["sensor_noise.seed", ">= 0"]),
    ("projector_unknown", "projector: oblique", ["projector", "oblique", "inertia_weighted"]),
    ("annihilator_unknown", "annihilator: symbolic", ["annihilator", "symbolic", "numerical"]),
    ("kinematics_unknown", "kinematics: symbolic",
     ["kinematics", "symbolic", "'compiled' or 'drake'"]),
    ("bushing_model_unknown", "bushing_model: spring",
     ["bushing_model", "spring", "'compiled' or 'drake'"]),
    ("noise_negative", "sensor_noise: {force_std_N: -0.1}", ["sensor_noise.force_std_N", ">= 0"]),
    ("reference_step_wrong_length", "object_reference_step: {position_offset_m: [0.1]}",
     ["object_reference_step.position_offset_m", "(3,)"]),
    ("malformed_yaml", "gains: {k_P: [0.2\n", ["malformed YAML", "line 1"]),
    ("controller_unknown", "controller: mpc", ["controller = 'mpc'", "'paper', 'qp', 'admittance'"]),
    ("qp_on_fused_stack", "controller: qp\ncontroller_stack: fused",
     ["controller = 'qp'", "controller_stack: 'modular'", "is 'fused'"]),
    ("admittance_on_fused_stack", "controller: admittance\ncontroller_stack: fused",
     ["controller = 'admittance'", "controller_stack: 'modular'"]),
    ("friction_negative", "friction_coefficient: -0.5", ["friction_coefficient", "> 0"]),
    ("admittance_with_internal_wrench", "controller: admittance\ninternal_wrench: {enabled: true}",
     ["internal_wrench.enabled = True", "controller 'paper' or 'qp'", "is 'admittance'"]),
    ("servo_inertia_unknown", "admittance: {servo_inertia: full}",
     ["admittance.servo_inertia = 'full'", "'diagonal' or 'matrix'"]),
    ("servo_unstable_at_the_step",
     "controller: admittance\nadmittance: {servo_frequency_hz: 200, servo_damping_ratio: 5}",
     ["admittance.servo_inertia = 'matrix'", "spectral radius", ">= 1 at 200 Hz"]),
    ("preload_squeeze_wrong_length", "initial_state: {preload_squeeze_N: [1.0, 2.0]}",
     ["initial_state.preload_squeeze_N", "one force per contact pair (1)"]),
    ("preload_squeeze_negative", "initial_state: {preload_squeeze_N: [-1.0]}",
     ["initial_state.preload_squeeze_N", ">= 0"]),
    ("squeeze_time_constant_negative", "admittance: {squeeze_time_constant_s: -0.1}",
     ["admittance.squeeze_time_constant_s", "> 0"]),
]


def _run(tmp_path, argv, capsys):
    out = tmp_path / "results"
    status = run_experiment.main(argv + ["--out", str(out), "--no-replay", "--no-progress"])
    err = capsys.readouterr().err
    return status, err, out


@pytest.mark.parametrize("case, text, words", CASES, ids=[c[0] for c in CASES])
def test_bad_scenario_is_refused_clearly(tmp_path, capsys, case, text, words):
    config = tmp_path / f"{case}.yaml"
    config.write_text(textwrap.dedent(text) + "\n")
    status, err, out = _run(tmp_path, ["--config", str(config)], capsys)
    assert status == 2, err
    assert err.startswith("error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    assert not out.exists(), "a refused scenario must write nothing"


def test_missing_file(tmp_path, capsys):
    status, err, out = _run(tmp_path, ["--config", str(tmp_path / "nope.yaml")], capsys)
    assert status == 2 and "nope.yaml" in err and "does not exist" in err
    assert not out.exists()


def test_unreadable_file(tmp_path, capsys):
    config = tmp_path / "binary.yaml"
    config.write_bytes(b"\xff\xfe\x00 not text")
    status, err, out = _run(tmp_path, ["--config", str(config)], capsys)
    assert status == 2 and "cannot be read" in err
    assert not out.exists()


def test_unknown_scenario_name(tmp_path, capsys):
    status, err, out = _run(tmp_path, ["--scenario", "paper_sideways"], capsys)
    assert status == 2 and "paper_sideways" in err and "paper_position_only" in err
    assert not out.exists()


def test_no_traceback_from_the_command_line(tmp_path):
    config = tmp_path / "bad.yaml"
    config.write_text("task: wiggle\n")
    proc = subprocess.run([sys.executable, "scripts/run_experiment.py", "--config", str(config),
                           "--out", str(tmp_path / "r")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "wiggle" in proc.stderr
    assert not (tmp_path / "r").exists()


def test_every_shipped_scenario_validates():
    from diagrams.world.validation import load_runs

    assert len(load_runs(None, ["all"])) >= 6


def test_collinear_finger_contacts_are_refused(tmp_path, capsys):
    """A three-finger object model whose contacts lie on a line cannot be grasped (the
    robot described in the scenario's `robot` field, the object from a file of its own)."""
    import re

    from diagrams.world.plant import MODELS

    sphere = (MODELS / "object_sphere.sdf").read_text()
    bad = re.sub(r'(<frame name="contact_(\d)".*?<pose relative_to="object">)[^<]*',
                 lambda m: f"{m.group(1)}{0.02 * int(m.group(2)):g} 0 0 0 0 0", sphere,
                 flags=re.S)
    (tmp_path / "object_collinear.sdf").write_text(bad)
    config = tmp_path / "collinear.yaml"
    config.write_text(
        "robot:\n  models: [{file: three_finger_hand.sdf}]\n"
        "  contacts: [{frame: f1_tip, type: finger, object_frame: contact_1},\n"
        "             {frame: f2_tip, type: finger, object_frame: contact_2},\n"
        "             {frame: f3_tip, type: finger, object_frame: contact_3}]\n"
        f"  object: {{file: {tmp_path / 'object_collinear.sdf'}}}\n"
        "joint_targets_deg: {}\ngains: {K_j: {}}\n")
    status, err, out = _run(tmp_path, ["--config", str(config)], capsys)
    assert status == 2, err
    assert "collinear" in err and "finger contacts 1, 2, 3" in err
    assert not out.exists()


# The string options: one table (diagrams/scenario/options.py), checked in one place.

@pytest.mark.parametrize("field", ["controller_stack", "annihilator", "projector",
                                   "kinematics", "bushing_model"])
def test_every_string_option_is_checked_with_its_allowed_values(field):
    from diagrams.scenario.options import STRING_OPTIONS
    from diagrams.scenario.fields import Scenario
    from diagrams.world.validation import ScenarioError, validate

    sc = Scenario()
    assert getattr(sc, field) in STRING_OPTIONS[field], "the default must be allowed"
    setattr(sc, field, "bogus")
    with pytest.raises(ScenarioError) as e:
        validate(sc, "mine")
    message = str(e.value)
    assert message.startswith("scenario 'mine': ") and f"{field} = 'bogus'" in message
    for allowed in STRING_OPTIONS[field]:
        assert repr(allowed) in message


def test_string_options_match_what_the_systems_accept():
    from diagrams.scenario.options import KINEMATICS_BACKENDS, PROJECTORS, STRING_OPTIONS
    from diagrams.scenario.fields import Scenario
    from systems import closed_chain_impedance_controller as ctrl

    assert set(PROJECTORS) == set(ctrl.PROJECTORS)
    assert set(KINEMATICS_BACKENDS) == {"compiled", "drake"}
    assert set(STRING_OPTIONS) <= set(Scenario.__dataclass_fields__)
    assert Scenario().kinematics == "compiled" and Scenario().bushing_model == "compiled"


def test_new_backend_fields_load_from_yaml():
    from diagrams.scenario.fields import load_scenario_text

    sc = load_scenario_text("kinematics: drake\nbushing_model: drake\n")
    assert (sc.kinematics, sc.bushing_model) == ("drake", "drake")


# A typo in a file holding one scenario at its top level names the field and the closest
# known one, as in a file of named scenarios.

@pytest.mark.parametrize("text, named, words", [
    ("description: mine\ndurration_s: 3.0\n", False,
     ["'durration_s'", "unknown field", "did you mean 'duration_s'?"]),
    ("durration_s: 3.0\n", False, ["'durration_s'", "did you mean 'duration_s'?"]),
    ("description: mine\ngains: {k_Q: 1.0}\n", False,
     ["'gains.k_Q'", "unknown field", "did you mean 'k_P'?"]),
    ("external_wrench: {wrenhc: [1, 0, 0, 0, 0, 0]}\n", False,
     ["'external_wrench.wrenhc'", "did you mean 'wrench'?"]),
    ("plant: {time_stepp: 0.001}\n", False, ["'plant.time_stepp'", "did you mean 'time_step'?"]),
    ("mine:\n  durration_s: 3.0\n", True, ["'durration_s'", "did you mean 'duration_s'?"]),
], ids=["top_level", "top_level_alone", "nested", "optional_struct", "drake_struct", "named"])
def test_typo_names_the_field_and_the_closest_known_one(tmp_path, capsys, text, named, words):
    config = tmp_path / "task.yaml"
    config.write_text(text)
    status, err, out = _run(tmp_path, ["--config", str(config)], capsys)
    assert status == 2, err
    assert err.startswith("error: scenario 'mine'" if named else "error: scenario 'task'"), err
    assert "YAML root" not in err and "Traceback" not in err
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    assert not out.exists()


def test_a_file_of_named_scenarios_is_still_read_as_named(tmp_path):
    from diagrams.world.validation import load_runs

    config = tmp_path / "two.yaml"
    config.write_text("a: {duration_s: 1.0}\nb: {task: full_pose}\n")
    runs = load_runs(config)
    assert [n for n, _ in runs] == ["a", "b"] and runs[1][1].task == "full_pose"


@pytest.mark.parametrize("argv, suggestion", [
    (["--scenario", "paper_ful_pose"], "did you mean 'paper_full_pose'?"),
    (["--config", "PAPER_YAML", "--scenario", "paper_positon_only"],
     "did you mean 'paper_position_only'?"),
])
def test_unknown_scenario_name_suggests_the_closest(tmp_path, capsys, argv, suggestion):
    from diagrams.scenario.fields import SCENARIOS_FILE

    argv = [str(SCENARIOS_FILE) if a == "PAPER_YAML" else a for a in argv]
    status, err, out = _run(tmp_path, argv, capsys)
    assert status == 2 and suggestion in err, err
    assert not out.exists()
