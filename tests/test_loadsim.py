"""Load simulation: compensators, profiles and the surplus force, against independent routes."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import pneuforce as pf
from pneuforce.analysis.freqresp import freq_eval
from pneuforce.control.compensators import FlowFeedforward, VelocityFeedforward, linear_feedforward_gains
from pneuforce.control.loadsim import load_loadsim_spec, run_loadsim, valve_limits
from pneuforce.errors import JobSpecError
from pneuforce.model.profiles import ProfileError, read_trajectory, scurve_moves

FRICTION_OFF = {"F_C": 0.0, "F_brk": 0.0, "f_v": 0.0}


@pytest.mark.parametrize("comp", [FlowFeedforward(), VelocityFeedforward(17.0, 50.0)], ids=["flow", "linear"])
def test_compensators_are_zero_while_the_rod_is_still(any_bench, comp):
    res = pf.simulate(any_bench, pf.Scenario(pf.Step(final=0.05 * pf.stall_force(any_bench), t_step=0.01)), 0.3,
                      compensator=comp)
    assert np.max(np.abs(res["V_ff"])) == 0.0


def _fundamental(t, y, omega):
    return abs(2 * np.mean(y * np.exp(-1j * omega * t)))


def test_small_motion_surplus_as_the_linear_model_predicts():
    """d63_rod (a leaky valve), friction off, 0.1 mm at 2 Hz about 1 kN: the surplus force's fundamental
    against the Jacobian loop's closed-loop disturbance path, with and without the linear feedforward.

    At 1 kN the leaky valve holds the force with C = 3e-10 m^3/(s Pa), and the motion moves C by about a
    tenth of that: the point stays on one side of the port switch (a kink at C = 0), where the plant is smooth.
    """
    b = pf.load_bench("d63_rod").replace(**FRICTION_OFF)
    F0, A, w = 1000.0, 1e-4, 2 * math.pi * 2.0
    K_v, K_a = linear_feedforward_gains(b, F0, omega0=w)
    op = pf.trim(b, F0, loop="open")
    loop = pf.loop_model(b, "jacobian", point=op)
    S = 1.0 / (1.0 + complex(freq_eval(loop.L, [w])[0]))
    Gd = complex(loop.disturbance(1j * w))
    PF = complex(freq_eval(loop.plant[0, 0], [w])[0]) * complex(
        freq_eval(loop.delay, [w])[0])
    predicted = {"pi": abs(Gd * S) * A * w, "pi+ff_linear": abs((Gd + PF * (K_v + 1j * w * K_a)) * S) * A * w}
    # in the linear model the feedforward cancels the disturbance path at its design frequency, to rounding
    assert abs(Gd + PF * (K_v + 1j * w * K_a)) < 1e-10 * abs(Gd)
    t = np.linspace(0.0, 4.0, 40001)
    scen = pf.Scenario(pf.Constant(F0), pf.RodSine(amplitude=A, omega=w))
    late = t >= 2.0  # four periods, after the start-up transient
    measured = {}
    for name, comp in (("pi", None), ("pi+ff_linear", VelocityFeedforward(K_v, K_a))):
        r = pf.simulate(b, scen, 4.0, t=t, compensator=comp)
        measured[name] = _fundamental(t[late], (r["F_e"] - r["F_set"])[late], w)
    # small motion on a smooth point: within 5 % of the linear prediction (the pressures move by 0.1 %, and
    # the fundamental over four periods carries the start-up transient's tail)
    assert measured["pi"] == pytest.approx(predicted["pi"], rel=0.05)
    # compensated, the linear model predicts nothing left: what remains on the nonlinear plant is below 2 % of
    # the uncompensated surplus (the second-order terms of a 0.1 mm motion)
    assert measured["pi+ff_linear"] < 0.02 * measured["pi"]


def test_flow_feedforward_meets_the_friction_free_targets():
    """20 mm at 1 Hz and 4 mm at 5 Hz, friction off: the flow feedforward's attenuation (measured 40 and 26 dB)."""
    b = pf.load_bench("bertolino2025").replace(**FRICTION_OFF)
    for A, f, target in ((0.02, 1.0, 35.0), (0.004, 5.0, 25.0)):
        w = 2 * math.pi * f
        t = np.linspace(0.0, 2.0, 20001)
        scen = pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=A, omega=w))
        late = t >= 1.0
        rms = {}
        for name, comp in (("pi", None), ("flow", FlowFeedforward(friction=False))):
            r = pf.simulate(b, scen, 2.0, t=t, compensator=comp)
            rms[name] = np.sqrt(np.mean((r["F_e"] - r["F_set"])[late] ** 2))
        assert 20 * math.log10(rms["pi"] / rms["flow"]) >= target, (A, f, rms)


