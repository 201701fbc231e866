"""Loading and checking scenarios before anything runs.

Every check raises ScenarioError with one message naming the scenario, the field, the bad
value and what was expected. `run_experiment.py` prints it and exits with status 2.
"""

import dataclasses
import difflib
import math
import pathlib
import typing

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load_file, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant

from diagrams.environment import EnvironmentError, check_environment
from systems.sensor_faults import check_faults
from diagrams.options import STRING_OPTIONS, describe_choices
from diagrams.plant import (
    controller_joint_names,
    joint_positions,
    make_controller_plant,
    object_pose,
)
from diagrams.robot import (
    SHIPPED,
    RobotDescription,
    RobotDescriptionError,
    add_robot_models,
    driven_joints,
)
from diagrams.scenario import (
    Scenario,
    load_scenario,
    robot_of,
    scenario_names,
    shipped_scenario_files,
)
from systems.closed_chain import (
    FINGER,
    TASK_TYPES,
    ClosedChainError,
    check_not_collinear,
    contact_pairs,
    num_constraints,
    task_selection,
)
from systems.external_wrench_source import FRAMES


class ScenarioError(ValueError):
    """A scenario that cannot run, with a message for the user."""


_JOINT_NAMES = {}

# How far a hand's contact frame may be from the object's contact frame in the initial
# state: the bushings start nearly unstretched (a gap of 1 mm is 10 N at the default
# stiffness).
CONTACT_GAP_M, CONTACT_GAP_DEG = 1e-3, 1.0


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


def initial_contact_gaps(description: RobotDescription, initial) -> list[tuple[float, float]]:
    """[(distance m, angle deg)] between each robot contact frame and its object contact
    frame at the initial state (joint angles and object pose, before the weight preload)."""
    plant, built, context = _bare_world(description)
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
    def __init__(self, name):
        self.name = name

    def fail(self, field, value, expected):
        raise ScenarioError(f"scenario {self.name!r}: {field} = {value!r}: expected {expected}")

    def finite(self, field, value, shape=None):
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            self.fail(field, value, "numbers")
        if shape is not None and a.shape != shape:
            self.fail(field, value, f"shape {shape} (got shape {a.shape})")
        if not np.all(np.isfinite(a)):
            self.fail(field, value, "finite numbers")
        return a

    def positive(self, field, value, allow_zero=False, allow_inf=False):
        if value is None or not isinstance(value, (int, float)) or math.isnan(value) or (
                math.isinf(value) and not allow_inf):
            self.fail(field, value, "a finite number" if not allow_inf else "a number")
        if value < 0 or (value == 0 and not allow_zero):
            self.fail(field, value, "a number >= 0" if allow_zero else "a number > 0")

    def matrix(self, field, value, definite):
        A = self.finite(field, value, (6, 6))
        if not np.allclose(A, A.T, rtol=0, atol=1e-12 * max(1.0, np.abs(A).max())):
            self.fail(field, value, "a symmetric 6 x 6 matrix")
        eig = np.linalg.eigvalsh(A)
        if definite and eig.min() <= 0:
            self.fail(field, value, f"a positive definite matrix (smallest eigenvalue "
                                    f"{eig.min():g})")
        if not definite and eig.min() < -1e-12 * max(1.0, eig.max()):
            self.fail(field, value, f"a positive semi-definite matrix (smallest eigenvalue "
                                    f"{eig.min():g})")

    def joints(self, field, mapping, names, allow_zero=True, nonneg=True):
        for joint, v in mapping.items():
            if joint not in names:
                self.fail(f"{field}.{joint}", v, f"a joint name, one of {names}")
            if nonneg:
                self.positive(f"{field}.{joint}", v, allow_zero=allow_zero)
            else:
                self.finite(f"{field}.{joint}", v)


