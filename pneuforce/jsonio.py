"""The one JSON writer of the toolkit: strict JSON (non-finite floats become ``null``), numpy made plain."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["plain", "dumps", "write_json"]


def plain(o):
    """A copy of ``o`` made of dicts, lists, str, int, float, bool and None only.

    numpy scalars and arrays become Python numbers and lists, complex numbers ``{"re", "im"}``,
    non-finite floats ``None`` (strict JSON has no NaN); dict keys become strings.

    Examples
    --------
    >>> plain({"a": np.float64(1.5), "b": [float("nan"), np.arange(2)], 3: 1j})
    {'a': 1.5, 'b': [None, [0, 1]], '3': {'re': 0.0, 'im': 1.0}}
    """
    if isinstance(o, dict):
        return {str(k): plain(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [plain(v) for v in o]
    if isinstance(o, np.ndarray):
        return plain(o.tolist())
    if isinstance(o, bool | np.bool_):
        return bool(o)
    if isinstance(o, int | np.integer):
        return int(o)
    if isinstance(o, float | np.floating):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, complex | np.complexfloating):
        return {"re": plain(float(o.real)), "im": plain(float(o.imag))}
    if o is None or isinstance(o, str):
        return o
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dumps(obj) -> str:
    """Strict JSON text of ``obj`` (indented)."""
    return json.dumps(plain(obj), indent=2, allow_nan=False)


def write_json(path: str | Path, obj) -> None:
    """Write ``obj`` as strict JSON to ``path``."""
    from .outputs import write_text

    write_text(path, dumps(obj) + "\n")  # atomically (docs/conventions.md U7)
