"""Reading a scenario file into a Scenario with messages that name the bad field: the
kinds of every field checked before Drake's loader (which does not always name the field),
the unknown field's closest known name, and the closest scenario name
(diagrams/world/validation.py `load_runs` then validates what it loaded)."""

import dataclasses
import difflib
import typing

from pydrake.common.yaml import yaml_dump, yaml_load_file, yaml_load_typed

from diagrams.scenario.fields import Scenario, load_scenario
from systems.declared import ScenarioError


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
