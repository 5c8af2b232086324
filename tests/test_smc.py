"""Sliding-mode force control (docs/controllers.md K7-K9): the law against the plant it inverts, its linear part
against the nonlinear loop, the reaching time against the design's bound, the gain bound against a dense sample,
the margins against python-control, the like-for-like sine."""

import dataclasses
import math
import warnings

import casadi as ca
import control
import numpy as np
import pytest

from pneuforce.analysis.operating import trim
from pneuforce.control.mpc import MPCSettings
from pneuforce.control.mpc_runner import MPCScenario, load_mpc_spec, run_mpc
from pneuforce.control.smc import GAIN_NAMES, SlidingModeController, SMCDesign, smc_law
from pneuforce.control.smc_design import (
    ETA,
    design_smc,
    mismatch_box,
    rate_error_bound,
    smc_loop,
    smc_margins,
)
from pneuforce.errors import InputError
from pneuforce.model.benchfile import synthesis_dir
from pneuforce.model.params import piston_areas
from pneuforce.model.plant import plant_for
from pneuforce.model.signals import Constant, RodStill, Step


@pytest.fixture(scope="module")
def design(bench):
    return design_smc(bench, 1e-3, point_force=1000.0)


def _pressure_force_rate(plant, bench, x, z, u, p):
    """``A1 dP1/dt - A2 dP2/dt`` from the plant's right-hand side, the areas computed apart (numpy)."""
    ode = np.asarray(plant.f(x, z, u, p)[0]).ravel()
    A1, A2 = piston_areas(bench.D, bench.d_rod)
    return A1 * ode[plant.state_names.index("P1")] - A2 * ode[plant.state_names.index("P2")]


def test_the_equivalent_control_cancels_the_nominal_force_dynamics(bench, design):
    """With the spool at the conductance the law asks for, the plant's own right-hand side gives the pressure force
    the asked rate plus what the rod's motion takes (damping, the friction's rate): at 40 states on both sides of the
    port, a moving and a still rod, to 1e-6 of the rate plus 1 N/s. The law and the check evaluate the same chamber
    equations, one through the inverse, one forward, which alone agree to rounding; the tolerance is the check's
    own friction slope, taken apart by a central difference (1e-7 m/s) on the steep Coulomb and Stribeck law."""
    plant = plant_for(bench, loop="open")
    f, p = smc_law(plant), plant.param_vector(bench)
    names = plant.state_names
    rng = np.random.default_rng(3)
    g = design.gains()
    checked = 0
    for _ in range(40):
        x = trim(bench, float(rng.uniform(-8e3, 8e3)), loop="open", plant=plant).x.copy()
        x[names.index("P1")] *= rng.uniform(0.9, 1.1)
        x[names.index("P2")] *= rng.uniform(0.9, 1.1)
        rod = np.array([rng.uniform(-0.05, 0.05), rng.choice([0.0, rng.uniform(-0.1, 0.1)]), rng.uniform(-1, 1), 0.0,
                        0.0, 0.0])
        rod[4:] = rod[1:3]  # the friction term at the present motion (no preview)
        y = np.array([x[names.index("F_m")], x[names.index("P1")], x[names.index("P2")]])
        r = y[0] + rng.uniform(-200, 200)
        q = np.array([rng.uniform(-5, 5), 0.0, 0.0, r])
        V, _, _, rate, C = (np.asarray(o).ravel() for o in f(y, rod, r, q, g, x, p))
        if abs(C[0]) >= 0.999 * bench.C_max:
            continue  # at the valve's limit the asked rate is not reachable: nothing to cancel
        xs = x.copy()
        xs[names.index("Cv")], xs[names.index("Cv_dot")] = C[0], 0.0
        u = plant.input_vector(V_ref=float(V[0]), x_rod=rod[0], v_rod=rod[1], a_rod=rod[2])
        got = _pressure_force_rate(plant, bench, xs, y[:1], u, p)
        v = rod[1]
        i_fr = plant.output_names.index("F_fr")
        F_fr = [float(plant.f(x, y[:1], plant.input_vector(x_rod=rod[0], v_rod=v + h), p)[2][i_fr])
                for h in (1e-7, -1e-7)]
        dfr = (F_fr[0] - F_fr[1]) / 2e-7  # finite difference: the friction's slope, apart
        takes = bench.gamma * rod[2] + dfr * rod[2]
        assert got - takes == pytest.approx(rate[0], rel=1e-6, abs=1e-6 * abs(rate[0]) + 1.0)
        checked += 1
    assert checked >= 20


