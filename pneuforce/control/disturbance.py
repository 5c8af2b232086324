"""The disturbance path of the loop, rod speed -> surplus force, measured sine by sine on the nonlinear plant with
each controller and set against the linear models (a study of :mod:`pneuforce.control.loadsim`'s controllers)."""

from __future__ import annotations

import math

import numpy as np

from ..analysis.operating import trim
from ..analysis.simulate import simulate
from ..analysis.sinestream.estimator import fundamental
from ..model.params import Bench
from ..model.signals import Constant, RodSine, Scenario
from .compensators import FlowFeedforward, VelocityFeedforward, linear_feedforward_gains

__all__ = ["disturbance_response", "plot_disturbance_response"]


def disturbance_response(bench: Bench, omegas, *, speed: float = 0.01, force: float = 2000.0,
                         controllers=("pi", "pi+ff_linear", "pi+ff_flow"), periods: int = 10,
                         design_hz: float = 1.0, progress: bool = False):
    """The disturbance path, rod speed -> surplus force [N/(m/s)], of the nonlinear plant with each controller,
    measured sine by sine, against the linear models.

    For each ``omega`` [rad/s] the rod follows a sine of peak speed ``speed`` [m/s]; after half of
    ``max(1 s, periods)`` the fundamental of ``F_e - F_set`` over that of ``v_rod`` is the estimate (the
    sine-stream's method, on :func:`pneuforce.simulate`). The linear models are the exact Jacobian loop at the
    blocked-rod trim holding ``force``: ``G_d S`` for the PI alone and ``(G_d + P_F D (K_v + j w K_a)) S`` with
    the linear feedforward designed at ``design_hz``. Returns a DataFrame with ``omega_rad_s`` and, per
    controller, ``<name>_mag_db``/``<name>_phase_deg`` (nonlinear) and ``linear_pi_*``, ``linear_ff_*``.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    from ..analysis.freqresp import freq_eval
    from ..analysis.loop import loop_model

    K_v, K_a = linear_feedforward_gains(bench, force, omega0=2 * math.pi * design_hz)
    smooth = bench.replace(F_C=0.0, F_brk=0.0, f_v=0.0)
    op = trim(smooth, force, loop="open")
    lm = loop_model(smooth, "jacobian", point=op)
    comps = {"pi": None, "pi+ff_linear": VelocityFeedforward(K_v, K_a),
             "pi+ff_flow": FlowFeedforward(friction=bench.F_C > 0 or bench.F_brk > 0)}
    rows = []
    for w in tqdm(np.asarray(omegas, float), disable=not progress, desc="disturbance path", unit="freq"):
        T = max(1.0, periods * 2 * math.pi / w)
        t = np.linspace(0.0, T, int(round(T * max(1e4, 40 * w / (2 * math.pi)))) + 1)
        scen = Scenario(Constant(force), RodSine(amplitude=speed / w, omega=w))
        late = t >= T / 2
        row = {"omega_rad_s": float(w)}
        for name in controllers:
            r = simulate(bench, scen, T, t=t, compensator=comps[name])
            H = fundamental(t[late], (r["F_e"] - r["F_set"])[late], w) / fundamental(t[late], r["v_rod"][late], w)
            row[f"{name}_mag_db"], row[f"{name}_phase_deg"] = 20 * math.log10(abs(H)), math.degrees(np.angle(H))
        S = 1.0 / (1.0 + complex(freq_eval(lm.L, [w])[0]))
        Gd = complex(lm.disturbance(1j * w))
        PFD = complex(freq_eval(lm.plant[0, 0], [w])[0]) * complex(freq_eval(lm.delay, [w])[0])
        for label, H in (("linear_pi", Gd * S), ("linear_ff", (Gd + PFD * (K_v + 1j * w * K_a)) * S)):
            row[f"{label}_mag_db"], row[f"{label}_phase_deg"] = 20 * math.log10(abs(H)), math.degrees(np.angle(H))
        rows.append(row)
    return pd.DataFrame(rows)


def plot_disturbance_response(df):
    """Magnitude of the disturbance path per controller, nonlinear (markers) and linear (lines)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    w = df["omega_rad_s"]
    for c in [c for c in df.columns if c.endswith("_mag_db")]:
        name = c[:-7]
        style = "-" if name.startswith("linear") else "o"
        ax.semilogx(w, df[c], style, ms=4, label=name.replace("linear_", "linear model, "))
    ax.set_xlabel("omega [rad/s]")
    ax.set_ylabel("|surplus force / rod speed| [dB re 1 N s/m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
