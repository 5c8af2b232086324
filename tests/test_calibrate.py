"""Calibration from recordings (docs/calibration.md): synthetic data with a known truth, made by the toolkit."""

import json
import subprocess
import sys

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.analysis.calibrate import calibrate, fit_percent
from pneuforce.analysis.recordings import RecordingError, make_recording, noise_sigma, read_recording, write_recording

B = pf.load_bench("bertolino2025")
STEP = pf.Scenario(pf.Step(final=2000.0, t_step=0.1))
CHIRP = pf.Scenario(pf.Chirp(amplitude=500.0, omega0=5.0, omega1=100.0, duration=1.0))


def recording(tmp_path, name, bench, scen, T=1.0, **kw):
    f = tmp_path / f"{name}.csv"
    write_recording(make_recording(bench, scen, T, **kw, interpolation="spline"), f)
    return read_recording(f)


@pytest.mark.slow
def test_noise_free_data_give_back_the_truth(tmp_path):
    """xi_n and C_max moved by +20 % and +10 %, a step and a chirp of 1 s at 1 kHz without noise: the fit
    lands on the truth to 1e-6 relative (the data are integrated at rtol 1e-10, the fit at 1e-8)."""
    truth = B.replace(xi_n=1.2 * B.xi_n, C_max=1.1 * B.C_max)
    recs = [recording(tmp_path, "step", truth, STEP), recording(tmp_path, "chirp", truth, CHIRP)]
    res = calibrate(B, recs, ["xi_n", "C_max"], suggest=False)
    for name in ("xi_n", "C_max"):
        i = res.names.index(name)
        assert res.values[i] == pytest.approx(getattr(truth, name), rel=1e-6)
        assert res.identifiable[name]
    assert res.cost_final < 1e-6 * res.cost_initial
    j = res.summary()
    assert set(j["parameters"]["xi_n"]) == {"value", "std_error", "ci95_low", "ci95_high", "initial",
                                            "std_error_robust", "ci95_robust_low", "ci95_robust_high"}
    assert j["parameters"]["xi_n"]["initial"] == B.xi_n
    assert j["correlation"]["xi_n"]["xi_n"] == pytest.approx(1.0)
    assert j["data"][0]["sha256"] and len(j["data"][0]["sha256"]) == 64


@pytest.mark.slow
@pytest.mark.parametrize("jit", [False, True], ids=["interpreted", "compiled"])
def test_the_jacobian_matches_central_differences_of_a_tight_simulation(tmp_path, jit):
    """The residuals' Jacobian comes from forward sensitivities (CVODES, the fit's integrator) with the
    Gauss-Newton settings (no sensitivity error test, no second-order correction, rtol 1e-8), the plant
    interpreted or compiled by gcc (the default where gcc is). Against central differences of the same residuals,
    interpreted and integrated at rtol 1e-11 with a step of 1e-3 relative, where the differences are best (their
    truncation error ~h^2 ~1e-6; the integration's noise grows as 1e-11/h and wins below h ~1e-4, measured): every
    column agrees to 1e-5 relative (measured 3e-7 to 8e-7 either way with IDAS; tight sensitivities differ from the
    fast ones by 5e-7 at most)."""
    import pneuforce.analysis.calibrate as cal
    from pneuforce.analysis.simulate import jit_available

    if jit and not jit_available():
        pytest.skip("no C compiler: the plant cannot be compiled here")

    names = ["xi_n", "x_m", "C_max", "F_C"]
    rec = recording(tmp_path, "chirp", B, CHIRP)
    sig = {k: 1.0 for k in ("F_m", "F_e", "P1", "P2", "x_rod", "v_rod")}
    scale = cal.parameter_scales(B, names)
    th = np.array([getattr(B, n) for n in names]) / scale * np.array([1.1, 0.9, 1.05, 1.2])
    _, J = cal.Experiment(B, rec, names, scale, sig, jit=jit).jacobian(th)
    tight = cal.Experiment(B, rec, names, scale, sig, rtol=1e-11, atol=1e-12)
    for j, name in enumerate(names):
        e = np.zeros(th.size)
        e[j] = 1e-3 * th[j]
        fd = (tight.residuals(th + e) - tight.residuals(th - e)) / (2 * e[j])
        if name == "F_C":  # no rod motion in a chirp: friction's column is (near) zero
            assert np.linalg.norm(J[:, j]) < 1e-6 * np.linalg.norm(J)
            continue
        assert np.linalg.norm(J[:, j] - fd) < 1e-5 * np.linalg.norm(fd), name


