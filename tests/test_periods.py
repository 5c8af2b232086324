"""The sample period's integrator (docs/signals.md S5): Radau IIA collocation against IDAS at tight tolerances,
against CasADi's own collocation integrator, its IDAS fallback, and a closed loop on it against one on IDAS."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

import pneuforce as pf
from pneuforce.analysis import periods
from pneuforce.analysis.periods import PeriodIntegrator, period_dae, period_steps, radau_period
from pneuforce.analysis.simulate import stretch_integrator
from pneuforce.control.mpc import MPCSettings
from pneuforce.control.mpc_runner import MPCScenario, sampled_loop
from pneuforce.control.sampled_loop import closed_loop
from pneuforce.fastcall import buffered
from pneuforce.model.signals import RodSine, Sine

TS = 1e-3


@pytest.fixture(scope="module")
def loop():
    b = pf.load_bench("bertolino2025")
    # a moving rod (friction, the chambers' volumes) and a setpoint: every input of the period moves
    sc = MPCScenario("periods", b, MPCSettings(Ts=TS, N=10), Sine(800.0, 20.0, offset=1500.0),
                     RodSine(0.01, 2.0 * np.pi * 2.0), 0.3)
    return sc, sampled_loop(sc)


def _command(k):
    """A valve command held over each period with jumps: a slow sine and a square wave on it."""
    return 0.3 * np.sin(20 * k * TS) + 0.05 * np.sign(np.sin(150 * k * TS + 0.1))


class _Idas:
    """The same periods on IDAS (the stretched-time integrator) at the given tolerances: the reference."""

    def __init__(self, plant, held, rtol, atol):
        self.f = buffered(stretch_integrator(plant, held, rtol, atol))

    def __call__(self, x0, z0, p, tk, h=TS, u=None):
        args = {"u": u} if u is not None and np.size(u) else {}
        r = self.f(x0=x0, z0=z0, p=np.concatenate([p, [tk, h]]), **args)
        return r["xf"].ravel(), r["zf"].ravel()


def _drive(integ, lp, n=300):
    plant, p, th0 = lp["plant"], lp["p"], lp["theta_rod"]
    xs, zs = lp["x0"] / plant.x_scale, lp["z0"] / plant.z_scale
    out = []
    for k in range(n):
        xs, zs = integ(xs, zs, np.concatenate([p, [_command(k)], th0]), k * TS)
        out.append(xs * plant.x_scale)
    return np.array(out)


def test_a_period_is_three_steps_and_the_step_count_follows_the_period():
    assert period_steps(1e-3) == 3
    assert period_steps(2e-4) == 1
    assert period_steps(1e-2) == 30
    assert period_steps(periods.RADAU_STEP * 2) == 2  # exactly two steps' length: not a third for rounding


def test_radau_periods_against_idas_at_tight_tolerances(loop):
    """Against IDAS at rtol 1e-11 (a second integrator, adaptive, of another family), over 300 periods of a moving
    rod (its friction reversing) with a jumping command: the force and the pressures within 1e-8 of their ranges,
    every state within 1e-6 (measured: 4e-10 to 2e-9 for F_m, P1, P2, 2.4e-8 for the load cell's rate, the spool's
    9e-9); IDAS at the same rtol 1e-7, the loop's integrator before, was within 2.5e-5 (its restart every period)."""
    sc, lp = loop
    plant = lp["plant"]
    ref = _drive(_Idas(plant, lp["held"], 1e-11, 1e-12), lp)
    got = _drive(PeriodIntegrator(plant, lp["held"], TS), lp)
    rng = np.ptp(ref, axis=0) + np.abs(ref).max(axis=0) * 1e-12
    err = np.max(np.abs(got - ref), axis=0) / rng
    i = [plant.state_names.index(k) for k in ("F_m", "P1", "P2")]
    assert np.all(err[i] < 1e-8), dict(zip(plant.state_names, err, strict=True))
    assert np.all(err < 1e-6), dict(zip(plant.state_names, err, strict=True))


def test_radau_period_is_casadis_collocation(loop):
    """The collocation equations written here against CasADi's own collocation integrator (Radau, three points,
    the same steps): one period from the same state agrees to 1e-10 of the state's scale (the Newton tolerances)."""
    sc, lp = loop
    plant = lp["plant"]
    local = period_dae(plant, lp["held"])
    mine = radau_period(local, 3)
    theirs = ca.integrator("c", "collocation", {k: v for k, v in local.items() if k != "u" or v.numel()}, 0.0, TS,
                           {"number_of_finite_elements": 3, "interpolation_order": 3, "collocation_scheme": "radau",
                            "rootfinder": "fast_newton"})
    xs, zs = lp["x0"] / plant.x_scale, lp["z0"] / plant.z_scale
    for k, V in enumerate((0.4, -0.2, 0.05)):  # three periods in a row, each from where the last ended
        pv = np.concatenate([lp["p"], [V], lp["theta_rod"], [k * TS]])
        a = [m.full().ravel() for m in mine(xs, zs, np.concatenate([pv, [TS]]), np.zeros(0))]
        b = theirs(x0=xs, z0=zs, p=pv)["xf"].full().ravel()
        assert a[2][0] < periods.ACCEPT_TOL
        np.testing.assert_allclose(a[0], b, rtol=0, atol=1e-10)
        xs, zs = a[0], a[1]


@pytest.fixture
def weak_newton(monkeypatch):
    """The fault injected: Newton stopped after one iteration (interpreted, rebuilt for the test)."""
    monkeypatch.setattr(periods, "NEWTON_MAX_ITER", 1)
    periods._compiled_period.cache_clear()
    yield
    periods._compiled_period.cache_clear()