def check_grasp_geometry(description: RobotDescription):
    """Finger contacts must span a plane (three or more point contacts on a line cannot
    hold the object's rotation about that line, and eq. 12-13 needs r1 x r2 != 0)."""
    types = description.contact_types
    if types.count(FINGER) < 3:
        return
    plant, built, context = _bare_world(description)
    p_OC = np.array([f.CalcPose(context, built.object_body.body_frame()).translation()
                     for f in built.object_contact_frames])
    fingers = p_OC[[i for i, t in enumerate(types) if t == FINGER]]
    try:
        check_not_collinear(fingers, f"grasp {description.name or 'robot'!r} "
                                     f"({description.object.file})")
    except ClosedChainError as e:
        raise ScenarioError(str(e)) from None


def _check_robot(c: _Checker, sc: Scenario) -> list[str]:
    """The robot description builds (files, joints, frames, contacts); returns the driven
    joint names."""
    if sc.robot is None and sc.grasp not in SHIPPED:
        c.fail("grasp", sc.grasp, f"one of {sorted(SHIPPED)} (or a `robot` description)")
    try:
        names = joint_names_of(robot_of(sc))
        _bare_world(robot_of(sc))  # the object side: its file, body and contact frames
        check_grasp_geometry(robot_of(sc))
    except RobotDescriptionError as e:
        c.fail(f"robot.{e.field}", e.value, e.expected)
    return names


def _check_initial_grasp(c: _Checker, sc: Scenario):
    """The hands reach the object's contact frames in the initial state."""
    gaps = initial_contact_gaps(robot_of(sc), sc.initial_state)
    for i, (d, angle) in enumerate(gaps):
        if d > CONTACT_GAP_M or angle > CONTACT_GAP_DEG:
            c.fail("initial_state", f"contact {i + 1}: {1e3 * d:.1f} mm, {angle:.1f} deg "
                   "from the object's contact frame",
                   f"hands on the object's contact frames (within {1e3 * CONTACT_GAP_M:g} mm "
                   f"and {CONTACT_GAP_DEG:g} deg): change initial_state.joint_positions_deg "
                   "or the object pose")


def _check_options(c: _Checker, sc: Scenario):
    """The string options (diagrams/options.py), all in one place."""
    for name, allowed in STRING_OPTIONS.items():
        value = getattr(sc, name)
        if value not in allowed:
            c.fail(name, value, describe_choices(allowed))


def _check_task(c: _Checker, sc: Scenario):
    if sc.task not in TASK_TYPES:
        c.fail("task", sc.task, f"one of {list(TASK_TYPES)}")
    if sc.task == "custom":
        if not sc.selection_matrix:
            c.fail("selection_matrix", sc.selection_matrix, "a p x 6 matrix for task 'custom'")
        rows = sc.selection_matrix
        if any(not isinstance(r, list) or len(r) != 6 for r in rows):
            c.fail("selection_matrix", rows, "a p x 6 matrix (every row 6 numbers)")
        try:
            task_selection("custom", rows)
        except ClosedChainError as e:
            c.fail("selection_matrix", rows, str(e))
    elif sc.selection_matrix:
        c.fail("selection_matrix", sc.selection_matrix, "empty unless task is 'custom'")
    c.positive("primary_damping", sc.primary_damping, allow_zero=True)


def _check_gains(c: _Checker, sc: Scenario, names):
    g = sc.gains
    c.matrix("gains.M_o", g.M_o, definite=True)
    c.matrix("gains.B_o", g.B_o, definite=True)
    c.matrix("gains.K_o", g.K_o, definite=False)
    c.finite("gains.F_star", g.F_star, (6,))
    if g.M_j not in ("M", "diagonal"):
        c.fail("gains.M_j", g.M_j, "'M' (the joint-space inertia) or 'diagonal'")
    if g.M_j == "diagonal":
        c.joints("gains.M_j_diagonal", g.M_j_diagonal, names, allow_zero=False)
        missing = [n for n in names if n not in g.M_j_diagonal]
        if missing:
            c.fail("gains.M_j_diagonal", g.M_j_diagonal, f"a positive value for every joint "
                                                         f"(missing {missing})")
    elif g.M_j_diagonal:
        c.fail("gains.M_j_diagonal", g.M_j_diagonal, "empty unless gains.M_j is 'diagonal'")
    c.positive("gains.B_j_all", g.B_j_all)
    c.joints("gains.B_j", g.B_j, names, allow_zero=False)
    c.joints("gains.K_j", g.K_j, names, allow_zero=True)
    c.positive("gains.k_P", g.k_P, allow_zero=True)
    c.positive("gains.k_I", g.k_I, allow_zero=True)
    c.positive("gains.integral_limit_N_s", g.integral_limit_N_s, allow_inf=True)


