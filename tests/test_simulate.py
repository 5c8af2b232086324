"""Closed-loop simulation: IDAS against scipy's Radau, settling, pressure bounds, failures."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from pneuforce import (
    Chirp,
    RodConstantSpeed,
    RodSine,
    Sampled,
    Scenario,
    SimulationError,
    Sine,
    Step,
    plant_for,
    simulate,
    stall_force,
    trim,
)
from pneuforce.analysis.simulate import explicit_ode


def test_idas_matches_radau_on_the_same_rhs(bench):
    scen = Scenario(Sine(amplitude=1000.0, omega=10.0))
    t = np.linspace(0.0, 0.3, 301)
    res = simulate(bench, scen, 0.3, t=t, rtol=1e-9, atol=1e-9)
    plant = plant_for(bench)
    rhs, jac = explicit_ode(plant, scen)
    pf = np.concatenate([plant.param_vector(bench), scen.params()])
    x0 = trim(bench, 0.0).x / plant.x_scale
    sol = solve_ivp(lambda tt, x: np.asarray(rhs(tt, x, pf)).ravel(), (0, 0.3), x0, method="Radau",
                    t_eval=t, rtol=1e-10, atol=1e-10, jac=lambda tt, x: np.asarray(jac(tt, x, pf)))
    assert sol.success
    xs_idas = np.array([res[k] for k in plant.state_names]) / plant.x_scale[:, None]
    # two integrators at ~1e-9..1e-10 tolerances on order-one states: agreement to 1e-6 absolute
    assert_allclose(xs_idas, sol.y, rtol=0, atol=1e-6)
    # the load-cell force from Radau's pressures (rod still, equal areas: F_e = A (P1 - P2)) against IDAS's
    F_from_p = bench.A_1 * sol.y[2] * 1e5 - bench.A_2 * sol.y[3] * 1e5
    assert_allclose(res["F_e"], F_from_p, rtol=0, atol=0.05)  # 0.05 N of 1000 N


def test_closed_loop_step_settles_without_offset(any_bench):
    b = any_bench
    F = 0.07 * stall_force(b)  # the paper's 1000 N is 7 % of its stall force
    res = simulate(b, Scenario(Step(final=F, t_step=0.01)), 4.0, dt=1e-3)
    # integral action: the error decays like exp(-t K_i/K_p); after 4 s it is below 0.05 % of the step
    assert abs(res["F_e"][-1] - F) < 5e-4 * F
    late = res.t > 3.5
    assert np.ptp(res["F_e"][late]) < 5e-4 * F
    for P in (res["P1"], res["P2"]):
        assert np.all(P >= b.P_d) and np.all(P <= b.P_s)


@pytest.mark.parametrize(
    "scen",
    [
        Scenario(Step(final=5000.0, t_step=0.01)),
        Scenario(Sine(amplitude=1000.0, omega=100.0)),
        Scenario(Chirp(amplitude=1000.0, omega0=1.0, omega1=300.0, duration=1.0)),
        Scenario(Sampled(t=(0.0, 0.2, 0.4, 1.0), values=(0.0, 2000.0, -1000.0, 0.0))),
        Scenario(Step(final=1000.0, t_step=0.05), RodConstantSpeed(speed=0.05, t_start=0.3)),
        Scenario(Sine(amplitude=500.0, omega=30.0), RodSine(amplitude=0.01, omega=10.0)),
        Scenario(Step(final=13000.0, t_step=0.01)),  # near the stall force: the valve saturates
    ],
    ids=["step5k", "sine100", "chirp", "sampled", "rod-speed", "rod-sine", "near-stall"],
)
def test_pressures_stay_between_exhaust_and_supply(bench, scen):
    res = simulate(bench, scen, 1.0, dt=1e-3)
    assert res.complete
    for P in (res["P1"], res["P2"]):
        assert np.all(P >= bench.P_d - 1e-6) and np.all(P <= bench.P_s + 1e-6)
    assert np.all(np.abs(res["V_ref"]) <= bench.V_max + 1e-9)
    assert np.all(np.abs(res["C"]) <= bench.C_max * (1 + 1e-12))


def test_compliant_load_cell_converges_to_the_rigid_model(bench):
    """A stiffer load cell brings the compliant plant (piston position a state, F_e = k_lc (x_p - x_rod))
    to the rigid one (F_e algebraic, Eq. 6): two formulations of the rod, compared."""
    t = np.linspace(0.0, 0.5, 1001)
    scen = Scenario(Step(final=1000.0, t_step=0.01))
    rigid = simulate(bench, scen, 0.5, t=t)
    gaps = []
    for k_lc in (5e7, 5e8):
        comp = simulate(bench.replace(k_lc=k_lc), scen, 0.5, t=t)
        assert "x_p" in comp.signals
        gaps.append(np.max(np.abs(comp["F_e"] - rigid["F_e"])))
        # once the transient of the mass on the load cell has died out, the same force
        assert abs(comp["F_e"][-1] - rigid["F_e"][-1]) < 1.0
    # measured: 154 N and 25 N of 1000 N at the step's transient; the gap must shrink with stiffness
    assert gaps[1] < 0.3 * gaps[0]


def test_failure_reports_time_state_and_partial(bench):
    with pytest.raises(SimulationError) as ei:
        simulate(bench, Scenario(Step(final=3000.0, t_step=0.05, t_rise=1e-4)), 0.2, dt=0.005, max_num_steps=20)
    e = ei.value
    assert e.t_fail == pytest.approx(0.05)  # the quiet part before the step integrates; the step does not
    assert not e.partial.complete and e.partial.t[-1] == pytest.approx(0.05)
    assert set(e.state) >= {"P1", "P2", "Cv"} and "IDA_TOO_MUCH_WORK" in str(e)
    assert "t = 0.05 s" in str(e)


def test_result_frame_and_plot(bench):
    res = simulate(bench, Scenario(Step(final=1000.0, t_step=0.01)), 0.2)
    df = res.to_frame()
    assert {"F_e", "P1", "P2", "G1", "G2", "C", "V_ref", "V_fb"} <= set(df.columns)
    assert df.index.name == "t_s" and len(df) == res.t.size
    fig = res.plot()
    assert len(fig.axes) == 3 and all(ax.lines for ax in fig.axes)
    s = res.summary()
    assert {"final_force_N", "min_pressure_Pa", "max_pressure_Pa", "sim_time_s", "wall_time_s"} <= set(s)


def test_open_loop_voltage_step(bench):
    res = simulate(bench, Scenario(Step(final=0.5, t_step=0.01)), 0.3, loop="open")
    # V_ref > 0 pressurises chamber 1 and vents chamber 2: the force rises
    assert res["F_e"][-1] > res["F_e"][0] + 500.0  # about 3.5 kN/s at 0.5 V
    assert res["P1"][-1] > res["P1"][0] and res["P2"][-1] < res["P2"][0]


def test_bad_grid_and_x0(bench):
    with pytest.raises(ValueError, match="duration"):
        simulate(bench, Scenario(), -1.0)
    with pytest.raises(ValueError, match="x0 has 3 entries"):
        simulate(bench, Scenario(), 0.1, x0=np.zeros(3))


def test_the_compiled_plant_serves_every_scenario_and_gives_the_interpreted_result(bench):
    """simulate(jit="plant") compiles the plant once (pneuforce.analysis.simulate.
    compiled_core, the inputs an argument of the compiled code) and reuses it for scenarios of other structures,
    a recorded (sampled) command among them. The two evaluate the same expressions in another order, so IDAS's
    step choices part by rounding and the trajectories differ by the integration error: at rtol 1e-9 each is
    within about 1e-7 of its range of the exact one, and the bound is 1e-6 of the range (measured: 3e-9 to 1e-8)."""
    from pneuforce.analysis import simulate as S

    if not S.jit_available():
        pytest.skip("no C compiler: the plant cannot be compiled here")
    S.compiled_core.cache_clear()
    tt = np.linspace(0.0, 0.3, 31)
    scens = [Scenario(Step(final=2000.0, t_step=0.05)),
             Scenario(Sampled(tuple(tt), tuple(1500.0 + 500.0 * np.sin(20.0 * tt))), RodSine(0.005, 6.0))]
    for scen in scens:
        a = simulate(bench, scen, 0.3, dt=1e-3, rtol=1e-9, atol=1e-9)
        c = simulate(bench, scen, 0.3, dt=1e-3, rtol=1e-9, atol=1e-9, jit="plant")
        for k in ("F_e", "P1", "P2"):
            assert np.abs(np.asarray(a[k]) - np.asarray(c[k])).max() <= 1e-6 * np.ptp(a[k]) + 1e-9, k
    info = S.compiled_core.cache_info()
    assert info.misses == 1 and info.hits >= 1, info
    with pytest.raises(ValueError, match="jit = 'fast': False, True"):
        simulate(bench, scens[0], 0.1, jit="fast")


def test_a_long_grid_integrates_on_its_own_buffers_with_the_same_result(monkeypatch):
    """Above ``LONG_GRID`` points the integration runs on an integrator and buffers of its own, freed with the run
    (the memory of a long recording, docs/signals.md S3), instead of the cached integrator and its kept buffers; a
    0.3 s run is then one piece, built from the same DAE with the same options: the same numbers to the last bit."""
    import pneuforce.analysis.simulate as S
    from pneuforce.model.benchfile import load_bench
    from pneuforce.model.signals import RodSine, Scenario, Step

    b = load_bench("bertolino2025")
    sc = Scenario(Step(final=1000.0, t_step=0.01), RodSine(amplitude=0.005, omega=6.0))
    kept = S.simulate(b, sc, 0.3)
    monkeypatch.setattr(S, "LONG_GRID", 0)
    own = S.simulate(b, sc, 0.3)
    for k in ("F_e", "P1", "P2", "Cv", "q"):
        assert np.array_equal(kept[k], own[k]), k


def _sampled_scenario(T: float = 0.3):
    """A 1500 N step with a 5 mm / 3 Hz rod sine given as its samples at 1 kHz (spline): a sampled input whose
    samples are knots of the integration grid."""
    from pneuforce.model.profiles import RodSampled

    ts = np.arange(int(round(T / 1e-3)) + 1) * 1e-3
    w = 2 * np.pi * 3.0
    return Scenario(Step(final=1500.0, t_step=0.05),
                    RodSampled(ts, 0.005 * np.sin(w * ts), 0.005 * w * np.cos(w * ts), -0.005 * w**2 * np.sin(w * ts),
                               "spline"))


@pytest.mark.parametrize("dt", [1e-3, 1e-2 / 3])
def test_a_grid_above_the_long_limit_is_integrated_in_pieces_to_the_tolerance(bench, monkeypatch, dt):
    """docs/signals.md S3: above ``LONG_GRID`` points the grid is integrated in pieces of at most ``PIECE_POINTS``
    points that meet at output points, IDAS restarted at each from where the piece before ended. The limits are
    made small here (50 and 23 points) so that a 0.3 s run takes 14-18 pieces. Against the run in one piece at
    rtol = atol = 1e-9: measured 3.3e-9 (dt 1 ms) and 4.0e-9 of the force's range, 2.1e-8 and 5.3e-8 of the
    pressures' at the worst output point (the restarts' own error, at the integration's tolerance); the bound is
    1e-7 of the range. ``dt = 1/300 s`` puts output points between the samples, so pieces end on output points
    that are not knots."""
    import pneuforce.analysis.simulate as S

    sc = _sampled_scenario()
    t = np.linspace(0.0, 0.3, int(round(0.3 / dt)) + 1)
    whole = simulate(bench, sc, 0.3, t=t, rtol=1e-9, atol=1e-9)
    monkeypatch.setattr(S, "LONG_GRID", 50)
    monkeypatch.setattr(S, "PIECE_POINTS", 23)
    tg, out = S.integration_grid(t, sc.knots())
    pieces = S.grid_pieces(tg.size, out)
    assert pieces[0][0] == 0 and pieces[-1][1] == tg.size - 1 and len(pieces) >= 14
    assert all(b - a + 1 <= 23 for a, b in pieces)
    assert all(p[1] == q[0] for p, q in zip(pieces, pieces[1:], strict=False))
    assert {b for _, b in pieces} <= set(out.tolist())  # every piece ends on an output point
    cut = simulate(bench, sc, 0.3, t=t, rtol=1e-9, atol=1e-9)
    assert np.array_equal(cut.t, whole.t)
    for k in ("F_e", "P1", "P2"):
        assert np.abs(cut[k] - whole[k]).max() <= 1e-7 * np.ptp(whole[k]), k


def test_a_piece_runs_to_the_next_output_point_when_none_falls_within_its_limit(monkeypatch):
    """Outputs every 10 grid points and a limit of 4 points: each piece is one output interval of 11 points; a
    grid of at most ``LONG_GRID`` points is one piece."""
    import pneuforce.analysis.simulate as S

    out = np.arange(0, 101, 10)
    assert S.grid_pieces(101, out) == [(0, 100)]
    monkeypatch.setattr(S, "LONG_GRID", 10)
    assert S.grid_pieces(101, out, limit=4) == [(a, a + 10) for a in range(0, 100, 10)]
    assert S.grid_pieces(101, out, limit=25) == [(0, 20), (20, 40), (40, 60), (60, 80), (80, 100)]


def test_a_failure_in_a_later_piece_reports_its_time_and_the_partial_from_the_start(bench, monkeypatch):
    """The failing step of test_failure_reports_time_state_and_partial, integrated in pieces of 4 points: the
    failure is located inside its piece (the same time, 0.05 s, as in one piece) and the partial result starts at
    t = 0 with the pieces before it (the same signals as the one-piece partial to the integration's tolerance)."""
    import pneuforce.analysis.simulate as S

    sc = Scenario(Step(final=3000.0, t_step=0.05, t_rise=1e-4))
    with pytest.raises(SimulationError) as whole:
        simulate(bench, sc, 0.2, dt=0.005, max_num_steps=20)
    monkeypatch.setattr(S, "LONG_GRID", 10)
    monkeypatch.setattr(S, "PIECE_POINTS", 4)
    with pytest.raises(SimulationError) as cut:
        simulate(bench, sc, 0.2, dt=0.005, max_num_steps=20)
    e, w = cut.value, whole.value
    assert e.t_fail == pytest.approx(0.05) and w.t_fail == pytest.approx(0.05)
    assert not e.partial.complete and np.array_equal(e.partial.t, w.partial.t)
    for k in ("F_e", "P1", "P2"):
        assert np.abs(e.partial[k] - w.partial[k]).max() <= 1e-6 * max(np.ptp(w.partial[k]), 1.0), k
    assert "IDA_TOO_MUCH_WORK" in str(e) and "t = 0.05 s" in str(e)
