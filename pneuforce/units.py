"""Quantities as users type them, on flags, in specs and in bench files (``"8 bar"``, ``"2 Hz"``, ``"100 ms"``).

The one units module of the toolkit (docs/conventions.md U1). Every quantity has one unit in which a bare
number is read: its SI unit, except a cycle frequency, which is in ``Hz`` (names that say ``omega`` are
angular, in ``rad/s``); a value may also be a string ``"<number> <unit>"``. The unit is parsed and
converted by pint, the unit library of scientific Python, so the spellings of catalogues and bench
sheets work: ``psi``, ``inch``/``in``, ``degC``, ``l/min``, ``kN/mm``, ``dm^3/(s bar)``. Two conventions of
the field are added on top:

* a cycle frequency (``Hz``, ``kHz``) given for an angular frequency (``rad/s``) is converted with
  ``2 pi``, and an angular one (``rad/s``, ``rpm``) given for a cycle frequency (``Hz``) with ``1 / (2 pi)``
  (pint treats the radian as dimensionless and would not);
* ``Nl`` (normal litre: a litre of air at the ANR reference conditions), so that catalogue flows
  in ``Nl/min`` convert to ``m^3/s`` (ANR).
"""

from __future__ import annotations

import functools
import math
import re
import tokenize

from .errors import InputError, suggest

__all__ = ["parse_quantity", "unit_registry", "EXAMPLES", "header_columns", "column_to_si", "range_text", "in_range"]

#: spellings shown in error messages, per SI unit of a parameter (pint accepts many more)
EXAMPLES: dict[str, tuple[str, ...]] = {
    "Pa": ("Pa", "kPa", "MPa", "bar", "mbar", "psi"),
    "m": ("m", "mm", "cm", "um", "in"),
    "m^2": ("m^2", "mm^2", "cm^2"),
    "N": ("N", "kN", "daN", "lbf"),
    "V": ("V", "mV"),
    "s": ("s", "ms", "us"),
    "K": ("K", "degC", "degF"),
    "kg": ("kg", "g", "lb"),
    "rad/s": ("rad/s", "Hz", "rpm"),
    "Hz": ("Hz", "kHz", "rad/s"),
    "1/s": ("1/s", "Hz"),
    "m/s": ("m/s", "mm/s"),
    "m/s^2": ("m/s^2", "mm/s^2"),
    "N s/m": ("N s/m", "kN s/m", "N/(m/s)"),
    "N/m": ("N/m", "N/mm", "kN/mm"),
    "m^3/(s Pa)": ("m^3/(s Pa)", "dm^3/(s bar)", "l/(s bar)"),
    "m^3/s": ("m^3/s", "l/min", "Nl/min"),
    "kg/m^3": ("kg/m^3", "g/l"),
    "J/(kg K)": ("J/(kg K)",),
    "V/N": ("V/N", "V/kN"),
    "-": ("-", "%"),
}

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan)"
_QTY = re.compile(rf"^\s*({_NUM})\s*(.*?)\s*$", re.IGNORECASE)


@functools.cache
def unit_registry():
    """The toolkit's pint registry (built on first use): pint's defaults plus the normal litre.

    pint parses its definition files at every start (0.3 s, a third of a command's bench loading); its own disk
    cache (``cache_folder``) keeps the parsed result, but it writes each file in place, so a process started beside
    the one writing (the test workers, a sweep's workers) could read half a file. The cache is therefore built in a
    folder of this process's own and published whole by one rename (:func:`_registry_cache`); one that cannot be
    read is set aside and the registry parsed afresh (docs/conventions.md U10).
    """
    import pint

    folder = _registry_cache(pint)
    try:
        ureg = pint.UnitRegistry(cache_folder=folder) if folder else pint.UnitRegistry()
    except Exception:  # a damaged cache (pickle, EOF, OS errors): without it, and not again
        _set_aside(folder)
        ureg = pint.UnitRegistry()
    ureg.define("normal_litre = liter = Nl = NL")
    return ureg


def _registry_cache(pint) -> str | None:
    """The folder of pint's parsed definitions, one per pint version and definition file (its size and time): built
    on first use in a temporary folder beside it and renamed into place complete; None where nothing can be kept
    (``PNEUFORCE_JIT_CACHE=off``, the toolkit's switch for its caches, or a folder that cannot be written)."""
    import os
    import shutil
    import tempfile
    from pathlib import Path

    env = os.environ.get("PNEUFORCE_JIT_CACHE", "")
    if env.lower() in ("0", "off"):
        return None
    try:
        defs = Path(pint.__file__).parent / "default_en.txt"
        st = defs.stat()
        root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pneuforce"
        folder = root / f"pint-{pint.__version__}-{st.st_size}-{st.st_mtime_ns}"
        if folder.is_dir():
            return str(folder)
        root.mkdir(parents=True, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=".pint-", dir=root)
        try:
            pint.UnitRegistry(cache_folder=tmp)  # parses and writes the cache, in this process's folder alone
            os.rename(tmp, folder)  # whole or not at all; another process's folder may have come first
        except OSError:
            pass
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return str(folder) if folder.is_dir() else None
    except OSError:
        return None


