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

__all__ = ["Margins", "Response", "freq_eval", "batch_freq_eval", "modal_form", "modal_grid", "modal_at",
           "first_crossings", "margins_on_grid", "margins_from_curves", "loop_margins", "bandwidth", "bode_data",
           "bode_overlay", "peak_sensitivity"]


def _abcd(sys):
    return (np.asarray(sys.A, float), np.asarray(sys.B, float), np.asarray(sys.C, float),
            np.asarray(sys.D, float))


def _balance(A):
    """``(S^-1 A S, s)``: scipy's diagonal balancing (``matrix_balance``) with ``S = diag(s)``. Its permutation output
    is not used here, and for some matrices scipy casts a NaN into it with a RuntimeWarning: silenced for that."""
    from scipy.linalg import matrix_balance

    with np.errstate(invalid="ignore"):
        Ab, (s, _) = matrix_balance(A, permute=False, separate=True)
    return Ab, s


class Response:
    """The SISO response of one state-space system at any points, balanced once (:func:`freq_eval`'s rule).

    :func:`freq_eval` builds one for each call; the margins' and the bandwidth's root searches evaluate the same
    system at a grid, then at a few dozen single points, and build one for all of them (the balancing was most of
    a single point's cost). Each call gives exactly what :func:`freq_eval` gives for the same points."""

    def __init__(self, sys):
        A, B, C, D = _abcd(sys)
        dt = getattr(sys, "dt", 0)
        self.discrete = dt not in (0, None, True) and dt > 0
        self.dt = float(dt) if self.discrete else 0.0
        self.n = A.shape[0]
        self.D = D[0, 0]
        if self.n:
            A, sc = _balance(A)
            self.A, self.B, self.C = A, (B / sc[:, None])[:, :1], (C * sc[None, :])[:1]
            self.eye = np.eye(self.n)

    def direct(self, z):
        """``C (zI - A)^-1 B + D`` by one solve a point (batched)."""
        M = z[:, None, None] * self.eye[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.B, (z.size, self.n, 1)))
        return (self.C @ x)[:, 0, 0] + self.D

    def __call__(self, omega) -> np.ndarray:
        w = np.atleast_1d(np.asarray(omega, float))
        if self.n == 0:
            return np.full(w.shape, self.D, dtype=complex)
        s = np.exp(1j * w * self.dt) if self.discrete else 1j * w
        if w.size <= 16:
            return self.direct(s)
        A, B, C, D = self.A, self.B, self.C, self.D
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) < 1e8:
            cb = (C @ V)[0]
            vb = np.linalg.solve(V, B)[:, 0]
            terms = cb * vb / (s[:, None] - lam[None, :])
            H = np.sum(terms, axis=1) + D
            k = np.unique(np.linspace(0, w.size - 1, 8).astype(int))
            ref = self.direct(s[k])
            if np.all(np.abs(H[k] - ref) <= 1e-9 * np.abs(ref) + 1e-12 * np.max(np.abs(ref))):
                # where the terms cancel to more than 3.5 of the 15.7 digits (a high-order roll-off), solved directly
                lost = np.abs(H) * 1e-9 < 1e3 * np.finfo(float).eps * (np.sum(np.abs(terms), axis=1) + abs(D))
                if lost.any():
                    H[lost] = self.direct(s[lost])
                return H
        return self.direct(s)

    def at(self, w: float) -> complex:
        """The response at one frequency [rad/s]."""
        return self(np.array([w]))[0]


def freq_eval(sys, omega) -> np.ndarray:
    """SISO response ``H(j omega)`` of a state-space system, vectorised over ``omega`` [rad/s]; of a discrete one
    (``dt > 0``), ``H(exp(j omega dt))``.

    On a grid (more than 16 points) through the eigendecomposition of ``A`` after a diagonal balancing (scipy's
    ``matrix_balance``: the response is unchanged; the loops' states in Pa beside states in m^3/(s Pa) left every
    eigenvector basis ill-conditioned, and every call took the slow path), checked against direct solves at eight
    of its points: where the modal sum loses digits (clustered poles, as a sampled loop's near z = 1) to more than
    1e-9 of the response (plus 1e-12 of its largest value), and at a few points, by direct solves; so are the
    points where the sum's terms cancel beyond what its rounding leaves 1e-9 of (far down a high-order roll-off).
    One system at many calls: :class:`Response`.
    """
    return Response(sys)(omega)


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