def _check_targets(c: _Checker, sc: Scenario, names):
    """Joint and interaction-force targets, the internal-wrench option, reference steps,
    pushes and the initial state."""
    c.joints("joint_targets_deg", sc.joint_targets_deg, names, nonneg=False)
    c.positive("joint_target_time_s", sc.joint_target_time_s, allow_zero=True)
    types = robot_of(sc).contact_types
    n_pairs = len(contact_pairs(len(types)))
    f_t = c.finite("interaction_force_target_N", sc.interaction_force_target_N)
    if f_t.ndim != 1 or len(f_t) not in (1, n_pairs):
        c.fail("interaction_force_target_N", sc.interaction_force_target_N,
               f"one force per contact pair ({n_pairs}) or a single force for all")
    iw = sc.internal_wrench
    for field in ("k_P_force", "k_P_torque", "k_I_force", "k_I_torque"):
        c.positive(f"internal_wrench.{field}", getattr(iw, field), allow_zero=True)
    n_other = max(num_constraints(types) - 6 - n_pairs, 0)
    if iw.other_target:
        c.finite("internal_wrench.other_target", iw.other_target, (n_other,))
    if sc.object_reference_step is not None:
        s = sc.object_reference_step
        c.positive("object_reference_step.time_s", s.time_s, allow_zero=True)
        c.finite("object_reference_step.position_offset_m", s.position_offset_m, (3,))
        c.finite("object_reference_step.rotation_offset_deg", s.rotation_offset_deg, (3,))
        c.positive("object_reference_step.ramp_duration_s", s.ramp_duration_s,
                   allow_zero=True)
    if sc.external_wrench is not None:
        w = sc.external_wrench
        c.positive("external_wrench.start_time_s", w.start_time_s, allow_zero=True)
        c.positive("external_wrench.duration_s", w.duration_s, allow_inf=True)
        c.finite("external_wrench.wrench", w.wrench, (6,))
        if w.frame not in FRAMES:
            c.fail("external_wrench.frame", w.frame, f"one of {list(FRAMES)}")
    ini = sc.initial_state
    c.joints("initial_state.joint_positions_deg", ini.joint_positions_deg, names, nonneg=False)
    c.finite("initial_state.object_position_m", ini.object_position_m, (3,))
    c.finite("initial_state.object_rpy_deg", ini.object_rpy_deg, (3,))


def _check_sensor_faults(c: _Checker, sc: Scenario):
    if not sc.sensor_faults:
        return
    try:
        check_faults(sc.sensor_faults, robot_of(sc).contact_types)
    except ValueError as e:
        field, _, rest = str(e).partition(" = ")
        value, _, expected = rest.partition(": expected ")
        c.fail(field, value, expected)
    if sc.controller_stack != "modular":
        c.fail("controller_stack", sc.controller_stack,
               "'modular' with sensor_faults (the fused tick has no place for the fault "
               "monitor)")
    c.positive("sensor_fault_hold_max_s", sc.sensor_fault_hold_max_s)
    c.positive("sensor_fault_jump_limit_N", sc.sensor_fault_jump_limit_N)


def _check_environment(c: _Checker, sc: Scenario):
    try:
        check_environment(sc.environment)
    except EnvironmentError as e:
        c.fail(f"environment.{e.field}", e.value, e.expected)


