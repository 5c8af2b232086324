"""The margins of a bench: the loop's figures, and their comparison with the paper's Section V.

:func:`loop_figures` is the one place that turns a bench into its gain and phase margins,
crossovers and closed-loop bandwidth (on the secant or the Jacobian loop); the report, the CLI,
the fit and the sensitivities all call it.
"""

from __future__ import annotations

import numpy as np

from ..model.benchfile import load_bench
from ..model.params import Bench
from .freqresp import bandwidth, loop_margins
from .loop import loop_model
from .operating import stall_force

__all__ = ["PAPER_FIGURES", "PAPER_TOLERANCES", "PAPER_BENCH", "loop_figures", "compare_to_paper", "paper_scaled_force"]

#: the bench the paper's figures belong to
PAPER_BENCH = "bertolino2025"

#: Section V's reported figures (crossover frequencies read as in docs/departures.md D7)
PAPER_FIGURES = {
    "gain_margin_db": 17.5,
    "phase_margin_deg": 87.5,
    "gain_crossover_rad_s": 35.4,
    "phase_crossover_rad_s": 442.0,
    "bandwidth_hz": 6.8,
}
#: the tolerances the toolkit holds itself to (absolute for dB/deg, relative for frequencies)
PAPER_TOLERANCES = {
    "gain_margin_db": ("abs", 0.5),
    "phase_margin_deg": ("abs", 1.0),
    "gain_crossover_rad_s": ("rel", 0.05),
    "phase_crossover_rad_s": ("rel", 0.05),
    "bandwidth_hz": ("rel", 0.05),
}

def loop_figures(bench: Bench, model: str = "secant", *, ms: bool = False, loop=None) -> dict[str, float]:
    """Margins [dB, deg], crossovers [rad/s] and closed-loop bandwidth [Hz] of the bench's loop.

    ``ms=True`` adds the peak sensitivity ``ms``; ``loop``: the :class:`~pneuforce.analysis.loop.LoopModel` if the
    caller has built it already (``bench`` and ``model`` are then not used).
    """
    lm = loop if loop is not None else loop_model(bench, model)
    out = loop_margins(lm.L, ms=ms).to_dict()  # Ms from the margins' own grid (peak_sensitivity's)
    out["bandwidth_hz"] = bandwidth(lm.T)
    if not ms:
        out.pop("ms", None)
    return out


def compare_to_paper(figures: dict[str, float]) -> dict[str, dict]:
    """Per figure: paper value, ours, difference and whether it is within tolerance."""
    rows = {}
    for k, ref in PAPER_FIGURES.items():
        v = figures[k]
        kind, tol = PAPER_TOLERANCES[k]
        diff = v - ref if kind == "abs" else (v - ref) / ref
        rows[k] = {"paper": ref, "toolkit": v, "difference": diff, "kind": kind, "tolerance": tol,
                   "within": bool(np.isfinite(v) and abs(diff) <= tol)}
    return rows


def paper_scaled_force(bench: Bench, force: float = 1000.0) -> float:
    """``force`` [N] on the paper's bench, scaled by the ratio of the stall forces to ``bench``.

    The paper drives its bench with 1000 N (about 7 % of its stall force); another bench is driven
    as hard by the same fraction of its own stall force.
    """
    return force * stall_force(bench) / stall_force(load_bench(PAPER_BENCH))