def test_inside_the_layer_the_loop_is_its_linear_part(bench, design):
    """A 5 N step about the trim at 1 kN (``|s|`` stays within a twentieth of the layer) in the sampled loop against
    the nonlinear plant, and the same sampled reference through the linear loop of :func:`smc_loop` with the law's
    reference-rate term: the load-cell force agrees to 5 % of the step at every sample and to 0.1 % at the end (seen:
    3.2 % and 0.07 %). The gap is the port switch: the law inverts the side its asked conductance is on, but the
    lightly damped spool (xi_n = 0.32) swings through the closed position after the ramp, where the other side's
    slope (7 % different at 1 kN) acts; the Jacobian holds the mean of the two.)"""
    sc = MPCScenario("small_step", bench, MPCSettings(Ts=1e-3, point_force=1000.0), Step(1005.0, 1000.0, 0.01, 0.005),
                     RodStill(), 0.25, controllers=("smc",))
    run = run_mpc(sc, smc_designs={"smc": design})
    lg = run.logs["smc"]
    assert np.abs(lg["s_N"]).max() < design.phi / 20
    L, G, K = smc_loop(design, bench, 1000.0)
    z = control.tf([1.0, 0.0], [1.0], design.Ts)
    fb = control.tf(K)
    rate_fb = design.lam + design.omega_s * (1 + design.lam * design.Ts / (z - 1))
    # the law's reference-rate term (r - r_prev)/Ts enters at the same gain per unit rate as the feedback
    per_rate = complex(fb(2.0) / rate_fb(2.0)).real
    ff = per_rate * (z - 1) / (z * design.Ts)
    T = control.series(control.parallel(control.ss(ff), K), control.feedback(G, K))
    r = lg["F_set_N"].to_numpy() - 1000.0
    _, y = control.forced_response(T, U=r / 1e3)
    F_lin = 1000.0 + 1e3 * np.asarray(y).ravel()
    gap = np.abs(lg["F_m_N"].to_numpy() - F_lin)
    assert np.max(gap) < 0.05 * 5.0 and gap[-1] < 1e-3 * 5.0


def test_the_margins_are_python_controls(bench, design):
    """The layer's loop margins (grid crossings interpolated, docs/controllers.md K8) against python-control's
    ``stability_margins`` on the same discrete loop with no delay: to 0.05 dB and 0.05 deg (the grid's accuracy)."""
    b0 = bench.replace(tau_d=1e-12)
    mg = smc_margins(design, b0, 1000.0)
    L, _, _ = smc_loop(design, b0, 1000.0)
    with warnings.catch_warnings():  # python-control's own note that it evaluates the loop on a grid here
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, _, _ = control.margin(L)
    assert mg["gain_margin_db"] == pytest.approx(20 * math.log10(gm), abs=0.05)
    assert mg["phase_margin_deg"] == pytest.approx(pm, abs=0.05)
    assert mg["stable"]


def test_the_design_meets_its_targets_and_the_layer_follows_from_the_bound(bench, design):
    """The loop gain is the largest that keeps 10 dB / 60 deg (a gain 5 % higher does not); ``k = (1 + ETA)
    Delta_max`` and ``phi = k / omega_s`` as docs/controllers.md K8 states them."""
    mg = design.derivation["margins"]
    assert mg["gain_margin_db"] >= 10.0 - 1e-6 and mg["phase_margin_deg"] >= 60.0
    up = dataclasses.replace(design, k=1.05 * design.k)
    m2 = smc_margins(up, bench, 1000.0)
    assert m2["gain_margin_db"] < 10.0 or m2["phase_margin_deg"] < 60.0
    dmax = design.derivation["bound"]["delta_max_N_s"]
    assert design.k == pytest.approx((1 + ETA) * dmax)
    assert design.phi == pytest.approx(design.k / design.omega_s)


