"""Parsing of values written with units in bench files (``"8 bar"``, ``"160 mm"``).

Every parameter has one SI unit; a value may be a bare number (taken as SI) or a
string ``"<number> <unit>"`` whose unit must be one of the spellings known for that
parameter's SI unit.
"""

from __future__ import annotations

import math
import re

__all__ = ["UNIT_FACTORS", "parse_quantity"]

# SI unit -> {spelling: factor to SI}
UNIT_FACTORS: dict[str, dict[str, float]] = {
    "Pa": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "mbar": 1e2, "hPa": 1e2},
    "m": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "um": 1e-6},
    "m^2": {"m^2": 1.0, "mm^2": 1e-6, "cm^2": 1e-4},
    "N": {"N": 1.0, "kN": 1e3, "daN": 10.0},
    "V": {"V": 1.0, "mV": 1e-3},
    "s": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "K": {"K": 1.0},
    "kg": {"kg": 1.0, "g": 1e-3},
    "rad/s": {"rad/s": 1.0, "Hz": 2.0 * math.pi},
    "1/s": {"1/s": 1.0, "Hz": 1.0},
    "m/s": {"m/s": 1.0, "mm/s": 1e-3},
    "N s/m": {"N s/m": 1.0, "N/(m/s)": 1.0, "kN s/m": 1e3},
    "N/m": {"N/m": 1.0, "kN/mm": 1e6, "N/mm": 1e3, "kN/m": 1e3},
    "m^3/(s Pa)": {"m^3/(s Pa)": 1.0, "dm^3/(s bar)": 1e-8, "l/(s bar)": 1e-8},
    "kg/m^3": {"kg/m^3": 1.0},
    "J/(kg K)": {"J/(kg K)": 1.0},
    "V/N": {"V/N": 1.0, "V/kN": 1e-3},
    "-": {"-": 1.0, "": 1.0},
}

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_QTY = re.compile(rf"^\s*({_NUM})\s*(.*?)\s*$")


def parse_quantity(value: object, si_unit: str) -> float:
    """Convert ``value`` to a float in ``si_unit``.

    Parameters
    ----------
    value : float, int or str
        A number (already SI) or ``"<number> <unit>"``.
    si_unit : str
        The SI unit of the parameter, a key of :data:`UNIT_FACTORS`.

    Raises
    ------
    TypeError
        ``value`` is neither a number nor a string (booleans are refused).
    ValueError
        The string does not parse, or its unit is not a spelling of ``si_unit``.

    Examples
    --------
    >>> parse_quantity("8 bar", "Pa")
    800000.0
    >>> parse_quantity(0.16, "m")
    0.16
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
        raise ValueError(f"cannot read {value!r} as '<number> <unit>'")
    number, unit = float(m.group(1)), m.group(2)
    table = UNIT_FACTORS.get(si_unit, {si_unit: 1.0})
    if unit == "" and si_unit != "-":
        return number
    if unit not in table:
        known = ", ".join(repr(k) for k in table if k)
        raise ValueError(f"unit {unit!r} is not a unit of {si_unit}; known spellings: {known}")
    return number * table[unit]
