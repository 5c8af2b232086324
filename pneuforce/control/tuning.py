"""PI design on the linear loop models, and its check on the nonlinear plant.

The loop without the controller, ``G(j w) = D(j w) P_fb(j w)`` (delay and plant
``V_ref -> V_fb``), and the forward path to the force, ``D P_F``, are evaluated once on a
frequency grid. Every candidate PI ``K_p (1 + 1/(T_i s))`` then costs one multiply per
frequency, so margins, bandwidth and peak sensitivity are computed for whole arrays of
candidates at once (:func:`batch_margins`). The final design's margins are confirmed on the loop's state
space by :func:`~pneuforce.analysis.freqresp.loop_margins` (exact crossings by root finding; python-control's
``stability_margins`` agrees with it on the paper's bench, tests/test_tuning.py, but goes through transfer
function polynomials that overflow for plants with lines).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np

from ..analysis.fig4 import block_jw, closed_loop_jw
from ..analysis.freqresp import bandwidth, freq_eval, loop_margins, margins_on_grid, peak_sensitivity
from ..analysis.loop import LoopModel
from ..analysis.protocol import Result
from ..analysis.sinestream.estimator import fundamental
from ..errors import InputError, PneuforceError, renamed
from ..model.pi import pi_tf_coefficients, tracking_time
from .schema import TARGET_FIELDS

__all__ = ["TuningError", "LoopResponse", "batch_margins", "tune_pi", "TuningResult", "verify_nonlinear",
           "check_targets", "TARGET_RANGES", "TARGET_FIELDS", "sampled_pi_check", "below_targets",
           "NonlinearMetrics", "confirmed_margins", "hold_targets", "CONFIRM_OMEGA", "step_response", "STEP_TIME",
           "STEP_DT"]


class TuningError(PneuforceError, ValueError):
    """The targets cannot all be met; ``binding`` names the target that cannot be satisfied."""

    def __init__(self, message: str, binding: str):
        self.binding = binding
        super().__init__(message)


DEFAULT_OMEGA = np.logspace(-2, 4.5, 500)

#: deprecated: (unit, lo, hi, lo_open, hi_open) of each target; TARGET_FIELDS is the one home
TARGET_RANGES = {k: (f.unit if f.unit != "-" else "", f.lo, f.hi, f.lo_open, f.hi_open)
                 for k, f in TARGET_FIELDS.items()}
#: how close the confirmed design must come to a target: the crossover target's (a fixed crossover is not scaled to
#: the margins, so its margins are read at that crossover); the bandwidth objective's margins meet the targets
#: exactly (:func:`hold_targets`), so its slack for gm, pm and ms is nil
TARGET_SLACK = {"gm": 0.05, "pm": 0.2, "ms": 0.01, "crossover": 0.01}


def check_targets(**targets) -> dict:
    """The targets (``gm`` [dB], ``pm`` [deg], ``ms``, ``crossover`` [rad/s]; numbers or unit strings) in their
    units, or ``InputError`` naming the first that is out of its range; ``None`` means no target."""
    return {name: None if v is None else TARGET_FIELDS[name].read(v, f"target {name}") for name, v in targets.items()}


@dataclass(frozen=True)
class LoopResponse:
    """``G = D P_fb`` and ``F = D P_F`` of a loop on a frequency grid [rad/s]."""

    omega: np.ndarray
    G: np.ndarray
    F: np.ndarray
    K_tf: float

    @functools.cached_property
    def phase_G(self) -> np.ndarray:
        """Unwrapped phase of ``G`` [rad]."""
        return np.unwrap(np.angle(self.G))

    @classmethod
    def of(cls, loop: LoopModel, omega=None) -> LoopResponse:
        w = DEFAULT_OMEGA if omega is None else np.asarray(omega, float)
        Dl = freq_eval(loop.delay, w)
        return cls(w, Dl * freq_eval(loop.plant[1, 0], w), Dl * freq_eval(loop.plant[0, 0], w), loop.K_tf)


def pi_response(kp, ki, w) -> np.ndarray:
    """``C(j w)`` of the PI of :mod:`pneuforce.model.pi` for (broadcast) arrays of gains and frequencies."""
    re, im = block_jw(pi_tf_coefficients(kp, ki), w)
    return re + 1j * im


def batch_margins(resp: LoopResponse, kp, ki, closed_loop: bool = True) -> dict[str, np.ndarray]:
    """Margins, crossovers, -3 dB bandwidth and Ms for arrays of PI gains (vectorised).

    Returns arrays ``gain_margin_db, phase_crossover_rad_s, phase_margin_deg,
    gain_crossover_rad_s, bandwidth_hz, ms`` of the broadcast shape of ``kp, ki``. The
    crossings are located on the grid and interpolated in log frequency; accuracy is
    that of the grid (500 points over 6.5 decades: about 0.2 % in frequency near smooth crossings).
    ``closed_loop=False`` skips the bandwidth (NaN) for speed.
    """
    kp, ki = np.broadcast_arrays(np.asarray(kp, float), np.asarray(ki, float))
    shape = kp.shape
    kp, ki = kp.reshape(-1, 1), ki.reshape(-1, 1)
    w = resp.omega
    C = pi_response(kp, ki, w[None, :])
    L = C * resp.G[None, :]
    # the PI's phase lies in (-90, 0] deg, so the loop phase unwraps with G's (computed once)
    ph = resp.phase_G[None, :] + np.angle(C)
    T = closed_loop_jw(resp.K_tf, C * resp.F[None, :], L) if closed_loop else None
    out = margins_on_grid(w, L, ph, T)
    return {k: v.reshape(shape) for k, v in out.items()}


def _old_name(old: str, new: str, value):
    import warnings

    warnings.warn(f"TuningResult.{old} is now called {new}; the old name goes in the next release", DeprecationWarning,
                  stacklevel=3)
    return value


@dataclass(frozen=True)
class TuningResult(Result):
    """A PI design and what it achieves on the linear loop (margins confirmed on its state space).

    A design, not a run: it answers ``summary()``, ``to_frame()`` (one row) and ``to_json()`` of the result
    protocol (docs/conventions.md U6); its loop's plots are :func:`~pneuforce.analysis.freqresp.bode_data`'s.
    """

    K_p: float
    K_i: float
    gain_margin_db: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    phase_crossover_rad_s: float
    bandwidth_hz: float
    ms: float
    model: str
    targets: dict

    @property
    def T_aw(self) -> float:
        """The anti-windup tracking time designed with the gains [s] (:func:`~pneuforce.model.pi.tracking_time`)."""
        return tracking_time(self.K_p, self.K_i) if self.K_i > 0 else math.inf

    @property
    def kp(self) -> float:
        """Deprecated: ``K_p`` (docs/conventions.md U2)."""
        return _old_name("kp", "K_p", self.K_p)

    @property
    def ki(self) -> float:
        """Deprecated: ``K_i`` (docs/conventions.md U2)."""
        return _old_name("ki", "K_i", self.K_i)

    @property
    def t_aw(self) -> float:
        """Deprecated: ``T_aw`` (docs/conventions.md U2)."""
        return _old_name("t_aw", "T_aw", self.T_aw)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["T_aw"] = self.T_aw
        return out

    def summary(self) -> dict:
        """The gains, the margins, the bandwidth and the targets: :meth:`to_dict`."""
        return self.to_dict()

    def to_frame(self):
        """The design as a one-row table (the targets left out)."""
        import pandas as pd

        return pd.DataFrame([{k: v for k, v in self.to_dict().items() if k != "targets"}])


def _feasible(mg, gm_min, pm_min, ms_max):
    # a stable loop of this kind has positive margins (an encirclement shows as a negative one)
    ok = (mg["gain_margin_db"] > 0) & (mg["phase_margin_deg"] > 0)
    if gm_min is not None:
        ok &= mg["gain_margin_db"] >= gm_min
    if pm_min is not None:
        ok &= mg["phase_margin_deg"] >= pm_min
    if ms_max is not None:
        ok &= mg["ms"] <= ms_max
    return ok


def tune_pi(loop: LoopModel, *, gm: float | None = 10.0, pm: float | None = 60.0, ms: float | None = None,
            crossover: float | None = None, ti_range=(1e-3, 10.0), n_ti: int = 30, omega=None,
            confirm: bool = True, also: tuple = ()) -> TuningResult:
    """Design a PI for ``loop``.

    Objectives:

    * default: maximise the closed-loop bandwidth subject to ``GM >= gm`` [dB],
      ``PM >= pm`` [deg] and ``Ms <= ms``;
    * ``crossover = w`` [rad/s]: gain crossover at ``w`` with the strongest integral action
      (smallest ``T_i``) that keeps the margins.

    ``confirm=True`` recomputes the final margins on the loop's state space (exact crossings, see
    :func:`_finish`) and, for the bandwidth objective, scales both gains down (the integral time kept) until the
    confirmed margins meet the targets exactly on ``loop`` and on every loop of ``also`` (the other linear models
    the design must hold on, e.g. the Jacobian beside the secant; :func:`hold_targets`): the search reads its
    crossings off a grid, which over-reads a margin by up to a few hundredths of a dB. ``False`` reports the grid
    figures (for batch sweeps).

    Raises
    ------
    TuningError
        The targets cannot all be met; the message says which one binds and what is reachable.

    Examples
    --------
    >>> from pneuforce import load_bench
    >>> from pneuforce.analysis.loop import loop_model
    >>> r = tune_pi(loop_model(load_bench("bertolino2025"), "secant"), gm=10, pm=60)
    >>> r.gain_margin_db >= 10 - 0.05 and r.phase_margin_deg >= 60 - 0.2
    True
    """
    t = check_targets(gm=gm, pm=pm, ms=ms, crossover=crossover)
    gm, pm, ms, crossover = t["gm"], t["pm"], t["ms"], t["crossover"]
    resp = LoopResponse.of(loop, omega)
    if crossover is not None and not resp.omega[0] < crossover < resp.omega[-1]:
        raise InputError(f"target crossover = {crossover:g} rad/s: outside the design grid "
                         f"({resp.omega[0]:g}, {resp.omega[-1]:.6g}) rad/s")
    ti = np.logspace(np.log10(ti_range[0]), np.log10(ti_range[1]), n_ti)
    targets = {"gm_db": gm, "pm_deg": pm, "ms": ms, "crossover_rad_s": crossover}
    if crossover is not None:
        G = freq_eval(loop.delay, [crossover])[0] * freq_eval(loop.plant[1, 0], [crossover])[0]
        kp = 1.0 / (np.abs(pi_response(1.0, 1.0 / ti, crossover)) * abs(G))
        ki = kp / ti
        mg = batch_margins(resp, kp, ki)
        ok = _feasible(mg, gm, pm, ms)
        if not ok.any():
            pure_p_pm = 180.0 + math.degrees(np.angle(G))
            limit = {"gm": mg["gain_margin_db"].max(), "pm": mg["phase_margin_deg"].max(), "ms": mg["ms"].min()}
            binding = _binding(mg, gm, pm, ms)
            raise TuningError(
                f"no PI crosses over at {crossover:g} rad/s with the targets: {binding} binds "
                f"(best reachable there: GM {limit['gm']:.3g} dB, PM {limit['pm']:.3g} deg, Ms {limit['ms']:.3g}; "
                f"a pure P controller would have PM {pure_p_pm:.3g} deg)", binding)
        i = int(np.argmax(ok))  # smallest feasible T_i: strongest integral action
        return _met(_finish(loop, float(kp[i]), float(ki[i]), targets, resp if not confirm else None))
    kp, t_i = _widest_bandwidth(resp, ti, gm, pm, ms, tuple(LoopResponse.of(lp, omega) for lp in also))
    kp, ki = float(kp), float(kp / t_i)
    if not confirm:
        return _met(_finish(loop, kp, ki, targets, resp))
    return _held(loop, also, kp, ki, targets, gm, pm, ms)


def _held(loop: LoopModel, also, kp: float, ki: float, targets: dict, gm, pm, ms) -> TuningResult:
    """The search's gains scaled to meet the targets exactly at the confirmed margins on ``loop`` and every loop of
    ``also`` (:func:`hold_targets`), or ``TuningError`` naming the target missed and its model."""
    try:
        scale = hold_targets((loop, *also), kp, ki, gm=gm, pm=pm, ms=ms)
    except TuningError:  # no scale meets them: the confirmed figures of the search's gains say which target misses
        scale = 1.0
    r = _met(_finish(loop, kp * scale, ki * scale, targets), strict=True)
    for other in also:  # the same targets, no slack, on every other model the design must hold on
        _met(_finish(other, r.K_p, r.K_i, targets), strict=True)
    return r


def _widest_bandwidth(resp: LoopResponse, ti, gm, pm, ms, others=()) -> tuple[float, float]:
    """``(K_p, T_i)`` of the widest bandwidth on ``resp`` meeting the targets on the grid, on ``resp`` and every
    response of ``others`` (the other models the design must hold on); ``TuningError`` when none does.

    The PI's phase -atan(1/(w T_i)) does not depend on K_p; where |L| falls
    monotonically, the gain crossover moves up with K_p, so the best K_p for a T_i puts the crossover
    at the highest frequency where the phase still leaves `pm` and |L| there still leaves `gm` at the
    phase crossover: a closed form on the grid, for all T_i at once. Feasibility need not be monotonic
    in K_p (the phase dips and recovers), which this handles; Ms, and any T_i where |L| is not
    monotonic, go through a grid scan with bisection instead.
    """
    n_ti = ti.size
    best = None if others else _closed_form(resp, ti, gm, pm, ms)
    if ms is not None and not others:  # Ms trades K_p against T_i: scan as well and keep the better design
        alt = _scan(resp, ti, np.logspace(-3, 3.5, 18), gm, pm, ms)
        if alt is not None and (best is None or alt[2] > best[2]):
            best = alt
    i = int(np.argmin(np.abs(ti - best[1]))) if best is not None else None
    if best is None:
        best = _scan(resp, ti, np.logspace(-3, 3.5, 27), gm, pm, ms, others)
        if best is None:
            mg = batch_margins(resp, np.full(n_ti, 1e-3), 1e-3 / ti, False)
            binding = _binding(mg, gm, pm, ms)
            raise TuningError(f"no PI gains meet the targets: {binding} binds", binding)
        i = int(np.argmin(np.abs(ti - best[1])))
    ti2 = np.logspace(np.log10(ti[max(i - 1, 0)]), np.log10(ti[min(i + 1, n_ti - 1)]), 21)
    best2 = (None if others else _closed_form(resp, ti2, gm, pm, ms)) or _scan(
        resp, ti2, np.logspace(-3, 3.5, 27), gm, pm, ms, others)
    if best2 is not None and best2[2] > best[2]:
        best = best2
    kp, t_i, _ = best
    return kp, t_i


def confirmed_margins(loop: LoopModel, K_p: float, K_i: float) -> dict:
    """The margins of ``loop`` with the PI ``(K_p, K_i)`` as every design figure of the toolkit is confirmed:
    :func:`~pneuforce.analysis.freqresp.loop_margins` on 6,000 points from 1e-5 rad/s (below the crossover the
    integrator puts there for small gains) with each crossing refined by root finding, Ms from
    :func:`~pneuforce.analysis.freqresp.peak_sensitivity` and the -3 dB bandwidth of the closed loop [Hz]."""
    lm = loop.with_gains(K_p, K_i)
    m = loop_margins(lm.L, CONFIRM_OMEGA).to_dict()
    m["ms"] = float(peak_sensitivity(lm.L))
    m["bandwidth_hz"] = float(bandwidth(lm.T))
    return {k: float(v) for k, v in m.items()}


#: the grid the confirmed margins start from [rad/s] (each crossing then refined by root finding)
CONFIRM_OMEGA = np.logspace(-5, 5, 6000)


def _holds(m: dict, gm, pm, ms) -> bool:
    """The confirmed margins meet the targets, and the loop crosses over at all (a gain so small that ``|L| < 1``
    down to 1e-5 rad/s has an infinite phase margin and no bandwidth: no design)."""
    return (math.isfinite(m["gain_crossover_rad_s"]) and (gm is None or m["gain_margin_db"] >= gm)
            and (pm is None or m["phase_margin_deg"] >= pm) and (ms is None or m["ms"] <= ms)
            and m["gain_margin_db"] > 0 and m["phase_margin_deg"] > 0)


def hold_targets(loops, K_p: float, K_i: float, *, gm=None, pm=None, ms=None, halvings: int = 30) -> float:
    """The largest scale ``s`` in (0, 1] of both gains (``T_i = K_p/K_i`` kept) at which the confirmed margins
    (:func:`confirmed_margins`) of every loop meet the targets; 1 when they already do.

    The gain margin in dB falls by exactly ``20 log10 s`` under the scale (the phase crossover does not move), so
    its share is a closed form; the phase margin and Ms move with the gain crossover and are found by bisection in
    ``log s`` to 2^-30 of the first bracket. ``TuningError`` when no scale down to 1e-3 meets them."""
    loops = tuple(loops)
    s = 1.0
    if gm is not None:  # closed form: GM(s) = GM(1) - 20 log10 s
        worst = min(confirmed_margins(lp, K_p, K_i)["gain_margin_db"] for lp in loops)
        if worst < gm:
            s = 10.0 ** ((worst - gm) / 20.0) * (1.0 - 1e-9)

    def ok(scale):
        return all(_holds(confirmed_margins(lp, K_p * scale, K_i * scale), gm, pm, ms) for lp in loops)

    if ok(s):
        return s
    lo, hi = s * 1e-3, s
    if not ok(lo):
        names = ", ".join(lp.name for lp in loops)
        raise TuningError(f"no scale of the gains K_p = {K_p:.4g}, K_i = {K_i:.4g} meets the targets on the {names} "
                          "loops", "pm")
    for _ in range(halvings):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _met(r: TuningResult, strict: bool = False) -> TuningResult:
    """The design, or ``TuningError`` when the confirmed figures miss a target by more than the grid's slack (by
    anything at all with ``strict``, the bandwidth objective's margins, which :func:`hold_targets` met exactly);
    the message names the model the figures are of."""
    t = r.targets
    slack = {k: 0.0 for k in TARGET_SLACK} if strict else TARGET_SLACK
    misses = []
    if t["gm_db"] is not None and r.gain_margin_db < t["gm_db"] - slack["gm"]:
        misses.append(("gm", f"GM >= {t['gm_db']:g} dB (reached {r.gain_margin_db:.4g} dB on the {r.model} model)"))
    if t["pm_deg"] is not None and r.phase_margin_deg < t["pm_deg"] - slack["pm"]:
        misses.append(("pm", f"PM >= {t['pm_deg']:g} deg (reached {r.phase_margin_deg:.4g} deg on the {r.model} "
                             "model)"))
    if t["ms"] is not None and r.ms > t["ms"] + slack["ms"]:
        misses.append(("ms", f"Ms <= {t['ms']:g} (reached {r.ms:.4g} on the {r.model} model)"))
    c = t["crossover_rad_s"]
    if c is not None and abs(r.gain_crossover_rad_s / c - 1.0) > TARGET_SLACK["crossover"]:
        misses.append(("crossover", f"crossover {c:g} rad/s (reached {r.gain_crossover_rad_s:.4g} rad/s)"))
    if misses:
        raise TuningError("the targets cannot all be met: " + "; ".join(m for _, m in misses), misses[0][0])
    return r


def _closed_form(resp, ti, gm, pm, ms):
    """Best (kp, ti, bandwidth) over ``ti`` by the closed form; None where it does not apply."""
    w = resp.omega
    n = ti.size
    C1 = pi_response(1.0, 1.0 / ti[:, None], w[None, :])  # the PI per unit K_p: its phase does not depend on K_p
    ph = resp.phase_G[None, :] + np.angle(C1)
    lM = np.log(np.abs(resp.G))[None, :] + np.log(np.abs(C1))
    if not np.all(np.diff(lM, axis=1) < 0):
        return None
    rows = np.arange(n)
    # K_p limit from the gain margin at the first phase crossover (-180 deg), independent of K_p
    below = ph <= -np.pi
    hasp = below.any(axis=1) & ~below[:, 0]
    kq = np.where(hasp, below.argmax(axis=1), 1)
    tq = (ph[rows, kq - 1] + np.pi) / (ph[rows, kq - 1] - ph[rows, kq])
    lM_pc = lM[rows, kq - 1] + tq * (lM[rows, kq] - lM[rows, kq - 1])
    lK_gm = np.where(hasp, (-(gm or 0.0) / 20.0) * np.log(10.0) - lM_pc, np.inf)
    # admissible crossover frequencies: phase above pm - 180 and |L| = 1 reachable with K_p <= K_gm
    lev = -np.pi + (np.radians(pm) if pm is not None else 0.0)
    adm = (ph >= lev) & (lM + lK_gm[:, None] >= 0.0)
    if gm is None:
        adm = ph >= lev
    has = adm.any(axis=1)
    if not has.any():
        return None
    k = np.where(has, adm.shape[1] - 1 - np.argmax(adm[:, ::-1], axis=1), 0)
    k1 = np.minimum(k + 1, adm.shape[1] - 1)
    # interpolate to the constraint that ends the admissible set between k and k + 1
    t_ph = np.where(ph[rows, k1] < lev, (ph[rows, k] - lev) / np.maximum(ph[rows, k] - ph[rows, k1], 1e-300), 1.0)
    gmlim = lM + lK_gm[:, None]
    t_gm = np.where(gmlim[rows, k1] < 0, gmlim[rows, k] / np.maximum(gmlim[rows, k] - gmlim[rows, k1], 1e-300), 1.0)
    t = np.clip(np.minimum(t_ph, t_gm), 0.0, 1.0)
    lM_star = lM[rows, k] + t * (lM[rows, k1] - lM[rows, k])
    kp = np.exp(-lM_star) * (1.0 - 1e-4)
    if ms is not None:
        ok_ms = batch_margins(resp, kp, kp / ti, False)["ms"] <= ms
        lo = np.where(ok_ms, kp, 1e-3)
        hi = np.where(ok_ms, kp, kp)
        for _ in range(20):
            mid = np.sqrt(lo * hi)
            okm = batch_margins(resp, mid, mid / ti, False)["ms"] <= ms
            lo = np.where(okm, mid, lo)
            hi = np.where(okm, hi, mid)
        kp = lo
    mg = batch_margins(resp, kp, kp / ti)
    ok = has & _feasible(mg, gm, pm, ms) & np.isfinite(mg["bandwidth_hz"])
    if not ok.any():
        return None
    bw = np.where(ok, mg["bandwidth_hz"], -np.inf)
    j = int(np.argmax(bw))
    return kp[j], ti[j], bw[j]


def _scan(resp, ti, kp_grid, gm, pm, ms, also=()):
    """Largest feasible K_p per T_i (grid scan + bisection), feasible on ``resp`` and on every response of
    ``also``; returns (kp, ti, bandwidth on ``resp``) of the best."""
    n_ti, n_kp = ti.size, kp_grid.size
    KP = np.broadcast_to(kp_grid[None, :], (n_ti, n_kp))
    TI = np.broadcast_to(ti[:, None], (n_ti, n_kp))

    def feasible(kp, t_i):
        return np.logical_and.reduce([_feasible(batch_margins(r, kp, kp / t_i, False), gm, pm, ms)
                                      for r in (resp, *also)])

    ok = feasible(KP, TI)
    has = ok.any(axis=1)
    if not has.any():
        return None
    j = np.where(has, n_kp - 1 - np.argmax(ok[:, ::-1], axis=1), 0)
    lo = kp_grid[j]
    hi = np.where(j + 1 < n_kp, kp_grid[np.minimum(j + 1, n_kp - 1)], kp_grid[-1])
    for _ in range(16):  # a grid step (x2.4) to 2e-5 relative
        mid = np.sqrt(lo * hi)
        okm = feasible(mid, ti)
        lo = np.where(okm, mid, lo)
        hi = np.where(okm, hi, mid)
    bw = batch_margins(resp, lo, lo / ti)["bandwidth_hz"]
    bw = np.where(has & np.isfinite(bw), bw, -np.inf)
    k = int(np.argmax(bw))
    return lo[k], ti[k], bw[k]


def _binding(mg, gm, pm, ms) -> str:
    fails = []
    if gm is not None and not (mg["gain_margin_db"] >= gm).any():
        fails.append(f"GM >= {gm:g} dB")
    if pm is not None and not (mg["phase_margin_deg"] >= pm).any():
        fails.append(f"PM >= {pm:g} deg")
    if ms is not None and not (mg["ms"] <= ms).any():
        fails.append(f"Ms <= {ms:g}")
    return " and ".join(fails) if fails else "the combination of the targets"


def _finish(loop: LoopModel, kp: float, ki: float, targets: dict, resp: LoopResponse | None = None) -> TuningResult:
    """Confirm the design on the loop's state space and package it (``resp`` given: the grid figures instead).

    The margins come from :func:`~pneuforce.analysis.freqresp.loop_margins` (the frequency response of the state
    space, refined by root finding), not python-control's ``stability_margins``: that one goes through transfer
    function polynomials, which overflow for plants of high order (a bench with connecting lines has 50
    states); tests/test_tuning.py holds the two to each other on the paper's bench."""
    if resp is not None:
        mg = {k: float(v) for k, v in batch_margins(resp, kp, ki).items()}
        return TuningResult(kp, ki, mg["gain_margin_db"], mg["phase_margin_deg"], mg["gain_crossover_rad_s"],
                            mg["phase_crossover_rad_s"], mg["bandwidth_hz"], mg["ms"], loop.name, targets)

    m = confirmed_margins(loop, kp, ki)
    return TuningResult(kp, ki, m["gain_margin_db"], m["phase_margin_deg"], m["gain_crossover_rad_s"],
                        m["phase_crossover_rad_s"], m["bandwidth_hz"], m["ms"], loop.name, targets)


