"""The MPC prototype runner: the sampled-data loop against the nonlinear plant, next to the bench's PI.

Every ``Ts`` the controller measures the load-cell force and both chamber pressures, updates the
Kalman filter, solves the MPC and holds the first move over the interval, while IDAS integrates the
nonlinear open-loop plant (the same CasADi plant as everywhere else) between samples. A solver
status other than optimal, or a controller step longer than ``Ts`` (a deadline miss), is counted
and logged, and the loop applies the fallback: the previous plan shifted by one sample while it
lasts, then a saturated PI (the bench's gains) that runs alongside all the time.
"""

from __future__ import annotations

import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.operating import trim
from ..analysis.simulate import dae_functions, interval_integrator, simulate
from ..errors import JobSpecError
from ..model.params import Bench, load_bench
from ..model.pi import DiscretePI
from ..model.plant import plant_for
from ..model.signals import Constant, RodConstantSpeed, RodSine, RodStill, Sampled, Scenario, Sine, Step
from .mpc import F_SCALE, P_SCALE, KalmanEstimator, LinearMPC, MPCSettings, discrete_model

__all__ = ["MPCScenario", "load_mpc_spec", "run_mpc", "MPCRun", "tracking_metrics"]


@dataclass(frozen=True)
class MPCScenario:
    """One closed-loop MPC run: bench, MPC settings, setpoint [N] and rod motion signals, duration [s].

    ``noise`` is the standard deviation of the measurement noise on ``F_m`` [N], ``P1``, ``P2`` [Pa];
    ``inject_failures`` lists sample indices whose solve is declared failed (to exercise the fallback).
    """

    name: str
    bench: Bench
    settings: MPCSettings
    setpoint: object
    rod: object
    duration: float
    noise: tuple = (0.0, 0.0, 0.0)  # std of F_m [N], P1, P2 [Pa]
    seed: int = 0
    inject_failures: tuple = ()     # step indices whose solve is declared failed (testing the fallback)


def _signal(d: dict, where: str):
    kind = d.get("kind", "constant")
    args = {k: v for k, v in d.items() if k != "kind"}
    try:
        if kind == "constant":
            return Constant(float(args.get("value", 0.0)))
        if kind == "step":
            return Step(**args)
        if kind == "sine":
            return Sine(**args)
        if kind == "sampled":
            return Sampled(t=tuple(args["t"]), values=tuple(args["values"]))
        if kind == "still":
            return RodStill(**args)
        if kind == "constant_speed":
            return RodConstantSpeed(**args)
        if kind == "rod_sine":
            return RodSine(**args)
    except (TypeError, KeyError, ValueError) as exc:
        raise JobSpecError(f"[{where}] kind = {kind!r}: {exc}") from None
    raise JobSpecError(f"[{where}] kind = {kind!r} is not one of constant, step, sine, sampled, still, "
                       "constant_speed, rod_sine")


def load_mpc_spec(path: str | Path) -> MPCScenario:
    """Read an MPC scenario spec (``synthesis/mpc_*.toml``)."""
    p = Path(path)
    if not p.is_file():
        raise JobSpecError(f"MPC spec {str(p)!r} does not exist")
    data = tomllib.loads(p.read_text())
    m = dict(data.get("mpc", {}))
    bench = load_bench(m.pop("bench", "bertolino2025"), **data.get("overrides", {}))
    allowed = set(MPCSettings.__dataclass_fields__)
    bad = set(m) - allowed
    if bad:
        raise JobSpecError(f"{p}: unknown [mpc] key(s) {sorted(bad)}; allowed: {sorted(allowed)}")
    for k in ("kf_q_d", "kf_r"):
        if k in m:
            m[k] = tuple(m[k])
    settings = MPCSettings(**m)
    sc = data.get("scenario", {})
    return MPCScenario(str(data.get("name", p.stem)), bench, settings,
                       _signal(sc.get("setpoint", {}), "scenario.setpoint"),
                       _signal(sc.get("rod", {"kind": "still"}), "scenario.rod"), float(sc.get("duration", 1.0)),
                       tuple(sc.get("noise", (0.0, 0.0, 0.0))), int(sc.get("seed", 0)),
                       tuple(sc.get("inject_failures", ())))


def tracking_metrics(t, ref, F) -> dict:
    """RMS [N], max [N] and integral [N s] of the absolute tracking error ``ref - F`` over ``t`` [s]."""
    e = np.asarray(ref) - np.asarray(F)
    return {"rms_error_N": float(np.sqrt(np.mean(e**2))), "max_error_N": float(np.max(np.abs(e))),
            "iae": float(np.trapezoid(np.abs(e), t))}


