"""Sampled signals as the integrator's piecewise input (docs/signals.md S1, S2).

The reconstructions are checked against closed forms through the same machinery a simulation uses (the
scenario's expressions of the integrator input, the integration grid with every sample time, the columns per
interval): IDAS integrates ``x' = s(t)`` and ``x(t)`` is compared with the exact integral of the zero-order hold,
the broken line or the spline, each computed here by hand or by scipy (tolerance 1e-9 absolute on integrals of
order one: IDAS at rtol 1e-12, and the reconstruction is exact inside each interval, so only the integrator's
error is left).
"""

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pandas as pd
import pytest
from scipy.interpolate import CubicSpline

import pneuforce as pf
from pneuforce.analysis import simulate as S
from pneuforce.control.loadsim import load_loadsim_spec, run_loadsim
from pneuforce.errors import JobSpecError
from pneuforce.model.profiles import RodSampled, RodSineSweep, scurve_moves
from pneuforce.model.sampled import PiecewiseSamples, SampledSpanError, integration_grid
from pneuforce.model.signals import Constant, RodSine, Sampled, Scenario

ROOT = Path(__file__).resolve().parents[1]


def integral_of(scen: Scenario, t_out):
    """``int_0^t command`` by IDAS through the scenario's piecewise input, on the output grid ``t_out``."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x")
    w = ca.SX.sym("w", scen.n_u)
    th = ca.SX.sym("theta", scen.params().size)
    cmd = scen.input_exprs(t, th, w)["command"]
    tg, out = integration_grid(np.asarray(t_out, float), scen.knots())
    F = ca.integrator("F", "cvodes", {"x": x, "t": t, "p": th, "u": w, "ode": cmd}, tg[0], list(tg),
                      {"abstol": 1e-13, "reltol": 1e-12})
    return np.asarray(F(x0=0.0, p=scen.params(), u=scen.integrator_u(tg))["xf"]).ravel()[out]


T_S = np.array([0.0, 0.1, 0.25, 0.3, 0.6, 1.0])
V_S = np.array([0.0, 2.0, -1.0, 3.0, 3.0, 0.5])
T_OUT = np.linspace(0.0, 1.2, 37)  # not on the samples, and past the last one (the end value held)


def test_zoh_integral_is_the_held_steps():
    got = integral_of(Scenario(Sampled(tuple(T_S), tuple(V_S), "zoh")), T_OUT)
    # each sample held until the next; the last held after the end
    edges = np.append(T_S, np.inf)
    exact = np.array([sum(V_S[j] * max(0.0, min(t, edges[j + 1]) - T_S[j]) for j in range(T_S.size)) for t in T_OUT])
    assert np.max(np.abs(got - exact)) < 1e-9


def test_linear_integral_is_the_trapezoids():
    got = integral_of(Scenario(Sampled(tuple(T_S), tuple(V_S), "linear")), T_OUT)
    fine = np.linspace(0.0, 1.2, 1_200_001)
    vals = np.interp(fine, T_S, V_S)  # held at the ends as np.interp does
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (vals[1:] + vals[:-1]) * np.diff(fine))])
    # the trapezoids of a broken line on a grid that holds every break are exact to rounding
    exact = np.interp(T_OUT, fine, cum)
    assert np.max(np.abs(got - exact)) < 1e-9


def test_spline_integral_is_scipys_not_a_knot_spline():
    got = integral_of(Scenario(Sampled(tuple(T_S), tuple(V_S), "spline")), T_OUT)
    cs = CubicSpline(T_S, V_S, bc_type="not-a-knot")
    inside = T_OUT <= T_S[-1]
    exact = np.where(inside, [cs.integrate(0.0, min(t, T_S[-1])) for t in T_OUT], 0.0)
    exact = exact + np.where(inside, 0.0, cs.integrate(0.0, T_S[-1]) + (T_OUT - T_S[-1]) * V_S[-1])
    assert np.max(np.abs(got - exact)) < 1e-9


@pytest.mark.parametrize("kind", ["zoh", "linear", "spline"])
def test_a_ramp_and_a_held_step(kind):
    """A ramp is rebuilt exactly by linear and spline (its integral t^2/2), a held step exactly by zoh."""
    t = np.linspace(0.0, 1.0, 11)
    if kind == "zoh":
        v = np.where(t >= 0.5, 1.0, 0.0)
        exact = np.maximum(0.0, T_OUT - 0.5)
    else:
        v = t.copy()
        exact = np.where(T_OUT <= 1.0, 0.5 * T_OUT**2, 0.5 + (T_OUT - 1.0))
    got = integral_of(Scenario(Sampled(tuple(t), tuple(v), kind)), T_OUT)
    assert np.max(np.abs(got - exact)) < 1e-9


def test_the_dae_does_not_grow_with_the_samples():
    """The structure of a sampled scenario names the reconstruction, never the samples: one DAE for any length."""
    plant = pf.plant_for(pf.load_bench("bertolino2025"))
    short = Scenario(Sampled(tuple(np.arange(11) * 1e-3), tuple(np.zeros(11)), "zoh"))
    long = Scenario(Sampled(tuple(np.arange(60001) * 1e-3), tuple(np.zeros(60001)), "zoh"))
    assert short.structure_key() == long.structure_key() and short.n_u == long.n_u == 2
    d1, _ = S.dae_functions(plant, short)
    d2, _ = S.dae_functions(plant, long)
    assert d1["ode"] is d2["ode"]  # the very same cached build
    assert d1["p"].numel() == plant.p.numel() + short.params().size == plant.p.numel() + 1  # the rod's x, no sample


def test_a_sampled_sine_gives_the_analytic_sine_surplus():
    """A 20 mm, 1 Hz rod sine sampled at 1 kHz and rebuilt by the spline against the analytic sine: the surplus force
    of the PI agrees to 0.5 N RMS over the run (the spline's error on the motion is ~ x w^4 h^4 / 384 ~ 8e-15 m, on
    the acceleration ~ 3e-7 m/s^2: far below the IDAS tolerance's ~0.1 N on the force, which dominates)."""
    b = pf.load_bench("bertolino2025")
    motion = RodSine(0.02, 2 * math.pi)
    ts = np.arange(0.0, 1.0 + 1e-9, 1e-3)
    x, v, a = motion.evaluate(ts)
    sampled = RodSampled(tuple(ts), tuple(x), tuple(v), tuple(a), "spline")
    t = np.linspace(0.0, 1.0, 2001)
    ref = pf.simulate(b, Scenario(Constant(2000.0), motion), 1.0, t=t)
    got = pf.simulate(b, Scenario(Constant(2000.0), sampled), 1.0, t=t)
    d = got["F_e"] - ref["F_e"]
    assert np.sqrt(np.mean(d**2)) < 0.5
    assert np.sqrt(np.mean((ref["F_e"] - 2000.0) ** 2)) > 50.0  # the surplus itself is large: the check has teeth


def test_a_trajectory_that_ends_early_is_refused(tmp_path):
    t = np.arange(0.0, 1.0, 1e-3)
    pd.DataFrame({"t [s]": t, "x_rod [mm]": 5.0 * np.sin(2 * math.pi * t)}).to_csv(tmp_path / "short.csv", index=False)
    spec = (ROOT / "synthesis" / "loadsim_measured.toml").read_text().replace(
        'path = "data/ema_trajectory.csv"', 'path = "short.csv"')
    (tmp_path / "spec.toml").write_text(spec)
    with pytest.raises(JobSpecError, match=r"covers \[0, 0.999\] s; the run asks for \[0, 2.5\] s"):
        load_loadsim_spec(tmp_path / "spec.toml")
    b = pf.load_bench("bertolino2025")
    m = RodSampled(tuple(t), tuple(np.zeros_like(t)), tuple(np.zeros_like(t)), tuple(np.zeros_like(t)))
    with pytest.raises(SampledSpanError, match="sampled rod motion covers"):
        pf.simulate(b, Scenario(Constant(0.0), m), 1.5)


def test_an_scurve_is_its_exact_pieces():
    """The S-curve is a handful of exact pieces (constant jerk), not a sample per millisecond, and it holds at rest
    after its end: the integrator sees only the knots."""
    m = scurve_moves([0.0, 0.06, -0.04, 0.0], v_max=0.15, a_max=2.0, j_max=50.0, dwell=0.2)
    assert len(m.t) < 40
    tt = np.union1d(np.linspace(0.0, m.span[1] + 0.5, 5001), m.t)
    x, v, a = m.evaluate(tt)
    assert abs(x[-1]) < 1e-12 and abs(v[-1]) < 1e-12 and abs(a[-1]) < 1e-9 and m.holds_at_rest
    # the speed is the integral of the acceleration: trapezoids are exact on a line, and the grid holds every knot
    vi = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(tt))])
    assert np.max(np.abs(vi - v)) < 1e-12


