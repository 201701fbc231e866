"""The scenario schema is declared once (systems/declared.py; the reference: diagrams/scenario/reference.py): every field has its
meaning, unit and bound beside it; the validation checks those bounds, naming the field's
full path, the value and what is allowed; the committed field reference
(docs/reference/scenario-fields.md) is the generator's output."""

import copy
import dataclasses
import subprocess
import sys

import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from diagrams.scenario import reference as schema_fields
from systems import declared
from diagrams.world.environment import EnvironmentBody, EnvironmentConfigError, check_environment
from diagrams.world.robot import RobotDescriptionError
from diagrams.scenario.fields import Scenario, load_scenario_text
from systems.declared import (
    Choices,
    DrakeConfig,
    Flag,
    Free,
    JointMap,
    Nested,
    OrNull,
    Range,
    Rows,
    ScenarioError,
    Shape,
    SymMatrix,
    spec,
)
from diagrams.scenario.reference import (
    REFERENCE_PATH,
    field_reference_markdown,
    missing_declarations,
    schema_tables,
)
from diagrams.world.validation import validate
from systems.sensor_faults import SensorFault, check_faults


def _declared_fields(schema=Scenario):
    """[(full dotted path, dataclasses.Field)] of every field below `schema`."""
    out = []
    for t, path in schema_tables(schema):
        if dataclasses.is_dataclass(t):
            out += [(f"{path}.{f.name}" if path else f.name, f) for f in dataclasses.fields(t)]
    return out


# -- Every field is declared.

def test_every_field_of_every_scenario_dataclass_has_doc_unit_and_bound():
    assert missing_declarations(Scenario) == []
    fields = _declared_fields()
    for path, f in fields:
        assert f.metadata["doc"].strip(), path
        assert f.metadata["unit"].strip(), path
        assert isinstance(f.metadata["bound"], declared.Bound), path
    # The structures the walk reaches: the scenario's 18 dataclasses (ObjectFilterNoise and
    # AdmittanceGains the last) and Drake's plant config.
    names = [t.__name__ for t, _ in schema_tables(Scenario)]
    assert names[0] == "Scenario" and len(names) == len(set(names)) == 19, names
    assert {"Gains", "ObjectReferenceStep", "ExternalWrench", "OutputOptions",
            "BushingParams", "InitialState", "RobotDescription", "ModelFile", "ContactPoint",
            "ObjectModel", "Environment", "EnvironmentBody", "SensorNoise", "SensorFault",
            "InternalWrenchGains", "MultibodyPlantConfig"} <= set(names)
    assert len(fields) >= 100


@dataclasses.dataclass
class _Inner:
    declared: float = spec(default=1.0, doc="a length", unit="m", bound=Range(0.0))
    undeclared: float = 2.0


@dataclasses.dataclass
class _Outer:
    inner: _Inner = spec(default_factory=_Inner, doc="the inner part", unit="-",
                         bound=Nested())
    no_doc: float = spec(default=0.0, doc="", unit="s", bound=Range())
    no_unit: float = spec(default=0.0, doc="a time", unit="", bound=Range())
    structure_as_leaf: _Inner = spec(default_factory=_Inner, doc="x", unit="-",
                                     bound=Free())


def test_the_declaration_check_fails_on_a_field_without_doc_unit_or_bound():
    """The check above is not vacuous: a tiny dataclass with gaps is caught, each gap
    named by its full path."""
    missing = missing_declarations(_Outer)
    assert missing == ["no_doc: doc", "no_unit: unit",
                       "structure_as_leaf: Nested or DrakeConfig as the bound of a structure",
                       "inner.undeclared: doc, unit, bound"], missing


# -- The declarations do not change the YAML format.

def test_defaults_and_format_are_unchanged_by_the_declarations():
    sc = Scenario()
    assert sc.duration_s == 10.0 and sc.gains.K_j == {"q1": 600.0, "q9": 600.0}
    assert sc.plant.time_step == 5e-4 and sc.robot is None and sc.sensor_faults == []
    text = yaml_dump_typed(sc)
    again = yaml_load_typed(schema=Scenario, data=text, retain_map_defaults=False)
    # (Drake's config structs have no ==: compare the dumps.)
    assert yaml_dump_typed(again) == text and again.gains == sc.gains
    assert list(Scenario.__dataclass_fields__)[:4] == ["description", "grasp", "robot", "task"]


def test_every_shipped_scenario_passes_validation():
    from diagrams.world.validation import load_runs

    runs = load_runs(None, ["all"])
    assert len(runs) >= 20
    for name, sc in runs:
        assert declared.first_violation(sc) is None, name


