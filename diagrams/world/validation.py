"""Loading and checking scenarios before anything runs.

Every check raises ScenarioError with one message naming the scenario, the field's full
path, the bad value and what is allowed. `run_experiment.py` prints it and exits with
status 2.

Two kinds of checks. Each field's own bound is declared beside the field
(systems/declared.py `spec`) and checked by one walk of the loaded scenario
(`systems.declared.violations`): ranges, shapes, definiteness, the string options. What
needs the built robot or several fields at once is checked here: the robot description
builds, joint names exist, the grasp geometry, the initial grasp gap, the selection matrix
for the task, the count of force targets, the controller period against plant.time_step,
the log period, the filter cutoff against the Nyquist rate, the sensor faults against the
contacts, and the table of what needs what (diagrams/scenario/options.py REQUIREMENTS).
"""

import dataclasses
import difflib
import pathlib
import typing

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load_file, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant

from diagrams.world.environment import EnvironmentConfigError, check_environment
from systems.sensor_faults import check_faults
from diagrams.scenario.options import REQUIREMENTS
from diagrams.world.plant import (
    controller_joint_names,
    joint_positions,
    make_controller_plant,
    object_pose,
)
from diagrams.world.robot import (
    SHIPPED,
    RobotDescription,
    RobotDescriptionError,
    add_robot_models,
    driven_joints,
)
from diagrams.scenario.fields import (
    Scenario,
    load_scenario,
    robot_of,
    scenario_names,
    shipped_scenario_files,
)
from systems.declared import Range, ScenarioError, first_violation
from systems.closed_chain import (
    FINGER,
    ClosedChainError,
    check_not_collinear,
    contact_types_of,
    contact_pairs,
    num_constraints,
    task_selection,
)


_JOINT_NAMES = {}

# How far a hand's contact frame may be from the object's contact frame in the initial
# state: the bushings start nearly unstretched (a gap of 1 mm is 10 N at the default
# stiffness).
CONTACT_GAP_M, CONTACT_GAP_DEG = 1e-3, 1.0

# The bounds on the physical magnitudes (MASS_MAX_KG, DURATION_MAX_S, ...) and the reasons
# for them live in systems/declared.py, beside the declarations that use them.


def joint_names_of(robot) -> list[str]:
    """The robot's driven joint names (controller order) of a RobotDescription or a shipped
    grasp name (cached); RobotDescriptionError for a description that does not build."""
    description = robot if isinstance(robot, RobotDescription) else SHIPPED.get(robot)
    if description is None:
        raise ValueError(f"unknown grasp {robot!r}; expected one of {sorted(SHIPPED)}")
    key = repr(description)
    if key not in _JOINT_NAMES:
        plant = make_controller_plant(description)
        _JOINT_NAMES[key] = controller_joint_names(plant, description)
    return _JOINT_NAMES[key]


def _bare_world(description: RobotDescription):
    """(plant, BuiltRobot, context): the robot and the object in a plant without geometry
    or bushings, for the checks of the initial grasp."""
    plant = MultibodyPlant(0.0)
    built = add_robot_models(plant, description, with_object=True)
    plant.Finalize()
    return plant, built, plant.CreateDefaultContext()


def initial_contact_gaps(description: RobotDescription, initial,
                         world=None) -> list[tuple[float, float]]:
    """[(distance m, angle deg)] between each robot contact frame and its object contact
    frame at the initial state (joint angles and object pose, before the weight preload).
    `world`: the description's _bare_world, if already built (its context is set here)."""
    plant, built, context = world or _bare_world(description)
    named = driven_joints(plant, built)
    names, joints = [n for n, _ in named], [j for _, j in named]
    q = plant.GetPositions(context)
    for joint, value in zip(joints, joint_positions(names, joints, initial.joint_positions_deg)):
        q[joint.position_start()] = value
    plant.SetPositions(context, q)
    plant.SetFreeBodyPose(context, built.object_body, object_pose(initial))
    gaps = []
    for A, C in zip(built.contact_frames, built.object_contact_frames):
        X_AC = C.CalcPose(context, A)
        angle = np.degrees(X_AC.rotation().ToAngleAxis().angle())
        gaps.append((float(np.linalg.norm(X_AC.translation())), float(angle)))
    return gaps