def test_the_gain_bound_holds_on_a_dense_sample(bench):
    """``Delta_max`` from the corners, 100 random points and IPOPT against 1500 other random points of the box
    at the envelope's extreme rates, evaluated apart (the law's Function for the conductance, the plant's own
    right-hand side with the sample's values for the rate it gives): no sample exceeds the bound (the bound is a
    maximum over a superset of the corners, and the error is monotone in each of the box's values at fixed rate)."""
    box = mismatch_box(bench)
    rate = 40e3
    bound = rate_error_bound(bench, box, force=6e3, rate=rate, samples=100, seed=1)
    plant = plant_for(bench, loop="open")
    f, p_nom = smc_law(plant), plant.param_vector(bench)
    g = SMCDesign(1e-3, 1.0, 1.0, 1.0).gains()
    rng = np.random.default_rng(7)
    worst = 0.0
    names = sorted(box)
    for _ in range(1500):
        vals = {k: rng.uniform(*box[k]) for k in names}
        if vals["F_brk"] < vals["F_C"]:
            continue  # not a bench (the breakaway friction is at least the Coulomb one); the bound covers it anyway
        op = trim(bench, float(rng.choice([-6e3, 0.0, 6e3])), loop="open", plant=plant)
        y = np.array([op.x[plant.state_names.index(k)] for k in ("F_m", "P1", "P2")])
        want = float(rng.choice([-rate, rate]))
        # a gain state that asks exactly `want`: lam = 0 path, k sat(s/phi) with s = e = want / k ... set via r_prev
        q = np.array([0.0, 0.0, 0.0, y[0] - want * 1e-3])
        gg = g.copy()
        gg[GAIN_NAMES.index("lam")] = 0.0
        gg[GAIN_NAMES.index("k")] = 0.0
        V, _, _, asked, C = (np.asarray(o).ravel() for o in f(y, np.zeros(6), y[0], q, gg, op.x, p_nom))
        assert asked[0] == pytest.approx(want)
        if abs(C[0]) >= bench.C_max * (1 - 1e-12):
            continue  # beyond the nominal valve there: the bound leaves such points out (the valve's, not the model's)
        x = op.x.copy()
        x[plant.state_names.index("Cv")], x[plant.state_names.index("Cv_dot")] = C[0], 0.0
        p_true = plant.param_vector(bench.replace(**vals))
        got = _pressure_force_rate(plant, bench.replace(**vals), x, y[:1], plant.input_vector(V_ref=float(V[0])),
                                   p_true)
        worst = max(worst, abs(got - want))
    assert worst <= bound["delta_max_N_s"] * (1 + 1e-9)
    assert worst > 0.5 * bound["delta_max_N_s"]  # the sample is dense enough to come near it


def test_the_sliding_variable_reaches_the_layer_in_the_predicted_time(bench, design):
    """A plant off the model within the box (C_max -20 %, T -20 K, dead volume +50 %) held at 1 kN, the nominal law
    asked for 3.5 kN (``s0 = 2.5 kN``, outside the layer, no reference-rate spike): ``|s|`` enters the layer before
    ``(|s0| - phi)/eta`` (eta = ETA Delta_max, the design's bound, which assumes the spool where the law asks) plus
    the spool's own settling, ``4/(xi_n sigma_n)`` (the valve is the one part the law does not invert), and stays
    inside after (seen: 0.32 s against 1.13 s predicted; the bound takes the model error at its largest over the
    whole box and envelope, this plant's is smaller)."""
    from pneuforce.control.mpc_runner import run_controller, sampled_loop

    wrong = bench.replace(C_max=0.8 * bench.C_max, T=bench.T - 20.0, x_m=1.5 * bench.x_m)
    sc = MPCScenario("reach", wrong, MPCSettings(Ts=1e-3), Constant(1000.0), RodStill(), 1.5)
    x_fix = trim(bench, 1000.0, loop="open").x
    inner = SlidingModeController(design, bench, x_fix)

    class AskedMore:  # the law's own reference is 3.5 kN from its first sample on
        def step(self, k, y, F_ref):
            return inner.step(k, y, np.full(len(F_ref), 3500.0))

    assert sampled_loop(sc)["x0"] is not None
    lg = run_controller(sc, AskedMore())
    s, t = np.abs(lg["s_N"].to_numpy()), lg["t_s"].to_numpy()
    eta = ETA * design.derivation["bound"]["delta_max_N_s"]
    s0 = s[0]
    assert s0 == pytest.approx(2500.0, rel=0.01) and s0 > 2 * design.phi
    inside = np.nonzero(s <= design.phi)[0]
    predicted = (s0 - design.phi) / eta + 4.0 / (bench.xi_n * bench.sigma_n)
    assert t[inside[0]] <= predicted
    assert np.all(s[inside[0]:] <= design.phi)