def _check_timing(c: _Checker, sc: Scenario):
    c.positive("duration_s", sc.duration_s)
    c.positive("controller_rate_hz", sc.controller_rate_hz)
    c.positive("plant.time_step", sc.plant.time_step)
    ratio = sc.controller_period_s / sc.plant.time_step
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        c.fail("controller_rate_hz", sc.controller_rate_hz,
               f"a rate whose period is a whole multiple of plant.time_step = "
               f"{sc.plant.time_step} s")
    c.positive("output.log_period_s", sc.output.log_period_s, allow_zero=True)


def _check_physics(c: _Checker, sc: Scenario, names):
    """Bushings, sensor noise, masses and the torque limit."""
    b = sc.bushing
    for field in ("force_stiffness_N_per_m", "torque_stiffness_N_m_per_rad"):
        a = c.finite(f"bushing.{field}", getattr(b, field), (3,))
        if np.any(a <= 0):
            c.fail(f"bushing.{field}", getattr(b, field), "three stiffnesses > 0")
    for field in ("force_damping_N_s_per_m", "torque_damping_N_m_s_per_rad"):
        a = c.finite(f"bushing.{field}", getattr(b, field), (3,))
        if np.any(a < 0):
            c.fail(f"bushing.{field}", getattr(b, field), "three dampings >= 0")
    n = sc.sensor_noise
    c.positive("sensor_noise.force_std_N", n.force_std_N, allow_zero=True)
    c.positive("sensor_noise.torque_std_N_m", n.torque_std_N_m, allow_zero=True)
    c.finite("sensor_noise.force_bias_N", n.force_bias_N, (3,))
    c.finite("sensor_noise.torque_bias_N_m", n.torque_bias_N_m, (3,))
    if n.seed < 0:
        c.fail("sensor_noise.seed", n.seed, "a seed >= 0")
    c.positive("sensor_noise.joint_velocity_std_rad_per_s", n.joint_velocity_std_rad_per_s,
               allow_zero=True)
    c.positive("sensor_noise.wrench_filter_cutoff_hz", n.wrench_filter_cutoff_hz,
               allow_zero=True)
    if n.wrench_filter_cutoff_hz >= 0.5 * sc.controller_rate_hz:
        c.fail("sensor_noise.wrench_filter_cutoff_hz", n.wrench_filter_cutoff_hz,
               f"a cutoff below the Nyquist rate {0.5 * sc.controller_rate_hz:g} Hz")
    for field in ("object_mass_kg", "controller_object_mass_kg", "torque_limit_N_m"):
        if getattr(sc, field) is not None:
            c.positive(field, getattr(sc, field))
    c.joints("torque_limits_N_m", sc.torque_limits_N_m, names, allow_zero=False)


def validate(sc: Scenario, name: str) -> Scenario:
    """Checks every field of `sc` (README "Scenario fields"); raises ScenarioError naming
    scenario `name`, the field, the bad value and what was expected; returns `sc`."""
    c = _Checker(name)
    names = _check_robot(c, sc)
    _check_task(c, sc)
    _check_options(c, sc)
    _check_gains(c, sc, names)
    _check_targets(c, sc, names)
    _check_initial_grasp(c, sc)
    _check_environment(c, sc)
    _check_sensor_faults(c, sc)
    _check_timing(c, sc)
    _check_physics(c, sc, names)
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


def _load(path, name):
    try:
        return load_scenario(name, path)
    except (RuntimeError, ValueError, TypeError) as e:
        # Drake's yaml reports unknown keys and type errors this way.
        try:
            raw = yaml_load_file(str(path), private=True)
            raw = raw[name] if name is not None else raw
            found = _locate_bad_field(raw)
        except Exception:
            found = None
        where = f" field {found[0]} = {found[1]!r}:" if found else ""
        hint = unknown_field_hint(found[0]) if found else ""
        detail = f"{hint} (Drake: {e})" if hint else f" {e}"
        raise ScenarioError(f"scenario {name or path.stem!r} in {path}:{where}{detail}"
                            ) from None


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
        available = scenario_names(path)
    except Exception as e:
        raise ScenarioError(f"scenario file {str(path)!r}: malformed YAML: {e}") from None
    fields = set(Scenario.__dataclass_fields__)
    raw = yaml_load_file(str(path), private=True)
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