def _interp_log(w, a, b, ya, yb, target):
    """log-frequency interpolation of the crossing of y = target between grid points a and b (rows without a
    crossing, where ``ya == yb``, give NaN and are masked by the caller)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = (target - ya) / (yb - ya)
        return np.exp(np.log(w[a]) + t * (np.log(w[b]) - np.log(w[a])))


def margins_on_grid(w, L, ph=None, T=None) -> dict[str, np.ndarray]:
    """Margins of many loops at once from their responses on one grid (the vectorised form of
    :func:`loop_margins`, the same crossing rule :func:`first_crossings`): rows of ``L`` (complex, cases x
    frequencies), their unwrapped phase ``ph`` [rad] if already known, and the closed loops ``T`` for the -3 dB
    bandwidth (NaN without). Crossings are interpolated in log frequency: the grid's accuracy (0.2 % in frequency
    on 500 points over 6.5 decades near smooth crossings). Returns arrays ``gain_margin_db,
    phase_crossover_rad_s, phase_margin_deg, gain_crossover_rad_s, ms, bandwidth_hz``."""
    L = np.atleast_2d(L)
    ph = np.unwrap(np.angle(L), axis=1) if ph is None else np.atleast_2d(ph)
    tdb = None if T is None else 20 * np.log10(np.abs(np.atleast_2d(T)))
    return margins_from_curves(w, np.log(np.abs(L)), ph, tdb, np.max(1.0 / np.abs(1.0 + L), axis=1))


def margins_from_curves(w, lmag, ph, tdb, ms) -> dict[str, np.ndarray]:
    """:func:`margins_on_grid` from the curves it reads: ``lmag = ln|L|``, the unwrapped phase ``ph`` [rad], the
    closed loops' ``tdb = 20 log10|T|`` (None: no bandwidth) on the grid ``w``, and the peaks ``ms`` of ``|S|``
    (per case); :func:`~pneuforce.analysis.loopgrid.loop_curves` gives all of them in one compiled pass."""
    n = lmag.shape[0]
    rows = np.arange(n)
    k, has, kq, hasp, target = first_crossings(lmag, ph)
    wgc = np.where(has, _interp_log(w, k, k + 1, lmag[rows, k], lmag[rows, k + 1], 0.0), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(has, -lmag[rows, k] / (lmag[rows, k + 1] - lmag[rows, k]), 0.0)
        tq = np.where(hasp, (target - ph[rows, kq]) / (ph[rows, kq + 1] - ph[rows, kq]), 0.0)
    ph_gc = ph[rows, k] + t * (ph[rows, k + 1] - ph[rows, k])
    pm = np.full(n, np.inf)
    pm[has] = (np.degrees(ph_gc[has]) + 360.0) % 360.0 - 180.0
    wpc = np.where(hasp, _interp_log(w, kq, kq + 1, ph[rows, kq], ph[rows, kq + 1], target), np.nan)
    lm_pc = lmag[rows, kq] + tq * (lmag[rows, kq + 1] - lmag[rows, kq])
    gm = np.where(hasp, -20.0 / np.log(10.0) * lm_pc, np.inf)
    out = {"gain_margin_db": gm, "phase_crossover_rad_s": wpc, "phase_margin_deg": pm, "gain_crossover_rad_s": wgc,
           "ms": ms, "bandwidth_hz": np.full(n, np.nan)}
    if tdb is not None:  # the -3 dB point relative to the low-frequency gain
        d = tdb - tdb[:, :1] + 3.0
        below = (d[:, :-1] > 0) & (d[:, 1:] <= 0)
        hasb = below.any(axis=1)
        kb = np.where(hasb, below.argmax(axis=1), 0)
        out["bandwidth_hz"] = np.where(hasb, _interp_log(w, kb, kb + 1, d[rows, kb], d[rows, kb + 1], 0.0),
                                       np.nan) / (2 * np.pi)
    return out


def modal_form(A, B, C, D, shared_balance: bool = False) -> dict:
    """The pieces :func:`batch_freq_eval` evaluates many single-input state spaces of one size from: after a
    diagonal balancing of each ``A`` (one for all with ``shared_balance``), its eigenvalues ``lam`` (cases, n), the
    residues ``res`` (cases, outputs, n) of ``C V diag(1/(s - lambda)) V^-1 B`` and ``D`` (cases, outputs); ``good``
    marks the cases whose eigenvectors are well conditioned (their condition number in the 1-norm below 1e10), the
    balanced ``A, B, C`` are kept for the others' direct solves. Every entry has the cases first, so a selection of
    cases is a selection of rows."""
    A, B, C, D = (np.array(x, float) for x in (A, B, C, D))
    if C.ndim == 2:
        C, D = C[:, None, :], D[:, None]
    if shared_balance:
        s = _balance(A[0])[1]
        A, B, C = A * (s[None, None, :] / s[None, :, None]), B / s, C * s
    for i in range(0 if shared_balance else A.shape[0]):  # a diagonal similarity per case (states of Pa beside
        A[i], s = _balance(A[i])  # states of m^3/(s Pa))
        B[i], C[i] = B[i] / s, C[i] * s
    lam, V = np.linalg.eig(A)
    try:  # the condition number in the 1-norm from the inverse the residues need anyway (within a factor n of
        Vi = np.linalg.inv(V)  # the 2-norm's, which an SVD a case costs half the eigendecomposition's time for)
        with np.errstate(invalid="ignore", over="ignore"):
            good = np.abs(V).sum(axis=1).max(axis=1) * np.abs(Vi).sum(axis=1).max(axis=1) < 1e10
    except np.linalg.LinAlgError:  # an exactly singular basis in the batch: the slower path for all
        good, Vi = np.linalg.cond(V) < 1e10, None
    res = np.zeros(C.shape, complex)
    if good.any():
        if Vi is None:
            right = np.linalg.solve(V[good], B[good][..., None].astype(complex))[..., 0]
        else:
            right = np.einsum("kij,kj->ki", Vi[good], B[good])
        res[good] = np.matmul(C[good], V[good]) * right[:, None, :]
    return {"lam": lam, "res": res, "D": D, "good": good, "A": A, "B": B, "C": C}


def modal_grid(form: dict, s) -> np.ndarray:
    """The responses of :func:`modal_form`'s cases on one grid of points ``s`` (``j w``): (cases, outputs, points)."""
    lam, res, D, good = form["lam"], form["res"], form["D"], form["good"]
    out = np.empty((lam.shape[0], res.shape[1], s.size), complex)
    if good.any():
        poles = 1.0 / (s[None, :, None] - lam[good][:, None, :])  # (cases, points, n)
        out[good] = np.einsum("kpj,kwj->kpw", res[good], poles) + D[good][:, :, None]
    for i in np.flatnonzero(~good):
        A, B, C = form["A"][i], form["B"][i], form["C"][i]
        M = s[:, None, None] * np.eye(A.shape[0])[None] - A[None]
        X = np.linalg.solve(M, np.broadcast_to(B, (s.size, B.size))[..., None])[..., 0]
        out[i] = (X @ C.T).T + D[i][:, None]
    return out


