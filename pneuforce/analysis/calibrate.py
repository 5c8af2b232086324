"""Calibration: the bench's parameters from its own recordings, with honest error bars (docs/calibration.md).

Weighted least squares on the recordings (:mod:`pneuforce.analysis.recordings`) with the exact derivatives of
the one CasADi plant: each experiment is the integrator of :func:`~pneuforce.analysis.simulate.ode_simulator`
(CVODES on the ODE with the algebraic force eliminated; IDAS on the DAE of
:func:`~pneuforce.analysis.simulate.simulator` where that force is recorded) on the recording's own time grid,
driven by its recorded input and rod motion, started from the closed loop's equilibrium at the first setpoint
(:func:`~pneuforce.analysis.operating.equilibrium_function`, a rootfinder that CasADi differentiates by the
implicit function theorem) or, in the open loop, from the first measured pressures and force. CasADi
differentiates the whole chain; the integrator integrates the forward sensitivities. The optimiser is scipy's
trust-region reflective ``least_squares`` (bounds, robust losses)
on the parameters scaled by their initial values.

At the optimum: standard errors and 95 % intervals from the Fisher information (the Gauss-Newton
``J^T J``, scaled by the residual variance), the correlation matrix, and the singular value decomposition of
the relative sensitivity matrix: a direction with a small singular value is a combination of parameters the
data cannot tell (two parameters entering as a product give a direction ``(+1, -1)/sqrt 2``); each is
reported with the candidate experiment that separates it best.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..budget import TIME_BUDGET, check_time
from ..model.params import SPEC_BY_NAME, Bench
from ..model.signals import RodStill, Scenario
from .experiment import Experiment
from .fitcheck import CalibrationError, beyond_capacity, check_fittable, check_request
from .fitstats import (
    fit_percent,
    gauss_newton_statistics,
    identifiability,
    lack_of_fit,
    relative_offset,
    sandwich_covariance,
)
from .frexperiment import FRExperiment, closed_loop_response
from .protocol import Result
from .recordings import CHANNELS, FrequencyResponseData, noise_sigma
from .simulate import jit_available

__all__ = ["calibrate", "CalibrationResult", "CalibrationError", "experiment_residuals", "fit_percent",
           "closed_loop_response", "relative_offset", "Experiment", "parameter_scales", "solve_least_squares",
           "lack_of_fit", "sandwich_covariance", "check_fittable", "evaluation_seconds"]

#: the fit has converged when the Gauss-Newton step left is this small a fraction of the confidence region's
#: radius (Bates and Watts' relative offset, docs/calibration.md R3): the cost can then fall by no more than
#: about ``0.5 p RELATIVE_OFFSET^2 s^2`` (2.5e-6 for five parameters at unit residual variance)
RELATIVE_OFFSET = 1e-3
#: or when it is this small and the step it asks for is rejected: the gain predicted, at most about
#: ``0.5 p NOISE_OFFSET^2 s^2``, is then below the adaptive integration's own noise in the cost (R3)
NOISE_OFFSET = 0.02


class _AtNoiseFloor(Exception):
    """A trial step from a point within NOISE_OFFSET of the optimum gained nothing: the integration's noise."""


def _experiment(bench, rec, names, scale, sigma, jit=False):
    if isinstance(rec, FrequencyResponseData):
        return FRExperiment(bench, rec, names, scale)
    return Experiment(bench, rec, names, scale, sigma, jit)


def evaluation_seconds(bench: Bench, recordings, fit, *, jit: bool = False) -> float:
    """The seconds one evaluation of the fit (the residuals and their Jacobian of every recording, as the fit's
    trust-region steps take them) takes at the bench's values, timed on a second call (the first builds): the
    budget's pilot before the whole recordings are read (:mod:`pneuforce.analysis.fitbudget`)."""
    names = [n.strip() for n in fit.split(",")] if isinstance(fit, str) else list(fit)
    recordings = list(recordings)
    sig = _noise_sigmas(recordings, None)
    scale = parameter_scales(bench, names)
    th0 = np.clip(np.array([getattr(bench, n) for n in names], float) / scale, *_bounds(names, scale))
    exps = [_experiment(bench, r, names, scale, sig, jit) for r in recordings]
    thetas = [np.concatenate([th0, e.extra_init]) for e in exps]
    for e, th in zip(exps, thetas, strict=True):
        e.jacobian(th)
    tic = time.perf_counter()
    for e, th in zip(exps, thetas, strict=True):
        e.jacobian(th)
    return time.perf_counter() - tic