@dataclass
class MPCRun:
    """Logs and figures of one closed-loop run (MPC and the PI reference)."""

    scenario: MPCScenario
    log: object          # DataFrame, one row per sample
    pi_log: object       # DataFrame of the PI run on the same grid
    summary: dict = field(default_factory=dict)

    def plot(self):
        """Force, valve voltage and pressures of the MPC and the PI runs; returns the figure."""
        import matplotlib.pyplot as plt

        lg, pl = self.log, self.pi_log
        fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 7.5))
        ax[0].plot(lg["t_s"], lg["F_set_N"], "k--", lw=1, label="F_set")
        ax[0].plot(lg["t_s"], lg["F_e_N"], label="MPC")
        ax[0].plot(pl["t_s"], pl["F_e_N"], label="PI (bench)", alpha=0.8)
        ax[0].set_ylabel("F_e [N]")
        ax[1].plot(lg["t_s"], lg["V_ref_V"], label="MPC")
        ax[1].plot(pl["t_s"], pl["V_ref_V"], label="PI", alpha=0.8)
        ax[1].set_ylabel("V_ref [V]")
        ax[2].plot(lg["t_s"], lg["P1_Pa"] / 1e5, label="P1 MPC")
        ax[2].plot(lg["t_s"], lg["P2_Pa"] / 1e5, label="P2 MPC")
        ax[2].plot(pl["t_s"], pl["P1_Pa"] / 1e5, ":", label="P1 PI")
        ax[2].plot(pl["t_s"], pl["P2_Pa"] / 1e5, ":", label="P2 PI")
        ax[2].set_ylabel("pressure [bar]")
        ax[2].set_xlabel("t [s]")
        for a in ax:
            a.grid(True, alpha=0.3)
            a.legend(fontsize=8, loc="best")
        s = self.summary
        fig.suptitle(f"{self.scenario.name}: RMS error MPC {s['mpc_rms_error_N']:.1f} N, "
                     f"PI {s['pi_rms_error_N']:.1f} N")
        fig.tight_layout()
        return fig