def modal_at(form: dict, s) -> np.ndarray:
    """The response of each of :func:`modal_form`'s cases at its own point ``s`` (cases,): (cases, outputs)."""
    s = np.asarray(s, complex)
    lam, res, D, good = form["lam"], form["res"], form["D"], form["good"]
    out = np.einsum("kpj,kj->kp", res, 1.0 / (s[:, None] - lam)) + D
    bad = np.flatnonzero(~good)
    if bad.size:
        A, B, C = form["A"][bad], form["B"][bad], form["C"][bad]
        M = s[bad, None, None] * np.eye(A.shape[1])[None] - A
        X = np.linalg.solve(M, B[..., None].astype(complex))[..., 0]
        out[bad] = np.einsum("kpn,kn->kp", C, X) + D[bad]
    return out


def batch_freq_eval(A, B, C, D, omega, shared_balance: bool = False) -> np.ndarray:
    """Responses of many single-input state spaces of one size at ``s = j omega``: ``A`` (cases, n, n), ``B``
    (cases, n), ``C`` (cases, n) or, for several outputs, (cases, outputs, n), ``D`` (cases,) or (cases, outputs);
    returns (cases, frequencies) or (cases, outputs, frequencies). Through each ``A``'s eigenvectors, ``C V
    diag(1/(j w - lambda)) V^-1 B + D``, one eigen-decomposition a case for all its outputs, after a diagonal
    balancing of each ``A`` (scipy's ``matrix_balance``: the response is unchanged, the eigenvectors well
    conditioned); a case whose eigenvectors are still ill-conditioned (a near-defective ``A``, condition above
    1e10) is evaluated by direct solves instead (:func:`modal_form`, :func:`modal_at` for one point a case). With
    ``shared_balance`` the first case's balancing serves all (a batch of samples about one bench: one scaling fits
    them, and the per-case balancing was a Python loop)."""
    out = modal_grid(modal_form(A, B, C, D, shared_balance), 1j * np.asarray(omega, float))
    return out[:, 0] if np.ndim(C) == 2 else out