LOADSIM_SPECS = sorted(p.name for p in (ROOT / "synthesis").glob("loadsim_*.toml"))


def test_the_sampled_profiles_are_among_the_shipped_specs_run():
    """The two sampled profiles (a measured trajectory, S-curve moves) are run below, by name."""
    assert {"loadsim_measured.toml", "loadsim_scurve_stiffness.toml"} <= set(LOADSIM_SPECS)


@pytest.mark.parametrize("name", LOADSIM_SPECS)
def test_every_shipped_loadsim_spec_runs(name):
    """Each shipped profile, shortened to 0.3 s (0.1 s settling), its controllers without the MPC (run by the
    MPC specs' own test below and by the shipped sine profile's test): a finite surplus for every controller."""
    spec = load_loadsim_spec(ROOT / "synthesis" / name)
    ctrl = tuple(c for c in spec.controllers if c != "mpc")
    short = dataclasses.replace(spec, duration=0.3, settle=0.1, controllers=ctrl, jit=False)
    if isinstance(short.motion, RodSineSweep):
        short = dataclasses.replace(short, motion=dataclasses.replace(short.motion, duration=0.3))
    res = run_loadsim(short)
    assert [r["name"] for r in res.summary["controllers"]] == list(ctrl)
    assert all(np.isfinite(r["surplus_rms_N"]) for r in res.summary["controllers"])