class _Checker:
    """The checks across fields, raising ScenarioError for scenario `name`."""

    def __init__(self, name):
        self.name = name

    def fail(self, field, value, expected):
        raise ScenarioError.of_field(field, value, expected, scenario=self.name)

    def bounds(self, obj, path="", skip=(), first=()):
        """Every declared bound of the fields of `obj` (at `path`; the top-level fields
        `skip` left out, those in `first` first): the first violation fails."""
        found = first_violation(obj, path, skip, first)
        if found is not None:
            self.fail(*found)

    def number(self, field, value, bound: Range, unit=""):
        """`value` within a bound that depends on other fields."""
        message = bound.check(value, unit)
        if message is not None:
            self.fail(field, value, message)

    def joint_names(self, field, mapping, names):
        """Every key of the joint map `mapping` is one of the robot's joint `names`."""
        for joint, v in mapping.items():
            if joint not in names:
                self.fail(f"{field}.{joint}", v, f"a joint name, one of {names}")


def _object_contact_points(world) -> np.ndarray:
    """The object's contact frames' origins in the object frame (a _bare_world)."""
    plant, built, context = world
    return np.array([f.CalcPose(context, built.object_body.body_frame()).translation()
                     for f in built.object_contact_frames])


def check_grasp_geometry(description: RobotDescription, world=None):
    """Finger contacts must span a plane (three or more point contacts on a line cannot
    hold the object's rotation about that line, and eq. 12-13 needs r1 x r2 != 0).
    `world`: the description's _bare_world, if already built."""
    types = description.contact_types
    if types.count(FINGER) < 3:
        return
    p_OC = _object_contact_points(world or _bare_world(description))
    fingers = p_OC[[i for i, t in enumerate(types) if t == FINGER]]
    try:
        check_not_collinear(fingers, f"grasp {description.name or 'robot'!r} "
                                     f"({description.object.file})")
    except ClosedChainError as e:
        raise ScenarioError(str(e)) from None


def _check_robot(c: _Checker, sc: Scenario):
    """The robot description builds (files, joints, frames, contacts); returns the driven
    joint names and the description's _bare_world. Building it checks the description
    first (diagrams/world/robot.py names the field); then its fields' declared bounds."""
    description = robot_of(sc)
    try:
        names = joint_names_of(description)
        world = _bare_world(description)  # the object side: its file, body, contact frames
        check_grasp_geometry(description, world)
    except RobotDescriptionError as e:
        c.fail(e.path, e.value, e.allowed)
    if sc.robot is not None:
        c.bounds(sc.robot, "robot")
    try:
        contact_types_of(description.contact_types)  # two contacts or more, known types
    except ClosedChainError as e:
        c.fail("robot.contacts", description.contacts, f"two contacts or more ({e})")
    # Two contacts at one point of the object have no squeeze direction between them
    # (eq. 15's u_ij): the controller stops on its first tick. The hands start within
    # CONTACT_GAP_M of the object's frames, so the frames must be twice that apart.
    p_OC = _object_contact_points(world)
    for i, j in contact_pairs(len(p_OC)):
        d = float(np.linalg.norm(p_OC[j] - p_OC[i]))
        if d < 2 * CONTACT_GAP_M:
            frames = [description.contacts[k].object_frame for k in (i, j)]
            c.fail("robot.contacts", f"contacts {i + 1} and {j + 1} (object frames {frames}) "
                   f"{1e3 * d:.3g} mm apart", f"distinct contact points on the object, at "
                   f"least {2e3 * CONTACT_GAP_M:g} mm apart")
    return names, world


def _check_initial_grasp(c: _Checker, sc: Scenario, world):
    """The hands reach the object's contact frames in the initial state."""
    gaps = initial_contact_gaps(robot_of(sc), sc.initial_state, world)
    for i, (d, angle) in enumerate(gaps):
        if d > CONTACT_GAP_M or angle > CONTACT_GAP_DEG:
            c.fail("initial_state", f"contact {i + 1}: {1e3 * d:.1f} mm, {angle:.1f} deg "
                   "from the object's contact frame",
                   f"hands on the object's contact frames (within {1e3 * CONTACT_GAP_M:g} mm "
                   f"and {CONTACT_GAP_DEG:g} deg): change initial_state.joint_positions_deg "
                   "or the object pose")


def _tree_kinematics_models(sc: Scenario, world) -> str:
    """'' when the compiled tree kinematics models the controller's plant, else why not."""
    from systems.closed_chain import hand_flags
    from systems.multibody import UnsupportedPlant
    from systems.multibody.tree_kinematics import CompiledTreeKinematics

    description = robot_of(sc)
    plant = make_controller_plant(description)
    _, built, _ = world
    try:
        frames = [plant.GetFrameByName(f.name()) for f in built.contact_frames]
        CompiledTreeKinematics.from_plant(plant, frames, hand_flags(description.contact_types))
    except UnsupportedPlant as e:
        return str(e)
    return ""


