"""Loading and checking scenarios before anything runs.

Every check raises ScenarioError with one message naming the scenario, the field, the bad
value and what was expected. `run_experiment.py` prints it and exits with status 2.
"""

import dataclasses
import difflib
import math
import pathlib
import re
import typing

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_load_file, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant

from diagrams.environment import EnvironmentError, check_environment
from systems.sensor_faults import check_faults
from diagrams.options import REQUIREMENTS, STRING_OPTIONS, describe_choices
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
    contact_types_of,
    contact_pairs,
    num_constraints,
    task_selection,
)
from systems.external_wrench_source import FRAMES


class ScenarioError(ValueError):
    """A scenario that cannot run, with a message for the user: one line (the command line
    prints it as its only line on stderr), so line breaks in a quoted error (Drake's, the
    YAML parser's) are folded into spaces."""

    def __init__(self, message):
        super().__init__(re.sub(r"\s*\n\s*", " ", str(message)).strip())


_JOINT_NAMES = {}

# How far a hand's contact frame may be from the object's contact frame in the initial
# state: the bushings start nearly unstretched (a gap of 1 mm is 10 N at the default
# stiffness).
CONTACT_GAP_M, CONTACT_GAP_DEG = 1e-3, 1.0

# Bounds on the physical magnitudes (units as in the field names). Each comes from the
# physics of a run, not from the shipped values (which sit far inside them); a value
# outside is refused with the bound in the message instead of overflowing, hanging or
# tripping a Drake assertion mid-run.
#
# Masses (kg; the same bound for M_o's eigenvalues, kg and kg m^2, and M_j_diagonal,
# kg m^2): 10 t is far beyond anything a grasp holds (the shipped objects weigh 0.3 to
# 2 kg). The weight preload already sags the default bushings by m g / k = 4.9 m at
# 1e4 kg, and at 1e300 kg the bushing forces overflow to NaN in the first tick.
MASS_MAX_KG = 1e4
# Translational stiffness (N/m; bushings, K_o): 1e9 N/m is steel-on-steel contact, so a
# stiffer bushing is a weld. Rotational (N m/rad; bushings, K_o, K_j): the same spring at
# a 0.1 m lever arm, 1e9 x 0.1^2.
FORCE_STIFFNESS_MAX, TORQUE_STIFFNESS_MAX = 1e9, 1e7
# Damping (N s/m; N m s/rad for the torque terms and B_j): the critical damping
# 2 sqrt(k m) of the stiffest bushing on the heaviest object is 2 sqrt(1e9 x 1e4) = 6e6
# N s/m; 1e7 bounds every damping that is not a weld. Torque: the same at 0.1 m, 1e5.
FORCE_DAMPING_MAX, TORQUE_DAMPING_MAX = 1e7, 1e5
# The damped least-squares lambda of primary_damping: lambda^2 is added to J J^T, whose
# entries are of the order of the reach squared (1 m^2); at lambda = 1e3 the primary task
# is scaled down by 1e-6 already (and lambda^2 overflows for lambda > 1e154).
PRIMARY_DAMPING_MAX = 1e3
# Force-loop gains: k_P, k_I and the internal-wrench force gains turn a force error (N)
# into an object acceleration ((m/s^2)/N, and per second for k_I): 1e6 commands 1 km/s^2
# for a 1 mN error, beyond any stable loop at the fastest controller rate. The torque
# rows of the internal wrench are scaled by the bushings' force/torque stiffness ratio
# (1e4 / 1e2 by default), so they get 1e8.
FORCE_GAIN_MAX, TORQUE_GAIN_MAX = 1e6, 1e8
# Simulated time (s): the loggers keep every controller tick in memory (about 1.5 kB per
# tick on the two arms: an hour at 2 kHz is 11 GB), so runs longer than an hour do not
# fit; the longest shipped scenario is 60 s. The same bound holds for a reference ramp.
DURATION_MAX_S = 3600.0
# Plant step (s): below 1 us a 10 s run is 1e7 discrete plant steps (hours; a step of
# 1e-300 s never ends), above 0.1 s no bushing mode (11 Hz on the default grasp) is
# resolved. The controller's period is a whole multiple of it, so its rate is at most
# 1 / time_step = 1e6 Hz; below 1 Hz the controller reacts slower than any grasp mode.
TIME_STEP_S = (1e-6, 0.1)
# The times of reference steps and ramps (s) are knots of a trajectory: between 0 and the
# shortest plant step a time is 0 to the simulation (and 1e-300 s is a knot Drake refuses
# as too close to the one at 0); later than the longest run, t and t + 1 s are one number
# at 1e300 s.
MOMENT_MIN_S = TIME_STEP_S[0]
CONTROLLER_RATE_HZ = (1.0, 1e6)
# Environment bodies (m): from 1 mm (the hydroelastic mesh resolution is the smallest
# side) to 100 m, a floor. Their hydroelastic modulus (Pa) at most 1e12, stiffer than
# diamond (1.2e12 Pa: rigid is the compliance to use); their Hunt-Crossley dissipation
# (s/m) at most 1e4, where a 0.1 mm/s approach doubles the contact force.
BODY_SIZE_M = (1e-3, 100.0)
HYDROELASTIC_MODULUS_MAX_PA, DISSIPATION_MAX_S_PER_M = 1e12, 1e4
# Drake's point-contact parameters (m and m/s): a penetration of a metre or a stiction
# speed of 1 m/s is no contact model at all.
PENETRATION_ALLOWANCE_MAX_M, STICTION_TOLERANCE_MAX_M_PER_S = 1.0, 1.0
# The string options of MultibodyPlantConfig that Drake accepts (others abort the run
# when the plant is built).
PLANT_OPTIONS = {
    "contact_model": ("point", "hydroelastic", "hydroelastic_with_fallback"),
    "discrete_contact_approximation": ("", "tamsi", "sap", "similar", "lagged"),
    "contact_surface_representation": ("triangle", "polygon"),
}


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
    def __init__(self, name):
        self.name = name

    def fail(self, field, value, expected):
        raise ScenarioError(f"scenario {self.name!r}: {field} = {value!r}: expected {expected}")

    def finite(self, field, value, shape=None):
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            self.fail(field, value, "numbers")
        if shape is not None and a.shape != shape:
            self.fail(field, value, f"shape {shape} (got shape {a.shape})")
        if not np.all(np.isfinite(a)):
            self.fail(field, value, "finite numbers")
        return a

    @staticmethod
    def _bound(lo, hi, unit, lo_open):
        """' > 0 and <= 1e+04 kg': the bound as the messages state it."""
        parts = []
        if lo is not None:
            parts.append(f"{'>' if lo_open else '>='} {lo:g}")
        if hi is not None and hi != math.inf:
            parts.append(f"<= {hi:g}")
        text = " and ".join(parts)
        return f" {text}{' ' + unit if unit and text else ''}" if text else ""

    def number(self, field, value, lo=None, hi=None, unit="", lo_open=False,
               allow_inf=False):
        """`value` is a real number in [lo, hi] ((lo, hi] with lo_open), finite unless
        allow_inf; the message states the bound."""
        bound = self._bound(lo, hi, unit, lo_open)
        if (value is None or isinstance(value, bool) or not isinstance(value, (int, float))
                or math.isnan(value) or (math.isinf(value) and not allow_inf)):
            self.fail(field, value, f"a finite number{bound}" if not allow_inf
                      else f"a number{bound}")
        if ((lo is not None and (value < lo or (lo_open and value == lo)))
                or (hi is not None and value > hi)):
            self.fail(field, value, f"a number{bound}")

    def moment(self, field, value):
        """A time of a reference step (or a ramp's duration): 0, or within [1e-6 s, 3600 s]
        (the trajectory's knots at t and t + 1 s must be distinct numbers)."""
        self.number(field, value, 0.0, DURATION_MAX_S, "s")
        if 0 < value < MOMENT_MIN_S:
            self.fail(field, value, f"0, or a number >= {MOMENT_MIN_S:g} and <= "
                                    f"{DURATION_MAX_S:g} s")

    def positive(self, field, value, allow_zero=False, allow_inf=False, hi=None, unit=""):
        self.number(field, value, 0.0, math.inf if allow_inf and hi is None else hi, unit,
                    lo_open=not allow_zero, allow_inf=allow_inf)

    def numbers(self, field, value, shape, lo=None, hi=None, unit="", lo_open=False,
                what="numbers"):
        """A finite array of `shape` with every entry in [lo, hi] ((lo, hi] with
        lo_open)."""
        a = self.finite(field, value, shape)
        if ((lo is not None and np.any(a < lo if not lo_open else a <= lo))
                or (hi is not None and np.any(a > hi))):
            self.fail(field, value, f"{what}{self._bound(lo, hi, unit, lo_open)}")
        return a

    def matrix(self, field, value, definite, hi, unit):
        """A symmetric 6 x 6 matrix, positive (semi-)definite, its eigenvalues <= hi."""
        A = self.finite(field, value, (6, 6))
        scale = np.abs(A).max()
        if scale > 1e100:  # before any product of it overflows
            self.fail(field, value, f"a matrix with eigenvalues <= {hi:g} {unit}")
        if not np.allclose(A, A.T, rtol=0, atol=1e-12 * max(1.0, scale)):
            self.fail(field, value, "a symmetric 6 x 6 matrix")
        eig = np.linalg.eigvalsh(A)
        if definite and eig.min() <= 0:
            self.fail(field, value, f"a positive definite matrix (smallest eigenvalue "
                                    f"{eig.min():g})")
        if not definite and eig.min() < -1e-12 * max(1.0, eig.max()):
            self.fail(field, value, f"a positive semi-definite matrix (smallest eigenvalue "
                                    f"{eig.min():g})")
        if eig.max() > hi:
            self.fail(field, value, f"a matrix with eigenvalues <= {hi:g} {unit} (largest "
                                    f"{eig.max():g})")

    def joints(self, field, mapping, names, allow_zero=True, nonneg=True, hi=None, unit=""):
        for joint, v in mapping.items():
            if joint not in names:
                self.fail(f"{field}.{joint}", v, f"a joint name, one of {names}")
            if nonneg:
                self.positive(f"{field}.{joint}", v, allow_zero=allow_zero, hi=hi, unit=unit)
            else:
                self.number(f"{field}.{joint}", v)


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
    joint names and the description's _bare_world."""
    if sc.robot is None and sc.grasp not in SHIPPED:
        c.fail("grasp", sc.grasp, f"one of {sorted(SHIPPED)} (or a `robot` description)")
    description = robot_of(sc)
    try:
        names = joint_names_of(description)
        world = _bare_world(description)  # the object side: its file, body, contact frames
        check_grasp_geometry(description, world)
    except RobotDescriptionError as e:
        c.fail(f"robot.{e.field}", e.value, e.expected)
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


