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

from dataclasses import dataclass
from itertools import product

import numpy as np

from ..analysis.fig4 import closed_loop_jw
from ..analysis.freqresp import batch_freq_eval, margins_on_grid
from ..analysis.protocol import Result
from ..analysis.robust import delay_jw, pi_jw, sample_loop
from ..errors import InputError
from ..model.uncertainty import UncertaintySet

__all__ = ["RobustDesign", "robust_pi"]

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


def _plants(unc: UncertaintySet, samples: int, seed: int):
    box = unc.box()
    if len(box) > 8:
        raise InputError(f"robust design: {len(box)} uncertain parameters make {2 ** len(box)} corners; at most 8")
    corners = [dict(zip(box, c, strict=True)) for c in product(*box.values())]
    cases = [{}] + corners + (unc.sample(samples, seed) if samples else [])
    done = [sample_loop(unc, v) for v in cases]
    if done[0][0] is None:
        raise InputError(f"the nominal bench has no loop at {unc.force:g} N: {done[0][1]}")
    keep = [i for i, (m, _) in enumerate(done) if m is not None and m["A"].shape == done[0][0]["A"].shape]
    ok = [done[i][0] for i in keep]
    G = batch_freq_eval(*(np.array([m[k] for m in ok]) for k in ("A", "B", "C", "D")), GRID)
    tau = np.array([m["tau_d"] for m in ok])
    pade = np.array([m["pade"] for m in ok])
    K_tf = np.array([m["K_tf"] for m in ok])
    return G, tau, pade, K_tf, len(cases) - len(ok), [cases[i] for i in keep]


def _evaluate(G, D, K_tf, kp, ki):
    """Margins of every plant (rows of ``G``) under each gain pair: arrays (gains, plants)."""
    n_g, n_p = kp.size, G.shape[0]
    C = pi_jw(kp[:, None], ki[:, None], GRID[None, :])
    L = (C[:, None, :] * (D * G[:, 1])[None]).reshape(n_g * n_p, -1)
    T = closed_loop_jw(np.tile(K_tf, n_g)[:, None], (C[:, None, :] * (D * G[:, 0])[None]).reshape(n_g * n_p, -1), L)
    m = margins_on_grid(GRID, L, None, T)
    return {k: v.reshape(n_g, n_p) for k, v in m.items()}


def _search(G, D, K_tf, gm, pm, rows):
    """The gains of the largest nominal bandwidth with GM >= gm and PM >= pm at every plant of ``rows``: a log
    grid of gains refined twice around the best; after the first pass only the plants that were ever the worst of
    a candidate are kept (the binding ones), and the result is checked on all of ``rows`` again, a violating plant
    added and the search repeated until it holds."""
    active = np.asarray(rows)
    for _ in range(10):
        best, binding = _search_on(G, D, K_tf, gm, pm, active, shrink=active.size > 16)
        m = _evaluate(G, D, K_tf, np.array([best[0]]), np.array([best[1]]))
        bad = rows[(m["gain_margin_db"][0, rows] < gm - 1e-9) | (m["phase_margin_deg"][0, rows] < pm - 1e-9)]
        if bad.size == 0:
            return best
        active = np.unique(np.concatenate([binding, bad[:4], [0]]))
    raise InputError("robust design: the search did not settle on gains that hold the targets at every plant")


def _search_on(G, D, K_tf, gm, pm, rows, shrink: bool):
    lo, hi = np.log10([0.2, 0.05]), np.log10([200.0, 5000.0])
    best = None
    binding = np.asarray(rows)
    for _ in range(3):
        kp, ki = (10 ** g.ravel() for g in np.meshgrid(np.linspace(lo[0], hi[0], 24), np.linspace(lo[1], hi[1], 24)))
        ok_all, bw = np.zeros(kp.size, bool), np.full(kp.size, -np.inf)
        worst = []
        sub = np.unique(np.concatenate([[0], binding]))  # the nominal plant first: its bandwidth is the objective
        for a in range(0, kp.size, 48):
            m = _evaluate(G[sub], D[sub], K_tf[sub], kp[a:a + 48], ki[a:a + 48])
            pos = np.searchsorted(sub, rows)
            ok = (np.min(m["gain_margin_db"][:, pos], axis=1) >= gm) & \
                (np.min(m["phase_margin_deg"][:, pos], axis=1) >= pm)
            ok_all[a:a + 48] = ok
            bw[a:a + 48] = np.where(ok, np.nan_to_num(m["bandwidth_hz"][:, 0], nan=-np.inf), -np.inf)
            worst += [sub[pos][np.argmin(m["gain_margin_db"][:, pos], axis=1)],
                      sub[pos][np.argmin(m["phase_margin_deg"][:, pos], axis=1)]]
        if shrink:
            binding = rows = np.unique(np.concatenate(worst))
        if not ok_all.any():
            break
        i = int(np.argmax(bw))
        best = (kp[i], ki[i])
        step = (hi - lo) / 23 * 2.0
        c = np.log10(best)
        lo, hi = c - step, c + step
    if best is None:
        raise InputError(f"no PI gains hold GM >= {gm:g} dB and PM >= {pm:g} deg at every plant of the set: "
                         "the set is too wide for these targets")
    return best, binding


def _describe(G, D, K_tf, kp, ki) -> dict:
    m = _evaluate(G, D, K_tf, np.array([kp]), np.array([ki]))
    w = int(np.argmin(m["gain_margin_db"][0]))
    return {"K_p": float(kp), "K_i": float(ki), "bandwidth_hz": float(m["bandwidth_hz"][0, 0]),
            "gm_nominal_db": float(m["gain_margin_db"][0, 0]), "pm_nominal_deg": float(m["phase_margin_deg"][0, 0]),
            "gm_worst_db": float(np.min(m["gain_margin_db"][0])),
            "pm_worst_deg": float(np.min(m["phase_margin_deg"][0])), "worst_plant": w}


def robust_pi(unc: UncertaintySet, gm: float = 10.0, pm: float = 60.0, *, samples: int = 0,
              seed: int = 0) -> RobustDesign:
    """The PI of the largest nominal bandwidth whose gain and phase margins meet ``gm`` [dB] and ``pm`` [deg] at
    every plant of ``unc`` (its box's corners, and ``samples`` Monte Carlo draws), beside the nominal design."""
    if not (0 < gm <= 60 and 0 < pm < 180):
        raise InputError(f"targets gm = {gm!r} dB, pm = {pm!r} deg: allowed (0, 60] dB and (0, 180) deg")
    G, tau, pade, K_tf, failed, cases = _plants(unc, samples, seed)
    D = delay_jw(tau, pade, GRID)
    every = np.arange(G.shape[0])
    robust = _describe(G, D, K_tf, *_search(G, D, K_tf, gm, pm, every))
    nominal = _describe(G, D, K_tf, *_search(G, D, K_tf, gm, pm, np.array([0])))
    for d in (robust, nominal):
        d["plants_without_loop"] = failed
        d["worst_at"] = {k: float(v) if isinstance(v, float | int) else v for k, v in cases[d["worst_plant"]].items()}
    return RobustDesign(unc, robust, nominal, int(G.shape[0]), {"gm": gm, "pm": pm})
