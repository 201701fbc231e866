"""Configuration fields declared once: each field's meaning, unit, default and bound.

A field of a configuration dataclass (a scenario's, diagrams/scenario/fields.py and the dataclasses
it holds, some of which live beside the systems that take them: SensorNoise, SensorFault,
InternalWrenchGains) is declared with `spec`, which returns a `dataclasses.field` whose
metadata holds the field's doc, unit and bound (Drake's `yaml_load_typed` ignores the
metadata, so the YAML format is the dataclasses' own). The same declarations serve

- the validation: `violations(obj, path)` walks a loaded configuration and checks every
  field against its bound (diagrams/world/validation.py raises the first as a `ScenarioError`
  naming the field's full path, the value and what is allowed); and
- the documentation: diagrams/scenario/reference.py writes the field reference from them
  (docs/reference/scenario-fields.md).

It sits at the bottom of the import graph (numpy and the standard library only), so that
both systems/ and diagrams/ declare their fields with it.
Bounds are typed objects, each checkable (`check(value, unit) -> None | message`) and
printable (`describe(unit)`, the text of the messages and of the reference):

============== ==============================================================================
``Range``      a real (or whole) number in an interval; optionally 0 as well, or +inf
``Choices``    one of a closed set of values (the string options)
``Shape``      a list of n numbers (any length with n None), each within a Range
``Rows``       a p x n matrix (row lists), p >= 0, every entry within a Range
``SymMatrix``  a symmetric n x n matrix, positive (semi-)definite, eigenvalues bounded
``JointMap``   a mapping of joint names to numbers, each within a Range (names: checked
               against the built robot, diagrams/world/validation.py)
``OrNull``     null, or what the inner bound allows
``Nested``     a structure (a dataclass, an optional one, or a list of them): its fields
``DrakeConfig`` one of Drake's config structs: the fields the project checks
``Free``       a text (or a list of texts): any value of the type
``Flag``       true or false
============== ==============================================================================

Units are SI strings ("s", "N", "N m", "rad", "deg", "kg", "Hz", "N/m", ...), "1" for a
dimensionless number, "-" for what is not a number. What needs the built world or several
fields at once (joint names, grasp geometry, the requirements table of diagrams/scenario/options.py,
the initial grasp gap, ...) is checked in diagrams/world/validation.py, not here.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from typing import Any, Iterator, Optional

import numpy as np

from systems.physical_bounds import (  # noqa: F401 (re-exported: declared beside the fields)
    BODY_SIZE_M,
    CONTROLLER_RATE_HZ,
    DISSIPATION_MAX_S_PER_M,
    DURATION_MAX_S,
    FORCE_DAMPING_MAX,
    FORCE_GAIN_MAX,
    FORCE_STIFFNESS_MAX,
    HYDROELASTIC_MODULUS_MAX_PA,
    MASS_MAX_KG,
    MOMENT_MIN_S,
    PENETRATION_ALLOWANCE_MAX_M,
    PRIMARY_DAMPING_MAX,
    STICTION_TOLERANCE_MAX_M_PER_S,
    TIME_STEP_S,
    TORQUE_DAMPING_MAX,
    TORQUE_GAIN_MAX,
    TORQUE_STIFFNESS_MAX,
)

DOC, UNIT, BOUND = "doc", "unit", "bound"


class ScenarioError(ValueError):
    """A scenario that cannot run, with a message for the user: one line (the command line
    prints it as its only line on stderr), so line breaks in a quoted error (Drake's, the
    YAML parser's) are folded into spaces. The one error class of every refusal (re-exported
    by diagrams/world/validation.py; RobotDescriptionError and EnvironmentConfigError are
    subclasses). A refusal of one field carries `path` (its full dotted path), `value` and
    `allowed` (what is allowed)."""

    def __init__(self, message, *, path: str | None = None, value: Any = None,
                 allowed: str | None = None):
        super().__init__(re.sub(r"\s*\n\s*", " ", str(message)).strip())
        self.path, self.value, self.allowed = path, value, allowed

    @classmethod
    def of_field(cls, path: str, value, allowed: str, scenario: str | None = None):
        """'[scenario 'name': ]path = value: expected allowed'."""
        where = f"scenario {scenario!r}: " if scenario is not None else ""
        return cls(f"{where}{path} = {value!r}: expected {allowed}", path=path, value=value,
                   allowed=allowed)


def describe_choices(values) -> str:
    """'a' or 'b' for two values, one of ['a', 'b', 'c'] for more (the wording of the
    validation messages)."""
    values = list(values)
    if len(values) == 2:
        return f"{values[0]!r} or {values[1]!r}"
    if len(values) == 1:
        return repr(values[0])
    return f"one of {values}"


def _with_unit(text: str, unit: str) -> str:
    return f"{text} {unit}" if text and unit and unit not in ("1", "-") else text


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(
        v, (bool, np.bool_))


# -- The bounds.

class Bound:
    """A field's bound: `check(value, unit)` is None when `value` is allowed, else the
    message's "expected ..." text; `describe(unit)` is that text."""

    def describe(self, unit: str = "") -> str:
        raise NotImplementedError

    def check(self, value, unit: str = "") -> Optional[str]:
        raise NotImplementedError

    def violations(self, value, path: str, unit: str = "") -> Iterator[tuple]:
        """(path, value, expected) of every violation (one, for a leaf bound)."""
        message = self.check(value, unit)
        if message is not None:
            yield path, value, message

    def text(self, unit: str = "") -> str:
        """The bound as the reference prints it."""
        return self.describe(unit)