def experiment_residuals(bench: Bench, rec, names, values, sigma: dict | None = None) -> dict:
    """The model's channels for a recording (or a frequency response) with ``names`` at ``values`` [SI]."""
    sig = sigma or {k: 1.0 for k in CHANNELS}
    scale = np.array([abs(v) if v else 1.0 for v in values], float)
    ex = _experiment(bench, rec, list(names), scale, sig)
    return ex.model(np.concatenate([np.asarray(values, float) / scale, ex.extra_init]))


@dataclass
class CalibrationResult(Result):
    """What a calibration found (the result protocol, docs/conventions.md U6); :meth:`summary` is the command's
    ``--json``, :meth:`to_frame` the parameter table. *Changed in 0.3*: ``to_json()`` is JSON text, as on every
    result; the dict it returned before is ``summary()``."""

    bench: Bench
    names: list
    initial: np.ndarray
    values: np.ndarray
    std_error: np.ndarray
    ci95: np.ndarray
    correlation: np.ndarray
    cost_initial: float
    cost_final: float
    iterations: int
    wall_time_s: float
    identifiable: dict
    weak_directions: list
    sigma: dict
    recordings: list
    models: dict = field(default_factory=dict)        # recording name -> {channel: fitted model}
    validation: dict = field(default_factory=dict)    # recording name -> {channel: fit %, rms}
    status: str = ""
    initial_states: dict = field(default_factory=dict)  # fitted initial states of open-loop recordings [Pa]
    lack_of_fit: dict = field(default_factory=dict)  # recording -> channel -> figures (:func:`lack_of_fit`)
    adequate: bool = True  # no channel flagged by the lack-of-fit test: the intervals' assumptions hold
    std_error_robust: np.ndarray | None = None  # from :func:`sandwich_covariance`
    correlation_robust: np.ndarray | None = None
    ci95_robust: np.ndarray | None = None
    notes: list = field(default_factory=list)  # what the user should know of the data (validation on training data)
    beyond_capacity: list = field(default_factory=list)  # recordings whose forces this bench cannot produce

    @property
    def trusted(self) -> str:
        """Which intervals to trust: ``gauss-newton`` for an adequate fit, else ``robust`` (docs/calibration.md R7)."""
        return "gauss-newton" if self.adequate else "robust"

    def uncertainty(self) -> tuple[list, np.ndarray, np.ndarray]:
        """``(names, std, correlation)`` of the intervals to trust (:attr:`trusted`): what an uncertainty set's
        ``[correlated]`` block takes from this fit (docs/robustness.md RB1)."""
        if self.trusted == "robust" and self.std_error_robust is not None:
            return list(self.names), np.asarray(self.std_error_robust), np.asarray(self.correlation_robust)
        return list(self.names), np.asarray(self.std_error), np.asarray(self.correlation)

    def to_frame(self):
        """One row per fitted parameter: start value, estimate, standard error, 95 % interval (and the robust
        ones when computed)."""
        import pandas as pd

        return pd.DataFrame([{"parameter": n, **p} for n, p in self.summary()["parameters"].items()])

    def summary(self) -> dict:
        """Estimates, intervals, correlation, identifiability, lack of fit and the data's provenance."""
        params = {n: {"value": float(v), "std_error": float(se), "ci95_low": float(lo), "ci95_high": float(hi),
                      "initial": float(v0)}
                  for n, v, se, (lo, hi), v0 in zip(self.names, self.values, self.std_error, self.ci95,
                                                    self.initial, strict=True)}
        if self.std_error_robust is not None:
            for k, n in enumerate(self.names):
                params[n].update({"std_error_robust": float(self.std_error_robust[k]),
                                  "ci95_robust_low": float(self.ci95_robust[k, 0]),
                                  "ci95_robust_high": float(self.ci95_robust[k, 1])})
        return {"bench": self.bench.name, "parameters": params,
                "correlation": {a: {b: float(self.correlation[i, j]) for j, b in enumerate(self.names)}
                                for i, a in enumerate(self.names)},
                "cost_initial": self.cost_initial, "cost_final": self.cost_final, "iterations": self.iterations,
                "wall_time_s": self.wall_time_s, "identifiable": self.identifiable,
                "weak_directions": self.weak_directions,
                "noise_sigma": self.sigma, "data": [{"file": r.path, "sha256": r.sha256, "notes": list(r.notes)}
                                                    for r in self.recordings],
                "validation": self.validation, "initial_states": self.initial_states, "status": self.status,
                "lack_of_fit": self.lack_of_fit, "adequate": self.adequate, "trusted_intervals": self.trusted,
                "notes": list(self.notes)}

    def plot(self):
        """Fit against data and the residuals, one row per recording and channel."""
        import matplotlib.pyplot as plt

        rows = [(r, ch) for r in self.recordings for ch in self.models.get(r.name, {})]
        fig, axes = plt.subplots(len(rows), 2, figsize=(11, 2.2 * len(rows)), squeeze=False)
        for (rec, ch), (a, b) in zip(rows, axes, strict=True):
            y, m = rec.channels[ch], self.models[rec.name][ch]
            fr = isinstance(rec, FrequencyResponseData)
            x, unit = (rec.omega, "dB" if ch == "mag_db" else "deg") if fr else (rec.t, CHANNELS[ch])
            a.plot(x, y, "o" if fr else ".", ms=3 if fr else 1.5, color="0.5", label="data")
            a.plot(x, m, lw=1.0, label="fitted model")
            a.set_ylabel(f"{ch} [{unit}]")
            a.set_title(f"{rec.name}: {ch}" + (" (against omega [rad/s])" if fr else ""), fontsize=8)
            if fr:
                a.set_xscale("log")
                b.set_xscale("log")
            b.plot(x, y - m, "o-" if fr else "-", lw=0.6, ms=2)
            b.axhline(0, color="k", lw=0.5)
            b.set_ylabel(f"residual [{unit}]")
        axes[0, 0].legend(fontsize=7)
        axes[-1, 0].set_xlabel("t [s]")
        axes[-1, 1].set_xlabel("t [s]")
        fig.tight_layout()
        return fig