def test_the_two_integrators_give_one_experiment(tmp_path):
    """A second integrator for the same recording (docs/calibration.md): CVODES on the ODE with the algebraic force
    eliminated (what the fit takes) against IDAS on the DAE (what it takes when F_e itself is recorded), both at the
    fit's rtol 1e-8 with the Gauss-Newton settings, on a rod sine with friction: the weighted residuals within 1e-5
    of their spread (measured 8e-6 noise standard deviations against a spread of 7.7: 1e-6, the two integrations' own
    error) and every Jacobian column within 1e-5 of its norm (measured 1e-8 to 4e-7)."""
    import pneuforce.analysis.calibrate as cal

    names = ["xi_n", "x_m", "C_max", "F_C", "sigma_R"]
    scen = pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=0.02, omega=2 * np.pi))
    rec = recording(tmp_path, "rod", B, scen, T=0.6, noise={"F_m": 2.0, "P1": 300.0, "P2": 300.0}, seed=3)
    sig = {"F_m": 2.0, "P1": 300.0, "P2": 300.0}
    scale = cal.parameter_scales(B, names)
    th = np.array([getattr(B, n) for n in names]) / scale * np.array([1.1, 0.9, 1.05, 1.2, 0.95])
    cv = cal.Experiment(B, rec, names, scale, sig, jit=True)
    ida = cal.Experiment(B, rec, names, scale, sig, jit=True, integrator="idas")
    assert (cv.integrator, ida.integrator) == ("cvodes", "idas")
    r1, J1 = cv.jacobian(th)
    r2, J2 = ida.jacobian(th)
    assert np.max(np.abs(r1 - r2)) < 1e-5 * np.std(r2)
    for j in range(len(names)):
        assert np.linalg.norm(J1[:, j] - J2[:, j]) < 1e-5 * np.linalg.norm(J2[:, j]), names[j]
    with_force = cal.Experiment(B, recording(tmp_path, "rod_fe", B, scen, T=0.2, channels=["F_m", "F_e"]), names,
                                scale, {"F_m": 2.0, "F_e": 2.0})
    assert with_force.integrator == "idas"  # the recorded algebraic force: IDAS's values at the grid points


def test_a_held_input_is_integrated_by_idas_and_a_failed_cvodes_run_falls_back_to_it(tmp_path):
    """A chirp to 150 rad/s held at every sample of 1 kHz (a digital bench): CVODES fails on it at every point tried
    (CV_ERR_FAILURE), IDAS on the DAE steps through. ``auto`` takes IDAS for a held input; an experiment made to
    take CVODES is rebuilt on IDAS at its first failure and gives IDAS's numbers exactly."""
    import pneuforce.analysis.calibrate as cal

    names = ["xi_n", "C_max"]
    scen = pf.Scenario(pf.Chirp(amplitude=500.0, omega0=5.0, omega1=150.0, duration=0.6))
    f = tmp_path / "held.csv"
    noise = {"F_m": 2.0, "P1": 300.0, "P2": 300.0}
    write_recording(make_recording(B, scen, 0.6, noise=noise, seed=1, interpolation="zoh"), f)
    rec = read_recording(f)
    scale = cal.parameter_scales(B, names)
    th = np.array([getattr(B, n) for n in names]) / scale
    auto = cal.Experiment(B, rec, names, scale, noise, jit=True)
    forced = cal.Experiment(B, rec, names, scale, noise, jit=True, integrator="cvodes")
    assert (auto.integrator, forced.integrator) == ("idas", "cvodes")
    r1, J1 = forced.jacobian(th)
    r2, J2 = auto.jacobian(th)
    assert forced.integrator == "idas" and np.array_equal(r1, r2) and np.array_equal(J1, J2)