# ------------------------------------------------------------------------------ nonlinear verification
@dataclass(frozen=True)
class NonlinearMetrics:
    """Closed-loop step and sine tracking of the nonlinear plant (SI)."""

    overshoot_pct: float
    settling_time_s: float
    iae: float
    sine_omega_rad_s: float
    sine_rms_error_N: float
    sine_gain_db: float
    sine_phase_deg: float
    final_error_N: float

    def to_dict(self) -> dict:
        return asdict(self)


def verify_nonlinear(bench, kp: float, ki: float, *, step: float = 1000.0, offset: float = 0.0,
                     duration: float | None = None, sine_omega: float = 10.0, sine_amplitude: float = 1000.0,
                     band: float = 0.02, t_aw: float | None = None, t_end: float | None = None) -> NonlinearMetrics:
    """Run a tuned PI on the nonlinear plant: a step and a sine, both about ``offset`` [N].

    The anti-windup tracking time is ``t_aw`` [s], by default the one designed with the gains
    (:func:`~pneuforce.model.pi.tracking_time`; the bench's own ``T_aw`` when the gains are the bench's).

    Overshoot [%] and settling time [s] (into +-``band`` of the step) of a ``step`` [N] at
    ``t = 0.01 s`` over ``duration`` [s] (default 1.5 s; ``t_end``: its old name, deprecated); IAE [N s] over
    the run; for the sine, RMS tracking error [N] and the
    gain [dB] and phase [deg] of the fundamental over the last two periods.

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> b = load_bench("bertolino2025")
    >>> m = verify_nonlinear(b, b.K_p, b.K_i, duration=0.5)
    >>> bool(0 <= m.overshoot_pct < 50 and m.sine_rms_error_N > 0)
    True
    """
    from ..analysis.simulate import simulate
    from ..model.signals import Scenario, Sine

    t_end = renamed("t_end", "duration", t_end, duration, "verify_nonlinear")
    t_end = 1.5 if t_end is None else t_end
    if t_aw is None:
        same = (kp, ki) == (bench.K_p, bench.K_i)
        t_aw = bench.T_aw if same or not ki > 0 else tracking_time(kp, ki)
    b = bench.replace(K_p=kp, K_i=ki, T_aw=t_aw)
    res, overshoot, settle, iae = step_response(b, step, offset=offset, duration=t_end, band=band)
    period = 2 * np.pi / sine_omega
    n_per = max(3, int(np.ceil(0.6 / period)) + 2)
    ts = np.linspace(0, n_per * period, n_per * 128 + 1)
    rs = simulate(b, Scenario(Sine(amplitude=sine_amplitude, omega=sine_omega, offset=offset)), ts[-1], t=ts)
    last = ts >= (n_per - 2) * period
    e = rs["F_set"][last] - rs["F_e"][last]
    y = rs["F_e"][last][:-1] - offset
    tt = ts[last][:-1]
    H = fundamental(tt, y, sine_omega) / fundamental(tt, sine_amplitude * np.sin(sine_omega * tt), sine_omega)
    return NonlinearMetrics(overshoot, settle, iae, sine_omega, float(np.sqrt(np.mean(e**2))),
                            float(20 * np.log10(abs(H))), float(np.degrees(np.angle(H))),
                            float(step - (res["F_e"][-1] - offset)))