@pytest.mark.slow
def test_preview_meets_the_friction_target_at_1_hz():
    """20 mm / 1 Hz with the bench's friction: >= 16 dB with preview (17.7 measured), 12.7 dB without."""
    from pathlib import Path

    spec = load_loadsim_spec(Path(__file__).resolve().parents[1] / "synthesis" / "loadsim_sine_20mm_1Hz.toml")
    from dataclasses import replace

    res = run_loadsim(replace(spec, controllers=("pi", "pi+ff_flow_preview")))
    rows = {r["name"]: r for r in res.summary["controllers"]}
    assert rows["pi+ff_flow_preview"]["attenuation_db"] >= 16.0


def test_mpc_with_rod_preview_rejects_the_motion():
    """Friction off, 10 mm at 1 Hz: the rod speed in the MPC's model removes most of the surplus force."""
    from pneuforce.control.loadsim import LoadSimSpec

    b = pf.load_bench("bertolino2025").replace(**FRICTION_OFF)
    spec = LoadSimSpec("t", b, pf.RodSine(amplitude=0.01, omega=2 * math.pi), pf.Constant(2000.0), 1.5, dt=1e-3,
                       settle=0.5, controllers=("pi", "mpc"))
    rows = {r["name"]: r for r in run_loadsim(spec).summary["controllers"]}
    assert rows["mpc"]["attenuation_db"] > 15.0, rows


def test_measured_speed_noise_reaches_the_feedforward_as_stated(bench):
    """Rod still, 2 mm/s of speed noise: V_ff = K_v v has the standard deviation K_v 2 mm/s (within 10 %: a
    32-line multisine over 2 s)."""
    r = pf.simulate(bench, pf.Scenario(pf.Constant(2000.0)), 2.0, dt=1e-4,
                    compensator=VelocityFeedforward(10.0, 0.0, noise=0.002, seed=4))
    assert np.std(r["V_ff"]) == pytest.approx(10.0 * 0.002, rel=0.1)


@pytest.mark.slow
def test_disturbance_path_against_the_linear_models():
    """Friction off, 5 mm/s: the nonlinear disturbance path with the PI alone within 0.2 dB of the Jacobian loop's
    at 30 and 100 rad/s (away from the valve's kink at C = 0, whose one-sided gains the Jacobian averages),
    the linear feedforward too; the flow feedforward below both."""
    from pneuforce.control.loadsim import disturbance_response

    b = pf.load_bench("bertolino2025").replace(**FRICTION_OFF)
    df = disturbance_response(b, [30.0, 100.0], speed=0.005)
    for _, r in df.iterrows():
        assert r["pi_mag_db"] == pytest.approx(r["linear_pi_mag_db"], abs=0.2)
        assert r["pi+ff_linear_mag_db"] == pytest.approx(r["linear_ff_mag_db"], abs=1.0)
        assert r["pi+ff_flow_mag_db"] < r["pi_mag_db"] - 10.0


