"""Every scenario file is refused cleanly or runs (docs/scenarios.md "Scenarios: configure a run without
touching code"): mutated copies of the shipped scenarios (wrong kinds, NaN, inf, huge and
tiny magnitudes, empty and wrong-shaped lists, unknown keys and joint names, YAML anchors,
aliases and merge keys, several mutations at once) either

- are refused: exit status 2, exactly one line on stderr ("error: ...") naming the field,
  and no output folder; or
- run: exit status 0 or 1 and a complete run folder (summary.json written; exit 1 exactly
  when the summary reports the run diverged).

The property test validates first (`load_runs`) and runs the command line only for scenarios
that pass, for 2 ms of simulated time, without replay, progress bar or figures. It is
derandomized (a fixed sequence of examples, no example database) so CI is deterministic.
"""

import contextlib
import copy
import io
import json
import logging
import math
import os
import pathlib
import re
import sys
import tempfile
import textwrap
import warnings

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from pydrake.common.yaml import yaml_load_file

from diagrams.scenario.fields import SCENARIOS_DIR, Scenario
from diagrams.scenario.loading import _field_types
from diagrams.world.validation import ScenarioError, load_runs
from scripts import run_experiment

SHORT_RUN = ["--duration", "0.002", "--no-replay", "--no-progress"]


def _panda_available() -> bool:
    from diagrams.world.model_files import registry_packages

    return "example-robot-data" in registry_packages()


def _base_scenarios():
    """[(file stem, scenario name, raw mapping)] of the shipped scenarios (merge keys
    resolved), one or two per file."""
    files = ["paper", "three_finger", "contact"] + (["panda"] if _panda_available() else [])
    picks = {"paper": ["paper_position_only", "push_position_only", "reference_step_full_pose"],
             "three_finger": ["three_finger_position_only"],
             "contact": ["press_force"],
             "panda": ["panda_push"]}
    out = []
    for stem in files:
        raw = yaml_load_file(str(SCENARIOS_DIR / f"{stem}.yaml"), private=True)
        for name in picks[stem]:
            out.append((stem, name, raw[name]))
    return out


BASES = _base_scenarios()

JOINT_NAMES = {
    "paper": [f"q{i}" for i in range(1, 15)],
    "contact": [f"q{i}" for i in range(1, 15)],
    "three_finger": [f"f{f}_q{j}" for f in (1, 2, 3) for j in (1, 2, 3, 4)],
    "panda": [f"{s}::panda_joint{j}" for s in ("right", "left") for j in range(1, 8)],
}
UNKNOWN_NAMES = ["q0", "q15", "elbow", "f4_q1", "right::panda_joint8", "bogus", "k_Q",
                 "durration_s", "1", ""]


# -- The schema: every field path a scenario has (dataclasses and Drake's config structs).

def _schema_paths(schema, prefix=()):
    """[(path tuple, type)] of every field below `schema`."""
    out = []
    for name, t in _field_types(schema).items():
        path = prefix + (name,)
        out.append((path, t))
        if _field_types(t):
            out += _schema_paths(t, path)
    return out


SCHEMA_PATHS = [p for p, _ in _schema_paths(Scenario)]
# Joint maps (name -> number): a mutation may add a known or an unknown joint name.
JOINT_MAPS = [("joint_targets_deg",), ("gains", "K_j"), ("gains", "B_j"),
              ("gains", "M_j_diagonal"), ("initial_state", "joint_positions_deg"),
              ("torque_limits_N_m",), ("robot", "locked_joints")]


def _raw_paths(value, prefix=()):
    """Every path into the raw (loaded) YAML data, containers and leaves."""
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out += _raw_paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _raw_paths(v, prefix + (i,))
    return out


def dotted(path) -> str:
    """('environment', 'bodies', 0, 'size_m') -> 'environment.bodies[0].size_m'."""
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


# -- Values of every kind.