def parameter_scales(bench: Bench, names) -> np.ndarray:
    out = []
    for n in names:
        v = float(getattr(bench, n))
        spec = SPEC_BY_NAME[n]
        out.append(abs(v) if v != 0.0 else (spec.hi if math.isfinite(spec.hi) else 1.0) * 1e-3)
    return np.array(out)


def _bounds(names, scale) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = [], []
    for n, s in zip(names, scale, strict=True):
        spec = SPEC_BY_NAME[n]
        a = spec.lo if math.isfinite(spec.lo) else -np.inf
        b = spec.hi if math.isfinite(spec.hi) else np.inf
        if spec.lo_open and math.isfinite(a):
            a = a + 1e-12 * max(abs(a), s)
        lo.append(a / s)
        hi.append(b / s)
    return np.array(lo), np.array(hi)


def calibrate(bench: Bench, recordings, fit, *, priors: dict | None = None, loss: str = "linear",
              validation=(), sigma: dict | None = None, max_iter: int = 50, progress: bool = False,
              suggest: bool = True, jit: bool | None = None,
              budget: float | None = TIME_BUDGET) -> CalibrationResult:
    """Fit the parameters ``fit`` of ``bench`` to ``recordings`` (:class:`~.recordings.Recording`).

    ``priors``: name -> spread [SI] of a Gaussian prior at the bench's value; ``loss``: scipy's
    ``linear`` (least squares), ``soft_l1``, ``huber`` or ``cauchy`` (robust to outliers); ``validation``:
    recordings left out of the fit and scored; ``sigma``: channel -> noise standard deviation [SI]
    (default: estimated from each recording's second differences, pooled per channel); ``jit``: compile each
    recording's whole DAE and the derivatives its sensitivity equations need with the C compiler (recordings of one
    shape share the code, their samples being the integrator's input; the objects are kept on disk, so gcc runs once
    per machine: docs/conventions.md U10, BENCHMARKS.md "Calibration"); unset: when a C compiler is on PATH. The
    results are those of the interpreted plant to the integration's tolerance (tests/test_calibrate.py).
    ``budget`` [s]: the first evaluation is timed and the fit refused when that times ``max_iter + 1`` is beyond
    it (None: no limit; docs/conventions.md U8).

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> from pneuforce.model.signals import Scenario, Sine
    >>> from pneuforce.analysis.recordings import make_recording, recording_from_table
    >>> b = load_bench("bertolino2025")
    >>> rec = recording_from_table(make_recording(b, Scenario(Sine(amplitude=300.0, omega=30.0)), 0.2))
    >>> fit = calibrate(b.replace(xi_n=1.05 * b.xi_n), [rec], ["xi_n"], suggest=False)
    >>> bool(abs(fit.values[0] / b.xi_n - 1) < 1e-3)
    True
    """
    names = [n.strip() for n in fit.split(",")] if isinstance(fit, str) else list(fit)  # "xi_n" is one name
    recordings = list(recordings)
    check_request(names, loss, recordings, priors or {})
    tic = time.perf_counter()
    sig = _noise_sigmas(recordings, sigma)
    scale = parameter_scales(bench, names)
    th0 = np.array([getattr(bench, n) for n in names], float) / scale
    lo, hi = _bounds(names, scale)
    th0 = np.clip(th0, lo, hi)
    if jit is None:
        jit = jit_available()
    exps = [_experiment(bench, r, names, scale, sig, bool(jit)) for r in recordings]
    n = len(names)
    u = _unknowns(exps, names, scale, th0, lo, hi)
    prior_rows = [(names.index(k), float(v) / scale[names.index(k)]) for k, v in (priors or {}).items()]
    th, status, r, J, cost0, nfev = _fit(exps, u, prior_rows, loss, max_iter, progress, budget)
    m_data = sum(e.m for e in exps)
    st = gauss_newton_statistics(J, r, th, m_data, u["scale"])
    values_all, se_all = th * u["scale"], st["se"]
    values, se = values_all[:n], se_all[:n]
    ci = np.column_stack([values - st["tq"] * se, values + st["tq"] * se])
    weak, identifiable, Jrel = identifiability(J, th, st["s2"], u["names"], names)
    fitted = bench.replace(**{k: float(v) for k, v in zip(names, values, strict=True)})
    models = {e.rec.name: e.model(th[c]) for e, c in zip(exps, u["cols"], strict=True)}
    res = CalibrationResult(fitted, names, th0 * scale, values, se, ci, st["corr"][:n, :n], cost0,
                            0.5 * float(r @ r), int(nfev), 0.0, identifiable, weak, sig, recordings, models, {}, status)
    res.initial_states = {nm: {"value": float(values_all[j]), "std_error": float(se_all[j])}
                          for j, nm in enumerate(u["names"]) if j >= n}
    _judge(res, exps, recordings, J, r, m_data, u["scale"][:n], st["tq"], sig)
    res.beyond_capacity = beyond_capacity(bench, recordings)
    res.notes.extend(res.beyond_capacity)
    trained = {getattr(r, "sha256", "") for r in recordings} - {""}
    for rec in validation:
        if getattr(rec, "sha256", "") in trained:
            res.notes.append(f"validation on {rec.path}: the same data as a training recording, so its score says "
                             "nothing about prediction")
        model = experiment_residuals(bench, rec, names, values, sig)
        res.validation[rec.name] = {ch: {"fit_percent": fit_percent(rec.channels[ch], model[ch]),
                                         "rms": float(np.sqrt(np.nanmean((rec.channels[ch] - model[ch]) ** 2)))}
                                    for ch in model}
    if weak and suggest:
        _suggest(res, bench, names, values, sig, Jrel[:, :n])
    res.wall_time_s = time.perf_counter() - tic
    return res


