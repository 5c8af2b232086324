"""How robust is the loop? Margins over what the bench may really be (docs/robustness.md RB2-RB3).

Each sample of an :class:`~pneuforce.model.uncertainty.UncertaintySet` is a bench; its loop is the exact
Jacobian of the open-loop plant at that bench's own blocked-rod equilibrium holding the set's force, closed by the
bench's PI and delay (:func:`~pneuforce.analysis.loop.jacobian_loop`: the same loop every other margin of the
toolkit comes from). The trims and linearisations of all samples of the nominal structure are one mapped CasADi
Function (:func:`loop_function`); the loops on the margins' grid are then evaluated for all samples in one compiled
pass (:func:`~pneuforce.analysis.loopgrid.loop_curves`), their crossings located by the margins' one rule
(:func:`~pneuforce.analysis.freqresp.margins_from_curves`) and each refined by secant steps on the exact response,
so that the figures agree with python-control's ``stability_margins`` on the same loop to 0.01 dB and 0.01 deg
(tests/test_robust.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, PneuforceError
from ..model.uncertainty import UncertaintySet
from ..threads import built_once
from .freqresp import margins_from_curves, modal_at, modal_form
from .protocol import Result

__all__ = ["RobustResult", "loop_matrices", "sample_loop", "sample_loops", "loop_function", "batch_margins",
           "monte_carlo", "evaluate", "confirm_nonlinear", "confirm_one", "nonlinear_picks", "PICK_PERCENTILES",
           "pi_jw", "delay_jw", "TARGETS", "MARGIN_COLUMNS", "GRID"]

#: the targets whose probability is reported (GM, PM as the PI is designed to; a bandwidth only when given)
TARGETS = {"gain_margin_db": 10.0, "phase_margin_deg": 60.0}
MARGIN_COLUMNS = ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s", "phase_crossover_rad_s", "ms",
                  "disk_margin", "disk_gain_margin_db", "disk_phase_margin_deg", "bandwidth_hz")
GRID = np.logspace(-1, 4.5, 300)  # rad/s: below the integral's corner to beyond the valve's resonance


def loop_matrices(bench, force: float) -> dict:
    """The pieces of the bench's exact Jacobian loop at its blocked-rod equilibrium holding ``force`` [N]: the
    open-loop plant ``V_ref -> (F_e, V_fb)`` as arrays ``A`` (n, n), ``B`` (n,), ``C`` (2, n), ``D`` (2,), and the
    PI, delay and sensor scalars; the loop is ``L = C_PI D_delay G_fb``, the closed loop ``T = K_tf C_PI D_delay
    G_F / (1 + L)`` (:func:`~pneuforce.analysis.fig4.closed_loop_jw`), as :class:`~pneuforce.analysis.loop.
    LoopModel` connects them (a test holds the two to python-control's margins of ``LoopModel.L``)."""
    from .linearize import linearize
    from .operating import trim

    op = trim(bench, force, loop="open")
    sys = linearize(op.plant, op, inputs=["V_ref"], outputs=["F_e", "V_fb"]).sys
    return {"A": np.asarray(sys.A, float), "B": np.asarray(sys.B, float)[:, 0], "C": np.asarray(sys.C, float),
            "D": np.asarray(sys.D, float)[:, 0], "K_p": bench.K_p, "K_i": bench.K_i, "tau_d": bench.tau_d,
            "pade": bench.effective_pade_order, "K_tf": bench.K_tf}


def pi_jw(K_p, K_i, w) -> np.ndarray:
    """The PI ``C(j w)`` of :func:`~pneuforce.model.pi.pi_tf_coefficients` for arrays of gains (cases) at the
    frequencies ``w`` (broadcast: ``K_p[:, None]`` against a grid, or one frequency per case)."""
    from ..model.pi import pi_tf_coefficients
    from .fig4 import block_jw

    re, im = block_jw(pi_tf_coefficients(np.asarray(K_p, float), np.asarray(K_i, float)), np.asarray(w, float))
    return re + 1j * im


def delay_jw(tau, pade, w, per_case: bool = False) -> np.ndarray:
    """The loop delay's Pade approximant (:func:`~pneuforce.model.delay.pade_tf_coefficients`) per case at ``w``:
    ``tau``, ``pade`` (cases,) and ``w`` a grid (the result cases x frequencies), or with ``per_case`` one
    frequency per case (cases,); cases of one order evaluated together."""
    from ..model.delay import pade_tf_coefficients
    from .fig4 import block_jw

    tau, pade, w = np.asarray(tau, float), np.asarray(pade), np.asarray(w, float)
    out = np.empty(tau.shape if per_case else (tau.size, w.size), complex)
    for order in np.unique(pade):
        sel = pade == order
        re, im = block_jw(pade_tf_coefficients(tau[sel] if per_case else tau[sel][:, None], int(order)),
                          w[sel] if per_case else w[None, :])
        out[sel] = re + 1j * im
    return out


def _factors(m: dict, w) -> np.ndarray:
    """``C_PI(j w) D_delay(j w)`` of every case at its own frequency ``w`` (cases,): the refinements' single points
    (on the grid the compiled pass evaluates the same blocks, :mod:`pneuforce.analysis.loopgrid`)."""
    return pi_jw(m["K_p"], m["K_i"], w) * delay_jw(m["tau_d"], m["pade"], w, per_case=True)


def _loop_at(m: dict, w):
    """``(L, T)`` of every case at one frequency per case ``w`` (exact: the modal sum of :func:`batch_margins`'s
    modal form when ``m`` carries it, else direct solves)."""
    from .fig4 import closed_loop_jw

    if "modal" in m:
        G = modal_at(m["modal"], 1j * w)
    else:
        n = m["A"].shape[1]
        M = 1j * w[:, None, None] * np.eye(n)[None] - m["A"]
        X = np.linalg.solve(M, m["B"][..., None].astype(complex))[..., 0]
        G = np.einsum("kon,kn->ko", m["C"], X) + m["D"]
    f = _factors(m, w)
    L = f * G[:, 1]
    return L, closed_loop_jw(m["K_tf"], f * G[:, 0], L)


def _refine(m: dict, w0, w1, f, iters: int = 4, part: int = 0):
    """Secant steps in log frequency on ``f(L) = 0`` (``f(T)`` with ``part=1``) between the grid points ``w0 <
    w1``: the crossing to a small fraction of the grid's spacing (each step one solve per case)."""
    a, b = np.log(w0), np.log(w1)
    fa, fb = f(_loop_at(m, w0)[part]), f(_loop_at(m, w1)[part])
    for _ in range(iters):
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(np.abs(fb - fa) > 0, b - fb * (b - a) / (fb - fa), b)
        c = np.clip(c, np.minimum(a, b) - 1.0, np.maximum(a, b) + 1.0)
        fc = f(_loop_at(m, np.exp(c))[part])
        a, fa, b, fb = b, fb, c, fc
    return np.exp(b)


def _vertex(x, y):
    """The abscissa of the parabola through three points per case (the middle one where it is flat)."""
    d = (x[1] - x[0]) * (y[1] - y[2]) - (x[1] - x[2]) * (y[1] - y[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        v = x[1] - 0.5 * ((x[1] - x[0]) ** 2 * (y[1] - y[2]) - (x[1] - x[2]) ** 2 * (y[1] - y[0])) / d
    return np.where(np.isfinite(v), np.clip(v, x[0], x[2]), x[1])


def _peak(m: dict, w, y, f):
    """The largest ``f(L)`` per case: the grid's largest ``y`` (cases x frequencies), then two parabolas in log
    frequency on the exact response (the grid's triple about the peak, then a triple a third as wide about its
    vertex); never below the grid's figure."""
    k = np.clip(np.argmax(y, axis=1), 1, w.size - 2)
    rows = np.arange(y.shape[0])
    x = [np.log(w[k + j]) for j in (-1, 0, 1)]
    v = _vertex(x, [y[rows, k + j] for j in (-1, 0, 1)])
    h = (x[2] - x[0]) / 6.0
    xs = [v - h, v, v + h]
    ys = [f(_loop_at(m, np.exp(xi))[0]) for xi in xs]
    v2 = _vertex(xs, ys)
    return np.maximum.reduce([np.max(y, axis=1), *ys, f(_loop_at(m, np.exp(v2))[0])])


def _take(m: dict, sel) -> dict:
    return {k: (_take(v, sel) if isinstance(v, dict) else v[sel]) for k, v in m.items()}


def batch_margins(m: dict, w=GRID) -> dict:
    """Margins of many loops of one plant size (``m``: :func:`loop_matrices`' entries stacked over the cases),
    each crossing refined on the exact response; returns arrays of :data:`MARGIN_COLUMNS` and ``T_db``."""
    from .loopgrid import loop_curves

    form = modal_form(m["A"], m["B"], m["C"], m["D"], shared_balance=True)
    m = {**m, "modal": form}  # the refinements below evaluate the same modal sums at single frequencies
    curves = loop_curves(form, m, w)  # ln|L|, its unwrapped phase, |T| in dB, |S|, |S - 1/2| on the grid
    ph, tdb = curves["ph"], curves["tdb"]
    out = margins_from_curves(w, curves["lmag"], ph, tdb, None)  # the peaks of |S| are refined below
    rows = np.arange(ph.shape[0])
    has = np.isfinite(out["gain_crossover_rad_s"])
    if has.any():  # |L| = 1
        k = np.clip(np.searchsorted(w, out["gain_crossover_rad_s"][has]) - 1, 0, w.size - 2)
        sub = _take(m, has)
        wc = _refine(sub, w[k], w[k + 1], lambda h: np.log(np.abs(h)))
        h = _loop_at(sub, wc)[0]
        ref = ph[rows[has], k]  # the phase on the branch the grid's unwrapping put it
        phc = np.angle(h) + 2 * np.pi * np.round((ref - np.angle(h)) / (2 * np.pi))
        out["gain_crossover_rad_s"][has] = wc
        out["phase_margin_deg"][has] = (np.degrees(phc) + 360.0) % 360.0 - 180.0
    hasp = np.isfinite(out["phase_crossover_rad_s"])
    if hasp.any():  # Im L = 0 with Re L < 0
        k = np.clip(np.searchsorted(w, out["phase_crossover_rad_s"][hasp]) - 1, 0, w.size - 2)
        sub = _take(m, hasp)
        wp = _refine(sub, w[k], w[k + 1], lambda h: np.imag(h) / np.abs(h))
        out["phase_crossover_rad_s"][hasp] = wp
        out["gain_margin_db"][hasp] = -20.0 * np.log10(np.abs(_loop_at(sub, wp)[0]))
    hasb = np.isfinite(out["bandwidth_hz"])
    if hasb.any():  # |T| 3 dB below its value at the grid's first frequency, as the margin rule defines it
        k = np.clip(np.searchsorted(w, 2 * np.pi * out["bandwidth_hz"][hasb]) - 1, 0, w.size - 2)
        ref = tdb[hasb, 0] - 3.0
        wb = _refine(_take(m, hasb), w[k], w[k + 1], lambda t: 20 * np.log10(np.abs(t)) - ref, part=1)
        out["bandwidth_hz"][hasb] = wb / (2 * np.pi)
    out["ms"] = _peak(m, w, curves["s_abs"], lambda h: np.abs(1.0 / (1.0 + h)))
    # the balanced disk margin (skew 0): alpha = 1 / max |S - 1/2|
    alpha = 1.0 / _peak(m, w, curves["sh_abs"], lambda h: np.abs(1.0 / (1.0 + h) - 0.5))
    out["disk_margin"] = alpha
    with np.errstate(divide="ignore", invalid="ignore"):
        out["disk_gain_margin_db"] = np.where(alpha < 2, 20 * np.log10((1 + alpha / 2) / (1 - alpha / 2)), np.inf)
    out["disk_phase_margin_deg"] = np.degrees(2 * np.arctan(alpha / 2))
    out["T_db"] = tdb
    return out


#: a number standing alone in a message (not part of a name such as ``bertolino2025.toml`` or a unit's ``m^3``)
_NUMBER = r"(?<![\w^.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])"


def _grouped_reasons(reasons, most: int = 3) -> dict:
    """The failures' reasons grouped by their wording with the numbers left out, the ``most`` most frequent, each
    shown by its first case with its own numbers: ``{example: count}``."""
    import re

    groups: dict = {}
    for r in reasons:
        key = re.sub(_NUMBER, "#", str(r))
        first, n = groups.get(key, (str(r), 0))
        groups[key] = (first, n + 1)
    top = sorted(groups.values(), key=lambda fn: -fn[1])[:most]
    return {first: n for first, n in top}


def sample_loop(unc: UncertaintySet, values: dict):
    """``(loop_matrices of the bench with values, "")``, or ``(None, reason)`` for a sample the bench refuses or
    cannot trim (recorded, never raised: a batch goes on)."""
    try:
        b = unc.bench.replace(**values)
        return loop_matrices(b, unc.force), ""
    except PneuforceError as exc:
        return None, str(exc).splitlines()[0]
    except (ValueError, np.linalg.LinAlgError) as exc:  # a sample the bench or the trim cannot take
        return None, f"{type(exc).__name__}: {exc}"


MAP_CHUNK = 1000  # parameter vectors per call of the mapped trim-and-Jacobian Function


@built_once(maxsize=16)
def loop_function(plant, bench, force: float):
    """``p -> (A, B, C, D, residual, P1, P2, Cv)``: the trim of :func:`~pneuforce.analysis.operating.trim_function`
    (started from ``bench``'s equilibrium holding ``force``) and the exact Jacobian of
    :func:`~pneuforce.analysis.linearize.jacobian_functions` at it, as one CasADi Function of the parameter
    vector: what :func:`loop_matrices` computes for one bench, for many at a time (mapped) and for the worst
    case's optimiser (differentiated)."""
    import casadi as ca

    from .linearize import jacobian_functions
    from .operating import trim_function

    p = ca.MX.sym("p", plant.p.numel())
    x, z, u, residual = trim_function(plant, bench, force)(p)
    A, B, C, D, _ = jacobian_functions(plant, ("V_ref",), ("F_e", "V_fb"))(x, z, u, p)
    s = plant.state_names
    return ca.Function("loop_at_trim", [p], [A, B, C, D, residual, x[s.index("P1")], x[s.index("P2")],
                                             x[s.index("Cv")]],
                       ["p"], ["A", "B", "C", "D", "residual", "P1", "P2", "Cv"])


@built_once(maxsize=16)
def _mapped(plant, bench, force: float):
    return loop_function(plant, bench, force).map(MAP_CHUNK)


def sample_loops(unc: UncertaintySet, samples: list[dict], progress: bool = False) -> list:
    """:func:`sample_loop` of every sample, the trims and Jacobians of all samples of the nominal bench's plant
    structure in one mapped CasADi Function (:func:`loop_function`). Each sample is still its own validated
    bench (its ranges and cross-checks, its message when it is refused); a sample whose structure differs (a
    choice, a parameter that changes the plant), or whose mapped trim fails the checks of
    :func:`~pneuforce.analysis.operating.trim` (converged, pressures within [P_d, P_s], ``|Cv| <= C_max``), goes
    the one-bench way, which names the reason."""
    from tqdm.auto import tqdm

    from ..model.plant import plant_for
    from .operating import physical_equilibrium

    nominal = unc.bench
    plant = plant_for(nominal, loop="open")
    flags = (nominal.C_leak == 0.0, nominal.K_i > 0)
    done: list = [None] * len(samples)
    fast, benches = [], []
    for i, v in enumerate(tqdm(samples, disable=not progress, desc="robust: benches", unit="sample")):
        try:
            b = nominal.replace(**v)
        except PneuforceError as exc:
            done[i] = (None, str(exc).splitlines()[0])
            continue
        if plant_for(b, loop="open") is plant and (b.C_leak == 0.0, b.K_i > 0) == flags:
            fast.append(i)
            benches.append(b)
        else:
            done[i] = sample_loop(unc, v)
    if fast:
        fn = _mapped(plant, nominal, float(unc.force))
        P = np.array([plant.param_vector(b) for b in benches]).T
        n = P.shape[1]
        pad = (-n) % MAP_CHUNK
        P = np.hstack([P, np.repeat(P[:, :1], pad, axis=1)])
        outs = []
        for k in range(0, P.shape[1], MAP_CHUNK):
            try:
                outs.append(fn(P[:, k:k + MAP_CHUNK]))
            except RuntimeError:  # CasADi could not evaluate a case of this chunk: NaNs, so its cases go one by one
                outs.append([np.full(np.asarray(x).shape, np.nan) for x in fn(P[:, :1].repeat(MAP_CHUNK, 1))])
        # a mapped (r, c) output is the cases' blocks side by side: (r, c N) -> (N, r, c), the padding cut off
        A, B, C, D, res, P1, P2, Cv = (np.hstack([np.asarray(o[j]) for o in outs]) for j in range(8))
        A, B, C, D = (M.reshape(M.shape[0], -1, M.shape[1] // P.shape[1]).transpose(1, 0, 2)[:n] for M in (A, B, C, D))
        B, D = B[:, :, 0], D[:, :, 0]
        res, P1, P2, Cv = (v.ravel()[:n] for v in (res, P1, P2, Cv))
        inside, within = physical_equilibrium(P1, P2, Cv, *(np.array([getattr(b, k) for b in benches])
                                                           for k in ("P_s", "P_d", "C_max")))
        good = (res <= 1e-9) & np.isfinite(A).all(axis=(1, 2)) & inside & within
        for j, (i, b) in enumerate(zip(fast, benches, strict=True)):
            if good[j]:
                done[i] = ({"A": A[j], "B": B[j], "C": C[j], "D": D[j], "K_p": b.K_p, "K_i": b.K_i,
                            "tau_d": b.tau_d, "pade": b.effective_pade_order, "K_tf": b.K_tf}, "")
            else:
                done[i] = sample_loop(unc, samples[i])
    return done


@dataclass
class RobustResult(Result):
    """Margins over the samples of an uncertainty set, beside the nominal bench's."""

    uncertainty: UncertaintySet
    frame: object  # pandas DataFrame: a row per sample, its values, its margins, status and reason
    nominal: dict
    targets: dict
    band: dict = field(default_factory=dict)  # |T| percentiles [dB] on the grid, for the Bode band
    worst: dict | None = None
    nonlinear: list | None = None

    @property
    def bench(self):
        return self.uncertainty.bench

    def to_frame(self):
        return self.frame

    def summary(self) -> dict:
        df = self.frame
        ok = df[df["status"] == "ok"]
        pct = {c: {f"p{q}": float(np.percentile(ok[c], q)) for q in (0, 5, 50, 95, 100)}
               for c in MARGIN_COLUMNS if c in ok and len(ok) and np.isfinite(ok[c]).any()}
        prob = {f"{c} >= {v:g}": float(np.mean(ok[c] >= v)) if len(ok) else float("nan")
                for c, v in self.targets.items()}
        if self.targets:
            meets = np.all([ok[c].to_numpy() >= v for c, v in self.targets.items()], axis=0)
            prob["all targets"] = float(np.mean(meets)) if len(ok) else float("nan")
        reasons = _grouped_reasons(df.loc[df["status"] != "ok", "reason"])
        return {"bench": self.bench.name, "uncertainty": self.uncertainty.source, "force_N": self.uncertainty.force,
                "samples": int(len(df)), "failed": int((df["status"] != "ok").sum()),
                "failure_reasons": reasons,
                "nominal": self.nominal, "percentiles": pct, "probability": prob, "targets": self.targets,
                "worst_case": self.worst, "nonlinear": self.nonlinear}

    def plot(self):
        """Histograms of the margins, the nominal value marked, and the band of the closed loop's magnitude."""
        import matplotlib.pyplot as plt

        ok = self.frame[self.frame["status"] == "ok"]
        fig, ax = plt.subplots(2, 3, figsize=(13, 7))
        for a, (c, label) in zip(ax.flat[:5], (("gain_margin_db", "gain margin [dB]"),
                                                ("phase_margin_deg", "phase margin [deg]"),
                                                ("disk_margin", "disk margin alpha"),
                                                ("ms", "Ms"), ("bandwidth_hz", "bandwidth [Hz]")), strict=True):
            x = ok[c][np.isfinite(ok[c])]
            # one filled outline, not forty bars: the same picture, a third less of the figure's drawing time
            a.hist(x, bins=40, color="0.6", histtype="stepfilled")
            a.axvline(self.nominal[c], color="C3", label="nominal")
            if c in self.targets:
                a.axvline(self.targets[c], color="C0", ls="--", label="target")
            a.set_xlabel(label)
            a.legend(fontsize=7)
        a = ax.flat[5]
        if self.band:
            w = np.asarray(self.band["omega"])
            a.fill_between(w, self.band["p5"], self.band["p95"], color="0.8", label="5-95 %")
            a.semilogx(w, self.band["p50"], "k", label="median")
            a.semilogx(w, self.band["nominal"], "C3--", label="nominal")
            a.set_xlabel("omega [rad/s]")
            a.set_ylabel("|T| [dB]")
            a.set_ylim(-40, 10)
            a.legend(fontsize=7)
        from pathlib import Path

        src = Path(self.uncertainty.source).name if self.uncertainty.source else "the uncertainty set"
        fig.suptitle(f"{self.bench.name}: {len(ok)} samples of {src} at {self.uncertainty.force:g} N")
        fig.tight_layout()
        return fig


def evaluate(unc: UncertaintySet, samples: list[dict], progress: bool = False):
    """``(margins per sample, statuses, reasons, |T| dB rows)`` for a list of parameter dicts."""
    done = sample_loops(unc, samples, progress)
    n = len(samples)
    cols = {c: np.full(n, np.nan) for c in MARGIN_COLUMNS}
    tdb = np.full((n, GRID.size), np.nan)
    status = np.array(["ok" if m is not None else "failed" for m, _ in done], dtype=object)
    reasons = [r for _, r in done]
    by_size: dict = {}
    for i, (m, _) in enumerate(done):
        if m is not None:
            by_size.setdefault(m["A"].shape[0], []).append(i)
    for idx in by_size.values():
        for lo in range(0, len(idx), 2000):  # in chunks: the responses of 2000 cases on the grid, 45 MB
            part = idx[lo:lo + 2000]
            res = batch_margins({k: np.array([done[i][0][k] for i in part]) for k in done[part[0]][0]})
            for c in MARGIN_COLUMNS:
                cols[c][part] = res[c]
            tdb[part] = res["T_db"]
    return cols, status, reasons, tdb


def monte_carlo(unc: UncertaintySet, n: int = 1000, *, seed: int = 0, targets=None,
                progress: bool = False) -> RobustResult:
    """Margins of ``n`` samples of ``unc`` and of its nominal bench (docs/robustness.md RB2)."""
    import pandas as pd

    targets = dict(TARGETS if targets is None else targets)
    unknown = set(targets) - set(MARGIN_COLUMNS)
    if unknown:
        raise InputError(f"targets: {sorted(unknown)[0]!r} is not one of {', '.join(MARGIN_COLUMNS)}")
    samples = unc.sample(n, seed)
    cols, status, reasons, tdb = evaluate(unc, [{}] + samples, progress)
    if status[0] != "ok":
        raise InputError(f"the nominal bench {unc.bench.name!r} has no loop at {unc.force:g} N: {reasons[0]}")
    nominal = {c: float(cols[c][0]) for c in MARGIN_COLUMNS}
    frame = pd.DataFrame(samples)
    for c in MARGIN_COLUMNS:
        frame[c] = cols[c][1:]
    frame["status"], frame["reason"] = status[1:], reasons[1:]
    good = tdb[1:][status[1:] == "ok"]
    band = {"omega": GRID.tolist(), "nominal": tdb[0].tolist()}
    if len(good):
        band.update({f"p{q}": np.percentile(good, q, axis=0).tolist() for q in (5, 50, 95)})
    return RobustResult(unc, frame, nominal, targets, band)


#: the gain-margin percentiles whose nearest samples are confirmed, in the order they are taken
PICK_PERCENTILES = (0, 5, 50, 25, 1, 10, 75, 95, 99)


def nonlinear_picks(res: RobustResult, k: int) -> list[tuple[str, dict]]:
    """The ``k`` loops to confirm on the nonlinear plant: the worst case's corner (when computed), then the samples
    nearest the gain margin's percentiles of :data:`PICK_PERCENTILES`."""
    unc, df = res.uncertainty, res.frame[res.frame["status"] == "ok"]
    picks = []
    if res.worst and "gain_margin_db" in res.worst:
        picks.append(("worst-case corner", dict(res.worst["gain_margin_db"]["at"])))
    for q in PICK_PERCENTILES if len(df) else ():
        target = np.percentile(df["gain_margin_db"], q)
        i = int(np.argmin(np.abs(df["gain_margin_db"].to_numpy() - target)))
        picks.append((f"sample at the p{q} gain margin", {n: df[n].iloc[i] for n in unc.names}))
    return picks[:k]


def confirm_one(unc: UncertaintySet, which: str, values: dict, amplitude: float = 200.0, workers: int = 1) -> dict:
    """One loop of :func:`confirm_nonlinear`: the sine-stream of the sample's closed loop on IDAS at its gain and
    phase crossovers against its own linear closed loop; a failure is recorded in the result (``error``), not
    raised, so that the other loops go on."""
    from .sinestream import frequency_response

    row = {"which": which, "values": {n: float(v) if isinstance(v, float | int | np.floating) else v
                                      for n, v in values.items()}}
    try:
        b = unc.bench.replace(**values)
        m = {key: np.array([v]) for key, v in loop_matrices(b, unc.force).items()}
        lin = batch_margins(m)
        w = np.array([x for x in (lin["gain_crossover_rad_s"][0], lin["phase_crossover_rad_s"][0])
                      if np.isfinite(x)])
        T = _loop_at({key: np.repeat(v, w.size, axis=0) for key, v in m.items()}, w)[1]
        fr = frequency_response(b, w, amplitude, offset=unc.force, workers=workers, progress=False).frame
    except PneuforceError as exc:
        return {**row, "error": str(exc).splitlines()[0]}
    nl = fr["nonlinear_mag_db"].to_numpy()
    ld = 20 * np.log10(np.abs(T))
    return {**row, "gain_margin_db": float(lin["gain_margin_db"][0]), "omega_rad_s": w.tolist(),
            "nonlinear_mag_db": nl.tolist(), "linear_mag_db": ld.tolist(),
            "max_difference_db": float(np.max(np.abs(nl - ld)))}


def confirm_nonlinear(res: RobustResult, k: int = 3, amplitude: float = 200.0, workers: int = 1,
                      mapper=None) -> list[dict]:
    """The linear verdict checked on the nonlinear plant (RB3): for the loops of :func:`nonlinear_picks`, the
    sine-stream of the closed loop on IDAS at each sample's gain and phase crossovers, about the set's force with
    ``amplitude`` [N], against that sample's own linear closed loop at the same frequencies (:func:`confirm_one`).
    ``mapper(fn, args_list)`` runs the loops elsewhere (the CLI passes the Dask cluster's map for more than a
    handful, ``pneuforce.batch.cluster.map_on_dask``); by default they run here, one after the other."""
    unc = res.uncertainty
    args = [(unc, which, values, amplitude) for which, values in nonlinear_picks(res, k)]
    out = [confirm_one(*a, workers=workers) for a in args] if mapper is None else mapper(confirm_one, args)
    res.nonlinear = out
    return out
