"""The run by Radau IIA over a whole integration grid (pneuforce.analysis.radau_run, docs/signals.md S6).

Held to things it does not share code with: the published Radau IIA matrix and stability function (closed forms),
IDAS at tight tolerances on the same plant and scenario, and the plant's fully converged Radau period of
pneuforce.analysis.periods (its own Newton solver and its own error estimate).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import pneuforce as pf
from pneuforce.analysis import radau_run as RR
from pneuforce.analysis import simulate as S
from pneuforce.analysis.periods import period_dae, radau_period
from pneuforce.control.loadsim import _compensator, _initial_force, load_loadsim_spec, run_loadsim
from pneuforce.errors import InputError, JobSpecError, SimulationError
from pneuforce.model.profiles import RodSampled
from pneuforce.model.signals import Constant, RodSine, Sampled, Scenario, Step

ROOT = Path(__file__).resolve().parents[1]


def test_the_tableau_is_radau_iia():
    """The matrix against its closed form (Hairer and Wanner, Table 5.6), the eigen-split against its definition."""
    tb = RR.radau_tableau()
    s6 = math.sqrt(6.0)
    A = np.array([[(88 - 7 * s6) / 360, (296 - 169 * s6) / 1800, (-2 + 3 * s6) / 225],
                  [(296 + 169 * s6) / 1800, (88 + 7 * s6) / 360, (-2 - 3 * s6) / 225],
                  [(16 - s6) / 36, (16 + s6) / 36, 1 / 9]])
    assert np.allclose(tb["A"], A, atol=1e-14, rtol=0)
    assert np.allclose(tb["c"], [(4 - s6) / 10, (4 + s6) / 10, 1.0], atol=1e-15)
    blk = tb["Tinv"] @ tb["Ainv"] @ tb["T"]
    want = np.array([[tb["gamma"], 0, 0], [0, tb["alpha"], tb["beta"]], [0, -tb["beta"], tb["alpha"]]])
    assert np.allclose(blk, want, atol=1e-12)
    assert abs(tb["gamma"] - 30.0 / (6.0 + 81.0 ** (1 / 3) - 9.0 ** (1 / 3))) < 1e-12  # RADAU5's u1


@pytest.mark.parametrize("lam", [-1.0, -1e3, -1e6, complex(-50.0, 400.0)])
def test_a_step_of_a_linear_ode_is_the_stability_function(lam):
    """``x' = lam x`` (a complex ``lam`` as the real 2 x 2 system): one step is ``R(h lam) x0``, Radau IIA's
    stability function ``(1 + 2z/5 + z^2/20) / (1 - 3z/5 + 3z^2/20 - z^3/60)``; the simplified Newton iterations are
    exact on a linear ODE (its Jacobian is the matrix), so the step agrees to rounding (1e-12)."""
    x = ca.SX.sym("x", 2)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", 1)
    L = np.array([[np.real(lam), -np.imag(lam)], [np.imag(lam), np.real(lam)]])
    step = RR.radau_step(ca.mtimes(ca.DM(L), x), x, t, [p], 1e-6, 1e-7)
    h = 1e-3
    z = h * lam
    R = (1 + 2 * z / 5 + z * z / 20) / (1 - 3 * z / 5 + 3 * z * z / 20 - z ** 3 / 60)
    x1 = np.asarray(step([1.0, 0.0], 0.0, h, 0.0)[0]).ravel()
    assert abs(complex(x1[0], x1[1]) - R) < 1e-12


def _bench_step(comp_name=None):
    spec = load_loadsim_spec(ROOT / "synthesis" / "loadsim_measured.toml")
    scen = Scenario(spec.force, spec.motion)
    comp = _compensator(comp_name, spec, _initial_force(spec)) if comp_name else None
    return spec, scen, comp


def test_a_step_on_the_plant_is_the_converged_radau_period():
    """One Radau step of the bench's plant on the measured trajectory, from states along a run, against the plant's
    Radau period of pneuforce.analysis.periods (the same method on the DAE, its Newton iterations run to a residual
    of 1e-11 with fresh Jacobians): the simplified iterations stop at RADAU5's bound, a few thousandths of the
    transformed tolerance (1e-5), so the two agree to 1e-7 of each state's scale; the error estimates agree in
    whether the step passes."""
    spec, scen, _ = _bench_step()
    b = spec.bench
    plant = pf.plant_for(b)
    dae, _ = S.dae_functions(plant, scen)
    ode, _ = S.eliminate_affine_z(dae["ode"], dae["alg"], dae["z"])
    step = RR.radau_step(ode, dae["x"], dae["t"], [dae["p"], dae["u"]], 1e-6, 1e-7)
    ref = radau_period(period_dae(plant, scen), 1, rtol=1e-6, atol=1e-7)
    t = np.linspace(0.0, 0.05, 251)
    run = pf.simulate(b, scen, 0.05, t=t, rtol=1e-9, atol=1e-9)
    p = np.concatenate([plant.param_vector(b), scen.params()])
    tg = t
    U = scen.integrator_u(tg)
    worst = 0.0
    agree = 0
    for k in range(20, 250, 23):
        xs = np.array([run[n][k] for n in plant.state_names]) / plant.x_scale
        zs = np.array([run["F_e"][k]]) / plant.z_scale
        h = tg[k + 1] - tg[k]
        x1, err, newt = (np.asarray(v).ravel() for v in step(xs, tg[k], h, p, U[:, k + 1]))
        r = ref(x0=xs, z0=zs, p=np.concatenate([p, [tg[k], h]]), u=U[:, k + 1])
        assert float(newt[0]) <= RR.newton_tolerance(1e-6)
        worst = max(worst, float(np.max(np.abs(x1 - np.asarray(r["xf"]).ravel()))))
        agree += (float(err[0]) <= 1.0) == (float(r["error"]) <= 1.0)
    assert worst < 1e-7
    assert agree >= 9  # of 10: an estimate within rounding of 1 may land either side


@pytest.mark.parametrize("comp_name", [None, "pi+ff_flow"])
def test_a_run_on_the_measured_trajectory_is_idas_at_tight_tolerances(comp_name):
    """The shipped measured trajectory, 0.3 s of it, the PI alone and with the flow feedforward on a measured speed
    (1 ms late, 2 mm/s of noise: the late copy of the motion, docs/signals.md S4), against IDAS at rtol = atol =
    1e-10. Both integrators run at rtol 1e-6, atol 1e-7, so each state's error is held to IDAS's own error at those
    tolerances: within three times it (measured: 0.1-2.6x; the fast Pade state of the delay is where Radau's is the
    larger), or 1e-6 of the state's range; the force within 1e-6 of its range (IDAS's: 3e-6), and the surplus
    force's RMS within 1e-5 of the reference's."""
    spec, scen, comp = _bench_step(comp_name)
    b = spec.bench
    t = np.linspace(0.0, 0.3, 1501)
    ref = pf.simulate(b, scen, 0.3, t=t, rtol=1e-10, atol=1e-10, compensator=comp, jit=True)
    got = pf.simulate(b, scen, 0.3, t=t, compensator=comp, jit=True, integrator="radau")
    ida = pf.simulate(b, scen, 0.3, t=t, compensator=comp, jit=True)
    plant = pf.plant_for(b)
    for n in plant.state_names:
        scale = np.ptp(ref[n])
        assert np.max(np.abs(got[n] - ref[n])) <= max(3.0 * np.max(np.abs(ida[n] - ref[n])), 1e-6 * scale), n
    assert np.max(np.abs(got["F_e"] - ref["F_e"])) <= 1e-6 * np.ptp(ref["F_e"])
    late = t >= 0.1
    rms = [np.sqrt(np.mean((r["F_e"] - r["F_set"])[late] ** 2)) for r in (got, ref)]
    assert abs(rms[0] - rms[1]) <= 1e-5 * rms[1]
    st = got.meta["integrator"]
    assert st["method"] == "radau" and sum(st["levels"]) + st["idas"] == t.size - 1


def test_a_held_valve_command_in_open_loop():
    """The open loop under a valve command held at 1 kHz (a jump every millisecond) and a rod sine, against IDAS at
    1e-10: the force and a pressure within 1e-6 of their ranges, where IDAS at the run's rtol 1e-6 is off by about
    1e-4 (its history through the jumps: measured 1.1e-4 and 1.6e-4)."""
    b = pf.load_bench("bertolino2025")
    ts = np.arange(0.0, 0.1001, 1e-3)
    scen = Scenario(Sampled(tuple(ts), tuple(0.3 * np.sin(40.0 * ts)), "zoh"), RodSine(0.002, 6.0))
    t = np.linspace(0.0, 0.1, 501)
    ref = pf.simulate(b, scen, 0.1, t=t, loop="open", rtol=1e-10, atol=1e-10)
    got = pf.simulate(b, scen, 0.1, t=t, loop="open", integrator="radau", jit=True)
    for n in ("F_e", "P1"):
        assert np.max(np.abs(got[n] - ref[n])) <= 1e-6 * np.ptp(ref[n]), n


def test_a_held_command_and_an_analytic_run():
    """A zero-order-hold setpoint (a jump at every sample) and an analytic step with the rod on a sine (no sampled
    signal: no piecewise input at all) against IDAS at 1e-10: the force within 1e-5 of its range."""
    b = pf.load_bench("bertolino2025")
    ts = np.arange(0.0, 0.2001, 1e-3)
    held = Sampled(tuple(ts), tuple(1000.0 + 500.0 * np.sin(2 * math.pi * 15 * ts)), "zoh")
    t = np.linspace(0.0, 0.2, 1001)
    for scen in (Scenario(held, RodSine(0.005, 2 * math.pi * 3)), Scenario(Step(final=2000.0, t_step=0.01),
                                                                            RodSine(0.01, 2 * math.pi * 2))):
        ref = pf.simulate(b, scen, 0.2, t=t, rtol=1e-10, atol=1e-10)
        got = pf.simulate(b, scen, 0.2, t=t, integrator="radau", jit=True)
        assert np.max(np.abs(got["F_e"] - ref["F_e"])) <= 1e-5 * np.ptp(ref["F_e"])
        assert np.max(np.abs(got["F_m"] - ref["F_m"])) <= 1e-5 * np.ptp(ref["F_m"])


def test_intervals_the_halvings_do_not_pass_go_to_idas(monkeypatch):
    """Every step refused (the Newton bound set to zero, so only increments at rounding pass): each interval is
    integrated by IDAS from where the one before ended, and the run is still the reference run."""
    monkeypatch.setattr(RR, "newton_tolerance", lambda rtol: -1.0)
    RR._chunk_function.cache_clear()
    try:
        b = pf.load_bench("bertolino2025")
        scen = Scenario(Step(final=1500.0, t_step=0.002), RodSine(0.01, 2 * math.pi * 2))
        t = np.linspace(0.0, 0.02, 41)
        got = pf.simulate(b, scen, 0.02, t=t, integrator="radau", jit=False)
        ref = pf.simulate(b, scen, 0.02, t=t, rtol=1e-10, atol=1e-10)
    finally:
        RR._chunk_function.cache_clear()
    assert got.meta["integrator"]["idas"] == 40
    assert np.max(np.abs(got["F_e"] - ref["F_e"])) <= 1e-4 * np.ptp(ref["F_e"])


def test_an_interval_nothing_integrates_reports_when_and_where(monkeypatch):
    """IDAS failing on the interval the halvings handed it (injected at the interval that begins at 10 ms): the
    error names that time and the state there, and the partial result ends there."""
    monkeypatch.setattr(RR, "newton_tolerance", lambda rtol: -1.0)
    RR._chunk_function.cache_clear()
    real = RR.RadauRun._by_idas

    def by_idas(self, xs, tk, h, pf_, w):
        if tk >= 0.01 - 1e-12:
            raise RuntimeError("IDA_CONV_FAIL (injected)")
        return real(self, xs, tk, h, pf_, w)

    monkeypatch.setattr(RR.RadauRun, "_by_idas", by_idas)
    try:
        b = pf.load_bench("bertolino2025")
        scen = Scenario(Constant(1500.0), RodSine(0.01, 2 * math.pi * 2))
        with pytest.raises(SimulationError, match=r"Radau IIA and IDAS failed between t = 0.01 s and t = 0.0105 s "
                                                  r"\(IDA_CONV_FAIL\)") as info:
            pf.simulate(b, scen, 0.02, t=np.linspace(0.0, 0.02, 41), integrator="radau", jit=False)
    finally:
        RR._chunk_function.cache_clear()
    err = info.value
    assert err.t_fail == pytest.approx(0.01)
    assert err.partial is not None and err.partial.t[-1] == pytest.approx(0.01) and err.partial.t.size == 21
    assert set(err.state) == set(pf.plant_for(b).state_names)


def test_an_unknown_integrator_is_refused():
    b = pf.load_bench("bertolino2025")
    with pytest.raises(InputError, match=r"integrator = 'rk4' is not one of 'idas', 'radau'"):
        pf.simulate(b, Scenario(Constant(1000.0)), 0.01, integrator="rk4")


def test_the_loadsim_spec_chooses_the_integrator(tmp_path):
    """``integrator`` in ``[loadsim]``: the shipped measured profile runs on Radau IIA, 0.3 s of it, and gives the
    surplus force of the same run on IDAS to 1e-5; an unknown name is refused with the allowed ones."""
    spec = load_loadsim_spec(ROOT / "synthesis" / "loadsim_measured.toml")
    assert spec.integrator == "radau"
    short = dataclasses.replace(spec, duration=0.3, settle=0.1, controllers=("pi",))
    a = run_loadsim(short).summary["controllers"][0]["surplus_rms_N"]
    b = run_loadsim(dataclasses.replace(short, integrator="idas")).summary["controllers"][0]["surplus_rms_N"]
    assert abs(a - b) <= 1e-5 * b
    src = (ROOT / "synthesis" / "loadsim_measured.toml").read_text().replace('integrator = "radau"',
                                                                              'integrator = "rk4"')
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "ema_trajectory.csv").write_text(
        (ROOT / "synthesis" / "data" / "ema_trajectory.csv").read_text())
    (tmp_path / "s.toml").write_text(src)
    with pytest.raises(JobSpecError, match=r"integrator.*rk4.*idas.*radau"):
        load_loadsim_spec(tmp_path / "s.toml")


def test_a_sampled_trajectory_of_zeros_stays_at_the_trim():
    """A rod held still by its samples (no motion, every piece the same): the run stays at the blocked-rod trim to
    the tolerance, every interval passing at its first try (nothing for a step to resolve): one step, or two for the
    100 intervals that begin at a sample (a new piece, docs/signals.md S6)."""
    b = pf.load_bench("bertolino2025")
    ts = np.arange(0.0, 0.1001, 1e-3)
    z = tuple(np.zeros_like(ts))
    scen = Scenario(Constant(1500.0), RodSampled(tuple(ts), z, z, z, "spline"))
    got = pf.simulate(b, scen, 0.1, t=np.linspace(0.0, 0.1, 501), integrator="radau", jit=True)
    assert np.max(np.abs(got["F_e"] - 1500.0)) < 1e-3
    st = got.meta["integrator"]
    assert st["levels"][:2] == [400, 100] and sum(st["levels"][2:]) == 0 and st["idas"] == 0


def test_an_interval_begins_with_steps_of_at_most_the_period_step():
    """The first try's steps are at most RADAU_STEP (0.34 ms) for the grid's median interval: a 1 ms grid begins
    with four steps, 0.5 ms with two, 0.2 ms with one; and a run on a 1 ms grid (the measured trajectory, every
    output a sample) is IDAS at rtol 1e-10 to three times IDAS's own error at the run's tolerances."""
    assert [RR.first_level(np.arange(0.0, 0.1, h)) for h in (1e-3, 5e-4, 2e-4, 1e-2)] == [2, 1, 0, 5]
    spec, scen, _ = _bench_step()
    b = spec.bench
    t = np.linspace(0.0, 0.3, 301)
    ref = pf.simulate(b, scen, 0.3, t=t, rtol=1e-10, atol=1e-10, jit=True)
    got = pf.simulate(b, scen, 0.3, t=t, jit=True, integrator="radau")
    ida = pf.simulate(b, scen, 0.3, t=t, jit=True)
    assert got.meta["integrator"]["first_steps"] == 4
    for n in ("F_e", "F_m", "P1", "P2", "Cv"):
        scale = np.ptp(ref[n])
        assert np.max(np.abs(got[n] - ref[n])) <= max(3.0 * np.max(np.abs(ida[n] - ref[n])), 1e-6 * scale), n


def test_the_time_parts_are_the_ode_with_its_parts_of_time_hoisted():
    """The flow feedforward's ODE with its parts of the parameters alone and of time and parameters replaced by
    symbols (the noise's 32 cosines among the second), evaluated with those parts (once, and at the step's four time
    points): the same step as on the ODE itself, to rounding (1e-12 of the states' scale)."""
    spec, scen, comp = _bench_step("pi+ff_flow")
    plant = pf.plant_for(spec.bench)
    sc = scen.with_late_rod(comp.delay)
    dae, _ = S.dae_functions(plant, sc, comp)
    ode, _ = S.eliminate_affine_z(dae["ode"], dae["alg"], dae["z"])
    x, t, p, u = dae["x"], dae["t"], dae["p"], dae["u"]
    ode_tau, tau, parts, kappa, constants = RR.time_parts(ode, t, p)
    assert ca.depends_on(parts(t, p, kappa), t) and not ca.depends_on(ode_tau, p[-1])  # the noise's phases hoisted
    plain = RR.radau_step(ode, x, t, [p, u], 1e-6, 1e-7, jacobian_input=True)
    split = RR.radau_step(ode_tau, x, t, [p, kappa, u], 1e-6, 1e-7, jacobian_input=True, tau=tau)
    jac = ca.Function("j", [x, t, p, u], [ca.jacobian(ode, x)])
    pv = np.concatenate([plant.param_vector(spec.bench), sc.params(), comp.params()])
    tg = np.linspace(0.0, 0.01, 51)
    U = sc.integrator_u(tg)
    c = RR.radau_tableau()["c"]
    run = pf.simulate(spec.bench, scen, 0.01, t=tg, compensator=comp)
    for k in (5, 20, 40):
        xs = np.array([run[n][k] for n in plant.state_names]) / plant.x_scale
        h = tg[k + 1] - tg[k]
        J = jac(xs, tg[k], pv, U[:, k + 1])
        kv = constants(pv)
        T = np.column_stack([np.asarray(parts(tg[k] + ci * h, pv, kv)).ravel() for ci in (0.0, *c)])
        a = np.asarray(plain(xs, tg[k], h, J, pv, U[:, k + 1])[0]).ravel()
        b = np.asarray(split(xs, tg[k], h, J, T, pv, kv, U[:, k + 1])[0]).ravel()
        assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(a)))
