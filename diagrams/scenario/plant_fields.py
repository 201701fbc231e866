"""The plant's fields of the scenario: the grasp bushings' stiffness and damping and the
initial state, plain data with each field declared once (diagrams/world/plant.py builds
the plant from them)."""

from dataclasses import dataclass
from typing import Optional

from systems.declared import (
    FORCE_DAMPING_MAX,
    FORCE_STIFFNESS_MAX,
    TORQUE_DAMPING_MAX,
    TORQUE_STIFFNESS_MAX,
    Flag,
    JointMap,
    OrNull,
    Range,
    Shape,
    spec,
)


@dataclass
class BushingParams:
    """Stiffness and damping of each grasp bushing (LinearBushingRollPitchYaw), per axis of
    the bushing frame. A finger contact sets the torque terms to zero (point contact)."""

    force_stiffness_N_per_m: list[float] = spec(
        default_factory=lambda: [1.0e4] * 3, unit="N/m",
        bound=Shape(3, Range(0.0, FORCE_STIFFNESS_MAX, lo_open=True)),
        doc="translational stiffness per bushing axis")
    force_damping_N_s_per_m: list[float] = spec(
        default_factory=lambda: [1.5e2] * 3, unit="N s/m",
        bound=Shape(3, Range(0.0, FORCE_DAMPING_MAX)),
        doc="translational damping per bushing axis")
    torque_stiffness_N_m_per_rad: list[float] = spec(
        default_factory=lambda: [1.0e2] * 3, unit="N m/rad",
        bound=Shape(3, Range(0.0, TORQUE_STIFFNESS_MAX, lo_open=True)),
        doc="rotational stiffness per bushing axis (zeroed for a finger contact)")
    torque_damping_N_m_s_per_rad: list[float] = spec(
        default_factory=lambda: [1.0] * 3, unit="N m s/rad",
        bound=Shape(3, Range(0.0, TORQUE_DAMPING_MAX)),
        doc="rotational damping per bushing axis (zeroed for a finger contact)")


@dataclass
class InitialState:
    """The paper's initial state (Section VII): q4 = q11 = 90 deg, the rest 0; the object
    at (0, 0.5, -0.4) m with xyz Euler angles (90, 0, 0) deg.

    preload_weight lowers the object by the sag of the bushings under its weight, so the
    run starts in static equilibrium (interaction force still zero) instead of dropping.
    preload_squeeze_N (null: none) then moves the robot's joints by the least-squares
    Newton step on the bushings' forces so that the bushings also carry an internal force
    whose squeezes (15) are the given f_ij (one per contact pair, or one for all), the
    object's weight and every other bushing force unchanged (diagrams/world/plant.py
    preload_squeeze): a grasp that starts squeezed.
    """

    joint_positions_deg: dict[str, float] = spec(
        default_factory=lambda: {"q4": 90.0, "q11": 90.0}, unit="deg", bound=JointMap(),
        doc="initial joint angles by joint name (the others 0; m for a prismatic joint)")
    object_position_m: list[float] = spec(
        default_factory=lambda: [0.0, 0.5, -0.4], unit="m", bound=Shape(3),
        doc="initial object position in the world (before the weight preload)")
    object_rpy_deg: list[float] = spec(
        default_factory=lambda: [90.0, 0.0, 0.0], unit="deg", bound=Shape(3),
        doc="initial object orientation (xyz Euler angles)")
    preload_weight: bool = spec(
        default=True, unit="-", bound=Flag(),
        doc="start in static equilibrium: the object lowered by the bushings' sag under "
            "its weight")
    preload_squeeze_N: Optional[list[float]] = spec(
        default=None, unit="N", bound=OrNull(Shape(None, Range(0.0, 1e4))),
        doc="null, or start squeezed: the robot's joints moved so that the bushings carry "
            "these squeezes f_ij (15) (one per contact pair, or one for all) beside the "
            "weight (the joints change by about f / k_bushing at the contacts)")