def test_the_mpc_runs_on_an_scurve_split_at_its_knots():
    """The sampled loop integrates a period that a knot of the S-curve falls into piece by piece: the run against
    the same loop with a motion rebuilt from samples every 1 ms (knots on the sample times, no split) agrees to
    within the sampled motion's error (its speed's kinks: under 2 N on the force)."""
    from pneuforce.control.mpc import MPCSettings
    from pneuforce.control.mpc_runner import MPCScenario, run_controller, sampled_loop

    b = pf.load_bench("bertolino2025")
    m = scurve_moves([0.0, 0.01], v_max=0.1, a_max=1.9, j_max=37.0, dwell=0.0503)  # knots between the samples
    sc = MPCScenario("s", b, MPCSettings(Ts=1e-3, N=10), Constant(2000.0), m, 0.2)
    assert sampled_loop(sc)["splits"]
    ts = np.arange(0.0, 0.2 + 1e-9, 1e-3)
    x, v, a = m.evaluate(ts)
    sc2 = dataclasses.replace(sc, rod=RodSampled(tuple(ts), tuple(x), tuple(v), tuple(a), "linear"))
    assert not sampled_loop(sc2)["splits"]

    class Hold:  # a fixed valve command: the difference is the plant's integration alone
        def step(self, k, y, F):
            return 0.5, {"controller_time_s": 0.0, "solver_status": "", "deadline_miss": False, "fallback": "",
                         "d_valve": 0.0, "d_force_N": 0.0}

    f1 = run_controller(sc, Hold())["F_e_N"].to_numpy()
    f2 = run_controller(sc2, Hold())["F_e_N"].to_numpy()
    assert np.max(np.abs(f1 - f2)) < 2.0


