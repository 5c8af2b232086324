"""The sampled loop of the MPC runner: a controller every ``Ts`` against the nonlinear plant held over the sample.

Every controller's command reaches the valve the bench's loop delay ``tau_d`` after its sample (acquisition,
computation and output, the delay the continuous PI's loop carries as its Pade approximant): the one sampled-data
loop of every controller (docs/controllers.md K10).

:func:`sampled_loop` sets the loop up (the open-loop plant with the scenario's rod motion, its period integrator
(docs/signals.md S5), the trim at the initial setpoint, the setpoint and the rod's motion on the sample grid);
:func:`closed_loop` runs one controller in it (``step(k, y_meas, F_ref) -> (V_ref, info)``) and logs every sample.
The runner (:mod:`pneuforce.control.mpc_runner`), the load simulation's sampled controllers and the
software-in-the-loop runs of the exported C all go through these two.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..analysis.loop import loop_delay_split
from ..analysis.operating import trim
from ..analysis.periods import period_integrator
from ..analysis.simulate import dae_functions
from ..errors import SimulationError
from ..fastcall import FastFunction
from ..model.plant import plant_for
from ..model.signals import Constant, Scenario
from ..threads import built_once

__all__ = ["sampled_loop", "closed_loop", "loop_delay_split", "at_valve"]


def closed_loop(sc, ctrl, loop: dict, progress: bool, label: str):
    """One controller on the scenario, sampled at ``Ts`` against the nonlinear plant; the log as a DataFrame."""
    import pandas as pd
    from tqdm.auto import tqdm

    plant, integ, inputs_fun, p = loop["plant"], loop["integ"], loop["inputs_fun"], loop["p"]
    lead = loop.get("integ_lead")
    Ts, n_steps, F_ref = loop["Ts"], loop["n_steps"], loop["F_ref"]
    theta_rod, i_rod = loop["theta_rod"], loop["i_rod"]
    iF, iP1, iP2 = (plant.state_names.index(k) for k in ("F_m", "P1", "P2"))
    iFe = plant.output_names.index("F_e")
    x, z = loop["x0"].copy(), loop["z0"].copy()
    rng = np.random.default_rng(sc.seed)  # the same noise sequence for every controller
    rows = []
    # the inputs and the plant's outputs at each sample, one Function on numpy buffers (a plain Function call converts
    # every argument through DM: a third of a sample's time, BENCHMARKS.md "Sampled signals")
    logged = FastFunction(_logged(plant, inputs_fun))
    held = loop["held"]
    pieces = held.n_u > 0  # a sampled motion: its piece of the input looked up at each sample, else none
    no_u = np.zeros((0, 1))
    bar = tqdm(total=n_steps, disable=not progress, desc=f"{label} {sc.name}", unit="step")
    whole, frac = loop["delay_samples"], loop["delay_fraction"]
    issued: list = []  # the commands in the order they were issued

    def applied(j: int) -> float:  # the command issued at sample j (before the run: the trim's)
        return issued[j] if j >= 0 else loop["V0"]

    for k in range(n_steps):
        tk = k * Ts
        y_meas = np.array([x[iF], x[iP1], x[iP2]]) + rng.normal(0.0, 1.0, 3) * np.asarray(sc.noise)
        V, info = ctrl.step(k, y_meas, F_ref)
        issued.append(V)
        th = np.concatenate([[V], theta_rod])
        wk = held.u_columns([tk]) if pieces else no_u
        uk, yk = (v.ravel() for v in logged(tk, th, wk, x, z, p))
        extra = info.get("extra", {})
        rows.append((tk, F_ref[k], float(yk[iFe]), x[iP1], x[iP2], x[iF], V, info["controller_time_s"],
                     info["solver_status"], info["deadline_miss"], info["fallback"], info["d_valve"],
                     info["d_force_N"], *x, *uk[i_rod], *yk, *extra.values()))
        try:
            # a sampled motion's knot inside the period: one piece per part, each with its own piece of the input;
            # the loop delay tau_d = whole Ts + frac: the command issued `whole` samples ago from t_k + frac, the one
            # before it until then (docs/controllers.md K10)
            cuts = sorted({tk, tk + Ts, *loop["splits"].get(k, ()), *((tk + frac,) if frac else ())})
            xs, zs = x / plant.x_scale, z / plant.z_scale
            for a, bnd in zip(cuts[:-1], cuts[1:], strict=True):
                # the piece of the input looked up at the part's middle (a knot within rounding of t_k starts it)
                w_mid = held.u_columns([0.5 * (a + bnd)]) if pieces else None
                Va = applied(k - whole - (1 if a < tk + frac else 0))
                # the delay's short lead-in by an integrator of its own length (one Radau step for 0.1 ms, where the
                # period's took three): 4 steps a delayed period instead of 6 (BENCHMARKS.md "The design record")
                step = lead if lead is not None and bnd - a <= frac * (1 + 1e-9) else integ
                xs, zs = step(xs, zs, np.concatenate([p, [Va], theta_rod]), a, bnd - a, w_mid)
        except RuntimeError as exc:
            state = dict(zip(plant.state_names, x.tolist(), strict=True))
            raise SimulationError(f"{label}: the plant integration failed at t = {tk:.6g} s with V_ref = {V:.4g} V; "
                                  f"state {state}", t_fail=tk, state=state) from exc
        x, z = xs * plant.x_scale, zs * plant.z_scale
        bar.update(1)
    bar.close()
    cols = (["t_s", "F_set_N", "F_e_N", "P1_Pa", "P2_Pa", "F_m_N", "V_ref_V", "controller_time_s", "solver_status",
             "deadline_miss", "fallback", "d_valve", "d_force_N"]
            + [f"x_{n}" for n in plant.state_names] + [f"u_{plant.input_names[i]}" for i in i_rod]
            + [f"y_{n}" for n in plant.output_names] + list(extra))
    out = pd.DataFrame(rows, columns=cols)
    # what the valve got: V_ref_V is the command as issued at each sample; it reached the valve loop_delay_s later,
    # the trim's command before the first one arrived (at_valve rebuilds it)
    out.attrs.update({"loop_delay_s": loop["delay"], "Ts_s": Ts, "V_before": loop["V0"]})
    return out


def at_valve(lg, rod):
    """A sampled loop's log with the command as the valve received it (docs/controllers.md K10), for a recording
    whose input is rebuilt ``zoh``: at each sample the command in force there, and, with a delay that is not a whole
    number of samples, a row at ``t_k + frac`` where the next one took over (the measured channels missing there,
    the rod's motion ``rod``'s own). The log itself unchanged without a delay."""
    import pandas as pd

    delay, Ts, V0 = lg.attrs.get("loop_delay_s", 0.0), lg.attrs.get("Ts_s"), lg.attrs.get("V_before")
    if not delay:
        return lg
    whole, frac = loop_delay_split(delay, Ts)
    V = lg["V_ref_V"].to_numpy()
    k = np.arange(V.size)

    def issued(j):  # the command issued j samples into the run (before it: the trim's)
        return np.where(j >= 0, V[np.clip(j, 0, V.size - 1)], V0)

    at_k = lg.copy()
    at_k["V_ref_V"] = issued(k - whole - (1 if frac else 0))
    if not frac:
        return at_k
    mid = pd.DataFrame(np.nan, index=range(V.size), columns=lg.columns)
    mid["t_s"] = lg["t_s"].to_numpy() + frac
    mid["V_ref_V"] = issued(k - whole)
    x, v, a = rod.evaluate(mid["t_s"].to_numpy())[:3]
    for c, val in (("u_x_rod", x), ("u_v_rod", v), ("u_a_rod", a)):
        if c in mid:
            mid[c] = val
    for c in lg.columns:  # the non-numeric columns (solver status, fallback) as the sample's
        if lg[c].dtype == object:
            mid[c] = lg[c].to_numpy()
    both = pd.concat([at_k, mid], ignore_index=True).sort_values("t_s", kind="stable").reset_index(drop=True)
    both.attrs.update(lg.attrs)
    return both



@built_once(maxsize=32)
def _logged(plant, inputs_fun: ca.Function) -> ca.Function:
    """``(t, theta, w, x, z, p) -> (u, y)``: the plant's inputs from the scenario's and its outputs, for the log."""
    t, th, w = (ca.SX.sym(inputs_fun.name_in(i), inputs_fun.sparsity_in(i)) for i in range(3))
    x, z, p = ca.SX.sym("x", plant.nx), ca.SX.sym("z", plant.nz), ca.SX.sym("p", plant.p.numel())
    u = inputs_fun(t, th, w)
    y = plant.f(x, z, u, p)[plant.f.index_out("y")]  # the outputs by name
    return ca.Function("logged", [t, th, w, x, z, p], [u, y])


def sampled_loop(sc) -> dict:
    """The sampled loop's set-up: the open-loop plant held over each sample, its period integrator, the trim at the
    initial setpoint, the setpoint and the rod speed on the sample grid (plus the horizon)."""
    b, s = sc.bench, sc.settings
    Ts, N = s.Ts, s.N
    n_steps = int(round(sc.duration / Ts))
    F_first = float(sc.setpoint.evaluate([0.0])[0])
    # the plant between samples: open loop, V_ref held, the rod motion of the scenario
    plant = plant_for(b, loop="open")
    held = Scenario(Constant(0.0), sc.rod)
    splits = _splits(held, Ts, sc.duration)
    integ = period_integrator(plant, held, Ts)
    _, inputs_fun = dae_functions(plant, held)
    theta_rod = held.params()[1:]
    i_rod = [plant.input_names.index(k) for k in ("x_rod", "v_rod", "a_rod")]  # the imposed rod motion
    x_rod0 = float(np.asarray(inputs_fun(0.0, np.concatenate([[0.0], theta_rod]), held.u_columns([0.0]))
                              ).ravel()[i_rod[0]])
    op = trim(b, F_first, x_rod0, loop="open", plant=plant)
    grid = Scenario(sc.setpoint, sc.rod).evaluate(np.arange(n_steps + N + 1) * Ts)
    whole, frac = loop_delay_split(b.tau_d, Ts)
    lead = period_integrator(plant, held, frac) if frac else None  # the part of a period before the command arrives
    return {"plant": plant, "integ": integ, "integ_lead": lead, "inputs_fun": inputs_fun, "held": held,
            "splits": splits,
            "delay": float(b.tau_d), "delay_samples": whole, "delay_fraction": frac,
            "V0": float(op.u[plant.input_names.index("V_ref")]),
            "p": plant.param_vector(b),
            "Ts": Ts,
            "n_steps": n_steps, "F_ref": grid["command"], "v_rod": grid["v_rod"], "x_rod": grid["x_rod"],
            "a_rod": grid["a_rod"],
            "theta_rod": theta_rod, "i_rod": i_rod, "x0": op.x, "z0": op.z, "x_rod0": x_rod0}


def _splits(held: Scenario, Ts: float, duration: float) -> dict:
    """The periods a sampled rod motion's knots fall inside (the plant is integrated over a period with one
    piecewise input, so such a period is integrated piece by piece, docs/signals.md S1): period index -> the knot
    times inside it. A sampled motion must cover the run unless it ends at rest."""
    kn = held.knots()
    if kn is None:
        return {}
    held.rod.check_covers(0.0, duration, "the sampled rod motion")
    inside = kn[(kn > 0) & (kn < duration)]
    k = np.floor(inside / Ts + 1e-9).astype(int)
    off = inside - k * Ts
    keep = (off > 1e-9 * Ts) & (off < Ts * (1 - 1e-9))
    out: dict = {}
    for kk, tt in zip(k[keep].tolist(), inside[keep].tolist(), strict=True):
        out.setdefault(kk, []).append(tt)
    return out