SPECIAL_NUMBERS = [0, 0.0, -0.0, 1, -1, 2.5, -2.5, 1e300, -1e300, 1e30, 1e12, 1e9, 1e-300,
                   5e-324, -1e-300, 1e-12, math.nan, math.inf, -math.inf, 2 ** 64, -2 ** 63]
SCALE_FACTORS = [-1.0, 0.0, 1e-300, 1e-9, 1e-3, 0.5, 2.0, 1e3, 1e9, 1e300]
numbers = st.one_of(st.sampled_from(SPECIAL_NUMBERS),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.integers(-10 ** 6, 10 ** 6))
strings = st.one_of(st.sampled_from(["", "ten", "q1", "nan", "inf", "1e3", "true", "null",
                                     "world", "two_hands", "{}", "[1, 2]"]),
                    st.text(alphabet="abcxyz_ 019.:-", max_size=8))
scalars = st.one_of(numbers, strings, st.booleans(), st.none())
lists = st.one_of(st.just([]), st.lists(numbers, min_size=1, max_size=8),
                  st.lists(scalars, min_size=1, max_size=4),
                  st.lists(st.lists(numbers, max_size=7), min_size=1, max_size=7),
                  st.lists(st.dictionaries(st.sampled_from(["file", "frame", "name", "zz"]),
                                           scalars, max_size=2), min_size=1, max_size=2))
mappings = st.one_of(st.just({}),
                     st.dictionaries(st.sampled_from(UNKNOWN_NAMES + JOINT_NAMES["paper"][:3]
                                                     + ["time_s", "wrench", "file"]),
                                     st.one_of(numbers, strings, st.none(), st.just([1.0])),
                                     min_size=1, max_size=3))
values = st.one_of(scalars, lists, mappings)


@st.composite
def mutation(draw, base, stem):
    """(kind, path, value) for one mutation of `base`."""
    kind = draw(st.sampled_from(["replace", "replace", "replace", "element", "resize",
                                 "unknown_key", "joint_name", "alias", "scale", "scale",
                                 "scale"]))
    raw_paths = _raw_paths(base)
    if kind == "scale":  # a number of the scenario scaled: plausible kinds, odd magnitudes
        leaves = [p for p in raw_paths if isinstance(_get(base, p), (int, float))
                  and not isinstance(_get(base, p), bool)]
        if leaves:
            p = draw(st.sampled_from(leaves))
            factor = draw(st.sampled_from(SCALE_FACTORS))
            return "replace", p, _get(base, p) * factor
        kind = "replace"
    if kind == "element":
        lists_ = [p for p in raw_paths if isinstance(_get(base, p), list) and _get(base, p)]
        if lists_:
            p = draw(st.sampled_from(lists_))
            i = draw(st.integers(0, len(_get(base, p)) - 1))
            return "replace", p + (i,), draw(values)
        kind = "replace"
    if kind == "resize":
        lists_ = [p for p in raw_paths if isinstance(_get(base, p), list)]
        if lists_:
            p = draw(st.sampled_from(lists_))
            return "resize", p, draw(st.integers(0, 8))
        kind = "replace"
    if kind == "unknown_key":
        parents = [()] + [p for p, t in _schema_paths(Scenario) if _field_types(t)]
        p = draw(st.sampled_from(parents))
        return "replace", p + (draw(st.sampled_from(UNKNOWN_NAMES[:-2] + ["zzz"])),), \
            draw(values)
    if kind == "joint_name":
        p = draw(st.sampled_from(JOINT_MAPS))
        name = draw(st.sampled_from(JOINT_NAMES[stem] + UNKNOWN_NAMES))
        return "replace", p + (name,), draw(st.one_of(numbers, values))
    if kind == "alias":  # the same object in two places: the dump writes &id001 / *id001
        containers = [p for p in raw_paths if isinstance(_get(base, p), (list, dict))]
        if containers:
            return "alias", draw(st.sampled_from(containers)), draw(st.sampled_from(
                SCHEMA_PATHS + raw_paths))
    paths = sorted(set(SCHEMA_PATHS) | set(raw_paths), key=dotted)
    return "replace", draw(st.sampled_from(paths)), draw(values)