def test_piecewise_samples_refuse_bad_input():
    with pytest.raises(ValueError, match="interpolation = 'cubic'"):
        PiecewiseSamples([0.0, 1.0], [0.0, 1.0], "cubic")
    with pytest.raises(ValueError, match="strictly increasing"):
        PiecewiseSamples([0.0, 0.0, 1.0], [0.0, 1.0, 2.0], "zoh")
    with pytest.raises(ValueError, match="not finite at t = 1"):
        PiecewiseSamples([0.0, 1.0], [0.0, float("nan")], "linear")


def _lsoda_recording(truth, command, duration: float, rate: float, noise: dict, seed: int) -> pd.DataFrame:
    """A digital bench made by a second implementation: scipy's LSODA on the plant's equations (the toolkit's
    compiled right-hand side, the algebraic force eliminated exactly), the setpoint held over each sample period
    and integrated period by period, so neither IDAS nor the toolkit's piecewise input is involved."""
    from scipy.integrate import solve_ivp

    t = np.arange(int(round(duration * rate)) + 1) / rate
    F = np.asarray([command(tk) for tk in t], float)
    scen = Scenario(Sampled(tuple(t), tuple(F), "zoh"))
    plant = pf.plant_for(truth)
    rhs, jac = S.explicit_ode(plant, scen)
    p = np.concatenate([plant.param_vector(truth), scen.params()])
    x = pf.trim(truth, float(F[0]), 0.0, plant=plant).x / plant.x_scale
    X = [x]
    for k in range(t.size - 1):
        w = scen.u_columns([t[k]])  # the held sample's block: its start time and value
        sol = solve_ivp(lambda tt, xx, w=w: np.asarray(rhs(tt, xx, p, w)).ravel(), (t[k], t[k + 1]), x,
                        method="LSODA", jac=lambda tt, xx, w=w: np.asarray(jac(tt, xx, p, w)), rtol=1e-10, atol=1e-11)
        x = sol.y[:, -1]
        X.append(x)
    X = np.asarray(X).T * plant.x_scale[:, None]
    rng = np.random.default_rng(seed)
    out = {"t [s]": t, "F_set [N]": F}
    for ch, unit in (("F_m", "N"), ("P1", "Pa"), ("P2", "Pa")):
        out[f"{ch} [{unit}]"] = X[plant.state_names.index(ch)] + rng.normal(0.0, noise[ch], t.size)
    return pd.DataFrame(out)


@pytest.mark.slow
def test_calibration_on_an_independent_digital_bench(tmp_path):
    """Recordings of a digital bench (setpoint held at 1 kHz) made by LSODA, not by the toolkit: read back as held
    (the header says so), the fit of xi_n and C_max lands within 2 % of the truth with every 95 % interval covering
    it and no lack of fit; read back as a spline on purpose, the lack-of-fit test flags the fit and the robust
    intervals widen (docs/calibration.md R7)."""
    from pneuforce.analysis.calibrate import calibrate
    from pneuforce.analysis.recordings import read_recording, write_recording

    b = pf.load_bench("bertolino2025")
    truth = b.replace(xi_n=0.4, C_max=1e-7)
    noise = {"F_m": 2.0, "P1": 300.0, "P2": 300.0}
    runs = {"step": lambda t: 2000.0 if t >= 0.05 else 0.0,
            "chirp": lambda t: 500.0 * math.sin(5.0 * t + 0.5 * (150.0 - 5.0) / 0.6 * t**2)}
    paths = []
    for i, (name, cmd) in enumerate(runs.items()):
        f = tmp_path / f"{name}.csv"
        write_recording(_lsoda_recording(truth, cmd, 0.6, 1000.0, noise, seed=i), f, {"command": "zoh"})
        paths.append(f)
    good = calibrate(b, [read_recording(f) for f in paths], ["xi_n", "C_max"], suggest=False)
    for name, v, (lo, hi) in zip(good.names, good.values, good.ci95, strict=True):
        true = getattr(truth, name)
        assert abs(v / true - 1) < 0.02, (name, v)
        assert lo <= true <= hi, (name, lo, hi)
    assert good.adequate and good.trusted == "gauss-newton", good.lack_of_fit
    # white residuals: the robust (Newey-West) errors are the Gauss-Newton ones to sampling error (a factor 1.5)
    assert np.all(np.abs(np.log(good.std_error_robust / good.std_error)) < math.log(1.5))
    wrong = calibrate(b, [read_recording(f, "spline") for f in paths], ["xi_n", "C_max"], suggest=False)
    assert not wrong.adequate and "lack of fit" in wrong.status and wrong.trusted == "robust"
    # correlated residuals: the robust errors are wider than the Gauss-Newton ones
    assert np.all(wrong.std_error_robust > 1.5 * wrong.std_error)


