"""The toolkit's spec files (job specs, MPC scenarios, load-simulation profiles) and flags: one schema, one reader.

Every spec kind is described declaratively, as :class:`Table` s of :class:`Field` s (name, quantity kind,
range, default, one-line doc); :func:`read_table` is the one reader of a table: unknown keys are refused with
a close-match suggestion, each value is read through the one units module (a unit string, or a bare number
in the field's unit, docs/conventions.md U1) and checked against its range, and every message names the file,
the table, the key, the value and what is allowed. The same :class:`Field` checks a command-line flag
(:func:`pneuforce.app.argtypes.flag`), so a flag and a spec key of one quantity read alike.
``pneuforce spec KIND`` prints a kind's schema; docs/specs.md is tested against it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import InputError, JobSpecError, suggest, why_not_a_file
from .units import in_range, parse_quantity, range_text

__all__ = ["suggest", "check_keys", "read_toml", "Field", "Table", "SpecKind", "read_table", "read_spec", "REQUIRED",
           "schema_markdown", "quantity"]

#: a field's default when the key must be given
REQUIRED = object()

_TYPES = ("number", "integer", "bool", "string", "choice", "numbers", "integers", "choices", "path")


@dataclass(frozen=True)
class Field:
    """One key of a spec table (or one flag): its type, unit, range, default and a one-line doc.

    ``type`` is ``number`` (a quantity: a bare number in ``unit``, or a unit string), ``integer``, ``bool``,
    ``string``, ``choice`` (one of ``choices``), a list -- ``numbers`` (quantities; ``unit`` may name one
    unit per entry, ``"N, Pa, Pa"``), ``integers`` or ``choices`` -- of ``length`` = (min, max) entries (max
    ``None``: no limit), or ``path`` (a file, relative to the spec's folder). ``default`` is the value when the key is
    absent (``None``: unset; :data:`REQUIRED`: must be given).
    """

    name: str
    type: str = "number"
    unit: str = ""
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    default: Any = None
    doc: str = ""
    choices: tuple = ()
    length: tuple | None = None

    def __post_init__(self):
        if self.type not in _TYPES:
            raise ValueError(f"Field {self.name}: type {self.type!r} is not one of {_TYPES}")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def allowed(self) -> str:
        """What the field takes, as the messages and the schema print it."""
        if self.type == "bool":
            return "true or false"
        if self.type == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        n = "" if self.length is None else (f"{self.length[0]}" if self.length[0] == self.length[1]
                                            else f"{self.length[0]} or more" if self.length[1] is None
                                            else f"{self.length[0]} to {self.length[1]}")
        n = n + " " if n else ""
        if self.type == "choices":
            return f"a list of {n}entries from " + ", ".join(repr(c) for c in self.choices)
        if self.type in ("string", "path"):
            return "a string" if self.type == "string" else "a file path (relative to the spec's folder)"
        rng = range_text(self.lo, self.hi, self.lo_open, self.hi_open, self.unit)
        if self.type == "integer":
            return f"a whole number in {rng}"
        if self.type == "integers":
            return f"a list of {n}whole numbers in {rng}"
        if self.type == "numbers":
            return f"a list of {n}values in {rng}"
        return rng

    def _quantity(self, v, label: str, unit: str | None = None) -> float:
        unit = self.unit if unit is None else unit
        try:
            x = parse_quantity(v, unit or "-")
        except (TypeError, ValueError) as exc:
            raise InputError(f"{label} = {v!r}: {exc}; allowed {self.allowed()}") from None
        if not in_range(x, self.lo, self.hi, self.lo_open, self.hi_open):
            shown = repr(v) if isinstance(v, str) else f"{v!r}{' ' + unit if unit and unit != '-' else ''}"
            rng = range_text(self.lo, self.hi, self.lo_open, self.hi_open, unit)
            raise InputError(f"{label} = {shown}: allowed {rng}")
        return x

    def _integer(self, v, label: str) -> int:
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int) or not in_range(v, self.lo, self.hi, self.lo_open,
                                                                             self.hi_open):
            raise InputError(f"{label} = {v!r}: expected {self.allowed()}")
        return v

    def read(self, v, label: str | None = None):
        """The value in the field's unit (SI, or Hz for a cycle frequency), or ``InputError`` naming it."""
        label = label or self.name
        if self.type == "bool":
            if not isinstance(v, bool):
                raise InputError(f"{label} = {v!r}: expected true or false")
            return v
        if self.type in ("string", "path"):
            if not isinstance(v, str) or (self.type == "path" and not v):
                raise InputError(f"{label} = {v!r}: expected {self.allowed()}")
            return v
        if self.type == "choice":
            if v not in self.choices:
                raise InputError(f"{label} = {v!r}{suggest(v, self.choices)}: {self.allowed()}")
            return v
        if self.type == "integer":
            return self._integer(v, label)
        if self.type in ("numbers", "integers", "choices"):
            n_lo, n_hi = self.length or (0, None)
            if not isinstance(v, list | tuple) or len(v) < n_lo or (n_hi is not None and len(v) > n_hi):
                raise InputError(f"{label} = {v!r}: expected {self.allowed()}")
            if self.type == "integers":
                return tuple(self._integer(x, label) for x in v)
            if self.type == "choices":
                for x in v:
                    if x not in self.choices:
                        raise InputError(f"{label} = {v!r}: {x!r}{suggest(x, self.choices)} is not one of "
                                         + ", ".join(repr(c) for c in self.choices))
                return tuple(v)
            units = [u.strip() for u in self.unit.split(",")] if "," in self.unit else [self.unit] * len(v)
            return tuple(self._quantity(x, label, u) for x, u in zip(v, units, strict=False))
        return self._quantity(v, label)


@dataclass(frozen=True)
class Table:
    """One table of a spec: its fields, or, with ``kinds``, the fields of each ``kind = ...``."""

    name: str
    fields: tuple = ()
    doc: str = ""
    kinds: dict = field(default_factory=dict)   # kind -> tuple of Field
    default_kind: str | None = None
    required: bool = False
    free: bool = False   # any keys (bench overrides: checked by the bench reader)
    subtables: tuple = ()  # names of the tables nested in this one (read on their own)

    def fields_of(self, kind: str | None = None) -> tuple:
        return self.fields + (tuple(self.kinds.get(kind, ())) if kind is not None else ())

    def keys(self) -> tuple:
        out = [f.name for f in self.fields] + (["kind"] if self.kinds else []) + list(self.subtables)
        for fs in self.kinds.values():
            out += [f.name for f in fs if f.name not in out]
        return tuple(out)


@dataclass(frozen=True)
class SpecKind:
    """A kind of spec file: its top-level fields and its tables (the schema ``pneuforce spec KIND`` prints)."""

    name: str
    title: str          # as messages name a file of the kind: "MPC spec"
    doc: str
    top: tuple          # top-level fields (name, description)
    tables: tuple       # Table s; a dotted name ("scenario.setpoint") is nested

    def table(self, name: str) -> Table:
        return next(t for t in self.tables if t.name == name)


def quantity(name: str, value, unit: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
             hi_open: bool = False) -> float:
    """One argument of the Python API read as the command line reads its flag: a number in ``unit`` or a unit
    string (``"1 s"``, ``"1 kN"``), checked against its range; ``InputError`` naming the argument, the value as
    given, the unit and the range (the same words as a flag's or a spec key's, :class:`Field`)."""
    if isinstance(value, bool) or not isinstance(value, int | float | str) and not hasattr(value, "__float__"):
        raise InputError(f"{name} = {value!r}: expected a number in {unit} or a unit string "
                         f"(e.g. '1 {unit}'), allowed {range_text(lo, hi, lo_open, hi_open, unit)}")
    if not isinstance(value, str):
        value = float(value)
    return Field(name, unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open).read(value)


def check_keys(table, allowed, where: str, source: str) -> None:
    """``JobSpecError`` unless ``table`` is a table whose keys are all in ``allowed``."""
    if not isinstance(table, dict):
        raise JobSpecError(f"{source}: [{where}] must be a table, got {table!r}")
    for k in table:
        if k not in allowed:
            raise JobSpecError(f"{source}: unknown key {k!r} in [{where}]{suggest(k, allowed)} (allowed: "
                               f"{', '.join(sorted(map(str, allowed)))})")


def read_table(data, table: Table, source: str, where: str | None = None, *, fill: bool = True) -> dict:
    """The values of one spec table, read and checked by its schema (docs/conventions.md U3).

    Unknown keys are refused with a suggestion, a missing required key is named, every value is read in
    its field's unit and range; with ``fill`` the absent keys take their defaults (an unset default,
    ``None``, is left out). A table with kinds returns its ``kind`` too. Errors are ``JobSpecError`` naming
    the file, the table, the key, the value and what is allowed.
    """
    where = where or table.name
    if not isinstance(data, dict):
        raise JobSpecError(f"{source}: [{where}] must be a table, got {data!r}")
    if table.free:
        return dict(data)
    kind = None
    if table.kinds:
        check_keys(data, table.keys(), where, source)
        kind = data.get("kind", table.default_kind)
        if kind not in table.kinds:
            raise JobSpecError(f"{source}: [{where}] kind = {kind!r}{suggest(kind, table.kinds)}: must be one of "
                               f"{', '.join(table.kinds)}")
        fields = table.fields_of(kind)
        check_keys({k: v for k, v in data.items() if k != "kind"}, tuple(f.name for f in fields),
                   f"{where}, kind = {kind}", source)
    else:
        fields = table.fields
        check_keys(data, table.keys(), where, source)
    out: dict = {"kind": kind} if kind is not None else {}
    for f in fields:
        if f.name in data:
            try:
                out[f.name] = f.read(data[f.name], f"[{where}] {f.name}")
            except InputError as exc:
                raise JobSpecError(f"{source}: {exc}") from None
        elif f.required:
            raise JobSpecError(f"{source}: [{where}]{' kind = ' + repr(kind) if kind else ''} needs {f.name!r} "
                               f"({f.doc}; {f.allowed()})")
        elif fill and f.default is not None:
            out[f.name] = f.default
    return out


def read_toml(path, kind: str) -> tuple[Path, dict]:
    """The parsed file, or ``JobSpecError`` saying that it is missing or not TOML."""
    from .budget import MAX_SPEC_BYTES, BudgetError, format_bytes

    p = Path(path)
    why = why_not_a_file(p)
    if why:
        raise JobSpecError(f"{kind} {str(p)!r} {why}")
    size = p.stat().st_size
    if size > MAX_SPEC_BYTES:  # refused from its size, before it is parsed (docs/conventions.md U8)
        raise BudgetError(f"{kind} {str(p)!r} is {format_bytes(size)}, beyond the {format_bytes(MAX_SPEC_BYTES)} a "
                          "spec file holds; put long sampled signals in a CSV or Parquet file (a load-simulation "
                          "[motion] or [force] of kind = \"file\"), or fewer samples")
    try:
        return p, tomllib.loads(p.read_text(encoding="utf-8-sig"))  # a byte-order mark dropped
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise JobSpecError(f"{p}: not valid TOML: {exc}") from None


def _nested(data: dict, name: str):
    for part in name.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def read_spec(path, spec: SpecKind) -> tuple[Path, dict]:
    """Read a spec file by its schema: ``(path, values)``, ``values[""]`` the top-level fields and
    ``values[table]`` each table's values (:func:`read_table`; an absent optional table: its defaults)."""
    p, data = read_toml(path, spec.title)
    src = str(p)
    check_keys(data, [f.name for f in spec.top] + [t.name for t in spec.tables if "." not in t.name],
               "top level", src)
    missing = [t.name for t in spec.tables if t.required and _nested(data, t.name) is None]
    if missing:
        need = ", ".join(f"[{t.name}]" for t in spec.tables if t.required)
        raise JobSpecError(f"{src}: no [{'] or ['.join(missing)}] table; a {spec.title} needs {need} "
                           f"(pneuforce spec {spec.name} lists every key)")
    out = {"": read_table({k: v for k, v in data.items() if k in {f.name for f in spec.top}},
                          Table("top level", spec.top), src)}
    for t in spec.tables:
        raw = _nested(data, t.name)
        out[t.name] = read_table({} if raw is None else raw, t, src)
    return p, out


def _default_text(f: Field) -> str:
    if f.required:
        return "required"
    if f.default is None:
        return "unset"
    if isinstance(f.default, bool):
        return "true" if f.default else "false"
    if isinstance(f.default, float | int):
        return f"{f.default:g}{' ' + f.unit if f.unit and f.unit != '-' else ''}"
    if isinstance(f.default, tuple | list):
        return "[" + ", ".join(f"{x:g}" if isinstance(x, float | int) else repr(x) for x in f.default) + "]"
    return repr(f.default)


def _field_rows(fields) -> list[str]:
    return [f"| `{f.name}` | {f.unit or '-'} | {f.allowed()} | {_default_text(f)} | {f.doc} |" for f in fields]


def schema_markdown(spec: SpecKind) -> str:
    """The schema of a spec kind as a Markdown section (what ``pneuforce spec KIND`` prints)."""
    head = "| key | unit | allowed | default | meaning |\n|---|---|---|---|---|"
    lines = [f"## `{spec.name}`: {spec.title}", "", spec.doc, ""]
    if spec.top:
        lines += ["Top level:", "", head, *_field_rows(spec.top), ""]
    for t in spec.tables:
        lines += [f"### [{t.name}]{' (required)' if t.required else ''}", "", t.doc, ""]
        if t.free:
            continue
        if t.fields:
            lines += [head, *_field_rows(t.fields), ""]
        for kind, fs in t.kinds.items():
            dflt = " (the default)" if kind == t.default_kind else ""
            lines += [f"`kind = \"{kind}\"`{dflt}:", ""]
            lines += ([head, *_field_rows(fs)] if fs else ["(no other keys)"]) + [""]
    return "\n".join(lines).rstrip() + "\n"