def _get(data, path):
    for p in path:
        data = data[p]
    return data


def apply(data, kind, path, value):
    """Applies one mutation in place; False when it does not apply (a parent is not a
    container any more, after an earlier mutation)."""
    parent = data
    for p in path[:-1]:
        if isinstance(parent, dict):
            if p not in parent or parent[p] is None:
                parent[p] = {}
            parent = parent[p]
        elif isinstance(parent, list) and isinstance(p, int) and p < len(parent):
            parent = parent[p]
        else:
            return False
        if not isinstance(parent, (dict, list)):
            return False
    key = path[-1]
    if isinstance(parent, list) and not (isinstance(key, int) and key < len(parent)):
        return False
    if isinstance(parent, dict) and isinstance(key, int):
        return False
    if kind == "resize":
        old = parent[key]
        if not isinstance(old, list):
            return False
        parent[key] = (old * 9)[:value] if old else [1.0] * value
    elif kind == "alias":
        try:
            shared = _get(data, path)
        except (KeyError, IndexError, TypeError):
            return False
        if not value or any(_within(shared, node) for node in _parents(data, value)):
            return False  # an alias inside itself: a recursive structure (a test below)
        return apply(data, "replace", value, shared)
    else:
        parent[key] = value
    return True


def _parents(data, path):
    """The containers on the way to `path` (as far as they exist)."""
    out = [data]
    for p in path[:-1]:
        try:
            data = data[p]
        except (KeyError, IndexError, TypeError):
            break
        if not isinstance(data, (dict, list)):
            break
        out.append(data)
    return out


def _within(container, node) -> bool:
    """`node` is `container` or inside it (by identity)."""
    if container is node:
        return True
    children = container.values() if isinstance(container, dict) else (
        container if isinstance(container, list) else [])
    return any(_within(c, node) for c in children if isinstance(c, (dict, list)))


def _flow(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True, width=math.inf).strip()


def _package(draw, scenario: dict) -> tuple[str, str]:
    """(YAML text, the run's name): the scenario alone at the top level, named in a file of
    scenarios, or named and built from merge keys (`<<: *base`, chained)."""
    style = draw(st.sampled_from(["single", "named", "merged"]))
    if style == "single":
        return yaml.safe_dump(scenario, width=math.inf), "mutated"
    if style == "named" or len(scenario) < 2:
        return yaml.safe_dump({"mine": scenario}, width=math.inf), "mine"
    keys = list(scenario)
    cut = draw(st.lists(st.integers(0, len(keys)), min_size=1, max_size=2))
    cuts = sorted(set(cut)) + [len(keys)]
    parts, start = [], 0
    for c in cuts:
        parts.append({k: scenario[k] for k in keys[start:c]})
        start = c
    lines, previous = [], None
    for i, part in enumerate(parts[:-1]):
        body = _flow(part)[1:-1]
        merge = f"<<: *base{previous}, " if previous is not None else ""
        lines.append(f"_base{i}: &base{i} {{{merge}{body}}}")
        previous = i
    body = _flow(parts[-1])[1:-1]
    merge = f"<<: *base{previous}" + (", " if body else "") if previous is not None else ""
    lines.append(f"mine: {{{merge}{body}}}")
    return "\n".join(lines) + "\n", "mine"


@st.composite
def mutated_files(draw):
    """(YAML text, run name, [dotted mutated paths])."""
    stem, name, base = draw(st.sampled_from(BASES))
    scenario = copy.deepcopy(base)
    scenario.setdefault("output", {}).update(figures=False, replay=False)
    paths = []
    for _ in range(draw(st.integers(1, 3))):
        kind, path, value = draw(mutation(scenario, stem))
        if apply(scenario, kind, path, copy.deepcopy(value) if kind != "alias" else value):
            paths.append(path if kind != "alias" else value)
    text, run_name = _package(draw, scenario)
    return text, run_name, [dotted(p) for p in paths if p]