def _noise_sigmas(recordings: list, sigma: dict | None) -> dict:
    """Each channel's noise standard deviation [SI]: as given, else pooled over the recordings from their second
    differences, floored for noise-free (synthetic) data at 1e-6 of the channel's range."""
    sig = dict(sigma or {})
    for ch in CHANNELS:
        if ch in sig:
            continue
        found = [noise_sigma(r.channels[ch]) for r in recordings if ch in r.channels]
        if found:
            rng = max(np.nanmax(r.channels[ch]) - np.nanmin(r.channels[ch]) for r in recordings if ch in r.channels)
            sig[ch] = max(float(np.sqrt(np.mean(np.square(found)))), 1e-6 * max(rng, 1.0))
    return sig


def _unknowns(exps, names, scale, th0, lo, hi) -> dict:
    """The global unknowns: the bench's parameters, then each experiment's own (an open loop's initial pressures),
    with their scales, starts and bounds, and each experiment's columns among them."""
    all_names, all_scale = list(names), list(scale)
    all_th0, all_lo, all_hi = list(th0), list(lo), list(hi)
    cols = []
    for e in exps:
        c = list(range(len(names)))
        for nm, init, sc, (a_, b_) in zip(e.extra_names, e.extra_init, e.extra_scale, e.extra_bounds, strict=True):
            c.append(len(all_names))
            all_names.append(nm)
            all_scale.append(sc)
            all_th0.append(init)
            all_lo.append(a_)
            all_hi.append(b_)
        cols.append(np.array(c))
    return {"names": all_names, "scale": np.array(all_scale), "th0": np.clip(np.array(all_th0), all_lo, all_hi),
            "lo": np.array(all_lo), "hi": np.array(all_hi), "cols": cols}