def test_valve_limits_against_the_choked_flow():
    """The slew rate of the pressure force at zero force, by hand: chamber 1 charging choked at C_max."""
    b = pf.load_bench("bertolino2025")
    lim = valve_limits(b, 0.0)
    P = 0.5 * (b.P_s + b.P_d)  # both chambers at the trim's mean pressure
    V = b.A_1 * (b.x_0 + b.x_m)
    G_in = float(pf.iso6358_mass_flow(b.P_s, P, b.C_max, b.b))  # P/P_s = 0.56 > b: subsonic
    G_out = float(pf.iso6358_mass_flow(P, b.P_d, b.C_max, b.b))
    up = b.A_1 * b.R * b.T * G_in / V + b.A_2 * b.R * b.T * G_out / V  # n = 1: dP/dt = R T G / V
    assert lim["slew_up_N_per_s"] == pytest.approx(up, rel=1e-3)
    assert lim["pneumatic_stiffness_N_per_m"] == pytest.approx(b.A_1**2 * P / V + b.A_2**2 * P / V, rel=1e-9)


def test_scurve_respects_its_limits_and_reaches_its_points():
    m = scurve_moves([0.0, 0.1, -0.05], v_max=0.2, a_max=2.0, j_max=50.0, dwell=0.1)
    t = np.arange(0.0, m.span[1], 1e-4)
    x, v, a = m.evaluate(t)
    assert np.max(np.abs(v)) <= 0.2 * (1 + 1e-12) and np.max(np.abs(a)) <= 2.0 * (1 + 1e-12)
    assert m.evaluate([m.span[1]])[0, 0] == pytest.approx(-0.05, abs=1e-12)
    assert np.max(x) == pytest.approx(0.1, abs=1e-12)
    # the pieces are consistent: v and a are the derivatives of x (central differences at 1e-4 s: the truncation
    # error of a cubic's central difference is j h^2 / 6 = 8e-8 m/s, the jerk steps at the knots add up to 5e-4)
    assert np.allclose(np.gradient(x, t)[1:-1], v[1:-1], atol=5e-4)
    assert np.allclose(np.gradient(v, t)[1:-1], a[1:-1], atol=5e-3 + 50.0 * 1e-4)
    # a short move does not reach v_max: the bisection lowers the peak speed
    short = scurve_moves([0.0, 0.002], v_max=0.2, a_max=2.0, j_max=50.0)
    vs = short.evaluate(np.linspace(*short.span, 2001))[1]
    assert 0 < np.max(vs) < 0.2


def test_measured_trajectory_derivatives(tmp_path):
    """A recorded sine in mm, non-uniformly sampled with noise: the Savitzky-Golay speed within 1 % of the truth."""
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 2.0, 2000))
    t[0] = 0.0
    A, w = 10.0, 2 * math.pi * 1.5
    pd.DataFrame({"t [s]": t, "x_rod [mm]": A * np.sin(w * t) + rng.normal(0, 1e-3, t.size)}).to_csv(
        tmp_path / "tr.csv", index=False)
    m = read_trajectory(tmp_path / "tr.csv", dt=1e-3)
    tt, v = np.asarray(m.t), np.asarray(m.v)
    inner = (tt > 0.1) & (tt < 1.9)
    truth = A * 1e-3 * w * np.cos(w * tt[inner])
    assert np.max(np.abs(v[inner] - truth)) < 0.01 * A * 1e-3 * w


@pytest.mark.parametrize("text, needle", [
    ("x_rod\n0\n1\n", "no time column 't'"),
    ("t,x_rod\n0,0\n2,0\n1,0\n3,0\n4,0\n5,0\n", "strictly increasing"),
    ("t,y\n0,0\n1,0\n2,0\n3,0\n4,0\n", "no column 'x_rod'"),
    ("t,x_rod [blorp]\n0,0\n1,0\n2,0\n3,0\n4,0\n", "unknown unit 'blorp'"),
    ("t,x_rod\n0,0\n1,0\n", "at least 5"),
    ("t,x_rod\n0,0\n1,nan\n2,0\n3,0\n4,0\n", "non-finite"),
])
def test_bad_trajectory_files(tmp_path, text, needle):
    (tmp_path / "bad.csv").write_text(text)
    with pytest.raises(ProfileError, match=needle.replace("(", r"\(")):
        read_trajectory(tmp_path / "bad.csv")