# -- One scenario file through the command line.

@contextlib.contextmanager
def _stderr_lines():
    """Collects everything written to stderr, by Python (sys.stderr, logging, warnings)
    and by C++ (file descriptor 2), as a list of lines."""
    lines = []
    py = io.StringIO()
    # Log records reach pytest's handlers on the root logger, not stderr, under pytest.
    handler = logging.StreamHandler(py)
    handler.setLevel(logging.WARNING)
    with tempfile.TemporaryFile() as fd_file:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(fd_file.fileno(), 2)
        logging.getLogger().addHandler(handler)
        try:
            with contextlib.redirect_stderr(py), warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                yield lines
        finally:
            logging.getLogger().removeHandler(handler)
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            fd_file.seek(0)
            text = py.getvalue() + fd_file.read().decode(errors="replace")
            text += "".join(f"{x.category.__name__}: {x.message}\n" for x in w)
            lines += text.splitlines()


_FIELD_EQUALS = re.compile(r"([A-Za-z_][\w]*(?:\[\d+\])?(?:\.[\w:]+(?:\[\d+\])?)*) = ")


def names_a_field(message: str, mutated: list[str]) -> bool:
    """The message names a mutated field (or one of its parents), or a known field in the
    form `field = value` (a check across fields names the one it found wrong), or the
    line of malformed YAML."""
    for path in mutated:
        parts = re.split(r"(?=\.|\[)", path)
        for n in range(len(parts), 0, -1):
            prefix = "".join(parts[:n])
            if re.search(rf"(?<![\w.]){re.escape(prefix)}(?![\w])", message):
                return True
    top = set(Scenario.__dataclass_fields__)
    for m in _FIELD_EQUALS.finditer(message):
        if m.group(1).split(".")[0].split("[")[0] in top:
            return True
    return "malformed YAML" in message and "line" in message


def outcome(text: str, run_name: str, mutated: list[str], folder: pathlib.Path) -> str:
    """'refused', 'ran' or 'diverged' when the contract holds, else a description of how
    it broke (the failure kind first)."""
    config = folder / "mutated.yaml"
    config.write_text(text)
    out = folder / "results"
    try:
        load_runs(config)
        valid = True
    except ScenarioError:
        valid = False
    except Exception as e:  # noqa: BLE001 - the point of the test
        return f"load_runs raised {type(e).__name__}: {str(e)[:200]}"
    argv = ["--config", str(config), "--out", str(out)] + (
        SHORT_RUN if valid else ["--no-replay", "--no-progress"])
    status = None
    try:
        with _stderr_lines() as lines:
            status = run_experiment.main(argv)
    except BaseException as e:  # noqa: BLE001
        return f"traceback {type(e).__name__}: {str(e)[:200]}"
    if status == 2:
        if valid:
            return "exit 2 after validation passed: " + " | ".join(lines)[:300]
        if len(lines) != 1:
            return f"exit 2 with {len(lines)} lines on stderr: " + " | ".join(lines)[:300]
        if not lines[0].startswith("error: "):
            return f"exit 2 without 'error: ': {lines[0][:300]}"
        if not names_a_field(lines[0], mutated):
            return f"exit 2 naming no field ({mutated}): {lines[0][:300]}"
        if out.exists():
            return "exit 2 but the output folder exists"
        return "refused"
    if status in (0, 1):
        if not valid:
            return f"exit {status} after validation refused the scenario"
        summary = out / run_name / "summary.json"
        if not summary.is_file():
            return f"exit {status} without {summary.relative_to(folder)}"
        leftovers = [p.name for p in out.iterdir() if p.name.startswith(".")]
        if leftovers:
            return f"exit {status} left partial folders {leftovers}"
        diverged = json.loads(summary.read_text())["diverged"]
        if diverged != (status == 1):
            return f"exit {status} with diverged = {diverged}"
        return "diverged" if status == 1 else "ran"
    return f"exit status {status!r}"