#: the nonlinear step's time [s] and output step [s] (tune's check, the design's verification, the studio's step)
STEP_TIME, STEP_DT = 0.01, 5e-4


def step_response(bench, step: float = 1000.0, *, offset: float = 0.0, duration: float = 1.5, band: float = 0.02):
    """The closed-loop step of the nonlinear plant as every front shows it: ``(result, overshoot [%], settling
    time [s] into +-``band`` of the step, IAE [N s])`` for a ``step`` [N] from ``offset`` at :data:`STEP_TIME` on a
    :data:`STEP_DT` grid, the bench's own PI (its gains and its ``T_aw``). ``tune``'s check, a design's
    verification and the studio's step are this one run."""
    from ..analysis.simulate import simulate
    from ..model.signals import Scenario, Step

    t0 = STEP_TIME
    res = simulate(bench, Scenario(Step(final=offset + step, initial=offset, t_step=t0)), duration, dt=STEP_DT)
    t, F = res.t, res["F_e"] - offset
    ref = res["F_set"] - offset
    peak = np.max(F) if step > 0 else np.min(F)
    overshoot = max(0.0, (peak - step) / step * 100.0)
    outside = np.nonzero(np.abs(F - step) > band * abs(step))[0]
    settle = float(t[outside[-1] + 1] - t0) if outside.size and outside[-1] + 1 < t.size else (
        math.inf if outside.size else 0.0)
    iae = float(np.trapezoid(np.abs(ref - F), t))
    return res, float(overshoot), settle, iae