@pytest.mark.slow
def test_the_fit_stops_at_the_optimum_to_a_fraction_of_its_error_bars(tmp_path):
    """The fit stops on the relative-offset tests (docs/calibration.md R3), not on scipy's tolerances. Checked
    independently at the point it returns: the residuals integrated at rtol 1e-11 and their Jacobian by central
    differences (step 1e-3 relative, as above) give a Gauss-Newton step that moves no parameter by more than
    1 % of its standard error (the test stops at 0.1 % of the confidence radius; measured 0.003-0.02 %), or 3 %
    where the fit stopped at the integration's noise (at most 2 % of the radius, times sqrt(p)), and the
    cost that step predicts to save is below 1e-4 (measured 3e-8; the cost's own standard deviation is sqrt(m/2)
    ~ 55)."""
    import pneuforce.analysis.calibrate as cal

    names = ["xi_n", "C_max"]
    truth = B.replace(xi_n=0.4, C_max=1.0e-7)
    recs = [recording(tmp_path, "step", truth, STEP, noise={"F_m": 2.0, "P1": 300.0, "P2": 300.0}, seed=3),
            recording(tmp_path, "chirp", truth, CHIRP, noise={"F_m": 2.0, "P1": 300.0, "P2": 300.0}, seed=4)]
    res = calibrate(B, recs, names, suggest=False)
    assert res.status.startswith("converged"), res.status
    # the relative-offset rule leaves less than 1e-3 sqrt(p) of a standard error, the noise rule 0.02 sqrt(p)
    bound = 0.01 if res.status.startswith("converged: the relative offset") else 0.03
    scale = np.asarray(res.values)
    exps = [cal.Experiment(B, r, names, scale, res.sigma, rtol=1e-11, atol=1e-12) for r in recs]

    def resid(th):
        return np.concatenate([e.residuals(th) for e in exps])

    th = np.ones(len(names))
    r = resid(th)
    J = np.column_stack([(resid(th + 1e-3 * e) - resid(th - 1e-3 * e)) / 2e-3 for e in np.eye(len(names))])
    step = np.linalg.lstsq(J, -r, rcond=None)[0]
    assert np.all(np.abs(step * scale) < bound * res.std_error), step * scale / res.std_error
    assert 0.5 * float(np.sum((J @ step) ** 2)) < 1e-4


@pytest.mark.slow
def test_parameters_that_enter_only_together_are_flagged(tmp_path):
    """The loop sees the load-cell gain K_tf only through K_tf K_p and K_tf K_i: fitting all three, the
    direction (+1, +1, -1) in relative changes is invisible. It is found, its parameters flagged, and an
    experiment suggested (none of the candidates can separate a pure gain product: it says so or names one)."""
    rec = recording(tmp_path, "step", B, STEP, noise={"F_m": 1.0, "P1": 100.0, "P2": 100.0})
    res = calibrate(B, [rec], ["K_p", "K_i", "K_tf"])
    assert not any(res.identifiable.values())
    weak = res.weak_directions[0]
    c = weak["combination"]
    assert c["K_p"] == pytest.approx(c["K_i"], abs=1e-3) and c["K_tf"] == pytest.approx(-c["K_p"], abs=1e-3)
    assert "suggestion" in weak


@pytest.mark.slow
def test_the_95_percent_intervals_cover_the_truth():
    """20 noisy step recordings (F_m 2 N, P1 and P2 300 Pa, seeds 0-19): each fit's 95 % intervals of xi_n and
    C_max hold the truth in at least 18 of 20 (90 %)."""
    import tempfile
    from pathlib import Path

    truth = B.replace(xi_n=0.4, C_max=1.0e-7)
    hits = {"xi_n": 0, "C_max": 0}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(20):
            rec = recording(Path(tmp), f"s{seed}", truth, STEP, T=0.6, noise={"F_m": 2.0, "P1": 300.0, "P2": 300.0},
                            seed=seed)
            res = calibrate(B, [rec], ["xi_n", "C_max"], suggest=False)
            for i, n in enumerate(res.names):
                lo, hi = res.ci95[i]
                hits[n] += int(lo <= getattr(truth, n) <= hi)
    assert min(hits.values()) >= 18, hits