@settings(max_examples=100, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(mutated_files())
def test_every_mutated_scenario_is_refused_cleanly_or_runs(case):
    text, run_name, mutated = case
    with tempfile.TemporaryDirectory() as d:
        result = outcome(text, run_name, mutated, pathlib.Path(d))
    event(result if result in ("refused", "ran", "diverged") else "broken")
    assert result in ("refused", "ran", "diverged"), f"{result}\n--- mutated {mutated}:\n{text}"


# -- The failure kinds the fuzzer found, as regression tests.

def _cli(tmp_path, capsys, text, extra=()):
    config = tmp_path / "case.yaml"
    config.write_text(textwrap.dedent(text))
    out = tmp_path / "results"
    status = run_experiment.main(["--config", str(config), "--out", str(out), "--no-replay",
                                  "--no-progress", *extra])
    return status, capsys.readouterr().err, out


def _assert_refused(status, err, out, *words):
    """Exit 2, one line on stderr (no traceback) holding every one of `words`, nothing
    written."""
    assert status == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    assert not out.exists()


@pytest.mark.parametrize("text, field", [
    ("external_wrench: 5\n", "external_wrench"),
    ("external_wrench: [1, 0, 0, 0, 0, 0]\n", "external_wrench"),
    ("object_reference_step: oops\n", "object_reference_step"),
    ("robot: 3\n", "robot"),
    ("environment: [table]\n", "environment"),
    ("internal_wrench: true\n", "internal_wrench"),
    ("sensor_noise: 0.1\n", "sensor_noise"),
    ("bushing: [1, 2, 3]\n", "bushing"),
    ("output: false\n", "output"),
    ("initial_state: 0\n", "initial_state"),
    ("gains: 3\n", "gains"),
    ("plant: 0.001\n", "plant"),
    ("environment: {bodies: [5]}\n", "environment.bodies[0]"),
    ("robot: {object: box}\n", "robot.object"),
    ("robot: {models: [humanoid_two_arm.sdf]}\n", "robot.models[0]"),
], ids=lambda v: v if not v.endswith("\n") else None)
def test_wrong_kind_where_a_mapping_belongs_is_refused(tmp_path, capsys, text, field):
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, f"field {field} = ", "a mapping")
    assert err.startswith("error: "), err


@pytest.mark.parametrize("text, field", [
    ("joint_targets_deg: 5\n", "joint_targets_deg"),
    ("joint_targets_deg: [30, -10]\n", "joint_targets_deg"),
    ("gains: {K_j: [1, 2]}\n", "gains.K_j"),
    ("gains: {K_j: null}\n", "gains.K_j"),
    ("gains: {B_j: q1}\n", "gains.B_j"),
    ("initial_state: {joint_positions_deg: null}\n", "initial_state.joint_positions_deg"),
    ("initial_state: {joint_positions_deg: 90}\n", "initial_state.joint_positions_deg"),
    ("torque_limits_N_m: fifty\n", "torque_limits_N_m"),
    ("robot: {locked_joints: 3}\n", "robot.locked_joints"),
    ("robot: {locked_joints: [0.04]}\n", "robot.locked_joints"),
], ids=lambda v: v if not v.endswith("\n") else None)
def test_wrong_kind_where_a_joint_map_belongs_is_refused(tmp_path, capsys, text, field):
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, f"field {field} = ", "joint names")
    assert err.startswith("error: "), err