def _fit(exps, u: dict, prior_rows: list, loss: str, max_iter: int, progress: bool, budget: float | None = None):
    """The trust-region fit over every experiment: ``(theta, status, residuals, Jacobian, initial cost, evaluations)``.

    The experiments' simulations are independent: CasADi releases the GIL while it evaluates, so threads run them
    side by side on the machine's cores.
    """
    import os
    from concurrent.futures import ThreadPoolExecutor

    N, cols, all_th0 = len(u["names"]), u["cols"], u["th0"]
    cache, trace = {}, []
    pool = ThreadPoolExecutor(max_workers=max(1, min(len(exps), os.cpu_count() or 1)))
    P = np.zeros((len(prior_rows), N))
    for k, (i, s) in enumerate(prior_rows):
        P[k, i] = 1.0 / s

    def _prior(th):
        return np.array([(th[i] - all_th0[i]) / s for i, s in prior_rows])

    def _record(r, kind: str) -> None:
        trace.append(0.5 * float(r @ r))
        if progress:
            print(f"calibrate: evaluation {len(trace)}{kind}, cost {trace[-1]:.6g}", flush=True)

    def evaluate(th):
        """Residuals and Jacobian at ``th`` in one sensitivity run per experiment (the run integrates the states
        too): trust-region steps are nearly always accepted here, and an accepted point needs both."""
        key = th.tobytes()
        if key not in cache:
            rs, Js = [], []
            for (r, Je), c in zip(pool.map(lambda ec: ec[0].jacobian(th[ec[1]]), zip(exps, cols, strict=True)),
                                  cols, strict=True):
                Jg = np.zeros((r.size, N))
                Jg[:, c] = Je
                rs.append(r)
                Js.append(Jg)
            cache.clear()
            cache[key] = (np.concatenate(rs + [_prior(th)]), np.vstack(Js + [P]))
            _record(cache[key][0], "")
        return cache[key]

    def evaluate_residuals(th):
        """The residuals alone, states integrated without sensitivities (a sixth to a ninth of a sensitivity run
        here): for trial points from near the optimum, where a step is as likely rejected as not."""
        key = th.tobytes()
        if key in cache:
            return cache[key][0]
        r = np.concatenate(list(pool.map(lambda ec: ec[0].residuals(th[ec[1]]), zip(exps, cols, strict=True)))
                           + [_prior(th)])
        _record(r, " (residuals)")
        return r

    try:
        tic = time.perf_counter()
        r0 = evaluate(all_th0)[0]  # the first evaluation is the time budget's pilot (docs/conventions.md U8)
        t1 = time.perf_counter() - tic
        check_time("the calibration", t1 * (max_iter + 1), budget, f"one evaluation of {len(exps)} recording(s) "
                   f"took {t1:.3g} s, at most {max_iter + 1} evaluations", "fewer or shorter recordings",
                   force_flag=None)  # calibrate's --force is the capacity's (R8)
        cost0 = 0.5 * float(r0 @ r0)
        th, status, (r, J) = solve_least_squares(evaluate, all_th0, u["lo"], u["hi"], loss, max_iter,
                                                 evaluate_residuals)
        return th, status, r, J, cost0, len(trace)
    finally:
        pool.shutdown()