def test_noise_sigma_is_the_white_noise_std():
    """On a smooth signal plus white noise of std 3, the second-difference MAD estimate is within 5 % (2e4 samples:
    the estimator's own spread is about 1 %)."""
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 20000)
    y = 1000 * np.sin(2 * np.pi * 2 * t) + rng.normal(0, 3.0, t.size)
    assert noise_sigma(y) == pytest.approx(3.0, rel=0.05)
    assert fit_percent(y, y) == 100.0


def test_a_recording_with_units_gaps_nan_and_extra_columns(tmp_path):
    f = tmp_path / "r.csv"
    n = 200
    t = np.arange(n) * 1e-3
    t[100:] += 0.05  # a gap
    P1 = np.full(n, 4.5)
    P1[7] = np.nan
    import pandas as pd

    pd.DataFrame({"time [ms]": t * 1e3, "F_set [kN]": np.ones(n), "P1 [bar]": P1, "F_m [N]": np.zeros(n),
                  "temperature [degC]": np.full(n, 20.0)}).to_csv(f, index=False)
    r = read_recording(f)
    assert r.t[-1] == pytest.approx(t[-1]) and r.command[0] == pytest.approx(1000.0)
    assert r.channels["P1"][0] == pytest.approx(4.5e5) and np.isnan(r.channels["P1"][7])
    text = " ".join(r.notes)
    assert "1 gaps" in text and "P1: 1 missing" in text and "ignored columns: temperature [degC]" in text


@pytest.mark.parametrize("table, needle", [
    ({"x": [0, 1], "F_set": [0, 0]}, "no time column"),
    ({"t": [0.0, 0.002, 0.001] + [0.01 + 0.001 * k for k in range(30)], "F_set": [0.0] * 33, "F_m": [0.0] * 33},
     "not strictly increasing at row 3"),
    ({"t [s]": np.arange(30) * 1e-3, "F_set [N]": np.zeros(30), "P1 [N]": np.zeros(30)}, "P1 [N]"),
    ({"t": np.arange(5) * 1e-3, "F_set": np.zeros(5), "F_m": np.zeros(5)}, "5 samples; a recording needs at least"),
    ({"t": np.arange(30) * 1e-3, "F_m": np.zeros(30)}, "needs one input column"),
    ({"t": np.arange(30) * 1e-3, "F_set": np.zeros(30)}, "no measured channel"),
])
def test_bad_recordings_get_one_clear_error(tmp_path, table, needle):
    import pandas as pd

    f = tmp_path / "bad.csv"
    pd.DataFrame(table).to_csv(f, index=False)
    with pytest.raises(RecordingError, match=None) as exc:
        read_recording(f)
    assert needle in str(exc.value) and "bad.csv" in str(exc.value)


