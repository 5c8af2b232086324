"""Bench files: where they live, how one is found by name, read, checked and turned into a :class:`Bench`.

The reader of the TOML bench files (``models/*.toml``; docs/specs.md lists every key): each parameter a bare
number in its SI unit or a unit string through :mod:`pneuforce.units`, or a table ``{ value, provenance,
note }``; unknown and misplaced keys refused with a close-match suggestion; the values checked by the
parameter table of :mod:`pneuforce.model.params` when the :class:`Bench` is made.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import ParameterError, suggest, why_not_a_file
from .catalogue import apply_catalogue
from .params import (
    BENCH_META_KEYS,
    CATALOGUE_SPECS,
    CHOICE_KEYS,
    META_KEYS,
    OPTIONAL_DEFAULTS,
    OPTIONAL_DOCS,
    PARAM_NAMES,
    PROVENANCES,
    SPEC_BY_NAME,
    Bench,
    coerce_value,
    unknown_key_message,
)

__all__ = ["models_dir", "synthesis_dir", "list_benches", "bench_path", "load_bench", "bench_from_mapping"]


def models_dir() -> Path:
    """The folder of the shipped bench files."""
    env = os.environ.get("PNEUFORCE_MODELS")
    if env:
        return Path(env)
    pkg = Path(__file__).resolve().parent.parent  # the pneuforce package
    for cand in (pkg.parent / "models", pkg / "_models"):
        if cand.is_dir():
            return cand
    return pkg.parent / "models"


def synthesis_dir() -> Path:
    """The folder of the shipped job specs (tuning sweeps, MPC scenarios)."""
    pkg = Path(__file__).resolve().parent.parent
    for cand in (pkg.parent / "synthesis", pkg / "_synthesis"):
        if cand.is_dir():
            return cand
    return pkg.parent / "synthesis"


#: the ending of an uncertainty set's file beside its bench (docs/robustness.md RB1): not a bench
UNCERTAINTY_SUFFIX = "_uncertainty"


def list_benches() -> list[str]:
    """Names of the shipped bench files (the uncertainty sets beside them left out)."""
    return sorted(p.stem for p in models_dir().glob("*.toml") if not p.stem.endswith(UNCERTAINTY_SUFFIX))


def bench_path(name_or_path: str | os.PathLike) -> Path:
    """Resolve a bench name (``"bertolino2025"``) or a path to a TOML file."""
    if not isinstance(name_or_path, str | os.PathLike):
        raise ParameterError(f"bench = {name_or_path!r}: a {type(name_or_path).__name__}; give a shipped bench's name "
                             f"({', '.join(list_benches())}) or the path of a bench file (.toml)")
    if not str(name_or_path).strip():
        raise ParameterError(f"the bench name is empty; shipped benches: {', '.join(list_benches())}")
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or os.sep in str(name_or_path):
        if p.is_dir():
            raise ParameterError(f"bench {str(p)!r} is a folder; give a bench file (.toml) or a shipped name",
                                 source=str(p))
        why = why_not_a_file(p)
        if why:
            raise ParameterError(f"bench file {str(p)!r} {why}", source=str(p))
        return p
    cand = models_dir() / f"{name_or_path}.toml"
    if not cand.is_file():
        names = list_benches()
        hint = suggest(name_or_path, names, n=3)
        raise ParameterError(
            f"no bench named {str(name_or_path)!r}{hint} (shipped: {', '.join(names) or 'none'})"
        )
    return cand


def load_bench(name_or_path: str | os.PathLike, **overrides: Any) -> Bench:
    """Read and validate a bench file.

    Parameters
    ----------
    name_or_path : str or path
        A shipped bench name (see :func:`list_benches`) or the path of a TOML file.
    **overrides
        Values to change after reading (SI numbers or ``"<number> <unit>"``).

    Raises
    ------
    ParameterError
        Anything missing, unknown, mistyped or out of range; the message names the
        file, the key, the value, the unit and the allowed range.

    Examples
    --------
    >>> b = load_bench("bertolino2025")
    >>> b.P_s
    800000.0
    """
    path = bench_path(name_or_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))  # a byte-order mark is not TOML's: dropped
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"not valid TOML: {exc}", source=str(path)) from None
    except UnicodeDecodeError as exc:
        raise ParameterError(f"not UTF-8 text (byte {exc.start}: {exc.object[exc.start:exc.start + 1]!r}); save the "
                             "bench file as UTF-8", source=str(path)) from None
    bench = bench_from_mapping(data, source=str(path), name=path.stem)
    return bench.replace(**overrides) if overrides else bench


def bench_from_mapping(data: Mapping[str, Any], *, source: str = "<memory>", name: str = "unnamed") -> Bench:
    """Build a :class:`Bench` from the parsed content of a bench file."""
    if not isinstance(data, Mapping):
        raise ParameterError("a bench file must be a table of parameters", source=source)
    meta = data.get("bench", {})
    if not isinstance(meta, Mapping):
        raise ParameterError("[bench] must be a table (name, title, citation)", key="bench", source=source)
    for key in meta:
        if key in SPEC_BY_NAME or key in CHOICE_KEYS:
            raise ParameterError(
                f"{key} is written below the [bench] header, so TOML reads it as bench.{key} and it would be "
                "ignored; move it above [bench] (or put [bench] last)", key=key, source=source)
        if key not in BENCH_META_KEYS:
            raise ParameterError(f"unknown key {key!r} in [bench]{suggest(key, BENCH_META_KEYS)} (allowed: "
                                 f"{', '.join(BENCH_META_KEYS)})",
                                 key=key, source=source)
    values: dict[str, Any] = {}
    prov: dict[str, str] = {}
    notes: dict[str, str] = {}
    choices: dict[str, str] = {}
    for key, entry in data.items():
        if key in META_KEYS:
            continue
        if key in CHOICE_KEYS:
            raw = entry.get("value") if isinstance(entry, Mapping) else entry
            if isinstance(entry, Mapping):
                prov[key] = entry.get("provenance", "unspecified")
                notes[key] = str(entry.get("note", ""))
            if raw not in CHOICE_KEYS[key]:
                raise ParameterError(f"{key} = {raw!r}{suggest(raw, CHOICE_KEYS[key])}: must be one of "
                                     f"{', '.join(repr(c) for c in CHOICE_KEYS[key])}", key=key, source=source)
            choices[key] = raw
            continue
        if key not in SPEC_BY_NAME and key not in CATALOGUE_SPECS:
            raise ParameterError(unknown_key_message(key), key=key, source=source)
        spec = SPEC_BY_NAME[key] if key in SPEC_BY_NAME else CATALOGUE_SPECS[key][0]
        if isinstance(entry, Mapping):
            extra = set(entry) - {"value", "provenance", "note", "source"}
            if extra:
                raise ParameterError(
                    f"{key}: unknown field(s) {sorted(extra)}; allowed: value, provenance, note, source",
                    key=key, source=source,
                )
            if "value" not in entry:
                raise ParameterError(f"{key}: the table has no 'value'", key=key, source=source)
            raw = entry["value"]
            p = entry.get("provenance", "unspecified")
            if p not in PROVENANCES and p != "unspecified":
                raise ParameterError(
                    f"{key}: provenance {p!r} is not one of {', '.join(PROVENANCES)}", key=key, source=source
                )
            prov[key] = p
            note = entry.get("note", "")
            if not isinstance(note, str):
                raise ParameterError(f"{key}: note must be a string", key=key, source=source)
            notes[key] = note
        else:
            raw = entry
            prov[key] = "unspecified"
        values[key] = coerce_value(spec, raw, source)
    apply_catalogue(values, prov, notes, source, CATALOGUE_SPECS)
    for key, default in OPTIONAL_DEFAULTS.items():  # optional physics' values, stated as defaults
        if key not in values:
            values[key] = values.get(default, 293.15) if isinstance(default, str) else default
            prov[key] = "assumed"
            notes[key] = f"not in the bench file: the toolkit's default (docs/assumptions.md {OPTIONAL_DOCS[key]})"
    missing = [k for k in PARAM_NAMES if k not in values]
    if missing:
        raise ParameterError(f"missing parameter(s): {', '.join(missing)}", key=missing[0], source=source)
    return Bench(
        **values,
        **choices,
        name=str(meta.get("name", name)),
        source=source,
        title=str(meta.get("title", "")),
        provenance=prov,
        notes=notes,
    )