# -- The generated reference.

def test_the_committed_field_reference_is_the_generators_output():
    assert REFERENCE_PATH.read_text() == field_reference_markdown(), (
        "docs/reference/scenario-fields.md is out of date: run "
        "python -m diagrams.scenario.reference --write")


def test_the_reference_lists_every_field_with_its_unit_and_bound():
    text = field_reference_markdown()
    assert text.index("## Scenario") < text.index("## RobotDescription") < text.index(
        "## Gains")
    for path, f in _declared_fields():
        row = next((line for line in text.splitlines() if line.startswith(f"| `{path}` |")),
                   None)
        assert row is not None, path
        assert f" {f.metadata['unit']} " in row, (path, row)
    assert "| `plant.time_step` | float | s | `0.0005` |" in text
    assert "drake.mit.edu" in text and "`use_sampled_output_ports`" in text


def test_the_script_entry_checks_the_reference():
    proc = subprocess.run([sys.executable, "-m", "diagrams.scenario.reference", "--check"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


# -- Each bound kind refuses a bad value, naming the path, the value and the bound.

def _scenario(**changes):
    sc = Scenario()
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        obj = sc
        for p in parents:
            obj = getattr(obj, p)
        setattr(obj, last, value)
    return sc


def _with_body(**body):
    sc = Scenario(task="full_pose")
    sc.environment.bodies = [EnvironmentBody(**body)]
    return sc


def _with_faults(*faults):
    sc = Scenario()
    sc.sensor_faults = list(faults)
    return sc


CASES = [
    # (id, scenario, path, value, words of the bound)
    ("range_duration", _scenario(duration_s=-1.0), "duration_s", -1.0,
     "a finite number > 0 and <= 3600 s"),
    ("choices_controller_stack", _scenario(controller_stack="turbo"), "controller_stack",
     "turbo", "'modular' or 'fused'"),
    ("shape_F_star", _scenario(**{"gains.F_star": [0.0] * 5}), "gains.F_star", [0.0] * 5,
     "shape (6,)"),
    ("range_force_std", _scenario(**{"sensor_noise.force_std_N": -1.0}),
     "sensor_noise.force_std_N", -1.0, "a finite number >= 0 N"),
    ("nested_list_friction", _with_body(friction=-0.1), "environment.bodies[0].friction",
     -0.1, "a finite number >= 0"),
    ("sym_matrix_K_o", _scenario(**{"gains.K_o": [[-1.0 if i == j == 0 else float(i == j)
                                                   for j in range(6)] for i in range(6)]}),
     "gains.K_o", None, "positive semi-definite"),
    ("joint_map_K_j", _scenario(**{"gains.K_j": {"q1": -5.0}}), "gains.K_j.q1", -5.0,
     "a finite number >= 0 and <= 1e+07 N m/rad"),
    ("or_null_mass", _scenario(object_mass_kg=0.0), "object_mass_kg", 0.0,
     "null, or a finite number > 0 and <= 10000 kg"),
    ("rows_selection", _scenario(task="custom", selection_matrix=[[1.0, 0.0]]),
     "selection_matrix", [[1.0, 0.0]], "a p x 6 matrix"),
    ("flag_replay", _scenario(**{"output.replay": "yes"}), "output.replay", "yes",
     "true or false"),
    ("free_description", _scenario(description=5), "description", 5, "a text"),
    ("drake_config_stiction", _scenario(**{"plant.stiction_tolerance": -1.0}),
     "plant.stiction_tolerance", -1.0, "a finite number > 0 and <= 1 m/s"),
    ("moment_joint_target_time", _scenario(joint_target_time_s=1e-300),
     "joint_target_time_s", 1e-300, "0, or a finite number >= 1e-06 and <= 3600 s"),
    ("nested_optional_push", _scenario(external_wrench=None), None, None, None),
    ("sensor_fault_value", _with_faults(SensorFault(), SensorFault(kind="spike",
                                                                    value=[1.0, 2.0])),
     "sensor_faults[1].value", [1.0, 2.0], "6 finite numbers"),
    ("sensor_fault_kind", _with_faults(SensorFault(kind="glitch")), "sensor_faults[0].kind",
     "glitch", "one of ['dropout', 'nan', 'spike', 'bias']"),
]


@pytest.mark.parametrize("sc, path, value, bound", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_each_bound_kind_refuses_a_bad_value_naming_path_value_and_bound(sc, path, value,
                                                                          bound):
    if path is None:  # a null optional structure is allowed
        validate(sc, "mine")
        return
    with pytest.raises(ScenarioError) as e:
        validate(copy.deepcopy(sc), "mine")
    message = str(e.value)
    assert message.startswith(f"scenario 'mine': {path} = "), message
    if value is not None:
        assert f"{path} = {value!r}: expected " in message, message
    assert bound in message, message
    assert e.value.path == path


@pytest.mark.parametrize("bound, good, bad, text", [
    (Range(0.0, 1.0, lo_open=True), 0.5, 0.0, "a finite number > 0 and <= 1 s"),
    (Range(0.0, finite=False), float("inf"), float("nan"), "a number >= 0 s"),
    (Range(1, integer=True), 3, 1.5, "a whole number >= 1"),
    (Range(1e-6, 10.0, or_zero=True), 0.0, 1e-9, "0, or a finite number >= 1e-06 and <= 10 s"),
    (Choices(("a", "b", "c")), "b", "d", "one of ['a', 'b', 'c']"),
    (Shape(3, Range(0.0)), [0.0, 1.0, 2.0], [0.0, -1.0, 2.0],
     "shape (3,), each a finite number >= 0 s"),
    (Rows(2), [[1.0, 2.0]], [[1.0]], "a p x 2 matrix"),
    (SymMatrix(2, definite=True, hi=10.0), [[1.0, 0.0], [0.0, 2.0]], [[1.0, 2.0], [0.0, 1.0]],
     "a symmetric 2 x 2 matrix"),
    (JointMap(Range(0.0)), {"q1": 1.0}, {"q1": -1.0}, "a finite number >= 0 s"),
    (OrNull(Range(0.0)), None, -1.0, "null, or a finite number >= 0 s"),
    (Free(), "text", 3, "a text"),
    (Flag(), False, 0, "true or false"),
])
def test_each_bound_checks_and_prints(bound, good, bad, text):
    assert bound.check(good, "s") is None
    message = bound.check(bad, "s")
    assert message is not None and text in message, message
    assert bound.describe("s")


# -- One error class.

def test_every_refusal_is_a_scenario_error():
    assert issubclass(RobotDescriptionError, ScenarioError)
    assert issubclass(EnvironmentConfigError, ScenarioError)
    assert issubclass(ScenarioError, ValueError)
    from diagrams.world import environment
    from diagrams.world import validation

    assert validation.ScenarioError is ScenarioError
    assert "EnvironmentError" not in vars(environment)  # the builtin is not shadowed
    with pytest.raises(ScenarioError, match=r"sensor_faults\[0\]\.sensor = 3: expected a "
                                            r"contact number 1\.\.2"):
        check_faults([SensorFault(sensor=3)], ("hand", "hand"))
    env = _with_body(friction=-0.1).environment
    with pytest.raises(EnvironmentConfigError) as e:
        check_environment(env)
    assert e.value.path == "environment.bodies[0].friction" and e.value.value == -0.1
    assert e.value.field == "bodies[0].friction"
    e = RobotDescriptionError("models[0].file", "x.sdf", "a file that exists")
    assert isinstance(e, ScenarioError) and e.path == "robot.models[0].file"


def test_a_refusal_from_yaml_names_the_full_path():
    sc = load_scenario_text("environment: {bodies: [{name: a}, {name: b, "
                            "position_m: [0, 2, 0], dissipation_s_per_m: -1.0}]}\n"
                            "task: full_pose\n")
    with pytest.raises(ScenarioError, match=r"^scenario 'yaml': environment\.bodies\[1\]\."
                                            r"dissipation_s_per_m = -1\.0: expected a finite "
                                            r"number >= 0 and <= 10000 s/m$"):
        validate(sc, "yaml")


def test_a_drake_config_bound_lists_the_checked_fields():
    bound = dataclasses.fields(Scenario)[[f.name for f in dataclasses.fields(Scenario)]
                                         .index("plant")].metadata["bound"]
    assert isinstance(bound, DrakeConfig)
    assert set(bound.checked) == {"time_step", "penetration_allowance", "stiction_tolerance",
                                  "sap_near_rigid_threshold", "contact_model",
                                  "discrete_contact_approximation",
                                  "contact_surface_representation"}


def test_the_string_options_are_the_fields_choices():
    """diagrams/scenario/options.py lists each string option's values once; the field's Choices
    bound is that tuple."""
    from diagrams.scenario.options import STRING_OPTIONS

    fields = {f.name: f for f in dataclasses.fields(Scenario)}
    for name, values in STRING_OPTIONS.items():
        bound = fields[name].metadata["bound"]
        assert isinstance(bound, Choices) and tuple(bound.values) == tuple(values), name
