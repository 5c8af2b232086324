"""Figures of the paper reproduced: Fig. 2 and Fig. 3 (flow curves, secants, tangents), Bode overlays.

Each function returns a matplotlib Figure; nothing is shown or saved here.
"""

from __future__ import annotations

import numpy as np

from ..model.flow import iso6358_mass_flow, secant_charge_flow, secant_discharge_flow
from ..model.params import Bench

__all__ = ["fig2_charging", "fig3_discharging", "save_figure", "write_png", "DPI"]  # bode_overlay: freqresp's


def __getattr__(name: str):
    """``bode_overlay``, still importable from here as before: :mod:`~pneuforce.analysis.freqresp`'s, imported on
    first use (the command line imports this module for ``save_figure`` before scipy's optimisers are needed)."""
    if name == "bode_overlay":
        from ..analysis.freqresp import bode_overlay

        return bode_overlay
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: the resolution of every figure the toolkit writes [dots per inch]
DPI = 110


def write_png(fig, path) -> None:
    """``fig`` as a PNG at :data:`DPI`, drawn once.

    ``tight_layout`` leaves a figure with a placeholder layout engine, and ``savefig`` draws a figure that has any
    layout engine twice: once unrendered, for a layout that a live engine (constrained layout) would redo, then for
    the pixels. A placeholder does nothing in that first draw, so it is removed first: the same bytes, the figure
    drawn once (a quarter of ``savefig``'s time; BENCHMARKS.md, the report's parts).
    """
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        fig.set_layout_engine(None)
    fig.savefig(path, dpi=DPI)


def save_figure(fig, path) -> None:
    """Write ``fig`` to ``path`` (the folder made if needed) at the toolkit's resolution, then close it."""
    from pathlib import Path

    import matplotlib.pyplot as plt

    from ..outputs import atomic_path

    try:
        with atomic_path(Path(path)) as tmp:  # written whole or not at all (docs/conventions.md U7)
            write_png(fig, tmp)
    finally:
        plt.close(fig)


def _flow(bench: Bench, p_up, p_down):
    return iso6358_mass_flow(p_up, p_down, bench.C_0, bench.b, bench.T, m=bench.m_sub, rho_ANR=bench.rho_ANR,
                             T_ANR=bench.T_ANR)


def fig2_charging(bench: Bench, tangent_slope: float | None = None):
    """Fig. 2: supply -> chamber 1 flow against ``P1`` at ``C_0``, with the secant of Eq. (10).

    ``tangent_slope`` [kg/(s Pa)] is ``dG1/dP1`` of the ISO 6358 law at ``P10`` (from the
    exact Jacobian, :func:`pneuforce.analysis.check.secant_check`); drawn when given.
    """
    import matplotlib.pyplot as plt

    P = np.linspace(bench.P_d, bench.P_s, 400)
    G = _flow(bench, bench.P_s, P)
    Gs = secant_charge_flow(bench.P_s, P, bench.C_0, bench.b_a, bench.rho_ANR)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(P / 1e5, G * 1e3, label="ISO 6358 (elliptic)", color="tab:blue")
    ax.plot(P / 1e5, Gs * 1e3, "--", label=f"secant, Eq. (10), b_a* = {bench.b_a:g}", color="tab:red")
    P10 = bench.P_10
    G10 = _flow(bench, bench.P_s, P10)
    if tangent_slope is not None:
        Pt = np.linspace(max(bench.P_d, P10 - 2e5), min(bench.P_s, P10 + 2e5), 50)
        ax.plot(Pt / 1e5, (G10 + tangent_slope * (Pt - P10)) * 1e3, ":", color="k", label="tangent at P10")
    ax.plot([P10 / 1e5], [G10 * 1e3], "ko", ms=4)
    ax.axvline(bench.b * bench.P_s / 1e5, color="0.7", lw=0.8)
    ax.set_xlabel("P1 [bar abs]")
    ax.set_ylabel("G1 [g/s]")
    ax.set_title(f"Charging flow, P_s = {bench.P_s / 1e5:g} bar, b = {bench.b:g}, C = C_0")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    return fig


def fig3_discharging(bench: Bench, tangent_slope: float | None = None):
    """Fig. 3: chamber 2 -> exhaust flow against ``P2`` at ``C_0``, with the secant of Eq. (14)."""
    import matplotlib.pyplot as plt

    P = np.linspace(bench.P_d, bench.P_s, 400)
    G = _flow(bench, P, bench.P_d)
    Gs = secant_discharge_flow(P, bench.P_d, bench.C_0, bench.b, bench.b_s, bench.rho_ANR)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(P / 1e5, G * 1e3, label="ISO 6358 (elliptic)", color="tab:blue")
    ax.plot(P / 1e5, Gs * 1e3, "--", label=f"secant, Eq. (14), b_s* = {bench.b_s:g}", color="tab:red")
    P20 = bench.P_20
    G20 = _flow(bench, P20, bench.P_d)
    if tangent_slope is not None:
        Pt = np.linspace(max(bench.P_d, P20 - 2e5), min(bench.P_s, P20 + 2e5), 50)
        ax.plot(Pt / 1e5, (G20 + tangent_slope * (Pt - P20)) * 1e3, ":", color="k", label="tangent at P20")
    ax.plot([P20 / 1e5], [G20 * 1e3], "ko", ms=4)
    ax.axvline(bench.P_d / bench.b / 1e5, color="0.7", lw=0.8)
    ax.set_xlabel("P2 [bar abs]")
    ax.set_ylabel("G2 [g/s]")
    ax.set_title(f"Discharging flow, P_d = {bench.P_d / 1e5:g} bar, b = {bench.b:g}, C = C_0")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_ylim(0, max(G.max(), 1e-12) * 1e3 * 1.3)
    fig.tight_layout()
    return fig