@pytest.mark.parametrize("old, new, needle", [
    ('kind = "sine"', 'kind = "sinus"', "did you mean 'sine'"),
    ('amplitude = "20 mm"', 'amplitude = "200 mm"', "leaves the stroke"),
    ('amplitude = "20 mm"\nfrequency = "1 Hz"', 'amplitude = "20 mm"\nfrequency = "8 Hz"', "valve can supply"),
    ('value = "2 kN"', 'value = "20 kN"', "beyond the stall force"),
    ('settle = "1 s"', 'settle = "5 s"', "settle"),
    ("[force]", "[forse]", "unknown key 'forse'"),
])
def test_bad_loadsim_specs(tmp_path, old, new, needle):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "synthesis" / "loadsim_sine_20mm_1Hz.toml").read_text()
    assert old in text
    (tmp_path / "s.toml").write_text(text.replace(old, new))
    with pytest.raises(JobSpecError, match=needle):
        load_loadsim_spec(tmp_path / "s.toml")


def test_shipped_profiles_load():
    from pathlib import Path

    for p in sorted((Path(__file__).resolve().parents[1] / "synthesis").glob("loadsim_*.toml")):
        spec = load_loadsim_spec(p)
        assert spec.duration > spec.settle >= 0


@pytest.mark.slow
def test_shipped_sine_profile_runs():
    from pathlib import Path

    spec = load_loadsim_spec(Path(__file__).resolve().parents[1] / "synthesis" / "loadsim_sine_4mm_5Hz.toml")
    res = run_loadsim(spec)
    rows = {r["name"]: r for r in res.summary["controllers"]}
    assert set(rows) == {"pi", "pi+ff_linear", "pi+ff_flow", "pi+ff_flow_preview", "mpc"}
    # the summary's figures recomputed from each controller's own log: the RMS after the settling time, and the
    # attenuation as 20 log10 of the PI's RMS over it (to rounding)
    for name, df in res.frames.items():
        late = df["surplus_N"][df["t_s"] >= spec.settle].to_numpy()
        rms = float(np.sqrt(np.mean(late**2)))
        assert rows[name]["surplus_rms_N"] == pytest.approx(rms, rel=1e-12)
        pi = float(np.sqrt(np.mean(res.frames["pi"]["surplus_N"][res.frames["pi"]["t_s"] >= spec.settle] ** 2)))
        assert rows[name]["attenuation_db"] == pytest.approx(20 * np.log10(pi / rms), abs=1e-9)
    # friction on: each reversal asks for 2 F_brk, which the valve delivers in >= 15 ms; without preview a
    # couple of dB at most, with the preview of the actuator's command the target, >= 6 dB (7.9 measured)
    assert res.summary["bounds"]["friction_reversal_time_s"] > 0.01
    assert 0 < rows["pi+ff_flow"]["attenuation_db"] < 6.0
    assert rows["pi+ff_flow_preview"]["attenuation_db"] >= 6.0
    assert rows["pi+ff_flow_preview"]["saturated_fraction"] < rows["pi+ff_flow"]["saturated_fraction"]
    # the MPC with the actuator's speed over its horizon: sampled at 1 ms, a known disturbance in its model; better
    # than the flow feedforward without preview, short of it with the preview (measured 4.5 dB, 1.9 and 7.9 dB)
    assert rows["pi+ff_flow"]["attenuation_db"] + 1.0 < rows["mpc"]["attenuation_db"]
    assert rows["mpc"]["attenuation_db"] < rows["pi+ff_flow_preview"]["attenuation_db"]