def test_a_simulation_written_out_is_read_back_by_the_calibration(tmp_path):
    """``simulate --out`` writes the recording format (docs/calibration.md R1) with its reconstruction stated: read
    back, the calibration of a bench started 10 % off recovers the simulated bench's xi_n (noise-free, to 1e-4:
    the spline through 1 ms samples of the chirp and the two integrations' tolerances, measured 3e-6)."""
    from pneuforce.analysis.calibrate import calibrate
    from pneuforce.analysis.recordings import read_recording, write_recording

    b = pf.load_bench("bertolino2025")
    res = pf.simulate(b, Scenario(pf.Chirp(amplitude=500.0, omega0=5.0, omega1=100.0, duration=0.4)), 0.4, dt=1e-3)
    df = res.to_recording()
    assert list(df.columns[:3]) == ["t [s]", "F_set [N]", "F_m [N]"] and "V_valve [V]" in df.columns
    write_recording(df, tmp_path / "sim.csv", df.attrs["interpolation"], df.attrs["loop"])
    rec = read_recording(tmp_path / "sim.csv")
    assert rec.interpolation["command"] == "spline" and rec.loop == "closed"
    fit = calibrate(b.replace(xi_n=1.1 * b.xi_n), [rec], ["xi_n"], suggest=False)
    assert fit.values[0] == pytest.approx(b.xi_n, rel=1e-4)


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "synthesis").glob("mpc_*.toml")))
def test_every_shipped_mpc_spec_runs(name):
    """Each shipped MPC scenario, shortened to 0.05 s (50 samples), the MPC and the bench's PI in its sampled loop:
    every QP solved and both logs finite."""
    from pneuforce.control.mpc_runner import load_mpc_spec, run_mpc

    sc = load_mpc_spec(ROOT / "synthesis" / f"{name}.toml")
    run = run_mpc(dataclasses.replace(sc, duration=0.05), controllers=("mpc", "pi"), check_deadline=False)
    assert run.summary["solver_failures"] == 0
    assert all(np.isfinite(lg["F_e_N"]).all() and len(lg) == 50 for lg in run.logs.values())


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "synthesis").glob("pi_*.toml"))
                         + ["gain_schedule_force"])