@pytest.mark.slow
def test_smc_on_the_sine_meets_the_target_without_chattering(bench):
    """The 1000 N sine at 20 rad/s (the MPC's spec), no preview: RMS error under 40 N (issue target; the PI gives
    391 N, the MPC without preview 77.6 N), the command's power above 100 Hz under 1 % of its total."""
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    run = run_mpc(dataclasses.replace(sc, duration=0.6), controllers=("smc", "smc_st"))
    s = run.summary()
    for name in ("smc", "smc_st"):
        assert s["controllers"][name]["rms_error_N"] < 40.0
        assert s["sliding_mode"][name]["hf_power_fraction"] < 0.01
        assert s["sliding_mode"][name]["inside_layer_fraction"] == 1.0


def test_the_python_controller_carries_the_laws_state(bench, design):
    """The controller's state after 20 samples against its closed form, computed apart: inside the layer and away from
    the valve's limit the integral is ``Ts * sum(e)`` and the last reference is the last sample's; the commands are
    the law's at each sample's own state (exactly)."""
    plant = plant_for(bench, loop="open")
    op = trim(bench, 1000.0, loop="open", plant=plant)
    ctrl = SlidingModeController(design, bench, op.x)
    f = smc_law(plant)
    rng = np.random.default_rng(0)
    F_ref = 1000.0 + 20 * np.sin(np.arange(30) * 0.1)
    e_sum = 0.0
    for k in range(20):
        y = np.array([1000.0 + rng.normal(0, 5), op.x[2] + rng.normal(0, 1e2), op.x[3] + rng.normal(0, 1e2)])
        q = ctrl.q.copy() if ctrl.q is not None else design.initial_state(F_ref[0])
        V, info = ctrl.step(k, y, F_ref)
        assert V == float(f(y, np.zeros(6), F_ref[k], q, design.gains(), op.x, plant.param_vector(bench))[0])
        assert abs(info["extra"]["s_N"]) < design.phi and abs(V) < bench.V_max
        e_sum += F_ref[k] - y[0]
    assert ctrl.q[0] == pytest.approx(design.Ts * e_sum, rel=1e-12, abs=1e-12)
    assert ctrl.q[3] == F_ref[19] and ctrl.q[1] == 0.0


def test_the_shipped_chirp_spec_sweeps_to_30_hz_and_a_faster_one_is_refused(tmp_path):
    """``synthesis/mpc_chirp.toml`` reads as a 1000 N chirp from 1 to 30 Hz over 2 s (units through the spec's
    reader) with the sliding-mode law among its controllers; its first 50 ms run for those; a chirp above the
    Nyquist frequency is refused naming ``omega1``."""
    from pneuforce.errors import JobSpecError
    from pneuforce.model.signals import Chirp

    sc = load_mpc_spec(synthesis_dir() / "mpc_chirp.toml")
    assert isinstance(sc.setpoint, Chirp) and "smc" in sc.controllers
    assert (sc.setpoint.omega0, sc.setpoint.omega1) == pytest.approx((2 * math.pi, 60 * math.pi))
    assert sc.setpoint.amplitude == 1000.0 and sc.setpoint.duration == 2.0
    run = run_mpc(dataclasses.replace(sc, duration=0.05), controllers=("pi", "smc"))
    assert all(np.isfinite(lg["F_e_N"]).all() and len(lg) == 50 for lg in run.logs.values())
    bad = tmp_path / "fast.toml"
    bad.write_text((synthesis_dir() / "mpc_chirp.toml").read_text().replace('omega1 = "30 Hz"', 'omega1 = "600 Hz"'))
    with pytest.raises(JobSpecError, match=r"\[scenario.setpoint\] omega1 = 3769.91 rad/s: must lie in \(0, 3142\)"):
        load_mpc_spec(bad)


@pytest.mark.parametrize("field,value", [("k", -1.0), ("phi", 0.0), ("lam", float("nan")), ("alpha", -2.0)])
def test_a_bad_design_is_refused_by_name(field, value):
    kw = {"Ts": 1e-3, "lam": 10.0, "k": 1e4, "phi": 100.0, field: value}
    with pytest.raises(InputError, match=field):
        SMCDesign(**kw)