def _bushing_law_models(sc: Scenario, world) -> str:
    """'' when the compiled bushing law models the simulated world, else why not."""
    from pydrake.systems.framework import DiagramBuilder

    from diagrams.world.plant import add_plant
    from systems.closed_chain import hand_flags
    from systems.multibody import UnsupportedPlant
    from systems.multibody.bushing_law import CompiledBushingLaw

    description = robot_of(sc)
    built_world = add_plant(DiagramBuilder(), description, sc.bushing, sc.plant,
                            sc.environment)
    try:
        CompiledBushingLaw.from_world(built_world.plant, built_world.bushings,
                                      make_controller_plant(description),
                                      hand_flags(description.contact_types))
    except UnsupportedPlant as e:
        return str(e)
    return ""


def _torque_limit_set(sc: Scenario, world) -> str:
    if sc.torque_limit_N_m is None and not sc.torque_limits_N_m:
        return "no torque limit is set"
    return ""


# The checks of diagrams/scenario/options.py's REQUIREMENTS, by name: each returns '' when the
# requirement holds, else the reason.
REQUIREMENT_CHECKS = {"tree_kinematics": _tree_kinematics_models,
                      "bushing_law": _bushing_law_models,
                      "torque_limit_set": _torque_limit_set}


def _field_value(sc: Scenario, dotted: str):
    value = sc
    for part in dotted.split("."):
        value = getattr(value, part)
    return value


# (check, the fields it reads) -> its reason: the model checks build plants, and the same
# robot is checked for many scenarios.
_REQUIREMENT_CACHE: dict = {}
_REQUIREMENT_INPUTS = {"tree_kinematics": ("robot", "grasp"),
                       "bushing_law": ("robot", "grasp", "bushing", "plant", "environment"),
                       "torque_limit_set": ("torque_limit_N_m", "torque_limits_N_m")}


def _check_requirements(c: _Checker, sc: Scenario, world):
    """Every row of the table of what needs what (diagrams/scenario/options.py REQUIREMENTS)."""
    for req in REQUIREMENTS:
        value = _field_value(sc, req.field)
        if value != req.value:
            continue
        key = (req.check, repr([getattr(sc, f) for f in _REQUIREMENT_INPUTS[req.check]]))
        if key not in _REQUIREMENT_CACHE:
            _REQUIREMENT_CACHE[key] = REQUIREMENT_CHECKS[req.check](sc, world)
        reason = _REQUIREMENT_CACHE[key]
        if reason:
            c.fail(req.field, value, f"{req.needs}: {reason}")


def _check_task(c: _Checker, sc: Scenario):
    """The selection matrix goes with task 'custom' (and has full row rank)."""
    if sc.task == "custom":
        if not sc.selection_matrix:
            c.fail("selection_matrix", sc.selection_matrix, "a p x 6 matrix for task 'custom'")
        try:
            task_selection("custom", sc.selection_matrix)
        except ClosedChainError as e:
            c.fail("selection_matrix", sc.selection_matrix, str(e))
    elif sc.selection_matrix:
        c.fail("selection_matrix", sc.selection_matrix, "empty unless task is 'custom'")


def _check_gains(c: _Checker, sc: Scenario, names):
    """The joint gains name the robot's joints; M_j_diagonal goes with M_j 'diagonal'."""
    g = sc.gains
    if g.M_j == "diagonal":
        c.joint_names("gains.M_j_diagonal", g.M_j_diagonal, names)
        missing = [n for n in names if n not in g.M_j_diagonal]
        if missing:
            c.fail("gains.M_j_diagonal", g.M_j_diagonal, f"a positive value for every joint "
                                                         f"(missing {missing})")
    elif g.M_j_diagonal:
        c.fail("gains.M_j_diagonal", g.M_j_diagonal, "empty unless gains.M_j is 'diagonal'")
    c.joint_names("gains.B_j", g.B_j, names)
    c.joint_names("gains.K_j", g.K_j, names)