def test_every_shipped_sweep_spec_runs(name):
    """Each shipped sweep job, its first, middle and last case run as a sweep runs them (the nonlinear check
    included where the job asks for it): a case succeeds with positive gains, or is recorded as failed for a bench
    the grid makes invalid (pi_supply_pressure's corner of 4 bar with b_s = 0.22 puts P_d/b_s above P_s, by
    design of the grid); the middle case succeeds."""
    from pneuforce.batch.sweep import case_spec, load_job, run_case

    job = load_job(ROOT / "synthesis" / f"{name}.toml")
    rows = [run_case(case_spec(job), job.cases[k]) for k in (0, job.n_cases // 2, job.n_cases - 1)]
    for row in rows:
        if row["status"] == "ok":
            assert row["K_p"] > 0 and row["K_i"] > 0
        else:
            assert row["error"].startswith("ParameterError"), row["error"]
    assert rows[1]["status"] == "ok", rows[1]["error"]


@pytest.mark.slow
def test_the_reconstruction_bias_study_runs():
    """docs/studies/reconstruction_bias.py on 0.3 s recordings: the held reconstruction is adequate and within 2 % of
    the truth, both wrong ones are flagged and biased by more than 5 % in xi_n (the study's 0.6 s figures in
    docs/calibration.md R7: 0.19 % against 23 %)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("study", ROOT / "docs" / "studies" / "reconstruction_bias.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    rows = {r["reconstruction"]: r for r in study.run(0.3)["rows"]}
    assert rows["zoh"]["adequate"] and abs(rows["zoh"]["xi_n error %"]) < 2.0
    for kind in ("linear", "spline"):
        assert not rows[kind]["adequate"] and rows[kind]["xi_n error %"] > 5.0
    assert "| zoh |" in study.markdown(list(rows.values()))


def test_a_trajectory_files_differentiator_window(tmp_path):
    """``[motion] window`` sets the Savitzky-Golay window of a trajectory file's speed and acceleration: a wider one
    gives a smoother acceleration of the shipped noisy trajectory (its second differences several times smaller);
    a window outside [1 ms, 1 s] is refused by name."""
    src = (ROOT / "synthesis" / "loadsim_measured.toml").read_text()
    (tmp_path / "data").mkdir()
    data = (ROOT / "synthesis" / "data" / "ema_trajectory.csv").read_text()
    (tmp_path / "data" / "ema_trajectory.csv").write_text(data)
    rough = []
    for w in ("20 ms", "100 ms"):
        (tmp_path / "s.toml").write_text(src.replace('path = "data/ema_trajectory.csv"',
                                                     f'path = "data/ema_trajectory.csv"\nwindow = "{w}"'))
        rough.append(np.std(np.diff(np.asarray(load_loadsim_spec(tmp_path / "s.toml").motion.a), 2)))
    assert rough[1] < 0.2 * rough[0]
    (tmp_path / "s.toml").write_text(src.replace('path = "data/ema_trajectory.csv"',
                                                 'path = "data/ema_trajectory.csv"\nwindow = "2 s"'))
    with pytest.raises(JobSpecError, match=r"window = '2 s': allowed \[0.001, 1\] s"):
        load_loadsim_spec(tmp_path / "s.toml")


def test_samples_within_rounding_of_the_output_grid():
    """Samples 1e-12 s after the output times (a resampled grid's rounding) are merged into them by the integration
    grid; each output interval must still be integrated with the piece that holds it (looked up at its middle),
    not the piece before: the held integral exact to 1e-9 (a wrong piece is off by a whole sample's value)."""
    t_s = np.arange(11) * 0.1 + 1e-12
    t_s[0] = 0.0
    v = np.array([0.0, 5.0, -3.0, 2.0, 2.0, 7.0, -1.0, 0.0, 4.0, 1.0, 1.0])
    t_out = np.arange(11) * 0.1
    got = integral_of(Scenario(Sampled(tuple(t_s), tuple(v), "zoh")), t_out)
    exact = np.concatenate([[0.0], np.cumsum(v[:-1] * 0.1)])
    assert np.max(np.abs(got - exact)) < 1e-9


def _sampled_sine(A=0.01, w=2 * math.pi * 2, T=2.5, step=1e-3):
    ts = np.arange(int(round(T / step)) + 1) * step
    return RodSampled(ts, A * np.sin(w * ts), A * w * np.cos(w * ts), -A * w * w * np.sin(w * ts), "spline")


def test_the_late_copy_of_a_sampled_motion_is_the_motion_delayed_exactly():
    """docs/signals.md S4: ``Scenario.with_late_rod(d)`` adds the sampled motion's copy ``d`` later; through the
    integrator's input it is the motion at ``t - d`` to rounding (1e-12 of the speed's range: the same
    polynomials, their start times moved) at times on, just after and between the samples, and holds the first
    sample before ``t0 + d`` (as the motion itself holds it before ``t0``). Its knots fall on the motion's own for a
    delay of whole samples (one stop each); an analytic motion or no delay gives the scenario itself."""
    rod = _sampled_sine(T=0.5)
    for d in (1e-3, 0.37e-3):
        sc = Scenario(Constant(1000.0), rod).with_late_rod(d)
        assert sc.late is not None and sc.n_u == 2 * rod.n_u
        tt = np.concatenate([np.arange(0.0, 0.49, 1e-3) + d, np.arange(0.0, 0.49, 1e-3) + d + 1e-7,
                             np.linspace(d, 0.49, 777)])
        t, th = ca.SX.sym("t"), ca.SX.sym("th", sc.params().size)
        w = ca.SX.sym("w", sc.n_u)
        e = sc.input_exprs(t, th, w)
        f = ca.Function("f", [t, th, w], [ca.vertcat(e["late_x_rod"], e["late_v_rod"], e["late_a_rod"],
                                                     e["x_rod"], e["v_rod"], e["a_rod"])])
        late = np.hstack([np.asarray(f(ti, sc.params(), sc.u_columns([ti])))[:3] for ti in tt])
        now = np.hstack([np.asarray(f(ti - d, sc.params(), sc.u_columns([ti - d])))[3:] for ti in tt])
        for c in range(3):
            assert np.abs(late[c] - now[c]).max() <= 1e-12 * np.ptp(now[c]), c
        before = np.hstack([np.asarray(f(ti, sc.params(), sc.u_columns([ti])))[:3] for ti in (0.0, 0.5 * d)])
        assert np.allclose(before, np.array(rod.evaluate([0.0])).reshape(3, 1), rtol=0, atol=1e-15)
    # a whole-sample delay: the copy's samples fall on the motion's own to rounding, and the integration grid (on
    # outputs that are mostly not samples) holds each once: the outputs and the motion's interior samples only
    whole = Scenario(Constant(1000.0), rod).with_late_rod(1e-3)
    t_out = np.linspace(0.0, 0.5, 7)
    grid, _ = integration_grid(t_out, whole.knots())
    inner = rod.samples.t[(rod.samples.t > 0.0) & (rod.samples.t < 0.5)]
    assert whole.knots().size > rod.samples.t.size  # the copy's own stops are there, 1e-16 s off the motion's
    assert grid.size == np.union1d(t_out, inner).size  # (the sample at 0.25 s is an output time)
    assert np.diff(grid).min() > 1e-4
    analytic = Scenario(Constant(1000.0), RodSine(0.01, 3.0))
    assert analytic.with_late_rod(1e-3) is analytic and Scenario(Constant(1.0), rod).with_late_rod(0.0).late is None


def test_a_feedforward_on_a_late_sampled_speed_is_the_analytic_ones():
    """The flow feedforward on a speed 1 ms late (the measured-velocity load simulation), for a 10 mm / 2 Hz rod sine
    given as its samples at 1 kHz against the analytic sine: its voltage within 1e-5 V of the analytic run's after
    0.1 s (measured 3.5e-6 V of a 20 V range: the spline's own error) and the force within 0.05 N (measured
    0.015 N; the two motions differ before t = 1 ms, where the sampled one holds its first sample and the sine is
    its expression at negative time, and that start decays). Before the late copy (S4), the delayed speed was the
    current sample piece extrapolated back by 1 ms, and the voltage parted from the analytic one by 5.5e-2 V."""
    from pneuforce.control.compensators import FlowFeedforward

    b = pf.load_bench("bertolino2025")
    t = np.linspace(0.0, 2.5, 12501)
    comp = FlowFeedforward(delay=1e-3)
    ra = pf.simulate(b, Scenario(Constant(1500.0), RodSine(0.01, 2 * math.pi * 2)), 2.5, t=t, compensator=comp)
    rs = pf.simulate(b, Scenario(Constant(1500.0), _sampled_sine()), 2.5, t=t, compensator=comp)
    m = t > 0.1
    assert np.abs(ra["V_ff"] - rs["V_ff"])[m].max() <= 1e-5
    assert np.abs(ra["F_e"] - rs["F_e"])[m].max() <= 0.05
    assert rs.scenario.late is None  # the result records the scenario as given