def _judge(res: CalibrationResult, exps, recordings, J, r, m_data: int, scale, tq: float, sig: dict) -> None:
    """The fit's robust intervals and its lack-of-fit verdict (docs/calibration.md R7), into ``res``: the sandwich
    covariance over the blocks of consecutive residuals (each channel of each recording), each recording's channels
    tested, and the status saying which intervals to trust."""
    blocks, offset = [], 0
    for e in exps:
        blocks += [(offset + lo, offset + hi) for lo, hi, *_ in e.channel_rows.values()]
        offset += e.m
    n = res.values.size
    cov = sandwich_covariance(J, r, blocks, n_prior=r.size - m_data)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))[:n]
    res.std_error_robust = sd * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        res.correlation_robust = np.clip(np.nan_to_num(cov[:n, :n] / np.outer(sd, sd)), -1.0, 1.0)
    np.fill_diagonal(res.correlation_robust, 1.0)
    res.ci95_robust = np.column_stack([res.values - tq * res.std_error_robust, res.values + tq * res.std_error_robust])
    for rec in recordings:
        if isinstance(rec, FrequencyResponseData) or rec.name not in res.models:
            continue
        res.lack_of_fit[rec.name] = {ch: lack_of_fit(rec.channels[ch] - m, sig[ch])
                                     for ch, m in res.models[rec.name].items() if ch in sig}
    flagged = [f"{name}: {ch}" for name, chs in res.lack_of_fit.items() for ch, v in chs.items() if v["flagged"]]
    res.adequate = not flagged
    if flagged:
        res.status = (res.status + "; " if res.status else "") + (
            "lack of fit (" + ", ".join(flagged) + "): the residuals are not the white noise the intervals assume; "
            "the model or the inputs' reconstruction does not match the data (docs/calibration.md R7), so the "
            "Gauss-Newton standard errors and 95 % intervals are too narrow: trust the robust ones")