def _check_targets(c: _Checker, sc: Scenario, names):
    """Joint targets and the initial joint angles name the robot's joints; one force
    target per contact pair (or one for all); one other internal-wrench target per
    internal component."""
    c.joint_names("joint_targets_deg", sc.joint_targets_deg, names)
    types = robot_of(sc).contact_types
    n_pairs = len(contact_pairs(len(types)))
    if len(sc.interaction_force_target_N) not in (1, n_pairs):
        c.fail("interaction_force_target_N", sc.interaction_force_target_N,
               f"one force per contact pair ({n_pairs}) or a single force for all")
    iw = sc.internal_wrench
    n_other = max(num_constraints(types) - 6 - n_pairs, 0)
    if iw.other_target and len(iw.other_target) != n_other:
        c.fail("internal_wrench.other_target", iw.other_target,
               f"shape ({n_other},) (got shape ({len(iw.other_target)},)): one target per "
               f"other internal component, or [] for zero")
    c.joint_names("initial_state.joint_positions_deg", sc.initial_state.joint_positions_deg,
                  names)


def _check_sensor_faults(c: _Checker, sc: Scenario):
    """Each fault names one of the robot's contacts, with a value of its kind's length."""
    if not sc.sensor_faults:
        return
    try:
        check_faults(sc.sensor_faults, robot_of(sc).contact_types)
    except ScenarioError as e:  # it names the field, the value and what is allowed
        c.fail(e.path, e.value, e.allowed)


def _check_environment(c: _Checker, sc: Scenario):
    """Its fields' bounds, body names used once, a non-zero normal (check_environment)."""
    try:
        check_environment(sc.environment)
    except EnvironmentConfigError as e:
        c.fail(e.path, e.value, e.allowed)


def _check_timing(c: _Checker, sc: Scenario):
    """The controller period is a whole multiple of plant.time_step; a log period is at
    least the plant's step."""
    ratio = sc.controller_period_s / sc.plant.time_step
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        c.fail("controller_rate_hz", sc.controller_rate_hz,
               f"a rate whose period is a whole multiple of plant.time_step = "
               f"{sc.plant.time_step} s")
    # 0 logs every controller tick; a shorter period than the plant's step logs nothing
    # new (and 1e-300 s never ends).
    if sc.output.log_period_s != 0:
        c.number("output.log_period_s", sc.output.log_period_s, Range(sc.plant.time_step),
                 unit="s (plant.time_step), or 0 for every controller tick")


def _check_physics(c: _Checker, sc: Scenario, names):
    """The wrench filter's cutoff below the Nyquist rate; torque limits by joint name."""
    n = sc.sensor_noise
    if n.wrench_filter_cutoff_hz >= 0.5 * sc.controller_rate_hz:
        c.fail("sensor_noise.wrench_filter_cutoff_hz", n.wrench_filter_cutoff_hz,
               f"a cutoff below the Nyquist rate {0.5 * sc.controller_rate_hz:g} Hz")
    c.joint_names("torque_limits_N_m", sc.torque_limits_N_m, names)


# The parts of a scenario whose own checks walk their declared bounds, in the order their
# messages need: the robot description after it builds (diagrams/world/robot.py names the field
# it cannot build), the environment in check_environment, the sensor faults in
# check_faults (a contact number is checked against the robot's contacts first).
_WALKED_BY_THEIR_CHECKS = ("robot", "environment", "sensor_faults")
# The plant's step first: the controller's and the logger's periods are checked against it.
_WALKED_FIRST = ("plant",)


def validate(sc: Scenario, name: str) -> Scenario:
    """Checks every field of `sc` (docs/reference/scenario-fields.md): first every field's
    declared bound (one walk), then what needs the built robot or several fields; raises
    ScenarioError naming scenario `name`, the field's full path, the bad value and what is
    allowed; returns `sc`."""
    c = _Checker(name)
    c.bounds(sc, skip=_WALKED_BY_THEIR_CHECKS, first=_WALKED_FIRST)
    names, world = _check_robot(c, sc)
    _check_task(c, sc)
    _check_gains(c, sc, names)
    _check_targets(c, sc, names)
    _check_initial_grasp(c, sc, world)
    _check_environment(c, sc)
    _check_sensor_faults(c, sc)
    _check_timing(c, sc)
    _check_physics(c, sc, names)
    _check_requirements(c, sc, world)
    return sc


def _locate_bad_field(raw: dict, prefix=""):
    """The dotted name of the first field that does not load on its own (Drake's loader
    does not always name it, e.g. for a string where a number belongs)."""
    for key, value in raw.items():
        try:
            yaml_load_typed(schema=Scenario, data=yaml_dump(_nest(prefix, key, value)),
                            retain_map_defaults=False)
        except Exception:
            if isinstance(value, dict) and value:
                inner = _locate_bad_field(value, prefix + key + ".")
                if inner:
                    return inner
            return prefix + key, value
    return None


