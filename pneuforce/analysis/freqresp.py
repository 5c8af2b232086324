"""Frequency responses, stability margins and bandwidth of linear loops.

Responses are evaluated vectorised over a frequency grid from the state-space
matrices (one complex solve per frequency, batched); crossings are refined with a
bracketing root search on the same evaluation. :func:`loop_margins` is checked in
the tests against python-control's ``stability_margins``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

__all__ = ["Margins", "freq_eval", "first_crossings", "loop_margins", "bandwidth", "bode_data", "bode_overlay",
           "peak_sensitivity"]


def _abcd(sys):
    return (np.asarray(sys.A, float), np.asarray(sys.B, float), np.asarray(sys.C, float),
            np.asarray(sys.D, float))


def freq_eval(sys, omega) -> np.ndarray:
    """SISO response ``H(j omega)`` of a state-space system, vectorised over ``omega`` [rad/s]; of a discrete one
    (``dt > 0``), ``H(exp(j omega dt))``.

    Uses the eigendecomposition of ``A`` when it is well conditioned, else batched solves.
    """
    A, B, C, D = _abcd(sys)
    w = np.atleast_1d(np.asarray(omega, float))
    dt = getattr(sys, "dt", 0)
    s = np.exp(1j * w * dt) if dt not in (0, None, True) and dt > 0 else 1j * w
    n = A.shape[0]
    if n == 0:
        return np.full(w.shape, D[0, 0], dtype=complex)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        cb = (C @ V)[0]
        vb = np.linalg.solve(V, B)[:, 0]
        return np.sum(cb * vb / (s[:, None] - lam[None, :]), axis=1) + D[0, 0]
    M = s[:, None, None] * np.eye(n)[None] - A[None]
    x = np.linalg.solve(M, np.broadcast_to(B[:, :1], (w.size, n, 1)))
    return (C[:1] @ x)[:, 0, 0] + D[0, 0]


@dataclass(frozen=True)
class Margins:
    """Stability margins and bandwidth (SI: dB, deg, rad/s, Hz)."""

    gain_margin_db: float
    phase_crossover_rad_s: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    bandwidth_hz: float = float("nan")
    ms: float = float("nan")

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def _grid(wmin=1e-2, wmax=1e5, n=4000):
    return np.logspace(np.log10(wmin), np.log10(wmax), n)


def first_crossings(lmag, ph):
    """The margins' crossing rule, one home for the scalar and the vectorised search: per row of a loop's
    log-magnitude ``lmag`` and unwrapped phase ``ph`` [rad] on a frequency grid, the grid interval of the first
    downward crossing of ``|L| = 1`` (``k``, found ``has``) and of the first crossing of -180 deg mod 360
    (``kq``, found ``hasp``, with the phase ``target`` [rad] crossed there)."""
    lmag, ph = np.atleast_2d(lmag), np.atleast_2d(ph)
    rows = np.arange(lmag.shape[0])
    down = (lmag[:, :-1] > 0) & (lmag[:, 1:] <= 0)
    has = down.any(axis=1)
    k = np.where(has, down.argmax(axis=1), 0)
    sh = np.floor((ph + np.pi) / (2 * np.pi))
    cr = sh[:, :-1] != sh[:, 1:]
    hasp = cr.any(axis=1)
    kq = np.where(hasp, cr.argmax(axis=1), 0)
    target = np.maximum(sh[rows, kq], sh[rows, kq + 1]) * 2 * np.pi - np.pi
    return k, has, kq, hasp, target


def loop_margins(L, omega=None) -> Margins:
    """Gain margin at the lowest phase crossover (-180 deg) and phase margin at the
    lowest gain crossover (|L| = 1) of a SISO loop transfer ``L``.

    The phase is unwrapped along the grid; crossings of ``-180 - k 360`` count as phase
    crossovers. Infinite gain margin (no phase crossover) is reported as ``inf``.
    """
    w = _grid() if omega is None else np.asarray(omega, float)
    H = freq_eval(L, w)
    mag = np.abs(H)
    ph = np.unwrap(np.angle(H))
    # gain crossover: first downward crossing of |L| = 1
    (k,), (has,), (kq,), (hasp,), (target,) = first_crossings(np.log(mag), ph)
    wgc, pm = np.nan, np.inf
    if has:
        f = lambda lw: np.log(np.abs(freq_eval(L, [np.exp(lw)])[0]))  # noqa: E731
        lw = brentq(f, np.log(w[k]), np.log(w[k + 1]), xtol=1e-12)
        wgc = float(np.exp(lw))
        phase = _phase_at(L, wgc, w, ph)
        pm = float(np.degrees(phase) + 180.0)
        pm = (pm + 180.0) % 360.0 - 180.0
    # phase crossover: phase passes -180 (mod 360)
    wpc, gm = np.nan, np.inf
    if hasp:
        def g(lw):
            return _phase_at(L, np.exp(lw), w, ph) - target

        lw = brentq(g, np.log(w[kq]), np.log(w[kq + 1]), xtol=1e-12)
        wpc = float(np.exp(lw))
        gm = float(-20.0 * np.log10(np.abs(freq_eval(L, [wpc])[0])))
    return Margins(gm, wpc, pm, wgc)


def _phase_at(L, wq, w, ph):
    """Unwrapped phase at ``wq``, continued from the grid's unwrapped phase."""
    k = int(np.clip(np.searchsorted(w, wq), 1, w.size - 1))
    ref = ph[k - 1]
    val = np.angle(freq_eval(L, [wq])[0])
    return val + 2 * np.pi * np.round((ref - val) / (2 * np.pi))


