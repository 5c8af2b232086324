"""A PI designed for what the bench may be: the margin targets held at the worst plant of an uncertainty set
(docs/robustness.md RB4).

The plants are linearised once -- the box's corners (all of them up to 2^8), the nominal bench and, if asked,
Monte Carlo samples -- each at its own equilibrium holding the set's force
(:func:`~pneuforce.analysis.robust.loop_matrices`). Their responses on a frequency grid do not depend on the PI,
so a candidate ``(K_p, K_i)`` costs only the PI's response times the stored ones; the margins of every plant
under every candidate on a grid of gains come from the one vectorised margin rule
(:func:`~pneuforce.analysis.freqresp.margins_on_grid`). The design maximises the nominal plant's -3 dB
bandwidth over the gains whose worst gain and phase margins over the plants meet the targets, on a log grid of
gains refined twice around the best. The nominal design (the same search, the targets on the nominal plant alone)
is returned beside it with its own worst margins over the set, so the price of robustness is stated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from ..analysis.fig4 import closed_loop_jw
from ..analysis.freqresp import batch_freq_eval, margins_on_grid
from ..analysis.protocol import Result
from ..analysis.robust import batch_margins, delay_jw, pi_jw, sample_loops
from ..errors import InputError
from ..model.uncertainty import UncertaintySet

__all__ = ["RobustDesign", "robust_pi", "refined_margins"]

GRID = np.logspace(-1, 4, 360)  # rad/s


@dataclass
class RobustDesign(Result):
    """The robust PI and the nominal one, each with its margins at the nominal plant and at the worst plant."""

    uncertainty: UncertaintySet
    robust: dict
    nominal: dict
    plants: int
    targets: dict

    @property
    def bench(self):
        return self.uncertainty.bench

    def summary(self) -> dict:
        return {"bench": self.bench.name, "uncertainty": self.uncertainty.source, "plants": self.plants,
                "targets": self.targets, "robust": self.robust, "nominal": self.nominal}

    def to_frame(self):
        import pandas as pd

        return pd.DataFrame([{"design": "robust", **self.robust}, {"design": "nominal", **self.nominal}])

    def plot(self):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for name, d in (("nominal", self.nominal), ("robust", self.robust)):
            ax.bar([f"{name}\nGM nominal", f"{name}\nGM worst"], [d["gm_nominal_db"], d["gm_worst_db"]])
        ax.axhline(self.targets["gm"], color="k", ls="--", label="target")
        ax.set_ylabel("gain margin [dB]")
        ax.legend()
        fig.tight_layout()
        return fig


def _plants(unc: UncertaintySet, samples: int, seed: int, corners: bool = True):
    box = unc.box()
    if corners and len(box) > 8:
        raise InputError(f"robust design: {len(box)} uncertain parameters make {2 ** len(box)} corners; at most 8")
    edge = [dict(zip(box, c, strict=True)) for c in product(*box.values())] if corners else []
    cases = [{}] + edge + (unc.sample(samples, seed) if samples else [])
    done = sample_loops(unc, cases)
    if done[0][0] is None:
        raise InputError(f"the nominal bench has no loop at {unc.force:g} N: {done[0][1]}")
    keep = [i for i, (m, _) in enumerate(done) if m is not None and m["A"].shape == done[0][0]["A"].shape]
    ok = [done[i][0] for i in keep]
    G = batch_freq_eval(*(np.array([m[k] for m in ok]) for k in ("A", "B", "C", "D")), GRID, shared_balance=True)
    tau = np.array([m["tau_d"] for m in ok])
    pade = np.array([m["pade"] for m in ok])
    K_tf = np.array([m["K_tf"] for m in ok])
    return G, tau, pade, K_tf, len(cases) - len(ok), [cases[i] for i in keep], ok


def _evaluate(G, D, K_tf, kp, ki):
    """Margins of every plant (rows of ``G``) under each gain pair: arrays (gains, plants)."""
    n_g, n_p = kp.size, G.shape[0]
    C = pi_jw(kp[:, None], ki[:, None], GRID[None, :])
    L = (C[:, None, :] * (D * G[:, 1])[None]).reshape(n_g * n_p, -1)
    T = closed_loop_jw(np.tile(K_tf, n_g)[:, None], (C[:, None, :] * (D * G[:, 0])[None]).reshape(n_g * n_p, -1), L)
    m = margins_on_grid(GRID, L, None, T)
    return {k: v.reshape(n_g, n_p) for k, v in m.items()}


def _share_meets(G, D, K_tf, gm, pm, rows, kp, ki, probability: float):
    """``(ok, nominal bandwidth)`` per gain pair, the targets held at a share ``probability`` of the plants
    ``rows``: the plants taken in blocks of 50, a gain pair dropped as soon as its failures exceed what the share
    allows (the high gains fail on most plants of the first block), so that only the close calls see every plant."""
    nom = _evaluate(G[:1], D[:1], K_tf[:1], kp, ki)
    bw = np.nan_to_num(nom["bandwidth_hz"][:, 0], nan=-np.inf)
    allowed = math.floor((1.0 - probability) * rows.size + 1e-9)
    fails = np.zeros(kp.size, int)
    alive = np.ones(kp.size, bool)
    for a in range(0, rows.size, 50):
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        blk = rows[a:a + 50]
        for c in range(0, idx.size, max(1, 24000 // blk.size)):
            sel = idx[c:c + max(1, 24000 // blk.size)]
            m = _evaluate(G[blk], D[blk], K_tf[blk], kp[sel], ki[sel])
            fails[sel] += np.sum((m["gain_margin_db"] < gm) | (m["phase_margin_deg"] < pm), axis=1)
        alive &= fails <= allowed
    return alive, np.where(alive, bw, -np.inf)


def _search(G, D, K_tf, gm, pm, rows, probability: float | None = None):
    """The gains of the largest nominal bandwidth with GM >= gm and PM >= pm at every plant of ``rows`` (or at a
    share ``probability`` of them): a log grid of gains refined twice around the best; for the worst case, after
    the first pass only the plants that were ever the worst of a candidate are kept (the binding ones), and the
    result is checked on all of ``rows`` again, a violating plant added and the search repeated until it holds."""
    if probability is not None:  # every plant counts towards the share: no shrinking
        return _search_on(G, D, K_tf, gm, pm, rows, shrink=False, probability=probability)[0]
    active = np.asarray(rows)
    for _ in range(10):
        best, binding = _search_on(G, D, K_tf, gm, pm, active, shrink=active.size > 16)
        m = _evaluate(G, D, K_tf, np.array([best[0]]), np.array([best[1]]))
        bad = rows[(m["gain_margin_db"][0, rows] < gm - 1e-9) | (m["phase_margin_deg"][0, rows] < pm - 1e-9)]
        if bad.size == 0:
            return best
        active = np.unique(np.concatenate([binding, bad[:4], [0]]))
    raise InputError("robust design: the search did not settle on gains that hold the targets at every plant")


def _all_meet(G, D, K_tf, gm, pm, rows, binding, kp, ki):
    """``(ok, nominal bandwidth, the worst plants)`` per gain pair, the targets held at every plant of ``rows``
    (evaluated on the nominal plant and ``binding``, about 24,000 loops on the grid at a time)."""
    ok_all, bw, worst = np.zeros(kp.size, bool), np.full(kp.size, -np.inf), []
    sub = np.unique(np.concatenate([[0], binding]))  # the nominal plant first: its bandwidth is the objective
    pos = np.searchsorted(sub, rows)
    per = max(1, 24000 // sub.size)
    for a in range(0, kp.size, per):
        m = _evaluate(G[sub], D[sub], K_tf[sub], kp[a:a + per], ki[a:a + per])
        ok = (np.min(m["gain_margin_db"][:, pos], axis=1) >= gm) & (np.min(m["phase_margin_deg"][:, pos], axis=1) >= pm)
        ok_all[a:a + per] = ok
        bw[a:a + per] = np.where(ok, np.nan_to_num(m["bandwidth_hz"][:, 0], nan=-np.inf), -np.inf)
        worst += [sub[pos][np.argmin(m["gain_margin_db"][:, pos], axis=1)],
                  sub[pos][np.argmin(m["phase_margin_deg"][:, pos], axis=1)]]
    return ok_all, bw, worst


def _search_on(G, D, K_tf, gm, pm, rows, shrink: bool, probability: float | None = None):
    lo, hi = np.log10([0.2, 0.05]), np.log10([200.0, 5000.0])
    best = None
    binding = np.asarray(rows)
    for _ in range(3):
        kp, ki = (10 ** g.ravel() for g in np.meshgrid(np.linspace(lo[0], hi[0], 24), np.linspace(lo[1], hi[1], 24)))
        if probability is None:
            ok_all, bw, worst = _all_meet(G, D, K_tf, gm, pm, rows, binding, kp, ki)
            if shrink:
                binding = rows = np.unique(np.concatenate(worst))
        else:
            ok_all, bw = _share_meets(G, D, K_tf, gm, pm, rows, kp, ki, probability)
        if not ok_all.any():
            break
        i = int(np.argmax(bw))
        best = (kp[i], ki[i])
        half = (hi - lo) / 23 * 2.0  # two grid steps either side of the best
        c = np.log10(best)
        lo, hi = c - half, c + half
    if best is None:
        share = "every plant" if probability is None else f"{probability:.1%} of the plants"
        raise InputError(f"no PI gains hold GM >= {gm:g} dB and PM >= {pm:g} deg at {share} of the set: "
                         "the set is too wide for these targets")
    return best, binding


def refined_margins(loops: list, kp: float, ki: float) -> dict:
    """The margins of every plant of ``loops`` (:func:`~pneuforce.analysis.robust.loop_matrices`' entries) under
    the PI ``(kp, ki)``, each crossing refined on the exact response: the one margin routine of the uncertainty set
    (:func:`~pneuforce.analysis.robust.batch_margins`, which ``robust`` and its worst case read too)."""
    m = {k: np.array([x[k] for x in loops]) for k in loops[0]}
    m["K_p"], m["K_i"] = np.full(len(loops), float(kp)), np.full(len(loops), float(ki))
    return batch_margins(m)


def _hold(loops: list, kp: float, ki: float, gm: float, pm: float, rows, probability: float | None) -> float:
    """The largest scale ``s`` in (0, 1] of both gains at which the refined margins meet the targets at every plant
    of ``rows`` (or at the share ``probability`` of them): the search reads its margins off the grid, which
    over-reads them by up to a few hundredths of a dB. The gain margin falls by exactly ``20 log10 s``; the phase
    margin by bisection in ``log s``."""
    rows = np.asarray(rows)
    allowed = 0 if probability is None else math.floor((1.0 - probability) * rows.size + 1e-9)

    def fails(scale):
        m = refined_margins(loops, kp * scale, ki * scale)
        return int(np.sum((m["gain_margin_db"][rows] < gm) | (m["phase_margin_deg"][rows] < pm)))

    s = 1.0
    gmr = np.sort(refined_margins(loops, kp, ki)["gain_margin_db"][rows])[allowed]  # the share's worst
    if gmr < gm:
        s = 10.0 ** ((gmr - gm) / 20.0) * (1.0 - 1e-9)
    if fails(s) <= allowed:
        return s
    lo, hi = 0.5 * s, s
    if fails(lo) > allowed:
        raise InputError(f"robust design: the gains K_p = {kp:.4g}, K_i = {ki:.4g} found on the grid miss the targets "
                         "at the refined margins, and no scale of them meets them")
    for _ in range(30):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if fails(mid) <= allowed else (lo, mid)
    return lo


def _describe(loops: list, kp, ki, gm: float, pm: float, rows) -> dict:
    """The design's figures at the refined margins (:func:`refined_margins`): nominal, worst over the plants, the
    share of ``rows`` meeting the targets."""
    m = refined_margins(loops, kp, ki)
    w = int(np.argmin(m["gain_margin_db"]))
    ok = (m["gain_margin_db"][rows] >= gm) & (m["phase_margin_deg"][rows] >= pm)
    return {"K_p": float(kp), "K_i": float(ki), "bandwidth_hz": float(m["bandwidth_hz"][0]),
            "gm_nominal_db": float(m["gain_margin_db"][0]), "pm_nominal_deg": float(m["phase_margin_deg"][0]),
            "gm_worst_db": float(np.min(m["gain_margin_db"])),
            "pm_worst_deg": float(np.min(m["phase_margin_deg"])), "worst_plant": w,
            "worst_pm_plant": int(np.argmin(m["phase_margin_deg"])),
            "share_meeting_targets": float(np.mean(ok)), "share_lower_95": _lower_bound(int(ok.sum()), ok.size)}


def _lower_bound(k: int, n: int, level: float = 0.95) -> float:
    """The one-sided Clopper-Pearson lower confidence bound of a probability seen ``k`` times in ``n`` draws."""
    from scipy.stats import beta

    return 0.0 if k == 0 else float(beta.ppf(1.0 - level, k, n - k + 1))


def robust_pi(unc: UncertaintySet, gm: float = 10.0, pm: float = 60.0, *, samples: int = 0,
              seed: int = 0, probability: float | None = None) -> RobustDesign:
    """The PI of the largest nominal bandwidth whose gain and phase margins meet ``gm`` [dB] and ``pm`` [deg] at
    every plant of ``unc`` (its box's corners, and ``samples`` Monte Carlo draws), beside the nominal design.

    With ``probability`` the targets are held at that share of ``samples`` draws of the set's distribution instead
    (the corners left out: a chance constraint, not a worst case); each design reports the share of the draws at
    which it meets the targets and the one-sided 95 % Clopper-Pearson lower bound of that probability."""
    if not (0 < gm <= 60 and 0 < pm < 180):
        raise InputError(f"targets gm = {gm!r} dB, pm = {pm!r} deg: allowed (0, 60] dB and (0, 180) deg")
    if probability is not None:
        if not 0.5 <= probability < 1.0:
            raise InputError(f"probability = {probability!r}: allowed [0.5, 1); for 1, the worst case, leave it out")
        if samples < 100:
            raise InputError(f"probability = {probability:g} needs samples >= 100 draws to stand on (got {samples})")
    G, tau, pade, K_tf, failed, cases, loops = _plants(unc, samples, seed, corners=probability is None)
    D = delay_jw(tau, pade, GRID)
    every = np.arange(G.shape[0])
    draws = every[1:] if probability is not None else every  # the share is over the draws, not the nominal
    found = {}
    for name, rows, share in (("robust", draws, probability), ("nominal", np.array([0]), None)):
        kp, ki = _search(G, D, K_tf, gm, pm, rows, share)
        scale = _hold(loops, kp, ki, gm, pm, rows, share)  # the targets met at the refined margins
        found[name] = _describe(loops, kp * scale, ki * scale, gm, pm, draws)
    robust, nominal = found["robust"], found["nominal"]
    for d in (robust, nominal):
        d["plants_without_loop"] = failed
        d["worst_at"] = {k: float(v) if isinstance(v, float | int) else v for k, v in cases[d["worst_plant"]].items()}
        d["worst_pm_at"] = {k: float(v) if isinstance(v, float | int) else v
                            for k, v in cases[d["worst_pm_plant"]].items()}
    targets = {"gm": gm, "pm": pm, **({"probability": probability} if probability is not None else {})}
    return RobustDesign(unc, robust, nominal, int(G.shape[0]), targets)