def solve_least_squares(evaluate, x0, lo, hi, loss: str, max_iter: int, residuals_only=None):
    """scipy's trust-region reflective least squares on ``evaluate(x) -> (r, J)`` with the stopping rules of
    docs/calibration.md R3. Returns the point, the status and its ``(r, J)``. ``residuals_only(x) -> r``, where
    given, serves the trial points from within NOISE_OFFSET of the optimum (the Jacobian is then asked for only
    if the step is accepted)."""
    from scipy.optimize import least_squares

    offsets = []
    near = {}  # the last accepted point, while its relative offset is below NOISE_OFFSET: x, cost, (r, J)

    def converged(intermediate_result):  # the name scipy's callback introspection asks for
        """Stop when the Gauss-Newton step left is RELATIVE_OFFSET of the confidence region: scipy's tolerances
        on the cost and the step would wait for changes below the adaptive integration's own noise. Only for
        plain least squares away from the bounds, where it means that."""
        x = intermediate_result.x
        r, J = evaluate(x)
        near.clear()
        if loss != "linear" or np.any(x <= lo) or np.any(x >= hi):
            return
        offsets.append(relative_offset(r, J))
        if offsets[-1] < RELATIVE_OFFSET:
            raise StopIteration
        if offsets[-1] < NOISE_OFFSET:
            near.update(x=x.copy(), cost=0.5 * float(r @ r), rJ=(r, J))

    def residuals(x):
        r = residuals_only(x) if near and residuals_only is not None else evaluate(x)[0]
        if near and 0.5 * float(r @ r) >= near["cost"]:  # a step asked for by a point this near: rejected
            raise _AtNoiseFloor
        return r

    try:
        sol = least_squares(residuals, x0, jac=lambda x: evaluate(x)[1], bounds=(lo, hi), method="trf",
                            loss=loss, x_scale="jac", max_nfev=max_iter, xtol=1e-10, ftol=1e-10, gtol=1e-10,
                            callback=converged)
    except _AtNoiseFloor:
        return near["x"], (f"converged to the integration's noise: the relative offset {offsets[-1]:.2g} < "
                           f"{NOISE_OFFSET:g} and the step it asks for gains nothing (docs/calibration.md R3)"), \
            near["rJ"]
    status = (f"converged: the relative offset {offsets[-1]:.2g} < {RELATIVE_OFFSET:g} (docs/calibration.md R3)"
              if sol.status == -2 else str(sol.message))
    return sol.x, status, evaluate(sol.x)


#: candidate experiments for the suggestion: (description, loop, setpoint or command, rod)
def _candidates():
    from ..model.signals import Chirp, Constant, RodSine, Step

    return [
        ("a chirp of the setpoint, 10 to 300 rad/s, 500 N", "closed",
         Chirp(amplitude=500.0, omega0=10.0, omega1=300.0, duration=1.0), RodStill()),
        ("a setpoint step of 2 kN", "closed", Step(final=2000.0, t_step=0.05), RodStill()),
        ("a rod sine, 20 mm at 1 Hz, force held at 2 kN", "closed", Constant(2000.0),
         RodSine(amplitude=0.02, omega=2 * math.pi)),
    ]


def _suggest(res: CalibrationResult, bench: Bench, names, values, sig, Jrel) -> None:
    """For each weak direction, the candidate experiment (1 s at 1 kHz, F_m, P1, P2) that informs it most."""
    from .recordings import make_recording, recording_from_table

    fitted = res.bench
    infos = []
    for desc, loop, cmd, rod in _candidates():
        try:
            # a candidate's input as a spline: smooth for IDAS (a held one costs a step per jump), and the same
            # information to first order
            df = make_recording(fitted, Scenario(cmd, rod), 1.0, rate=1000.0, loop=loop, interpolation="spline")
            rec = recording_from_table(df, "candidate")
            scale = np.array([abs(v) if v else 1.0 for v in values])
            ex = Experiment(fitted, rec, names, scale, sig)
            _, J = ex.jacobian(np.asarray(values) / scale)
            infos.append((desc, J * (np.asarray(values) / scale)[None, :]))
        except Exception as exc:  # a candidate that cannot run here is skipped, and said so
            infos.append((f"{desc} (could not be evaluated: {exc})", None))
    base = Jrel.T @ Jrel
    for w in res.weak_directions:
        v = np.array([w["combination"].get(k, 0.0) for k in names])
        v = v / np.linalg.norm(v)
        before = float(v @ base @ v)
        best, gain = None, 0.0
        for desc, Jc in infos:
            if Jc is None:
                continue
            g = float(v @ (Jc.T @ Jc) @ v)
            if g > gain:
                best, gain = desc, g
        w["suggestion"] = (f"add {best}: it raises the information on this direction from {before:.3g} to "
                           f"{before + gain:.3g}" if best else "no candidate experiment informs this direction")