def _check_options(c: _Checker, sc: Scenario):
    """The string options (diagrams/options.py), all in one place."""
    for name, allowed in STRING_OPTIONS.items():
        value = getattr(sc, name)
        if value not in allowed:
            c.fail(name, value, describe_choices(allowed))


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

    from diagrams.plant import add_plant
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


# The checks of diagrams/options.py's REQUIREMENTS, by name: each returns '' when the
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
    """Every row of the table of what needs what (diagrams/options.py REQUIREMENTS)."""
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
    c.positive("primary_damping", sc.primary_damping, allow_zero=True, hi=PRIMARY_DAMPING_MAX)


def _check_gains(c: _Checker, sc: Scenario, names):
    g = sc.gains
    c.matrix("gains.M_o", g.M_o, definite=True, hi=MASS_MAX_KG, unit="kg (kg m^2)")
    c.matrix("gains.B_o", g.B_o, definite=True, hi=FORCE_DAMPING_MAX,
             unit="N s/m (N m s/rad)")
    c.matrix("gains.K_o", g.K_o, definite=False, hi=FORCE_STIFFNESS_MAX,
             unit="N/m (N m/rad)")
    c.finite("gains.F_star", g.F_star, (6,))
    if g.M_j not in ("M", "diagonal"):
        c.fail("gains.M_j", g.M_j, "'M' (the joint-space inertia) or 'diagonal'")
    if g.M_j == "diagonal":
        c.joints("gains.M_j_diagonal", g.M_j_diagonal, names, allow_zero=False,
                 hi=MASS_MAX_KG, unit="kg m^2")
        missing = [n for n in names if n not in g.M_j_diagonal]
        if missing:
            c.fail("gains.M_j_diagonal", g.M_j_diagonal, f"a positive value for every joint "
                                                         f"(missing {missing})")
    elif g.M_j_diagonal:
        c.fail("gains.M_j_diagonal", g.M_j_diagonal, "empty unless gains.M_j is 'diagonal'")
    c.positive("gains.B_j_all", g.B_j_all, hi=TORQUE_DAMPING_MAX, unit="N m s/rad")
    c.joints("gains.B_j", g.B_j, names, allow_zero=False, hi=TORQUE_DAMPING_MAX,
             unit="N m s/rad")
    c.joints("gains.K_j", g.K_j, names, allow_zero=True, hi=TORQUE_STIFFNESS_MAX,
             unit="N m/rad")
    c.positive("gains.k_P", g.k_P, allow_zero=True, hi=FORCE_GAIN_MAX, unit="(m/s^2)/N")
    c.positive("gains.k_I", g.k_I, allow_zero=True, hi=FORCE_GAIN_MAX, unit="(m/s^3)/N")
    c.positive("gains.integral_limit_N_s", g.integral_limit_N_s, allow_inf=True)