def run_mpc(sc: MPCScenario, *, progress: bool = False, model=None) -> MPCRun:
    """Run the sampled-data MPC loop and the bench's PI on the same scenario.

    ``model`` (a :class:`~pneuforce.control.mpc.DiscreteModel`) replaces the MPC's own linear model, e.g. one
    taken from another bench, to study model mismatch; by default the model is the bench's, linearised
    at the equilibrium holding the initial setpoint.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    b, s = sc.bench, sc.settings
    Ts, N = s.Ts, s.N
    n_steps = int(round(sc.duration / Ts))
    F_first = float(sc.setpoint.evaluate([0.0])[0])
    settings = s if s.point_force is not None else MPCSettings(**{**s.__dict__, "point_force": F_first})
    model = model if model is not None else discrete_model(b, settings)
    mpc = LinearMPC(model, settings)
    kf = KalmanEstimator(model, settings)
    # the plant between samples: open loop, V_ref held, the rod motion of the scenario
    plant = plant_for(b, loop="open")
    held = Scenario(Constant(0.0), sc.rod)
    integ = interval_integrator(plant, held, Ts, 1e-7, 1e-8)
    p = plant.param_vector(b)
    _, inputs_fun = dae_functions(plant, held)
    theta_rod = held.params()[1:]
    i_xrod = plant.input_names.index("x_rod")
    i_rod = [plant.input_names.index(k) for k in ("x_rod", "v_rod", "a_rod")]  # the imposed rod motion
    x_rod0 = float(np.asarray(inputs_fun(0.0, np.concatenate([[0.0], theta_rod]))).ravel()[i_xrod])
    op = trim(b, F_first, x_rod0, loop="open", plant=plant)
    x, z = op.x.copy(), op.z.copy()
    iF, iP1, iP2 = (plant.state_names.index(k) for k in ("F_m", "P1", "P2"))
    iFe = plant.output_names.index("F_e")
    rng = np.random.default_rng(sc.seed)
    t_grid = np.arange(n_steps + N + 1) * Ts
    F_ref = sc.setpoint.evaluate(t_grid)
    u_prev = 0.0
    plan, plan_age = None, 0
    pi = DiscretePI.of_bench(b, Ts)  # the fallback PI, sampled, running alongside all the time
    rows = []
    fails = set(sc.inject_failures)
    bar = tqdm(total=n_steps, disable=not progress, desc=f"mpc {sc.name}", unit="step")
    for k in range(n_steps):
        tk = k * Ts
        y_meas = np.array([x[iF], x[iP1], x[iP2]]) + rng.normal(0.0, 1.0, 3) * np.asarray(sc.noise)
        tic = time.perf_counter()
        y = np.array([(y_meas[0] - model.F0) / F_SCALE, (y_meas[1] - model.P0[0]) / P_SCALE,
                      (y_meas[2] - model.P0[1]) / P_SCALE])
        xa = kf.update(y)
        r = (F_ref[k + 1:k + 1 + N] - model.F0) / F_SCALE
        u_plan, status = mpc.solve(xa[:kf.n], xa[kf.n:], r, u_prev)
        t_ctrl = time.perf_counter() - tic
        if k in fails:
            status = "injected_failure"
        # the PI that runs alongside (error in V, as the bench's PI); its integrator tracks the applied input
        e_pi = b.K_tf * (F_ref[k] - y_meas[0])
        v_pi = pi.output(e_pi)
        deadline = t_ctrl > Ts
        fallback = ""
        if status == "optimal" and not deadline and np.all(np.isfinite(u_plan)):
            u_dev = float(u_plan[0])
            plan, plan_age = u_plan, 0
        elif plan is not None and plan_age + 1 < N:
            plan_age += 1
            u_dev = float(plan[plan_age])
            fallback = "shifted_plan"
        else:
            u_dev = (v_pi - model.u0) / b.V_max
            fallback = "pi"
        V = float(np.clip(model.u0 + u_dev * b.V_max, -b.V_max, b.V_max))
        u_dev = (V - model.u0) / b.V_max
        pi.step(e_pi, applied=V)
        kf.predict(u_dev)
        u_prev = u_dev
        th = np.concatenate([[V], theta_rod])
        uk = np.asarray(inputs_fun(tk, th)).ravel()
        yk = plant.evaluate(x, z, uk, p)["y"]
        Fe = float(yk[iFe])
        rows.append((tk, F_ref[k], Fe, x[iP1], x[iP2], x[iF], V, t_ctrl, status, deadline, fallback,
                     float(xa[kf.n]), float(xa[kf.n + 1]) * F_SCALE, *x, *uk[i_rod], *yk))
        try:
            res = integ(x0=x / plant.x_scale, z0=z / plant.z_scale, p=np.concatenate([p, th, [tk]]))
        except RuntimeError as exc:
            raise RuntimeError(f"the plant integration failed at t = {tk:.6g} s with V_ref = {V:.4g} V") from exc
        x = res["xf"].full().ravel() * plant.x_scale
        z = res["zf"].full().ravel() * plant.z_scale
        bar.update(1)
    bar.close()
    cols = (["t_s", "F_set_N", "F_e_N", "P1_Pa", "P2_Pa", "F_m_N", "V_ref_V", "controller_time_s", "solver_status",
             "deadline_miss", "fallback", "d_valve", "d_force_N"]
            + [f"x_{n}" for n in plant.state_names] + [f"u_{plant.input_names[i]}" for i in i_rod]
            + [f"y_{n}" for n in plant.output_names])
    log = pd.DataFrame(rows, columns=cols)
    tt = log["t_s"].to_numpy()
    # the PI reference run on the same scenario (the closed-loop plant with the bench's PI and delay)
    pi_res = simulate(b, Scenario(sc.setpoint, sc.rod), sc.duration, t=np.append(tt, tt[-1] + Ts))
    pi_log = pd.DataFrame({"t_s": pi_res.t[:-1], "F_set_N": pi_res["F_set"][:-1], "F_e_N": pi_res["F_e"][:-1],
                           "V_ref_V": pi_res["V_ref"][:-1], "P1_Pa": pi_res["P1"][:-1], "P2_Pa": pi_res["P2"][:-1]})
    mm = tracking_metrics(tt, log["F_set_N"], log["F_e_N"])
    pm = tracking_metrics(tt, pi_log["F_set_N"], pi_log["F_e_N"])
    ct = log["controller_time_s"].to_numpy()
    summary = {
        "scenario": sc.name, "model": settings.model, "Ts_s": Ts, "N": N, "steps": n_steps,
        "mpc_rms_error_N": mm["rms_error_N"], "pi_rms_error_N": pm["rms_error_N"],
        "mpc_max_error_N": mm["max_error_N"], "pi_max_error_N": pm["max_error_N"],
        "mpc_iae": mm["iae"], "pi_iae": pm["iae"],
        "step_time_median_s": float(np.median(ct)), "step_time_p99_s": float(np.percentile(ct, 99)),
        "step_time_max_s": float(np.max(ct)),
        "deadline_misses": int(log["deadline_miss"].sum()),
        "solver_failures": int((log["solver_status"] != "optimal").sum()),
        "solver_status_counts": {str(k): int(v) for k, v in log["solver_status"].value_counts().items()},
        "fallbacks": {str(k): int(v) for k, v in log["fallback"][log["fallback"] != ""].value_counts().items()},
        "mpc_min_pressure_Pa": float(min(log["P1_Pa"].min(), log["P2_Pa"].min())),
        "mpc_max_pressure_Pa": float(max(log["P1_Pa"].max(), log["P2_Pa"].max())),
        "mpc_max_abs_V_ref_V": float(log["V_ref_V"].abs().max()),
    }
    return MPCRun(sc, log, pi_log, summary)