def test_a_period_newton_does_not_converge_on_is_halved(loop, weak_newton, monkeypatch):
    """One Newton iteration leaves a large residual over a whole period; its halves, and theirs, are integrated
    until each converges: the end state is the full Newton's to 1e-8 of the scale (the halves' own accuracy)."""
    sc, lp = loop
    plant = lp["plant"]
    weak = PeriodIntegrator(plant, lp["held"], TS, jit=False)
    pv = np.concatenate([lp["p"], [0.3], lp["theta_rod"]])
    xs, zs = lp["x0"] / plant.x_scale, lp["z0"] / plant.z_scale
    got = weak(xs, zs, pv, 0.0)
    assert weak.halvings > 0 and weak.fallbacks == 0
    periods._compiled_period.cache_clear()
    monkeypatch.setattr(periods, "NEWTON_MAX_ITER", 30)
    full = PeriodIntegrator(plant, lp["held"], TS, jit=False)(xs, zs, pv, 0.0)
    np.testing.assert_allclose(got[0], full[0], rtol=0, atol=1e-8)


def test_a_period_that_does_not_converge_when_halved_is_integrated_by_idas(loop, weak_newton, monkeypatch):
    """No halving allowed: the period is integrated again by IDAS (counted), and the result is IDAS's."""
    sc, lp = loop
    plant = lp["plant"]
    monkeypatch.setattr(periods, "MAX_HALVINGS", 0)
    weak = PeriodIntegrator(plant, lp["held"], TS, jit=False)
    pv = np.concatenate([lp["p"], [0.3], lp["theta_rod"]])
    xs, zs = lp["x0"] / plant.x_scale, lp["z0"] / plant.z_scale
    got = weak(xs, zs, pv, 0.0)
    assert weak.fallbacks == 1 and weak.halvings == 0
    ref = _Idas(plant, lp["held"], periods.RTOL, periods.ATOL)(xs, zs, pv, 0.0)
    np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-12)


def test_a_closed_loop_on_radau_is_the_loop_on_idas(loop):
    """The bench's PI in the sampled loop, 0.3 s with a moving rod: the measured force within 1e-6 of its range of
    the same loop on IDAS at rtol 1e-11 (measured 2e-9), the valve command within 1e-6 V."""
    from pneuforce.control.mpc_runner import _PIController

    sc, lp = loop
    ref_loop = dict(lp, integ=_Idas(lp["plant"], lp["held"], 1e-11, 1e-12))
    a = closed_loop(sc, _PIController(sc.bench, TS), lp, False, "pi")
    b = closed_loop(sc, _PIController(sc.bench, TS), ref_loop, False, "pi")
    F, Fr = a["F_m_N"].to_numpy(), b["F_m_N"].to_numpy()
    assert np.max(np.abs(F - Fr)) < 1e-6 * np.ptp(Fr)
    assert np.max(np.abs(a["V_ref_V"].to_numpy() - b["V_ref_V"].to_numpy())) < 1e-6


def test_a_split_period_is_two_shorter_radau_pieces(loop):
    """A period cut at an inner time (a sampled motion's knot) is two calls with their own lengths: the same end
    state as the whole period to the method's accuracy (1e-8 of the scale)."""
    sc, lp = loop
    plant = lp["plant"]
    integ = PeriodIntegrator(plant, lp["held"], TS)
    pv = np.concatenate([lp["p"], [0.2], lp["theta_rod"]])
    xs, zs = lp["x0"] / plant.x_scale, lp["z0"] / plant.z_scale
    whole = integ(xs, zs, pv, 0.0)
    x1, z1 = integ(xs, zs, pv, 0.0, 0.37e-3)
    parts = integ(x1, z1, pv, 0.37e-3, 0.63e-3)
    np.testing.assert_allclose(parts[0], whole[0], rtol=0, atol=1e-8)


def test_a_period_that_cannot_be_integrated_reports_when_and_where(loop):
    """The fault injected: a command that is not a number at the sixth sample. Radau's residual is not finite, IDAS
    fails on it too, and the loop reports the sample's time, the command and the state it started from."""
    from pneuforce.errors import SimulationError

    sc, lp = loop

    class Broken:
        def step(self, k, y, F):
            return (float("nan") if k == 5 else 0.1), {"controller_time_s": 0.0, "solver_status": "", "deadline_miss":
                                                       False, "fallback": "", "d_valve": 0.0, "d_force_N": 0.0}

    with pytest.raises(SimulationError, match="failed at t = 0.005 s with V_ref = nan") as e:
        closed_loop(sc, Broken(), lp, False, "broken")
    assert e.value.t_fail == pytest.approx(5 * TS)
    assert set(e.value.state) == set(lp["plant"].state_names) and all(np.isfinite(list(e.value.state.values())))


def test_an_mpc_run_reports_how_its_periods_went():
    """The run's summary says how the plant was integrated: a 1 ms period in four Radau steps (the bench's 0.1 ms
    loop delay's lead-in in one, the 0.9 ms after it in three; docs/controllers.md K10), the periods halved (fewer
    under the PI on the first 50 ms of the shipped sine than under the MPC, whose commands jump more), none left
    to IDAS."""
    from pneuforce.control.mpc_runner import load_mpc_spec, run_mpc
    from pneuforce.model.benchfile import synthesis_dir

    sc = dataclasses.replace(load_mpc_spec(synthesis_dir() / "mpc_sine.toml"), duration=0.05)
    pi = run_mpc(sc, controllers=("pi",), check_deadline=False).summary()["plant_periods"]
    both = run_mpc(sc, controllers=("pi", "mpc"), check_deadline=False).summary()["plant_periods"]
    assert pi["method"] == "Radau IIA" and pi["steps_per_period"] == 4 and pi["on_idas"] == both["on_idas"] == 0
    assert pi["halved"] < both["halved"]
