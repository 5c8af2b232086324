"""Fitting the parameters the paper does not give to the figures it reports.

Section V reports, for its linear loop with its (unstated) PI gains: gain margin
17.5 dB, phase margin 87.5 deg, closed-loop bandwidth about 6.8 Hz; read as in
``docs/departures.md`` D7, the gain margin belongs to the phase crossover near 442 rad/s and
the phase margin to the gain crossover near 35.4 rad/s (see
:data:`~pneuforce.analysis.margins.PAPER_FIGURES`). :func:`fit_paper_margins` fits ``xi_n``,
``sigma_R``, ``K_p``, ``K_i`` and ``tau_d`` (``xi_R`` held) to the four margin figures by bounded
least squares on the secant loop, and reports the bandwidth it implies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputError
from ..model.benchfile import load_bench
from ..model.params import Bench
from .margins import PAPER_FIGURES, PAPER_TOLERANCES, compare_to_paper, loop_figures

__all__ = ["FitResult", "fit_paper_margins", "write_fitted", "write_values"]

FREE = ("xi_n", "sigma_R", "K_p", "K_i", "tau_d")
BOUNDS = {  # plausible ranges for this class of valve, sensor and digital loop
    "xi_n": (0.05, 2.0),
    "sigma_R": (500.0, 1e4),
    "K_p": (0.1, 100.0),
    "K_i": (0.0, 500.0),
    "tau_d": (1e-4, 5e-3),
}
SCALES = {"xi_n": 0.1, "sigma_R": 1000.0, "K_p": 1.0, "K_i": 5.0, "tau_d": 1e-3}


@dataclass(frozen=True)
class FitResult:
    """A fit: the fitted bench, the fitted values (SI), its loop figures and their comparison with the paper."""

    bench: Bench
    values: dict[str, float]
    figures: dict[str, float]
    comparison: dict[str, dict]
    cost: float


def fit_paper_margins(bench: Bench, free=FREE, include_bandwidth: bool = False, x0=None) -> FitResult:
    """Fit the unknown parameters to the paper's reported margins (secant model).

    Parameters
    ----------
    bench : Bench
        Starting values (and the fixed ones).
    free : sequence of str
        Parameters to fit (default ``xi_n, sigma_R, K_p, K_i, tau_d``).
    include_bandwidth : bool
        Also fit the 6.8 Hz bandwidth. It conflicts with the two crossovers: with a phase
        margin near 87.5 deg the loop behaves like ``omega_c/s`` near crossover and the
        -3 dB bandwidth sits just above ``omega_c``.
    """
    keys = [k for k in PAPER_FIGURES if include_bandwidth or k != "bandwidth_hz"]
    lo = np.array([BOUNDS[k][0] for k in free])
    hi = np.array([BOUNDS[k][1] for k in free])
    scale = np.array([SCALES[k] for k in free])
    start = np.clip(np.array([float(getattr(bench, k)) for k in free]) if x0 is None else np.asarray(x0, float),
                    lo, hi)

    def residual(v):
        try:
            fig = loop_figures(bench.replace(**dict(zip(free, v, strict=True))))
        except Exception:  # an unstable or degenerate trial point
            return np.full(len(keys), 1e3)
        r = []
        for k in keys:
            kind, tol = PAPER_TOLERANCES[k]
            val = fig[k]
            if not np.isfinite(val):
                r.append(1e3)
            elif kind == "abs":
                r.append((val - PAPER_FIGURES[k]) / tol)
            else:
                r.append(np.log(val / PAPER_FIGURES[k]) / tol)
        return np.array(r)

    sol = least_squares(residual, start, bounds=(lo, hi), x_scale=scale)
    values = dict(zip(free, sol.x.tolist(), strict=True))
    fitted = bench.replace(**values)
    figs = loop_figures(fitted)
    return FitResult(fitted, values, figs, compare_to_paper(figs), float(sol.cost))


def write_fitted(path, values: dict[str, float], command, *, source=None) -> None:
    """Write fitted values into a bench file (in place, or into ``path`` from the bench file ``source``), marking
    them ``fitted`` with the command (:func:`write_values`)."""
    write_values(path, values, command, source=source, provenance="fitted", label="fitted")


def write_values(path, values: dict[str, float], command, *, source=None, provenance="fitted", label=None) -> None:
    """Write values into a bench file (in place, or into ``path`` from the bench file ``source``) with their
    ``provenance`` (one for all, or one per key) and a note (``command``: one for all, or one per key; after
    ``label: `` when a label is given, replacing an earlier note of that label).

    Only the ``value``, ``provenance`` and ``note`` of the one-line inline tables of those keys change; the
    rest of the file (comments, order, notes of other keys) is kept. The new file is validated before it
    replaces the old one (docs/conventions.md U7): an invalid result leaves the old file as it was.
    """
    import re
    from pathlib import Path

    from ..outputs import atomic_path

    p = Path(path)
    lines = Path(source or path).read_text().splitlines()
    done = set()
    for i, line in enumerate(lines):
        m = re.match(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*)(\s*=\s*)\{(.*)\}\s*$", line)
        if not m or m.group(2) not in values:
            continue
        key = m.group(2)
        how = command[key] if isinstance(command, dict) else command  # one note for all, or one per key
        prov = provenance[key] if isinstance(provenance, dict) else provenance
        if label is not None:
            note = re.search(r'note\s*=\s*"([^"]*)"', m.group(4))
            text = note.group(1) if note else ""
            text = re.sub(rf";?\s*{label}:.*$", "", text).strip()
            text = (text + "; " if text else "") + f"{label}: {how}"
        else:
            text = how
        lines[i] = (f'{m.group(1)}{key}{m.group(3)}{{ value = {values[key]!r}, provenance = "{prov}", '
                    f'note = "{text}" }}')
        done.add(key)
    missing = set(values) - done
    if missing:
        raise InputError(f"{p}: no one-line entry for {sorted(missing)} to write the values into")
    with atomic_path(p) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
        load_bench(tmp)  # validates what was written, before it replaces the old file