def _check_targets(c: _Checker, sc: Scenario, names):
    """Joint and interaction-force targets, the internal-wrench option, reference steps,
    pushes and the initial state."""
    c.joints("joint_targets_deg", sc.joint_targets_deg, names, nonneg=False)
    c.moment("joint_target_time_s", sc.joint_target_time_s)
    types = robot_of(sc).contact_types
    n_pairs = len(contact_pairs(len(types)))
    f_t = c.finite("interaction_force_target_N", sc.interaction_force_target_N)
    if f_t.ndim != 1 or len(f_t) not in (1, n_pairs):
        c.fail("interaction_force_target_N", sc.interaction_force_target_N,
               f"one force per contact pair ({n_pairs}) or a single force for all")
    iw = sc.internal_wrench
    for field in ("k_P_force", "k_P_torque", "k_I_force", "k_I_torque"):
        c.positive(f"internal_wrench.{field}", getattr(iw, field), allow_zero=True,
                   hi=FORCE_GAIN_MAX if field.endswith("force") else TORQUE_GAIN_MAX)
    n_other = max(num_constraints(types) - 6 - n_pairs, 0)
    if iw.other_target:
        c.finite("internal_wrench.other_target", iw.other_target, (n_other,))
    if sc.object_reference_step is not None:
        s = sc.object_reference_step
        c.moment("object_reference_step.time_s", s.time_s)
        c.finite("object_reference_step.position_offset_m", s.position_offset_m, (3,))
        c.finite("object_reference_step.rotation_offset_deg", s.rotation_offset_deg, (3,))
        c.moment("object_reference_step.ramp_duration_s", s.ramp_duration_s)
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
    except ValueError as e:  # its message names the field, the value and what is expected
        raise ScenarioError(f"scenario {c.name!r}: {e}") from None
    c.positive("sensor_fault_hold_max_s", sc.sensor_fault_hold_max_s)
    c.positive("sensor_fault_jump_limit_N", sc.sensor_fault_jump_limit_N)