@pytest.mark.slow
def test_the_command_line_round_trip(tmp_path):
    """make-data with a perturbed bench, calibrate --json --write: the written bench holds the fitted value,
    provenance fitted, and a note naming the data file and its SHA-256."""
    run = [sys.executable, "-m", "pneuforce"]
    p = subprocess.run(run + ["make-data", "bertolino2025", "--scenario", "step", "--amplitude", "2000",
                              "--set", "xi_n=0.4", "--duration", "0.6", "--out", str(tmp_path / "s.csv")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    p = subprocess.run(run + ["calibrate", "bertolino2025", str(tmp_path / "s.csv"), "--fit", "xi_n", "--json",
                              "--write", str(tmp_path / "fitted.toml")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    obj = json.loads(p.stdout)
    assert obj["parameters"]["xi_n"]["value"] == pytest.approx(0.4, rel=1e-5)
    for key in ("correlation", "cost_initial", "cost_final", "iterations", "wall_time_s", "identifiable", "validation"):
        assert key in obj
    fitted = pf.load_bench(tmp_path / "fitted.toml")
    assert fitted.xi_n == pytest.approx(0.4, rel=1e-5) and fitted.provenance["xi_n"] == "fitted"
    assert obj["data"][0]["sha256"] in fitted.notes["xi_n"]
    # beside it, the fit's covariance as an uncertainty set naming the fitted bench (docs/robustness.md RB1)
    from pneuforce.model.uncertainty import load_uncertainty

    unc = load_uncertainty(tmp_path / "fitted_uncertainty.toml")
    se = obj["parameters"]["xi_n"]["std_error" if obj["trusted_intervals"] == "gauss-newton" else "std_error_robust"]
    assert unc.bench.xi_n == fitted.xi_n and unc.names == ("xi_n",)
    assert unc.params[0].dist == "normal" and unc.params[0].a == pytest.approx(se, rel=1e-12)


def test_the_shipped_example_recordings_calibrate():
    """The README's example: the two shipped recordings (truth xi_n = 0.4, C_max = 1e-7) give intervals
    holding the truth."""
    from pneuforce.model.benchfile import synthesis_dir

    recs = [read_recording(synthesis_dir() / "data" / f"calibration_{k}.csv") for k in ("step", "chirp")]
    res = calibrate(B, recs, ["xi_n", "C_max"], suggest=False)
    for i, truth in enumerate((0.4, 1e-7)):
        assert res.ci95[i][0] <= truth <= res.ci95[i][1]


@pytest.mark.slow
def test_a_measured_frequency_response_as_an_experiment(tmp_path):
    """make-data --scenario frequency-response writes F_m/F_set of a perturbed closed loop; calibrate recovers
    xi_n and sigma_R from it noise-free to 1e-6 (its Jacobian: central differences of the closed form)."""
    run = [sys.executable, "-m", "pneuforce"]
    f = tmp_path / "fr.csv"
    p = subprocess.run(run + ["make-data", "bertolino2025", "--scenario", "frequency-response",
                              "--frequency", "5 rad/s",
                              "--frequency-end", "500 rad/s", "--points", "25", "--set", "xi_n=0.4,sigma_R=9000",
                              "--out", str(f)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    from pneuforce.analysis.recordings import FrequencyResponseData, read_any

    fr = read_any(f)
    assert isinstance(fr, FrequencyResponseData) and fr.omega.size == 25
    res = calibrate(B, [fr], ["xi_n", "sigma_R"], suggest=False)
    assert res.values[0] == pytest.approx(0.4, rel=1e-6) and res.values[1] == pytest.approx(9000.0, rel=1e-6)
    fig = res.plot()
    assert len(fig.axes) == 4


def test_a_frequency_response_with_too_few_points(tmp_path):
    from pneuforce.analysis.recordings import read_frequency_response

    f = tmp_path / "fr.csv"
    f.write_text("omega [Hz],mag_db,phase_deg\n1,0,0\n2,,0\n")
    with pytest.raises(RecordingError, match="1 valid frequency points; at least 3"):
        read_frequency_response(f)


def test_an_open_loop_recording_with_its_initial_pressures_fitted(tmp_path):
    """V_ref as the input (the bench's PI off): no equilibrium to start from, so the initial chamber pressures are
    fitted with the parameters (started from the first valid samples; here P1's first is missing). Noise-free: the
    truth to 1e-5 and the initial pressures to 50 Pa (the dropped sample's neighbour is 30 Pa away)."""
    import pandas as pd

    truth = B.replace(xi_n=0.4, C_max=1e-7)
    df = make_recording(truth, pf.Scenario(pf.Sine(amplitude=0.3, omega=30.0)), 0.5, loop="open",
                        interpolation="spline")
    df.loc[0, "P1 [Pa]"] = float("nan")  # the first P1 sample missing: the start is the next one
    f = tmp_path / "ol.csv"
    write_recording(df, f)
    rec = read_recording(f)
    assert rec.loop == "open"
    res = calibrate(B, [rec], ["xi_n", "C_max"], suggest=False)
    assert res.values[0] == pytest.approx(0.4, rel=1e-5) and res.values[1] == pytest.approx(1e-7, rel=1e-5)
    p0 = pd.read_csv(f, comment="#").iloc[0]
    assert res.initial_states["ol.csv:P1(0)"]["value"] == pytest.approx(4.5e5, abs=1.0)  # the equilibrium
    assert res.summary()["initial_states"]["ol.csv:P2(0)"]["value"] == pytest.approx(p0["P2 [Pa]"], abs=1.0)


@pytest.mark.slow
def test_an_open_loop_recording_of_a_plant_with_lines_and_thermal_chambers(tmp_path):
    """The open-loop start for the fidelity options, as the plant fills it in (Plant.state_vector): the lines' nodes
    at their chamber's fitted initial pressure, the thermal chambers' air at the walls' temperature (not 0 K), the
    regulated supply at its set pressure (not 0 Pa). Noise-free, thermal chambers with 1 m lines of 4 segments and a
    regulator with 1 m of supply line: xi_n back to 1e-5."""
    b = B.replace(chamber="thermal", L_line=1.0, n_seg=4, C_reg=2e-7, L_sup=1.0)
    df = make_recording(b.replace(xi_n=0.4), pf.Scenario(pf.Sine(amplitude=0.3, omega=30.0)), 0.3, loop="open",
                        interpolation="spline")
    f = tmp_path / "ol.csv"
    write_recording(df, f)
    res = calibrate(b, [read_recording(f)], ["xi_n"], suggest=False)
    assert res.values[0] == pytest.approx(0.4, rel=1e-5)


def test_the_fit_stops_at_a_noise_floor_after_one_rejected_step():
    """docs/calibration.md R3, the noise rule, on a problem where it must act: a linear model (m = 2000, p = 3)
    whose residuals carry a deterministic rough noise of 0.005 per residual, a function of the point (as an
    adaptive integration's is). Near the optimum the relative offset stays at the noise's level (0.005 at the
    noise-free optimum, 0.012 where the fit stops): above 1e-3, below 0.02, and the cost's noise (standard
    deviation 0.3, measured) swamps the gain a step can bring (about 1e-4), so scipy alone rejects step after
    step until its tolerance on the step stops it (measured: 19 evaluations). With the rule the fit stops at the
    first rejected step (7 evaluations), at a point within 2 % of a standard error of the noise-free optimum
    (measured 0.3 %)."""
    import zlib

    import pneuforce.analysis.calibrate as cal

    rng = np.random.default_rng(0)
    A = rng.standard_normal((2000, 3))
    b = A @ np.array([1.0, -2.0, 0.5]) + rng.standard_normal(2000)
    x_ls = np.linalg.lstsq(A, b, rcond=None)[0]
    se = np.sqrt(np.diag(np.linalg.inv(A.T @ A)) * np.sum((A @ x_ls - b) ** 2) / (2000 - 3))
    calls = []

    def evaluate(x):
        calls.append(x.copy())
        rough = np.random.default_rng(zlib.crc32(np.round(x, 12).tobytes())).standard_normal(2000)
        return A @ x - b + 0.005 * rough, A

    lo, hi = np.full(3, -10.0), np.full(3, 10.0)
    x, status, (r, J) = cal.solve_least_squares(evaluate, np.zeros(3), lo, hi, "linear", 50)
    assert status.startswith("converged to the integration's noise"), status
    assert np.all(np.abs(x - x_ls) < 0.02 * se), (x - x_ls) / se
    n_rule = len({c.tobytes() for c in calls})
    calls.clear()
    old = cal.NOISE_OFFSET
    try:
        cal.NOISE_OFFSET = 0.0  # the rule off: scipy's tolerances decide
        cal.solve_least_squares(evaluate, np.zeros(3), lo, hi, "linear", 50)
    finally:
        cal.NOISE_OFFSET = old
    assert n_rule < len({c.tobytes() for c in calls}), (n_rule, len(calls))
