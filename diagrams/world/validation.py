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

import pathlib

import numpy as np
from pydrake.common.yaml import yaml_load_file

from diagrams.world.environment import EnvironmentConfigError, check_environment
from systems.sensor_faults import check_faults
from diagrams.scenario.options import REQUIREMENTS
from diagrams.world.robot import RobotDescriptionError
from diagrams.scenario.fields import (
    Scenario,
    robot_of,
    scenario_names,
    shipped_scenario_files,
)
from systems.declared import Range, ScenarioError, first_violation
from diagrams.scenario.loading import (  # noqa: F401 (re-exported)
    _load,
    did_you_mean,
    known_fields,
    unknown_field_hint,
)
from diagrams.world.checks import (  # noqa: F401 (re-exported)
    CONTACT_GAP_DEG,
    CONTACT_GAP_M,
    REQUIREMENT_CHECKS,
    _bare_world,
    _field_value,
    _object_contact_points,
    check_grasp_geometry,
    initial_contact_gaps,
    joint_names_of,
)
from systems.closed_chain import (
    ClosedChainError,
    contact_types_of,
    contact_pairs,
    num_constraints,
    task_selection,
)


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


# (check, the fields it reads) -> its reason: the model checks build plants, and the same
# robot is checked for many scenarios.
_REQUIREMENT_CACHE: dict = {}
_REQUIREMENT_INPUTS = {"tree_kinematics": ("robot", "grasp"),
                       "bushing_law": ("robot", "grasp", "bushing", "plant", "environment"),
                       "torque_limit_set": ("torque_limit_N_m", "torque_limits_N_m"),
                       "modular_stack": ("controller_stack",),
                       "friction_for_point_contacts": ("robot", "grasp",
                                                       "friction_coefficient"),
                       "internal_wrench_controller": ("controller",)}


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
    preload = sc.initial_state.preload_squeeze_N
    if preload is not None and len(preload) not in (1, n_pairs):
        c.fail("initial_state.preload_squeeze_N", preload,
               f"null, or one force per contact pair ({n_pairs}) or a single force for all")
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


_SERVO_PLANTS: dict = {}


def _check_servo(c: _Checker, sc: Scenario, names):
    """controller admittance: the joint servo stable at the plant's step on the free arm at
    the initial state (systems/joint_servo.py servo_spectral_radius < 1)."""
    if sc.controller != "admittance":
        return
    from diagrams.world.plant import joint_positions, make_controller_plant
    from systems.joint_servo import mass_matrix_at, servo_gains, servo_spectral_radius

    description = robot_of(sc)
    key = repr(description)
    if key not in _SERVO_PLANTS:
        _SERVO_PLANTS[key] = make_controller_plant(description)
    plant = _SERVO_PLANTS[key]
    # the controller plant's positions are the driven joints, in `names`' order
    joints = sorted((plant.get_joint(i) for i in plant.GetJointIndices()
                     if plant.get_joint(i).num_positions() == 1),
                    key=lambda j: j.position_start())
    q0 = joint_positions(names, joints, sc.initial_state.joint_positions_deg)
    a = sc.admittance
    K_p, K_d = servo_gains(plant, q0, a.servo_frequency_hz, a.servo_damping_ratio,
                           a.servo_inertia)
    rho = servo_spectral_radius(mass_matrix_at(plant, q0), K_p, K_d, sc.plant.time_step)
    if rho >= 1.0:
        c.fail("admittance.servo_inertia", a.servo_inertia,
               f"a joint servo stable at plant.time_step = {sc.plant.time_step} s (its "
               f"update's spectral radius on the arm at the start is {rho:.3g} >= 1 at "
               f"{a.servo_frequency_hz:g} Hz): servo_inertia 'matrix' or a lower "
               f"servo_frequency_hz")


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
    _check_servo(c, sc, names)
    _check_requirements(c, sc, world)
    return sc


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