def _nest(prefix, key, value):
    out = {key: value}
    for part in reversed([p for p in prefix.split(".") if p]):
        out = {part: out}
    return out


def known_fields(dotted_parent: str = "") -> list[str]:
    """The field names a scenario accepts under `dotted_parent` ("" for the top level,
    "gains", "external_wrench", ...); [] where that is not a structure."""
    schema = Scenario
    for part in [p for p in dotted_parent.split(".") if p]:
        schema = _field_types(schema).get(part)
        if schema is None:
            return []
    return list(_field_types(schema))


def _field_types(schema) -> dict:
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        out = {}
        for f in dataclasses.fields(schema):
            t = hints.get(f.name, f.type)
            args = [a for a in typing.get_args(t) if a is not type(None)]
            out[f.name] = args[0] if typing.get_origin(t) is typing.Union and len(args) == 1 \
                else t
        return out
    if hasattr(schema, "__fields__"):  # Drake's bound config structs (MultibodyPlantConfig)
        return {f.name: f.type for f in schema.__fields__}
    return {}


def unknown_field_hint(dotted: str) -> str:
    """'' when `dotted` (e.g. "gains.k_Q") is a known field, else "unknown field X" plus
    the closest known field at its level, if one is close."""
    parent, _, key = dotted.rpartition(".")
    known = known_fields(parent)
    if not known or key in known:
        return ""
    close = difflib.get_close_matches(key, known, n=1)
    where = f" under {parent}" if parent else ""
    hint = f"did you mean {close[0]!r}?" if close else f"the known fields{where} are {known}"
    return f" unknown field {dotted!r}; {hint}"