def _check_environment(c: _Checker, sc: Scenario):
    try:
        check_environment(sc.environment)
    except EnvironmentError as e:
        c.fail(f"environment.{e.field}", e.value, e.expected)
    for i, body in enumerate(sc.environment.bodies):
        where = f"environment.bodies[{i}]"
        c.numbers(f"{where}.size_m", body.size_m, (3,), *BODY_SIZE_M, unit="m",
                  what="three sizes")
        c.positive(f"{where}.hydroelastic_modulus_Pa", body.hydroelastic_modulus_Pa,
                   hi=HYDROELASTIC_MODULUS_MAX_PA, unit="Pa")
        c.positive(f"{where}.dissipation_s_per_m", body.dissipation_s_per_m, allow_zero=True,
                   hi=DISSIPATION_MAX_S_PER_M, unit="s/m")


def _check_plant(c: _Checker, sc: Scenario):
    """Drake's MultibodyPlantConfig: Drake aborts the process (a failed C++ condition) on
    some of these, so none may reach it unchecked."""
    p = sc.plant
    c.positive("plant.time_step", p.time_step, hi=TIME_STEP_S[1], unit="s")
    c.number("plant.time_step", p.time_step, *TIME_STEP_S, unit="s")
    c.positive("plant.penetration_allowance", p.penetration_allowance,
               hi=PENETRATION_ALLOWANCE_MAX_M, unit="m")
    c.positive("plant.stiction_tolerance", p.stiction_tolerance,
               hi=STICTION_TOLERANCE_MAX_M_PER_S, unit="m/s")
    c.positive("plant.sap_near_rigid_threshold", p.sap_near_rigid_threshold, allow_zero=True)
    for name, allowed in PLANT_OPTIONS.items():
        if getattr(p, name) not in allowed:
            c.fail(f"plant.{name}", getattr(p, name), f"one of {list(allowed)}")