@pytest.mark.parametrize("text, words", [
    ("object_mass_kg: 1.0e300\n", ["object_mass_kg = 1e+300", "> 0 and <= 10000 kg"]),
    ("controller_object_mass_kg: 1.0e300\n",
     ["controller_object_mass_kg = 1e+300", "> 0 and <= 10000 kg"]),
    ("bushing: {force_stiffness_N_per_m: [1.0e300, 1.0e4, 1.0e4]}\n",
     ["bushing.force_stiffness_N_per_m", "> 0 and <= 1e+09 N/m"]),
    ("duration_s: 1.0e300\n", ["duration_s = 1e+300", "> 0 and <= 3600 s"]),
    # a step of 1e-300 s never ends; the ratio of the two periods overflowed before
    ("plant: {time_step: 5.0e-324}\ncontroller_rate_hz: 1.0e-300\n",
     ["plant.time_step = 5e-324", ">= 1e-06 and <= 0.1 s"]),
    ("controller_rate_hz: 1.0e-300\n", ["controller_rate_hz = 1e-300", ">= 1 and <= 1e+06 Hz"]),
    ("output: {log_period_s: 1.0e-300}\n", ["output.log_period_s = 1e-300", ">= 0.0005 s"]),
    ("plant: {stiction_tolerance: -1.0}\n", ["plant.stiction_tolerance = -1.0", "> 0"]),
    ("environment: {bodies: [{size_m: [1.0e300, 1, 1]}]}\n",
     ["environment.bodies[0].size_m", ">= 0.001 and <= 100 m"]),
], ids=["object_mass", "controller_mass", "bushing_stiffness", "duration", "time_step",
        "controller_rate", "log_period", "stiction_tolerance", "body_size"])
def test_absurd_magnitude_is_refused_with_its_bound(tmp_path, capsys, text, words):
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, *words)


def test_a_non_finite_signal_in_the_warm_up_tick_is_a_divergence(tmp_path, capsys,
                                                                monkeypatch):
    """The warm-up tick (one controller evaluation at the initial state, before the
    simulation starts) is inside the run's error handling: a NaN there is reported as a
    divergence at t = 0, with the run folder written, not a traceback."""
    from diagrams.experiment.build import Experiment
    from systems.faults import NonFiniteSignal

    def nan_warm_up(self, root_context):
        raise NonFiniteSignal("hand_wrench_measured", 0.0, [math.nan])

    monkeypatch.setattr(Experiment, "_warm_up", nan_warm_up)
    status, err, out = _cli(tmp_path, capsys, "output: {figures: false}\n", SHORT_RUN)
    assert status == 1, err
    assert "Traceback" not in err and "diverged" in err and "NonFiniteSignal" in err, err
    summary = json.loads((out / "case" / "summary.json").read_text())
    assert summary["diverged"] is True and "hand_wrench_measured" in summary["diverged_reason"]


@pytest.mark.parametrize("text, field", [
    ("robot: {driven_joints: q1}\n", "robot.driven_joints"),  # Drake split it: ['q', '1']
    ("interaction_force_target_N: 20\n", "interaction_force_target_N"),
    ("gains: {F_star: null}\n", "gains.F_star"),
    ("gains: {M_o: [1, 0, 0, 0, 0, 0]}\n", "gains.M_o[0]"),
    ("selection_matrix: 5\ntask: custom\n", "selection_matrix"),
    ("environment: {bodies: {name: table}}\n", "environment.bodies"),
], ids=lambda v: v if not v.endswith("\n") else None)
def test_wrong_kind_where_a_list_belongs_is_refused(tmp_path, capsys, text, field):
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, f"field {field} = ", "a list of")


@pytest.mark.parametrize("text, field", [
    ("gains: &g {K_j: *g}\n", "gains.K_j.K_j"),
    ("a: &a [*a]\njoint_targets_deg: *a\n", "joint_targets_deg"),
    ("bushing: {force_stiffness_N_per_m: &k [1.0e4, *k, 1.0e4]}\n",
     "bushing.force_stiffness_N_per_m[1]"),
], ids=["mapping_in_itself", "list_in_itself", "list_element"])
def test_recursive_aliases_are_refused(tmp_path, capsys, text, field):
    """An alias inside its own anchor is a structure that contains itself."""
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, f"field {field} = ")