@dataclasses.dataclass(frozen=True)
class Range(Bound):
    """A real number (a whole one with `integer`) in [lo, hi] (open ends with lo_open,
    hi_open; None: unbounded); finite unless `finite` is False (then +inf is allowed when
    hi is None, -inf when lo is None); `or_zero`: 0 is allowed as well."""

    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    finite: bool = True
    or_zero: bool = False

    def _interval(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        return " and ".join(parts)

    def describe(self, unit: str = "") -> str:
        kind = "a whole number" if self.integer else (
            "a finite number" if self.finite else "a number")
        interval = self._interval()
        text = _with_unit(f"{kind} {interval}" if interval else kind, unit if interval
                          else "")
        return f"0, or {text}" if self.or_zero else text

    def admits(self, value) -> bool:
        if self.integer:
            if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
                return False
        elif not _is_number(value):
            return False
        v = float(value)
        if math.isnan(v):
            return False
        if self.or_zero and v == 0:
            return True
        if math.isinf(v) and (self.finite or (v > 0 and self.hi is not None)
                              or (v < 0 and self.lo is not None)):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
            return False
        return True

    def check(self, value, unit: str = "") -> Optional[str]:
        return None if self.admits(value) else self.describe(unit)


FINITE = Range()


@dataclasses.dataclass(frozen=True)
class Choices(Bound):
    """One of `values` (the closed set of a string option)."""

    values: tuple

    def describe(self, unit: str = "") -> str:
        return describe_choices(self.values)

    def check(self, value, unit: str = "") -> Optional[str]:
        return None if value in self.values else self.describe(unit)


def as_array(value):
    """value as a float array, or None when it is not numbers."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        return None
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    if a.dtype == object:
        return None
    return a


def _entries_admitted(value, each: Range) -> bool:
    flat = value if not isinstance(value, list) else [
        x for row in value for x in (row if isinstance(row, list) else [row])]
    return all(each.admits(x) for x in flat)


@dataclasses.dataclass(frozen=True)
class Shape(Bound):
    """A list of `n` numbers (any number with n None), each within `each`."""

    n: Optional[int] = None
    each: Range = FINITE

    def describe(self, unit: str = "") -> str:
        head = f"shape ({self.n},)" if self.n is not None else "a list"
        return f"{head}, each {self.each.describe(unit)}"

    def check(self, value, unit: str = "") -> Optional[str]:
        a = as_array(value)
        if a is None or not isinstance(value, list):
            return f"a list of numbers: {self.describe(unit)}"
        if self.n is not None and a.shape != (self.n,):
            return f"{self.describe(unit)} (got shape {a.shape})"
        if a.ndim != 1 or not _entries_admitted(list(value), self.each):
            return self.describe(unit)
        return None


@dataclasses.dataclass(frozen=True)
class Rows(Bound):
    """A p x `n` matrix as p row lists (p >= 0, [] for none), every entry within `each`."""

    n: int
    each: Range = FINITE

    def describe(self, unit: str = "") -> str:
        return f"a p x {self.n} matrix (every row {self.n} numbers, each " \
               f"{self.each.describe(unit)})"

    def check(self, value, unit: str = "") -> Optional[str]:
        if not isinstance(value, list) or any(
                not isinstance(r, list) or len(r) != self.n for r in value):
            return self.describe(unit)
        if not _entries_admitted(value, self.each):
            return self.describe(unit)
        return None


@dataclasses.dataclass(frozen=True)
class SymMatrix(Bound):
    """A symmetric `n` x `n` matrix (row lists), positive definite (`definite`) or
    semi-definite, its eigenvalues <= `hi`."""

    n: int
    definite: bool
    hi: float

    def describe(self, unit: str = "") -> str:
        kind = "definite" if self.definite else "semi-definite"
        return (f"a symmetric {self.n} x {self.n} matrix, positive {kind}, eigenvalues "
                f"<= {_with_unit(f'{self.hi:g}', unit)}")

    def check(self, value, unit: str = "") -> Optional[str]:
        A = as_array(value)
        shape = (self.n, self.n)
        if A is None:
            return f"numbers: {self.describe(unit)}"
        if A.shape != shape:
            return f"shape {shape} (got shape {A.shape})"
        if not np.all(np.isfinite(A)):
            return f"finite numbers: {self.describe(unit)}"
        scale = np.abs(A).max()
        bound = f"{self.hi:g}"
        if scale > 1e100:  # before any product of it overflows
            return f"a matrix with eigenvalues <= {_with_unit(bound, unit)}"
        if not np.allclose(A, A.T, rtol=0, atol=1e-12 * max(1.0, scale)):
            return f"a symmetric {self.n} x {self.n} matrix"
        eig = np.linalg.eigvalsh(A)
        if self.definite and eig.min() <= 0:
            return f"a positive definite matrix (smallest eigenvalue {eig.min():g})"
        if not self.definite and eig.min() < -1e-12 * max(1.0, eig.max()):
            return f"a positive semi-definite matrix (smallest eigenvalue {eig.min():g})"
        if eig.max() > self.hi:
            return (f"a matrix with eigenvalues <= {_with_unit(bound, unit)} (largest "
                    f"{eig.max():g})")
        return None


@dataclasses.dataclass(frozen=True)
class JointMap(Bound):
    """A mapping of joint names to numbers, each within `each` ({} for none). The names
    are checked against the robot's joints in diagrams/world/validation.py."""

    each: Range = FINITE

    def describe(self, unit: str = "") -> str:
        return f"a mapping of joint names to numbers, each {self.each.describe(unit)}"

    def check(self, value, unit: str = "") -> Optional[str]:
        for _, _, message in self.violations(value, "", unit):
            return message
        return None

    def violations(self, value, path, unit=""):
        if not isinstance(value, dict):
            yield path, value, self.describe(unit)
            return
        for name, v in value.items():
            message = self.each.check(v, unit)
            if message is not None:
                yield f"{path}.{name}", v, message


@dataclasses.dataclass(frozen=True)
class OrNull(Bound):
    """null (None), or what `inner` allows."""

    inner: Bound

    def describe(self, unit: str = "") -> str:
        return f"null, or {self.inner.describe(unit)}"

    def check(self, value, unit: str = "") -> Optional[str]:
        if value is None:
            return None
        return None if self.inner.check(value, unit) is None else self.describe(unit)

    def violations(self, value, path, unit=""):
        if value is not None:
            for p, v, message in self.inner.violations(value, path, unit):
                yield p, v, f"null, or {message}"


@dataclasses.dataclass(frozen=True)
class Free(Bound):
    """Any value of the type: a text (`what` says which), or a list of texts (`many`)."""

    what: str = "a text"
    many: bool = False

    def describe(self, unit: str = "") -> str:
        return self.what

    def check(self, value, unit: str = "") -> Optional[str]:
        ok = (isinstance(value, list) and all(isinstance(v, str) for v in value)) \
            if self.many else isinstance(value, str)
        return None if ok else self.describe(unit)


@dataclasses.dataclass(frozen=True)
class Flag(Bound):
    """true or false."""

    def describe(self, unit: str = "") -> str:
        return "true or false"

    def check(self, value, unit: str = "") -> Optional[str]:
        return None if isinstance(value, bool) else self.describe(unit)


@dataclasses.dataclass(frozen=True)
class Nested(Bound):
    """A structure: a dataclass (its fields' own bounds), an optional one (null allowed)
    or a list of them (each element's fields)."""

    def describe(self, unit: str = "") -> str:
        return "its fields' bounds"

    def check(self, value, unit: str = "") -> Optional[str]:
        for _, _, message in self.violations(value, "", unit):
            return message
        return None

    def violations(self, value, path, unit=""):
        if value is None:
            return
        if isinstance(value, list):
            for i, v in enumerate(value):
                yield from violations(v, f"{path}[{i}]")
        else:
            yield from violations(value, path)


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """The declaration of one field of a type the project does not define (Drake's)."""

    doc: str
    unit: str
    bound: Bound


@dataclasses.dataclass(frozen=True)
class DrakeConfig(Bound):
    """One of Drake's config structs (`MultibodyPlantConfig`): documented by Drake
    (`url`); the project checks the fields in `checked` (name -> FieldSpec), the others go
    to Drake as they are."""

    url: str
    checked: dict = dataclasses.field(default_factory=dict)

    def describe(self, unit: str = "") -> str:
        return f"Drake's own; the project checks {', '.join(self.checked)}"

    def check(self, value, unit: str = "") -> Optional[str]:
        for _, _, message in self.violations(value, "", unit):
            return message
        return None

    def violations(self, value, path, unit=""):
        for name, s in self.checked.items():
            yield from s.bound.violations(getattr(value, name), f"{path}.{name}", s.unit)


_MISSING = dataclasses.MISSING


def spec(*, doc: str, unit: str, bound: Bound, default=_MISSING, default_factory=_MISSING):
    """A dataclass field with its declaration: `doc` (what it means), `unit` (SI; "1":
    dimensionless, "-": not a number), `bound` (what is allowed), and its default
    (`default` or `default_factory`, as dataclasses.field takes them)."""
    metadata = {DOC: doc, UNIT: unit, BOUND: bound}
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


# -- The walk.

def field_types(schema) -> dict:
    return typing.get_type_hints(schema)


def violations(obj, path: str = "") -> Iterator[tuple]:
    """(full dotted path, value, expected) of every field of the dataclass `obj` (and,
    recursively, of the structures it holds) whose value its bound refuses, in field
    order. `path`: obj's own path ("" for a Scenario)."""
    for f in dataclasses.fields(obj):
        bound = f.metadata.get(BOUND)
        if bound is None:
            continue
        where = f"{path}.{f.name}" if path else f.name
        yield from bound.violations(getattr(obj, f.name), where, f.metadata.get(UNIT, ""))


def first_violation(obj, path: str = "", skip=(), first=()) -> Optional[tuple]:
    """The first of `violations(obj, path)`, leaving out the top-level fields `skip` and
    walking the top-level fields `first` before the others."""
    fields = dataclasses.fields(obj)
    fields = [f for f in fields if f.name in first] + [f for f in fields
                                                       if f.name not in first]
    for f in fields:
        if f.name in skip or BOUND not in f.metadata:
            continue
        where = f"{path}.{f.name}" if path else f.name
        for found in f.metadata[BOUND].violations(getattr(obj, f.name), where,
                                                   f.metadata.get(UNIT, "")):
            return found
    return None


def check_fields(obj, path: str = "", skip=(), error=ScenarioError):
    """Raises `error.of_field` for the first field of `obj` its bound refuses."""
    found = first_violation(obj, path, skip)
    if found is not None:
        raise error.of_field(*found)