def test_attenuation_map_records_what_cannot_be_followed():
    from pneuforce.control.loadsim import attenuation_map, plot_attenuation_map

    b = pf.load_bench("bertolino2025").replace(**FRICTION_OFF)
    df = attenuation_map(b, [0.004], [2.0, 40.0], controllers=("pi+ff_flow",))
    ok, refused = df.iloc[0], df.iloc[1]
    assert ok["note"] == "" and ok["pi+ff_flow_db"] > 25.0  # friction off, 0.05 m/s peak
    assert "beyond the valve" in refused["note"] and np.isnan(refused["pi_rms_N"])  # 1 m/s peak
    assert len(plot_attenuation_map(df).axes) >= 1


@pytest.mark.skipif(not __import__("pneuforce.analysis.simulate", fromlist=["x"]).jit_available(),
                    reason="no C compiler: the DAE cannot be compiled here")
def test_the_compiled_dae_gives_the_interpreted_result(tmp_path, monkeypatch):
    """jit=True compiles the whole DAE of the structure, feedforward included; jit="plant" the plant once
    (simulate.compiled_core) and the feedforward apart; both with gcc (pneuforce.jit.JIT_FLAGS) in the jit folder, and
    nothing is left in the working folder (CasADi's stray copies of the whole-DAE code removed; both seen here,
    so the comparison is not interpreted against interpreted). The compiled code evaluates the expressions in
    another order, so IDAS's steps part by rounding and the trajectories differ by the integration error: at
    rtol 1e-9 the bound is 1e-6 of each range (measured: 7e-11 to 1.1e-8)."""
    from pneuforce.analysis import simulate as S

    for f in (S._simulator, S.compiled_core, S._compiled_feedforward):  # built here, whatever ran before
        f.cache_clear()
    monkeypatch.chdir(tmp_path)
    b = pf.load_bench("bertolino2025")
    scen = pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=0.02, omega=2 * math.pi))
    comp = FlowFeedforward(friction=True)
    a = pf.simulate(b, scen, 0.5, dt=1e-3, compensator=comp, rtol=1e-9, atol=1e-9)
    for jit in (True, "plant"):
        c = pf.simulate(b, scen, 0.5, dt=1e-3, compensator=comp, jit=jit, rtol=1e-9, atol=1e-9)
        assert not list(tmp_path.iterdir()), f"jit={jit!r} left files in the working folder"
        assert list(Path(S.jit_directory()).glob("*.c")), "jit=True compiled nothing"
        for k in ("F_e", "P1", "V_ff"):
            assert np.abs(np.asarray(a[k]) - np.asarray(c[k])).max() <= 1e-6 * np.ptp(a[k]) + 1e-9, (jit, k)
    assert S.compiled_core.cache_info().misses == 1 and S._compiled_feedforward.cache_info().misses == 1


def test_a_loadsim_spec_jit_must_be_a_boolean(tmp_path):
    from pneuforce.model.benchfile import synthesis_dir

    text = (synthesis_dir() / "loadsim_sine_4mm_5Hz.toml").read_text().replace("[loadsim]", "[loadsim]\njit = 'yes'")
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(JobSpecError, match="jit = 'yes': expected true or false"):
        load_loadsim_spec(f)
    assert load_loadsim_spec(synthesis_dir() / "loadsim_sweep_spring_damper.toml").compiled  # 8 s: compiled
    assert not load_loadsim_spec(synthesis_dir() / "loadsim_sine_4mm_5Hz.toml").compiled  # 2 s: interpreted