def _set_aside(folder: str | None) -> None:
    if folder:
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


def _known(si_unit: str) -> str:
    return ", ".join(repr(k) for k in EXAMPLES.get(si_unit, (si_unit,)))


def parse_quantity(value: object, si_unit: str) -> float:
    """Convert ``value`` to a float in ``si_unit``.

    Parameters
    ----------
    value : float, int or str
        A number (already SI) or ``"<number> <unit>"``.
    si_unit : str
        The SI unit of the parameter (``"Pa"``, ``"m^3/(s Pa)"``, ``"-"`` for a dimensionless one).

    Raises
    ------
    TypeError
        ``value`` is neither a number nor a string (booleans are refused).
    ValueError
        The string does not parse, its unit is unknown, or it is not a unit of ``si_unit``; the
        message says which and gives spellings that work.

    Examples
    --------
    >>> parse_quantity("8 bar", "Pa")
    800000.0
    >>> parse_quantity(0.16, "m")
    0.16
    >>> round(parse_quantity("20 degC", "K"), 2)
    293.15
    >>> round(parse_quantity("1 Hz", "rad/s"), 6)   # 2 pi rad/s
    6.283185
    >>> round(parse_quantity("12.566 rad/s", "Hz"), 3)  # a cycle frequency: 2 Hz
    2.0
    >>> parse_quantity("100 ms", "s")
    0.1
    """
    if isinstance(value, bool):
        raise TypeError(f"expected a number or a '<number> <unit>' string, got the boolean {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if not isinstance(value, str):
        raise TypeError(
            f"expected a number or a '<number> <unit>' string, got {type(value).__name__} {value!r}"
        )
    m = _QTY.match(value)
    if not m:
        raise InputError(f"cannot read {value!r} as '<number> <unit>'")
    number, unit = float(m.group(1)), m.group(2)
    if unit == "" or (unit == "-" and si_unit == "-"):
        return number
    import pint

    ureg = unit_registry()
    target = "dimensionless" if si_unit == "-" else si_unit
    try:
        q = ureg.Quantity(number, unit)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError, AttributeError, TypeError,
            ValueError, AssertionError, tokenize.TokenError, SyntaxError) as exc:  # pint's parser: "0)" -> TokenError
        hint = suggest(unit, sorted({s for v in EXAMPLES.values() for s in v}), n=3)
        raise InputError(f"unknown unit {unit!r}{hint} (a unit of {si_unit} is e.g. {_known(si_unit)})") from (
            exc if not isinstance(exc, pint.errors.UndefinedUnitError) else None)
    try:
        angular = "radian" in str(q.to_root_units().units)
        if si_unit == "rad/s" and not angular:
            # a cycle frequency for an angular one: 1 Hz = 2 pi rad/s
            return float(q.to("1/s").magnitude) * 2.0 * math.pi
        if si_unit == "Hz":
            # an angular frequency for a cycle one: 2 pi rad/s = 1 Hz
            return float(q.to("1/s").magnitude) / (2.0 * math.pi if angular else 1.0)
        return float(q.to(target).magnitude)
    except pint.errors.DimensionalityError:
        raise InputError(f"unit {unit!r} is not a unit of {si_unit}; e.g. {_known(si_unit)}") from None


def in_range(v: float, lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> bool:
    """``v`` is finite and lies in the interval (``lo_open``/``hi_open``: the bound itself is excluded)."""
    return math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)


def range_text(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False, unit: str = "") -> str:
    """The allowed interval as every message of the toolkit writes it: ``"(0, 1e6] Hz"``, ``"[1, 200]"``."""
    u = f" {unit}" if unit and unit != "-" else ""
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{u}"


_HEADER = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[(.*)\])?\s*")


def header_columns(columns) -> dict[str, tuple[object, str | None]]:
    """A table's columns by name, with the unit in their header: ``"P1 [bar]"`` -> ``{"P1": ("P1 [bar]",
    "bar")}``; a column without ``[...]`` has unit ``None`` (SI). The one reader of unit headers of data files
    (load-simulation profiles, recordings)."""
    out: dict[str, tuple[object, str | None]] = {}
    for col in columns:
        m = _HEADER.fullmatch(str(col))
        name, unit = (m.group(1), m.group(2).strip() if m.group(2) is not None else None) if m else (str(col).strip(),
                                                                                                        None)
        if name in out:
            raise InputError(f"column {name!r} appears twice")
        out[name] = (col, unit or None)
    return out


def column_to_si(values, unit: str | None, si_unit: str):
    """Samples in ``unit`` converted to ``si_unit`` (affine, for units with an offset such as ``degC``);
    ``None`` or the SI unit itself: unchanged. Raises ``ValueError`` naming the unit when it is unknown or of
    another quantity."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    if unit is None or unit == si_unit:
        return v
    one, zero = parse_quantity(f"1 {unit}", si_unit), parse_quantity(f"0 {unit}", si_unit)
    return v * (one - zero) + zero