def _check_timing(c: _Checker, sc: Scenario):
    c.positive("duration_s", sc.duration_s, hi=DURATION_MAX_S, unit="s")
    c.positive("controller_rate_hz", sc.controller_rate_hz, hi=CONTROLLER_RATE_HZ[1],
               unit="Hz")
    c.number("controller_rate_hz", sc.controller_rate_hz, *CONTROLLER_RATE_HZ, unit="Hz")
    ratio = sc.controller_period_s / sc.plant.time_step
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        c.fail("controller_rate_hz", sc.controller_rate_hz,
               f"a rate whose period is a whole multiple of plant.time_step = "
               f"{sc.plant.time_step} s")
    # 0 logs every controller tick; a shorter period than the plant's step logs nothing
    # new (and 1e-300 s never ends).
    if sc.output.log_period_s != 0:
        c.number("output.log_period_s", sc.output.log_period_s, sc.plant.time_step,
                 unit="s (plant.time_step), or 0 for every controller tick")


def _check_physics(c: _Checker, sc: Scenario, names):
    """Bushings, sensor noise, masses and the torque limit."""
    b = sc.bushing
    for field, hi, unit in (("force_stiffness_N_per_m", FORCE_STIFFNESS_MAX, "N/m"),
                            ("torque_stiffness_N_m_per_rad", TORQUE_STIFFNESS_MAX, "N m/rad")):
        c.numbers(f"bushing.{field}", getattr(b, field), (3,), 0.0, hi, unit, lo_open=True,
                  what="three stiffnesses")
    for field, hi, unit in (("force_damping_N_s_per_m", FORCE_DAMPING_MAX, "N s/m"),
                            ("torque_damping_N_m_s_per_rad", TORQUE_DAMPING_MAX,
                             "N m s/rad")):
        c.numbers(f"bushing.{field}", getattr(b, field), (3,), 0.0, hi, unit,
                  what="three dampings")
    n = sc.sensor_noise
    c.positive("sensor_noise.force_std_N", n.force_std_N, allow_zero=True)
    c.positive("sensor_noise.torque_std_N_m", n.torque_std_N_m, allow_zero=True)
    c.finite("sensor_noise.force_bias_N", n.force_bias_N, (3,))
    c.finite("sensor_noise.torque_bias_N_m", n.torque_bias_N_m, (3,))
    if not isinstance(n.seed, int) or n.seed < 0:
        c.fail("sensor_noise.seed", n.seed, "a seed >= 0")
    c.positive("sensor_noise.joint_velocity_std_rad_per_s", n.joint_velocity_std_rad_per_s,
               allow_zero=True)
    c.positive("sensor_noise.wrench_filter_cutoff_hz", n.wrench_filter_cutoff_hz,
               allow_zero=True)
    if n.wrench_filter_cutoff_hz >= 0.5 * sc.controller_rate_hz:
        c.fail("sensor_noise.wrench_filter_cutoff_hz", n.wrench_filter_cutoff_hz,
               f"a cutoff below the Nyquist rate {0.5 * sc.controller_rate_hz:g} Hz")
    for field in ("object_mass_kg", "controller_object_mass_kg"):
        if getattr(sc, field) is not None:
            c.positive(field, getattr(sc, field), hi=MASS_MAX_KG, unit="kg")
    if sc.torque_limit_N_m is not None:
        c.positive("torque_limit_N_m", sc.torque_limit_N_m)
    c.joints("torque_limits_N_m", sc.torque_limits_N_m, names, allow_zero=False)


def validate(sc: Scenario, name: str) -> Scenario:
    """Checks every field of `sc` (README "Scenario fields"); raises ScenarioError naming
    scenario `name`, the field, the bad value and what was expected; returns `sc`."""
    c = _Checker(name)
    names, world = _check_robot(c, sc)
    _check_task(c, sc)
    _check_options(c, sc)
    _check_gains(c, sc, names)
    _check_targets(c, sc, names)
    _check_initial_grasp(c, sc, world)
    _check_environment(c, sc)
    _check_sensor_faults(c, sc)
    _check_plant(c, sc)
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