@pytest.mark.parametrize("text, field", [
    ("joint_target_time_s: 1.0e-300\n", "joint_target_time_s"),
    ("joint_target_time_s: 1.0e300\n", "joint_target_time_s"),
    ("object_reference_step: {time_s: 1.0e-300}\n", "object_reference_step.time_s"),
    ("object_reference_step: {ramp_duration_s: 1.0e-300}\n",
     "object_reference_step.ramp_duration_s"),
], ids=["tiny_joint_step", "huge_joint_step", "tiny_reference_step", "tiny_ramp"])
def test_step_times_drake_cannot_make_knots_of_are_refused(tmp_path, capsys, text, field):
    """Drake's trajectories refuse knots closer than 2.2e-16 s (a step at 1e-300 s beside
    the knot at 0; t and t + 1 s at 1e300 s): found by the fuzzer as a traceback while
    the diagram was built."""
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, f"{field} = ", "<= 3600 s")


def test_a_grasp_of_one_contact_is_refused(tmp_path, capsys):
    text = """\
        robot:
          models: [{file: humanoid_two_arm.sdf}]
          contacts: [{frame: right_contact, type: hand, object_frame: contact_1}]
        """
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, "robot.contacts = ", "at least 2 contacts")


@pytest.mark.skipif(not _panda_available(), reason="needs the robots extra")
def test_parser_warnings_are_dropped_when_the_scenario_is_refused(tmp_path, capsys, caplog,
                                                                 monkeypatch):
    """Drake's parser warns about the Panda URDF (held and reported once per file): with a
    refused scenario the error is the only line; with an accepted one the warning is shown."""
    from diagrams.world import robot

    raw = yaml_load_file(str(SCENARIOS_DIR / "panda.yaml"), private=True)["panda_push"]
    bad = copy.deepcopy(raw)
    bad["gains"]["k_P"] = -1.0
    monkeypatch.setattr(robot, "_REPORTED", set())
    status, err, out = _cli(tmp_path, capsys, yaml.safe_dump(bad))
    assert status == 2 and err.count("\n") == 1 and "gains.k_P" in err, err
    assert not [r for r in caplog.records if r.name == "drake"], caplog.records
    assert not out.exists()
    from diagrams.apps.cli import _held_messages

    monkeypatch.setattr(robot, "_REPORTED", set())
    config = tmp_path / "good.yaml"
    config.write_text(yaml.safe_dump(raw))
    with _held_messages():
        load_runs(config)
    assert [r for r in caplog.records if r.name == "drake" and "parser" in r.getMessage()]


@pytest.mark.parametrize("text, words", [
    ("- a\n- b\n", ["its top level = ['a', 'b']", "expected a mapping"]),
    ("hello\n", ["its top level = 'hello'", "expected a mapping"]),
    ("", ["holds no scenario"]),
    ("{1: {duration_s: 1.0}}\n", ["top-level key 1", "a string"]),
    ("mine: {duration_s: 1.0}\nyours: [1, 2]\n", ["yours"]),
], ids=["list", "string", "empty", "number_key", "named_and_a_list"])
def test_a_file_that_is_not_a_mapping_of_scenarios_is_refused(tmp_path, capsys, text, words):
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, *words)


def test_two_contacts_at_one_point_of_the_object_are_refused(tmp_path, capsys):
    """Found by the fuzzer (a contact listed twice): the squeeze direction between them is
    undefined, and the run stopped with a ClosedChainError traceback while building."""
    text = """\
        robot:
          models: [{file: humanoid_two_arm.sdf}]
          contacts: [{frame: right_contact, type: hand, object_frame: contact_1},
                     {frame: left_contact, type: hand, object_frame: contact_2},
                     {frame: right_contact, type: hand, object_frame: contact_1}]
        interaction_force_target_N: [20.0, 20.0, 20.0]
        """
    status, err, out = _cli(tmp_path, capsys, text)
    _assert_refused(status, err, out, "robot.contacts = ", "contacts 1 and 3",
                    "distinct contact points", "2 mm")