def loop_margins(L, omega=None, ms: bool = False) -> Margins:
    """Gain margin at the lowest phase crossover (-180 deg) and phase margin at the
    lowest gain crossover (|L| = 1) of a SISO loop transfer ``L``; with ``ms``, the peak sensitivity
    (:func:`peak_sensitivity`) from the same grid's response.

    The phase is unwrapped along the grid; crossings of ``-180 - k 360`` count as phase
    crossovers. Infinite gain margin (no phase crossover) is reported as ``inf``.
    """
    w = _grid() if omega is None else np.asarray(omega, float)
    R = L if isinstance(L, Response) else Response(L)
    H = R(w)
    mag = np.abs(H)
    ph = np.unwrap(np.angle(H))
    # gain crossover: first downward crossing of |L| = 1
    (k,), (has,), (kq,), (hasp,), (target,) = first_crossings(np.log(mag), ph)
    wgc, pm = np.nan, np.inf
    if has:
        f = lambda lw: np.log(np.abs(R.at(np.exp(lw))))  # noqa: E731
        lw = brentq(f, np.log(w[k]), np.log(w[k + 1]), xtol=1e-12)
        wgc = float(np.exp(lw))
        phase = _phase_at(R, wgc, w, ph)
        pm = float(np.degrees(phase) + 180.0)
        pm = (pm + 180.0) % 360.0 - 180.0
    # phase crossover: phase passes -180 (mod 360)
    wpc, gm = np.nan, np.inf
    if hasp:
        def g(lw):
            return _phase_at(R, np.exp(lw), w, ph) - target

        lw = brentq(g, np.log(w[kq]), np.log(w[kq + 1]), xtol=1e-12)
        wpc = float(np.exp(lw))
        gm = float(-20.0 * np.log10(np.abs(R.at(wpc))))
    return Margins(gm, wpc, pm, wgc, ms=_peak_sensitivity(H) if ms else float("nan"))


def _phase_at(R, wq, w, ph):
    """Unwrapped phase at ``wq``, continued from the grid's unwrapped phase (``R``: a :class:`Response`)."""
    k = int(np.clip(np.searchsorted(w, wq), 1, w.size - 1))
    ref = ph[k - 1]
    val = np.angle(R.at(wq))
    return val + 2 * np.pi * np.round((ref - val) / (2 * np.pi))


def bandwidth(T, omega=None, level_db: float = -3.0) -> float:
    """Closed-loop bandwidth [Hz]: the lowest frequency where ``|T|`` falls ``level_db``
    below its low-frequency value."""
    w = _grid(1e-3, 1e5, 4000) if omega is None else np.asarray(omega, float)
    R = T if isinstance(T, Response) else Response(T)
    mag_db = 20 * np.log10(np.abs(R(w)))
    ref = mag_db[0]
    d = mag_db - ref - level_db
    idx = np.nonzero((d[:-1] > 0) & (d[1:] <= 0))[0]
    if not idx.size:
        return float("nan")
    k = idx[0]

    def f(lw):
        return 20 * np.log10(np.abs(R.at(np.exp(lw)))) - ref - level_db

    return float(np.exp(brentq(f, np.log(w[k]), np.log(w[k + 1]), xtol=1e-12)) / (2 * np.pi))


def peak_sensitivity(L, omega=None) -> float:
    """``max |1/(1 + L(j omega))|`` over the grid."""
    w = _grid() if omega is None else np.asarray(omega, float)
    return _peak_sensitivity(freq_eval(L, w))


def _peak_sensitivity(H) -> float:
    """``max |1/(1 + L)|`` of a loop's response ``H`` on a grid: the rule :func:`peak_sensitivity` and
    ``loop_margins(..., ms=True)`` share."""
    return float(np.max(1.0 / np.abs(1.0 + H)))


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