def _optional_inner(t):
    """X for Optional[X], else None."""
    if typing.get_origin(t) is typing.Union:
        args = [a for a in typing.get_args(t) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return None


def _kind(t) -> str:
    """What a YAML value of schema type `t` looks like, for a message."""
    if _optional_inner(t) is not None:
        return f"{_kind(_optional_inner(t))} (or null)"
    fields = _field_types(t)
    if fields:
        return f"a mapping of {getattr(t, '__name__', 'its')} fields ({', '.join(fields)})"
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is dict:
        if args and args[0] is str and args[1] is float:
            return "a mapping of joint names to numbers ({name: value, ...}; {} for none)"
        return "a mapping"
    if origin is list:
        inner = _kind(args[0]) if args else "values"
        plural = {"a number": "numbers", "a string": "strings",
                  "a whole number": "whole numbers", "true or false": "booleans"}
        if inner in plural:
            inner = plural[inner]
        elif inner.startswith("a "):  # "a mapping of ..." -> "mappings of ..."
            word, _, rest = inner[2:].partition(" ")
            inner = f"{word}s {rest}".strip()
        return f"a list of {inner}"
    return {float: "a number", int: "a whole number", str: "a string",
            bool: "true or false"}.get(t, getattr(t, "__name__", str(t)))


def _check_kinds(value, t, field, fail):
    """Calls fail(field, value, expected) for the first value whose kind is not the
    schema's where the schema wants a container: a mapping for a structure (gains,
    external_wrench, robot, ...) or a joint map, a list for a list (rows for a matrix,
    mappings for robot.models, ...). Drake's loader fails on these with bare
    AssertionErrors and AttributeErrors (or, for a string where a list of strings belongs,
    splits it into characters); scalars it checks itself, naming the field."""
    inner = _optional_inner(t)
    if inner is not None:
        if value is None:
            return
        t = inner
    fields = _field_types(t)
    origin = typing.get_origin(t)
    if fields:
        if not isinstance(value, dict):
            fail(field, value, _kind(t))
        for key, v in value.items():
            if key in fields:
                _check_kinds(v, fields[key], f"{field}.{key}" if field else key, fail)
    elif origin is dict:
        if not isinstance(value, dict):
            fail(field, value, _kind(t))
        element = typing.get_args(t)[1]
        for key, v in value.items():
            _check_kinds(v, element, f"{field}.{key}", fail)
    elif origin is list:
        if not isinstance(value, list):
            fail(field, value, _kind(t))
        (element,) = typing.get_args(t)
        for i, v in enumerate(value):
            _check_kinds(v, element, f"{field}[{i}]", fail)
    elif isinstance(value, (dict, list)):  # a container where a number or a string belongs
        fail(field, value, _kind(t))


def _load(path, name):
    label = name or path.stem

    def fail(field, value, expected):
        raise ScenarioError(f"scenario {label!r} in {path}: field {field} = {value!r}: "
                            f"expected {expected}")

    try:
        raw = yaml_load_file(str(path), private=True)
        raw = raw[name] if name is not None else raw
    except Exception as e:  # noqa: BLE001 - reported with the file, as Drake says it
        raise ScenarioError(f"scenario {label!r} in {path}: malformed YAML: {e}") from None
    if not isinstance(raw, dict):
        fail(name or "(top level)", raw, "a mapping of scenario fields")
    _check_kinds(raw, Scenario, "", fail)
    try:
        return load_scenario(name, path)
    except Exception as e:  # noqa: BLE001
        # Drake's yaml reports unknown keys and type errors this way (RuntimeError,
        # ValueError, TypeError; an AssertionError or AttributeError for a container of
        # the wrong kind that _check_kinds did not catch).
        try:
            found = _locate_bad_field(raw)
        except Exception:  # noqa: BLE001
            found = None
        where = f" field {found[0]} = {found[1]!r}:" if found else ""
        hint = unknown_field_hint(found[0]) if found else ""
        detail = f"{hint} (Drake: {e})" if hint else f" {e}"
        raise ScenarioError(f"scenario {label!r} in {path}:{where}{detail}") from None


def did_you_mean(word, choices) -> str:
    """" did you mean 'X'?" for the closest of `choices` to `word` (difflib), else ''."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.5)
    return f" did you mean {close[0]!r}?" if close else ""


def load_runs(config=None, names=None, duration=None):
    """[(name, Scenario)] to run: names from the scenario file (default: every file in
    scenarios/, names unique across them), 'all' for every one; a --config file whose top
    level is one scenario runs as its stem."""
    if config is None:
        names = list(names or [])
        files = shipped_scenario_files()
        index = {}
        for f in files:
            for n in scenario_names(f):
                index.setdefault(n, f)
        wanted = list(index) if "all" in names else names
        for n in wanted:
            if n not in index:
                raise ScenarioError(f"unknown scenario {n!r};{did_you_mean(n, index)} the "
                                    f"shipped scenarios are {list(index)}")
        runs = []
        for n in wanted:
            runs += load_runs(index[n], [n], duration)
        return runs
    path = pathlib.Path(config)
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist or is not a file")
    try:
        path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"scenario file {str(path)!r} cannot be read: {e}") from None
    try:
        raw = yaml_load_file(str(path), private=True)
    except Exception as e:  # noqa: BLE001 - the YAML parser's errors, as it words them
        raise ScenarioError(f"scenario file {str(path)!r}: malformed YAML: {e}") from None
    if raw is None:
        raise ScenarioError(f"scenario file {str(path)!r} holds no scenario")
    if not isinstance(raw, dict):
        raise ScenarioError(f"scenario file {str(path)!r}: its top level = {raw!r}: expected "
                            "a mapping (scenario fields, or scenario names each holding "
                            "scenario fields)")
    for key in raw:
        if not isinstance(key, str):
            raise ScenarioError(f"scenario file {str(path)!r}: top-level key {key!r}: "
                                "expected a scenario name or a scenario field (a string)")
    available = scenario_names(path)
    fields = set(Scenario.__dataclass_fields__)
    # One scenario at the top level when any top-level key is a scenario field or holds
    # something other than a mapping (a named scenario is always a mapping): a typo such as
    # `durration_s: 3.0` beside known fields is then reported as an unknown field.
    single = bool(available) and (bool(set(available) & fields) or any(
        not isinstance(raw[k], dict) for k in available))
    if not available:
        raise ScenarioError(f"scenario file {str(path)!r} holds no scenario")
    if single:
        if names:
            raise ScenarioError(f"scenario file {str(path)!r} holds a single scenario at its "
                                f"top level; --scenario {names} does not apply")
        runs = [(path.stem, _load(path, None))]
    else:
        names = names or available
        if "all" in names:
            names = available
        for n in names:
            if n not in available:
                raise ScenarioError(f"unknown scenario {n!r};{did_you_mean(n, available)} "
                                    f"{path.name} has {available}")
        runs = [(n, _load(path, n)) for n in names]
    if duration is not None:
        for _, sc in runs:
            sc.duration_s = duration
    for n, sc in runs:
        validate(sc, n)
    return runs