def test_the_rate_limited_follower_is_the_sample_by_sample_loop():
    """``capacity.rate_limited`` (by segments) against the rule written as its plain loop, on 300 random signals
    with jumps, with uniform and varying steps, of 1 to 400 samples, and on a friction-like square wave of 150,000
    samples: the same to 1e-9 (the segments add the steps as a cumulative sum, the loop one by one)."""
    import numpy as np

    from pneuforce.analysis.capacity import rate_limited

    def loop(g, step):
        p = np.empty_like(g)
        p[0] = g[0]
        for i in range(1, g.size):
            p[i] = p[i - 1] + min(max(g[i] - p[i - 1], -step[i - 1]), step[i - 1])
        return p

    rng = np.random.default_rng(0)
    for trial in range(300):
        n = int(rng.integers(1, 400))
        g = np.cumsum(rng.normal(size=n)) * rng.uniform(0.1, 5) + np.where(rng.random(n) < 0.05,
                                                                           20 * rng.normal(size=n), 0.0)
        step = rng.uniform(0.05, 2, n - 1) if trial % 2 else np.full(n - 1, rng.uniform(0.05, 2))
        assert np.max(np.abs(rate_limited(g, step) - loop(g, step))) < 1e-9
    t = np.arange(0.0, 3.0, 2e-5)
    g = 300.0 * np.tanh(np.sin(2 * np.pi * t) / 1e-3)
    assert np.max(np.abs(rate_limited(g, np.full(t.size - 1, 4.0)) - loop(g, np.full(t.size - 1, 4.0)))) < 1e-9


def test_the_reversal_surplus_follows_the_friction_at_the_slew_rate(bench):
    """The no-preview bound's follower (docs/controllers.md K5) on a sine's reversals, against what it must be at
    its limits: an unbounded slew leaves nothing (to 1e-9 N), a zero slew leaves the friction's whole change from the
    start (exactly), and the surplus RMS falls as the slew rises; the friction is the plant's own output (its range
    over the sine is twice the Stribeck peak, F_brk + f_v v_brk at v = v_brk, to 0.1 %)."""
    import numpy as np

    from pneuforce.analysis.capacity import reversal_surplus

    t = np.arange(0.0, 1.0, 2e-5)
    v = 0.126 * np.cos(2 * np.pi * t)
    assert np.max(np.abs(reversal_surplus(bench, t, v, 1e15))) < 1e-9
    e0 = reversal_surplus(bench, t, v, 0.0)
    f = e0 + 0.0  # with no slew the follower stays at the first value
    assert f.max() - f.min() == pytest.approx(2 * (bench.F_brk + bench.f_v * bench.v_brk), rel=1e-3)
    rms = [float(np.sqrt(np.mean(reversal_surplus(bench, t, v, s) ** 2))) for s in (2e4, 5e4, 1e5, 3e5)]
    assert all(a > b for a, b in zip(rms, rms[1:], strict=False))
    late = reversal_surplus(bench, t, v, 5e4, lag=2e-3)
    assert float(np.sqrt(np.mean(late ** 2))) > rms[1]


@pytest.mark.parametrize("name", ["loadsim_sine_20mm_1Hz", "loadsim_scurve_stiffness"])
def test_the_no_preview_bound_on_its_lattice_is_the_fine_one(name):
    """The bound on the load simulation's lattice (``BOUND_DT``, 0.1 ms) against a 10 us one: both RMS figures within
    0.1 % (measured 0.018 % / 0.021 % on the sine, 0.044 % / 0.020 % on the S-curve)."""
    from pneuforce.analysis.capacity import load_bounds
    from pneuforce.control.loadsim import BOUND_DT, _initial_force
    from pneuforce.model.benchfile import synthesis_dir

    spec = load_loadsim_spec(synthesis_dir() / f"{name}.toml")
    F0 = _initial_force(spec)
    got = {}
    for dt in (BOUND_DT, 1e-5):
        t = np.arange(0.0, spec.duration, dt)
        got[dt] = load_bounds(spec.bench, F0, t, spec.motion.evaluate(t)[1], spec.settle, 100.0)
    for key in ("no_preview_surplus_rms_N", "no_preview_with_valve_lag_surplus_rms_N"):
        assert got[BOUND_DT][key] == pytest.approx(got[1e-5][key], rel=1e-3)