def bandwidth(T, omega=None, level_db: float = -3.0) -> float:
    """Closed-loop bandwidth [Hz]: the lowest frequency where ``|T|`` falls ``level_db``
    below its low-frequency value."""
    w = _grid(1e-3, 1e5, 4000) if omega is None else np.asarray(omega, float)
    mag_db = 20 * np.log10(np.abs(freq_eval(T, w)))
    ref = mag_db[0]
    d = mag_db - ref - level_db
    idx = np.nonzero((d[:-1] > 0) & (d[1:] <= 0))[0]
    if not idx.size:
        return float("nan")
    k = idx[0]

    def f(lw):
        return 20 * np.log10(np.abs(freq_eval(T, [np.exp(lw)])[0])) - ref - level_db

    return float(np.exp(brentq(f, np.log(w[k]), np.log(w[k + 1]), xtol=1e-12)) / (2 * np.pi))


def peak_sensitivity(L, omega=None) -> float:
    """``max |1/(1 + L(j omega))|`` over the grid."""
    w = _grid() if omega is None else np.asarray(omega, float)
    return float(np.max(1.0 / np.abs(1.0 + freq_eval(L, w))))


def bode_data(sys, omega) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude [dB] and unwrapped phase [deg] of a SISO system on ``omega``."""
    H = freq_eval(sys, omega)
    return 20 * np.log10(np.abs(H)), np.degrees(np.unwrap(np.angle(H)))


def bode_overlay(systems: dict, omega=None, title: str = ""):
    """Bode magnitude and phase of several SISO systems on one figure."""
    import matplotlib.pyplot as plt

    w = np.logspace(-1, 3, 500) if omega is None else np.asarray(omega)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    styles = ["-", "--", ":", "-."]
    for k, (name, sys) in enumerate(systems.items()):
        mag, ph = bode_data(sys, w)
        a1.semilogx(w, mag, styles[k % 4], label=name)
        a2.semilogx(w, ph, styles[k % 4], label=name)
    a1.set_ylabel("magnitude [dB]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("omega [rad/s]")
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
    a1.legend()
    fig.suptitle(title)
    fig.tight_layout()
    return fig
