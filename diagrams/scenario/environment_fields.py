"""The environment as a part of the scenario (its `environment:` field): boxes welded to
the world that the object can touch, their friction and compliance, and Drake's contact
model; plain data with each field declared once, and `check_environment`, the checks that
need several fields at once. diagrams/world/environment.py adds it to a plant.
"""

from dataclasses import dataclass

import numpy as np

from systems.declared import (
    BODY_SIZE_M,
    DISSIPATION_MAX_S_PER_M,
    HYDROELASTIC_MODULUS_MAX_PA,
    Choices,
    Free,
    Nested,
    Range,
    ScenarioError,
    Shape,
    check_fields,
    spec,
)

# Drake's contact models (MultibodyPlantConfig.contact_model) that an environment may use.
CONTACT_MODELS = ("hydroelastic_with_fallback", "point", "hydroelastic")
COMPLIANCE = ("compliant", "rigid")


@dataclass
class EnvironmentBody:
    """A box welded to the world: its centre's pose, size, Coulomb friction (static =
    dynamic), and contact compliance. `compliance`: "compliant" (a compliant-hydroelastic
    box of modulus `hydroelastic_modulus_Pa`) or "rigid". `dissipation_s_per_m`: Hunt-
    Crossley dissipation of the contact. Under `point` contact the hydroelastic properties
    are not used; the point stiffness is Drake's (from plant.penetration_allowance)."""

    name: str = spec(default="table", unit="-", bound=Free("a name"),
                     doc="the body's name (not used twice)")
    size_m: list[float] = spec(default_factory=lambda: [1.0, 1.0, 0.05], unit="m",
                               bound=Shape(3, Range(*BODY_SIZE_M)),
                               doc="the box's sides along its x, y, z")
    position_m: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="m",
                                   bound=Shape(3), doc="the box centre's position in the world")
    rpy_deg: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="deg",
                                bound=Shape(3),
                                doc="the box's orientation in the world (xyz Euler angles)")
    friction: float = spec(default=0.5, unit="1", bound=Range(0.0),
                           doc="Coulomb friction coefficient (static = dynamic)")
    compliance: str = spec(default="compliant", unit="-", bound=Choices(COMPLIANCE),
                           doc="'compliant' (compliant-hydroelastic, of modulus "
                               "hydroelastic_modulus_Pa) or 'rigid' (rigid-hydroelastic)")
    hydroelastic_modulus_Pa: float = spec(
        default=1.0e7, unit="Pa",
        bound=Range(0.0, HYDROELASTIC_MODULUS_MAX_PA, lo_open=True),
        doc="the hydroelastic modulus of a compliant box")
    dissipation_s_per_m: float = spec(
        default=5.0, unit="s/m", bound=Range(0.0, DISSIPATION_MAX_S_PER_M),
        doc="Hunt-Crossley dissipation of the contact")
    color_rgba: list[float] = spec(default_factory=lambda: [0.55, 0.45, 0.35, 1.0],
                                   unit="1", bound=Shape(4, Range(0.0, 1.0)),
                                   doc="the visual's colour (red, green, blue, alpha)")


@dataclass
class Environment:
    """The scenario's environment: the bodies ([]: none, the object touches nothing),
    Drake's contact model (set on the plant when there are bodies), and the direction
    called normal."""

    contact_model: str = spec(
        default="hydroelastic_with_fallback", unit="-", bound=Choices(CONTACT_MODELS),
        doc="Drake's contact model, set on the plant when there are bodies")
    bodies: list[EnvironmentBody] = spec(
        default_factory=list, unit="-", bound=Nested(),
        doc="boxes welded to the world ([]: none, the object touches nothing)")
    # The world direction the figures and summary.json call "normal" (the table's up).
    normal: list[float] = spec(
        default_factory=lambda: [0.0, 0.0, 1.0], unit="1", bound=Shape(3),
        doc="the world direction the figures and summary.json call normal (non-zero; the "
            "table's up)")


class EnvironmentConfigError(ScenarioError):
    """An environment entry that cannot be built: a ScenarioError whose `field` is the
    path below `environment` (path: environment.<field>)."""

    def __init__(self, field: str, value, expected: str):
        self.field, self.expected = field, expected
        super().__init__(f"environment.{field} = {value!r}: expected {expected}",
                         path=f"environment.{field}", value=value, allowed=expected)

    @classmethod
    def of_field(cls, path, value, allowed, scenario=None):
        return cls(path.removeprefix("environment."), value, allowed)


def check_environment(env: Environment):
    """Raises EnvironmentConfigError for a bad entry: a field outside its declared bound
    (an unknown contact model or compliance, sizes, friction, modulus, dissipation, colour,
    non-finite poses), a zero normal, a name used twice."""
    check_fields(env, "environment", error=EnvironmentConfigError)
    if np.linalg.norm(np.asarray(env.normal, float)) == 0:
        raise EnvironmentConfigError("normal", env.normal, "a non-zero direction")
    names = set()
    for i, b in enumerate(env.bodies):
        if not b.name or b.name in names:
            raise EnvironmentConfigError(f"bodies[{i}].name", b.name, "a name not used twice")
        names.add(b.name)
