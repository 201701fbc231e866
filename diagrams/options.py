"""The scenario's string options, each a closed set of values, written once.

Every choice a scenario makes by name is listed here as a `typing.Literal` type and the tuple
of its values; `diagrams/validation.py` checks a scenario against `STRING_OPTIONS` in one
loop, and the code that dispatches on a choice compares against these names only.

=================== ==================================== ==========================================
field               values                               what it picks
=================== ==================================== ==========================================
``controller_stack`` ``modular`` | ``fused``              one LeafSystem per equation, or the same
                                                          computations in one ``ControlStack``
``annihilator``     ``explicit`` | ``numerical``          Section IV's closed forms of E (where they
                                                          exist) or the SVD of eqs. (7)-(9)
``projector``       ``plain`` | ``inertia_weighted``      N = I - J^+ J (the paper's) or the
                                                          dynamically consistent projector
``kinematics``      ``compiled`` | ``drake``              ArmKinematics from the compiled tree
                                                          kinematics or from Drake's own calls
``bushing_model``   ``compiled`` | ``drake``              HandWrenchSensor's bushing law compiled or
                                                          Drake's ``CalcBushingSpatialForceOnFrameA``
=================== ==================================== ==========================================
"""

from typing import Literal, get_args

ControllerStack = Literal["modular", "fused"]
Annihilator = Literal["explicit", "numerical"]
Projector = Literal["plain", "inertia_weighted"]
Backend = Literal["compiled", "drake"]

CONTROLLER_STACKS: tuple[str, ...] = get_args(ControllerStack)
ANNIHILATORS: tuple[str, ...] = get_args(Annihilator)
PROJECTORS: tuple[str, ...] = get_args(Projector)
KINEMATICS_BACKENDS: tuple[str, ...] = get_args(Backend)
BUSHING_MODELS: tuple[str, ...] = get_args(Backend)

MODULAR, FUSED = CONTROLLER_STACKS

# Scenario field -> its allowed values: the one table validation.py checks.
STRING_OPTIONS: dict[str, tuple[str, ...]] = {
    "controller_stack": CONTROLLER_STACKS,
    "annihilator": ANNIHILATORS,
    "projector": PROJECTORS,
    "kinematics": KINEMATICS_BACKENDS,
    "bushing_model": BUSHING_MODELS,
}


def describe_choices(values) -> str:
    """'a' or 'b' for two values, one of ['a', 'b', 'c'] for more (the wording of the
    validation messages)."""
    values = list(values)
    if len(values) == 2:
        return f"{values[0]!r} or {values[1]!r}"
    return f"one of {values}"
