"""The scenario's field reference, generated from the one place every field is declared
(systems/declared.py: `spec`, the bounds and the walk that validation uses): one Markdown
table per structure of the scenario, depth first in field order, with each field's full
dotted path, type, unit, default, bound and meaning. Written to
docs/reference/scenario-fields.md by ``python -m diagrams.scenario.reference --write``
(``--check`` exits 1 when the page is out of date; tests/test_schema.py checks it too).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import re
import sys
import typing

import numpy as np

from systems.declared import (
    BOUND,
    DOC,
    UNIT,
    Bound,
    DrakeConfig,
    Nested,
    as_array,
    field_types,
)

REFERENCE_PATH = pathlib.Path(__file__).resolve().parents[2] / "docs" / "reference" / \
    "scenario-fields.md"


def _inner_type(t):
    """The dataclass (or Drake struct) a field of type `t` holds (Optional[X], list[X]
    and X), else None."""
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is typing.Union:
        args = [a for a in args if a is not type(None)]
        return _inner_type(args[0]) if len(args) == 1 else None
    if origin is list and args:
        return _inner_type(args[0])
    if dataclasses.is_dataclass(t) or hasattr(t, "__fields__"):
        return t
    return None


def _element_suffix(t) -> str:
    """'[i]' for a list of structures, else ''."""
    if typing.get_origin(t) is typing.Union:
        args = [a for a in typing.get_args(t) if a is not type(None)]
        return _element_suffix(args[0]) if len(args) == 1 else ""
    return "[i]" if typing.get_origin(t) is list else ""


def schema_tables(schema) -> list[tuple[type, str]]:
    """[(dataclass or Drake struct, its path)] of `schema` and every structure below it,
    depth first in field order (each type once, at its first path)."""
    out, seen = [], set()

    def visit(t, path):
        if t in seen:
            return
        seen.add(t)
        out.append((t, path))
        if not dataclasses.is_dataclass(t):
            return
        hints = field_types(t)
        for f in dataclasses.fields(t):
            inner = _inner_type(hints[f.name])
            if inner is not None:
                where = f"{path}.{f.name}" if path else f.name
                visit(inner, where + _element_suffix(hints[f.name]))

    visit(schema, "")
    return out


def missing_declarations(schema) -> list[str]:
    """'path: what is missing' for every field below `schema` lacking a doc, a unit or a
    bound (a nested structure's field declared with Nested or DrakeConfig)."""
    missing = []
    for t, path in schema_tables(schema):
        if not dataclasses.is_dataclass(t):
            continue
        hints = field_types(t)
        for f in dataclasses.fields(t):
            where = f"{path}.{f.name}" if path else f.name
            lacks = [k for k in (DOC, UNIT, BOUND) if not f.metadata.get(k)]
            bound = f.metadata.get(BOUND)
            if bound is not None and not isinstance(bound, Bound):
                lacks.append("a Bound object as bound")
            inner = _inner_type(hints[f.name])
            if inner is not None and bound is not None and not isinstance(
                    bound, (Nested, DrakeConfig)):
                lacks.append("Nested or DrakeConfig as the bound of a structure")
            if isinstance(bound, DrakeConfig):
                for name, s in bound.checked.items():
                    if not (s.doc and s.unit and isinstance(s.bound, Bound)):
                        lacks.append(f"doc, unit and bound of {name}")
            if lacks:
                missing.append(f"{where}: {', '.join(lacks)}")
    return missing


# -- The reference page.

def _anchor(t) -> str:
    return t.__name__.lower()


def _type_text(t) -> str:
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is typing.Union:
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return f"{_type_text(inner[0])} or null"
    if origin is list:
        return f"list[{_type_text(args[0])}]"
    if origin is dict:
        return f"dict[{_type_text(args[0])}, {_type_text(args[1])}]"
    if dataclasses.is_dataclass(t) or hasattr(t, "__fields__"):
        return f"[{t.__name__}](#{_anchor(t)})"
    return getattr(t, "__name__", str(t))


def _value_text(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return ".inf" if v == math.inf else f"{v:g}"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return f'"{v}"' if v == "" or not re.fullmatch(r"[\w.:/-]+", v) else v
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_value_text(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        if v and all(isinstance(r, list) for r in v):
            A = np.asarray(v, float) if as_array(v) is not None else None
            if A is not None and A.ndim == 2 and A.shape[0] == A.shape[1] and np.all(
                    A == np.diag(np.diag(A))):
                return "diag(" + ", ".join(f"{x:g}" for x in np.diag(A)) + ")"
        return "[" + ", ".join(_value_text(x) for x in v) + "]"
    return repr(v)


def _default_text(f, t) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "(required)"
    if dataclasses.is_dataclass(value):
        return f"its fields' defaults ([{type(value).__name__}](#{_anchor(type(value))}))"
    if hasattr(type(value), "__fields__"):  # a Drake struct
        return f"[{type(value).__name__}](#{_anchor(type(value))}) below"
    return f"`{_value_text(value)}`"


def _cell(text: str) -> str:
    # An HTML-like tag (<mimic>, <package>) would vanish from the rendered page.
    return re.sub(r"<(?=[A-Za-z/!?])", "&lt;", str(text).replace("|", "\\|").replace("\n", " "))


def _bound_text(bound: Bound, t, unit: str) -> str:
    if isinstance(bound, Nested):
        inner = _inner_type(t)
        text = f"the fields of [{inner.__name__}](#{_anchor(inner)})"
        if typing.get_origin(t) is typing.Union:
            text = f"null, or {text}"
        elif typing.get_origin(t) is list:
            text = f"a list, each element {text}"
        return text
    if isinstance(bound, DrakeConfig):
        inner = _inner_type(t)
        return f"Drake's; the checked fields in [{inner.__name__}](#{_anchor(inner)})"
    return bound.text(unit)


def _doc_line(t) -> str:
    doc = (t.__doc__ or "").strip()
    return re.sub(r"(\w)- (\w)", r"\1-\2", " ".join(doc.split("\n\n")[0].split()))


HEADER = "| field | type | unit | default | bound | meaning |\n|---|---|---|---|---|---|\n"


def _dataclass_table(t, path) -> str:
    hints = field_types(t)
    rows = []
    for f in dataclasses.fields(t):
        where = f"{path}.{f.name}" if path else f.name
        m = f.metadata
        bound = m.get(BOUND)
        rows.append("| " + " | ".join(_cell(x) for x in (
            f"`{where}`", _type_text(hints[f.name]), m.get(UNIT, ""),
            _default_text(f, hints[f.name]),
            _bound_text(bound, hints[f.name], m.get(UNIT, "")) if bound else "",
            m.get(DOC, ""))) + " |")
    return HEADER + "\n".join(rows) + "\n"


def _drake_table(t, path, config: DrakeConfig, default) -> str:
    types = {f.name: f.type for f in t.__fields__}
    rows = []
    for name, s in config.checked.items():
        rows.append("| " + " | ".join(_cell(x) for x in (
            f"`{path}.{name}`", getattr(types.get(name), "__name__", "?"), s.unit,
            f"`{_value_text(getattr(default, name))}`", s.bound.text(s.unit), s.doc)) + " |")
    others = [n for n in types if n not in config.checked]
    text = (f"Drake's own type, documented by Drake: <{config.url}>. The project checks "
            f"the fields below (with the scenario's default); the others "
            f"({', '.join(f'`{n}`' for n in others)}) go to Drake as they are.\n\n")
    return text + HEADER + "\n".join(rows) + "\n"


def _drake_field(schema, t):
    """(DrakeConfig, the default instance) of the field holding Drake struct `t`."""
    for s, _ in schema_tables(schema):
        if not dataclasses.is_dataclass(s):
            continue
        for f in dataclasses.fields(s):
            bound = f.metadata.get(BOUND)
            if isinstance(bound, DrakeConfig) and _inner_type(field_types(s)[f.name]) is t:
                default = f.default_factory() if f.default_factory is not dataclasses.MISSING \
                    else f.default
                return bound, default
    raise LookupError(t)


def field_reference_markdown(schema=None) -> str:
    """The field reference: per structure (the Scenario first, then the ones it holds, in
    order of appearance) a table of every field's full dotted path, type, unit, default,
    bound and meaning, all from the declarations."""
    if schema is None:
        from diagrams.scenario.fields import Scenario

        schema = Scenario
    parts = [
        "# Scenario fields\n",
        "<!-- Generated by `python -m diagrams.scenario.reference --write` from the field "
        "declarations (diagrams/scenario/reference.py); do not edit by hand. -->\n",
        "Every field of a scenario, generated from its declaration beside the field "
        "(`spec(doc=..., unit=..., bound=...)`, `diagrams/scenario/reference.py`); the "
        "validation checks the same bounds (`diagrams/world/validation.py`), and a value "
        "outside one is refused with one message naming the field's full path, the value "
        "and what is allowed. Units: SI; `1` is a dimensionless number, `-` not a number. "
        "`[i]` stands for an element of a list. Checks that need the built robot or "
        "several fields at once (joint names, grasp geometry, which options combine, the "
        "initial grasp) are listed in `diagrams/world/validation.py` and `diagrams/scenario/options.py`."
        "\n",
    ]
    for t, path in schema_tables(schema):
        where = f" (`{path}`)" if path else ""
        module = t.__module__
        parts.append(f"## {t.__name__}\n")
        if dataclasses.is_dataclass(t):
            parts.append(f"`{module}.{t.__name__}`{where}: {_doc_line(t)}\n")
            parts.append(_dataclass_table(t, path))
        else:
            config, default = _drake_field(schema, t)
            parts.append(f"`{module}.{t.__name__}`{where}.\n")
            parts.append(_drake_table(t, path, config, default))
    return "\n".join(parts)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m diagrams.scenario.reference",
        description="Print the scenario field reference, or write it to "
                    "docs/reference/scenario-fields.md.")
    parser.add_argument("--write", action="store_true",
                        help=f"write {REFERENCE_PATH.relative_to(REFERENCE_PATH.parents[2])}")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when the committed reference is out of date")
    args = parser.parse_args(argv)
    text = field_reference_markdown()
    if args.check:
        current = REFERENCE_PATH.read_text() if REFERENCE_PATH.is_file() else ""
        if current != text:
            print(f"{REFERENCE_PATH} is out of date: run python -m diagrams.scenario.reference "
                  "--write", file=sys.stderr)
            return 1
        return 0
    if args.write:
        REFERENCE_PATH.parent.mkdir(parents=True, exist_ok=True)
        REFERENCE_PATH.write_text(text)
        print(f"wrote {REFERENCE_PATH}")
        return 0
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    # Run as the imported module: the declarations hold its Bound classes, not __main__'s.
    from diagrams.scenario import reference as schema_fields

    sys.exit(schema_fields.main())