def test_an_unknown_variant_and_controller_are_refused(bench):
    with pytest.raises(InputError, match="variant"):
        SMCDesign(1e-3, 10.0, 1e4, 100.0, variant="smc_x")
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    with pytest.raises(InputError, match="smcc"):
        run_mpc(dataclasses.replace(sc, duration=0.01), controllers=("smcc",))


def test_the_law_is_symbolic_in_the_bench(bench):
    """One Function for every bench: its parameters are an input (the same law with another C_max asks a 25 %
    larger command for the same rate, the flow being linear in the conductance)."""
    plant = plant_for(bench, loop="open")
    f = smc_law(plant)
    assert f.name_in() == ["y", "rod", "r", "q", "g", "x_fix", "p"]
    op = trim(bench, 0.0, loop="open", plant=plant)
    y = np.array([op.x[4], op.x[2], op.x[3]])
    g = SMCDesign(1e-3, 0.0 + 1e-9, 1e3, 1e6).gains()
    args = (y, np.zeros(6), y[0] + 50.0, np.array([0.0, 0.0, 0.0, y[0] + 49.5]), g, op.x)  # 500 N/s asked
    V1 = float(f(*args, plant.param_vector(bench))[0])
    V2 = float(f(*args, plant.param_vector(bench.replace(C_max=0.8 * bench.C_max)))[0])
    assert V2 == pytest.approx(V1 / 0.8, rel=1e-9)
    assert isinstance(f, ca.Function)


@pytest.mark.slow
def test_over_the_mismatch_set_the_smc_stays_below_the_feedforwards_worst(bench):
    """The sine (0.4 s) on the nominal plant and the two C_max ends, the controllers' model kept nominal: the SMC's
    worst RMS is below the worst of the PI with feedforward (issue target), and the plant's change shows (the worst
    is at a C_max end; docs/controllers.md K8 gives the 40 N the layer's linear loop leaves at C_max -20 %)."""
    from pneuforce.control.mismatch import mismatch_cases, mismatch_study

    cases = mismatch_cases(bench)
    assert [c[0] for c in cases][:3] == ["nominal", "dead volume -50 %", "dead volume +50 %"]
    assert all(b.F_brk >= b.F_C for _, b in cases)
    sc = dataclasses.replace(load_mpc_spec(synthesis_dir() / "mpc_sine.toml"), duration=0.4)
    _, s = mismatch_study(sc, ("pi_ff", "smc"), cases=[c for c in cases if c[0] == "nominal" or "C_max" in c[0]])
    assert s["smc"]["worst_rms_N"] < s["pi_ff"]["worst_rms_N"]
    assert s["smc"]["worst_case"].startswith("C_max")


def test_the_cli_designs_and_runs_the_law(tmp_path, capsys):
    """``tune --controller smc --json`` prints the design and its margins; ``mpc --controllers`` runs it and an
    unknown name is one line naming the close match."""
    from pneuforce.app.cli import main

    assert main(["tune", "bertolino2025", "--controller", "smc", "--no-verify", "--json"]) == 0
    import json

    obj = json.loads(capsys.readouterr().out)
    assert obj["design"]["variant"] == "smc" and obj["design"]["derivation"]["margins"]["gain_margin_db"] >= 10 - 1e-6
    with pytest.raises(SystemExit) as exc:
        main(["mpc", str(synthesis_dir() / "mpc_sine.toml"), "--controllers", "pi,smcc"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "'smcc'" in err and "did you mean 'smc'" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_load_simulation_runs_the_laws_in_the_sampled_loop():
    """``loadsim`` with ``smc``: the law designed for the profile's largest speed runs at 1 ms with the actuator's
    motion, and beats the PI alone on the 20 mm / 1 Hz sine with friction (0.6 s, settled after 0.2 s)."""
    from pneuforce.control.loadsim import load_loadsim_spec, run_loadsim

    spec = load_loadsim_spec(synthesis_dir() / "loadsim_sine_20mm_1Hz.toml")
    res = run_loadsim(dataclasses.replace(spec, duration=0.6, settle=0.2, controllers=("pi", "smc")))
    rows = {r["name"]: r for r in res.summary()["controllers"]}
    assert rows["smc"]["attenuation_db"] > 6.0