def sampled_pi_check(bench, Ts: float, method: str = "zoh") -> tuple[dict, list[str]]:
    """The bench's PI sampled at ``Ts`` [s] on the exact Jacobian loop (:func:`~pneuforce.analysis.loop.
    sampled_margins`): ``(margins, warnings)``; ``InputError`` when the sampled loop is unstable, a warning for
    each margin below its design target (``gm`` 10 dB, ``pm`` 60 deg, :data:`TARGET_FIELDS`)."""
    from ..analysis.loop import loop_model, sampled_margins

    loop = loop_model(bench, "jacobian")
    m = sampled_margins(loop, Ts, method)
    if not m["stable"]:
        wc = loop_margins(loop.L).gain_crossover_rad_s
        raise InputError(f"Ts = {Ts:g} s: the bench's PI sampled at this rate does not stabilise the loop (a "
                         f"closed-loop pole at |z| = {m['max_pole_modulus']:.3g} > 1; the continuous loop crosses over "
                         f"at {wc:.3g} rad/s, the Nyquist frequency pi/Ts is {math.pi / Ts:.3g} rad/s); use a shorter "
                         "sample time")
    return m, below_targets(m, f"sampled at Ts = {Ts:g} s the PI's {{name}} is {{value}}, below the design target "
                               "{target}")


def below_targets(margins: dict, sentence: str) -> list[str]:
    """One warning per margin under its design target (gain 10 dB, phase 60 deg: :data:`TARGET_FIELDS`), worded by
    ``sentence`` with ``{name}``, ``{value}`` and ``{target}`` (the PI's sampled loop, the MPC's loop)."""
    out = []
    for key, name, unit, target in (("gain_margin_db", "gain margin", "dB", TARGET_FIELDS["gm"].default),
                                    ("phase_margin_deg", "phase margin", "deg", TARGET_FIELDS["pm"].default)):
        if margins[key] < target:
            out.append(sentence.format(name=name, value=f"{margins[key]:.3g} {unit}", target=f"{target:g} {unit}"))
    return out
