"""Linear MPC: LQ equivalence, the fast path against plain cvxpy, constraints, offset-free tracking, fallback."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pneuforce.control.mpc import LinearMPC, MPCSettings, discrete_model, lq_first_move
from pneuforce.control.mpc_runner import MPCScenario, load_mpc_spec, run_mpc
from pneuforce.model.signals import Constant, RodStill, Sampled, Step

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def mpc_setup(request):
    from pneuforce import load_bench

    bench = load_bench("bertolino2025")
    s = MPCSettings(point_force=0.0)
    m = discrete_model(bench, s)
    return bench, s, m, LinearMPC(m, s)


def test_unconstrained_mpc_equals_lq(mpc_setup):
    _, s, m, mpc = mpc_setup
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(0, 0.01, m.A.shape[0])
        d = rng.normal(0, 0.01, 2)
        r = np.full(s.N, rng.uniform(-0.05, 0.05))  # small: no limit is reached
        u, status = mpc.solve(x, d, r, 0.0)
        assert status == "optimal"
        assert np.max(np.abs(u)) < 0.9 * s.du_max  # really unconstrained
        # the LQ solution by batch least squares in numpy: only the solver's tolerance differs
        assert_allclose(u, lq_first_move(m, s, x, d, r, 0.0), rtol=0, atol=1e-6)


def test_fast_path_equals_cvxpy(mpc_setup):
    _, s, m, mpc = mpc_setup
    rng = np.random.default_rng(2)
    for scale in (0.01, 1.0, 10.0):  # from unconstrained to the input and rate limits active
        x = rng.normal(0, 0.01, m.A.shape[0])
        d = rng.normal(0, 0.01, 2)
        r = rng.uniform(-scale, scale) * np.ones(s.N)
        u_prev = rng.uniform(-0.1, 0.1)
        u_ref, st_ref = mpc.solve_cvxpy(x, d, r, u_prev)
        u_fast, st_fast = mpc.solve(x, d, r, u_prev)
        assert st_fast == "optimal" and st_ref == "optimal"
        # both solve the same QP: DAQP to 1e-6 primal tolerance, cvxpy's OSQP to 1e-6 (scaled input)
        assert_allclose(u_fast, u_ref, rtol=0, atol=2e-5)
    # the OSQP backend on the extracted QP agrees too (ADMM needs many iterations on this conditioning)
    slow = LinearMPC(m, replace(s, osqp_max_iter=100000))
    u_osqp, st = slow.solve(x, d, r, u_prev, backend="osqp")
    assert st == "optimal"
    assert_allclose(u_osqp, u_ref, rtol=0, atol=1e-3)


def _scenario(bench, setpoint, duration, **kw):
    return MPCScenario("t", bench, MPCSettings(**kw.pop("settings", {})), setpoint, RodStill(), duration, **kw)


def test_constraints_hold_in_closed_loop(mpc_setup):
    bench, *_ = mpc_setup
    sp = Sampled(t=(0.0, 0.02, 0.022, 0.3), values=(0.0, 0.0, 12000.0, 12000.0))
    run = run_mpc(_scenario(bench, sp, 0.3), controllers=("mpc",), check_deadline=False)
    lg = run.log
    V = lg["V_ref_V"].to_numpy()
    assert np.all(np.abs(V) <= bench.V_max + 1e-9)
    assert np.abs(V).max() == pytest.approx(bench.V_max)  # the limit is reached: it matters here
    # rate limit between samples (all steps were optimal, no fallback)
    assert (lg["solver_status"] == "optimal").all()
    assert np.max(np.abs(np.diff(V))) <= MPCSettings().du_max * bench.V_max * (1 + 1e-4) + 1e-6
    # soft pressure limits: within [P_d, P_s] up to a small violation
    P = np.concatenate([lg["P1_Pa"], lg["P2_Pa"]])
    assert P.min() >= bench.P_d - 2e3 and P.max() <= bench.P_s + 2e3


def test_offset_free_under_model_mismatch(mpc_setup):
    bench, *_ = mpc_setup
    # the MPC model comes from a bench with 30 % more valve conductance and 20 % larger dead volume
    wrong = bench.replace(C_max=1.3 * bench.C_max, C_0=1.3 * bench.C_0, x_m=1.2 * bench.x_m)
    sc = _scenario(bench, Step(final=2000.0, t_step=0.01), 0.6, settings={"point_force": 0.0})
    run = run_mpc(sc, model=discrete_model(wrong, sc.settings), controllers=("mpc",), check_deadline=False)
    late = run.log["t_s"] > 0.45
    err = run.log["F_set_N"][late] - run.log["F_e_N"][late]
    assert np.max(np.abs(err)) < 1.0  # N, of a 2000 N step: the disturbance estimate removes the offset


def test_fallback_on_injected_solver_failure(mpc_setup):
    bench, *_ = mpc_setup
    fails = tuple(range(100, 131))
    run = run_mpc(_scenario(bench, Constant(1000.0), 0.3, inject_failures=fails), controllers=("mpc",),
                  check_deadline=False)
    lg = run.log
    assert run.summary["solver_failures"] == len(fails)
    fb = lg["fallback"].to_numpy()
    N = MPCSettings().N
    assert all(fb[k] == "shifted_plan" for k in range(100, 100 + N - 1))
    assert all(fb[k] == "pi" for k in range(100 + N - 1, 131))
    assert fb[131] == "" and len(lg) == 300  # recovers, and the loop ran to the end
    assert {"x_Cv", "x_P1", "y_G1", "y_G2", "y_C", "u_v_rod"} <= set(lg.columns)  # every signal is logged
    assert abs(lg["F_e_N"].iloc[-1] - 1000.0) < 5.0


def test_a_deadline_miss_applies_the_shifted_plan(mpc_setup, monkeypatch):
    """A controller step longer than Ts is a deadline miss: counted, logged, and the loop applies the plan of
    the last step instead of the late one. The clock is injected (every reading 1 s after the last), so every
    step misses; the first has no plan yet and falls back to the PI."""
    import pneuforce.control.mpc_runner as runner

    bench, *_ = mpc_setup
    clock = iter(range(10**6))
    monkeypatch.setattr(runner.time, "perf_counter", lambda: float(next(clock)))
    run = run_mpc(_scenario(bench, Constant(1000.0), 0.02), controllers=("mpc",))
    lg = run.log
    assert lg["deadline_miss"].all() and run.summary["deadline_misses"] == len(lg)
    assert lg["fallback"].iloc[0] == "pi" and (lg["fallback"].iloc[1:] != "").all()


def test_shipped_scenarios_parse():
    for name in ("mpc_sine", "mpc_steps", "mpc_rod_speed"):
        sc = load_mpc_spec(ROOT / "synthesis" / f"{name}.toml")
        assert sc.duration > 0 and sc.settings.N == 20


@pytest.mark.slow
def test_shipped_sine_scenario_like_for_like():
    """Both comparisons on the 20 rad/s sine: each pair sees the reference equally far ahead."""
    sc = load_mpc_spec(ROOT / "synthesis" / "mpc_sine.toml")
    run = run_mpc(replace(sc, duration=0.5), check_deadline=False)
    s = run.summary
    assert s["solver_failures"] == 0 and set(run.logs) == {"mpc", "mpc_no_preview", "pi", "pi_ff"}
    c = s["comparisons"]
    assert c["no_preview"]["preview_samples"] == 0 and c["preview"]["preview_samples"] == sc.settings.N
    assert (c["preview"]["mpc"]["controller"], c["preview"]["pi"]["controller"]) == ("mpc", "pi_ff")
    # the feedforward of the same preview removes most of the PI's phase lag on the sine (measured 391 N ->
    # 7 N over 1 s); the MPC with preview tracks better still, and without preview both lag
    assert c["preview"]["pi"]["rms_error_N"] < 0.1 * c["no_preview"]["pi"]["rms_error_N"]
    assert c["preview"]["mpc"]["rms_error_N"] < c["preview"]["pi"]["rms_error_N"]
    assert c["no_preview"]["mpc"]["rms_error_N"] > 10 * c["preview"]["mpc"]["rms_error_N"]
    # the same measurement noise sequence and sampling: the logs share their grid and setpoint
    for lg in run.logs.values():
        assert_allclose(lg["F_set_N"], run.log["F_set_N"], rtol=0, atol=0)


def test_the_kalman_filter_is_built_on_a_bench_with_lines_and_refuses_an_undetectable_model(bench):
    """A bench with 1 m lines in 10 segments (48 augmented states) was refused as "not observable (rank 47 <
    48)": the observability matrix's powers lose rank numerically. The PBH test at the modes on the unit circle
    accepts it (the DARE then exists: the filter is built, its gain finite); a model whose force output is cut
    (C = 0: the disturbances cannot be seen) is refused, naming the bench and the mode."""
    from types import SimpleNamespace

    from pneuforce.control.mpc import KalmanEstimator

    s = MPCSettings()
    lined = bench.replace(L_line=1.0, n_seg=10)
    kf = KalmanEstimator(discrete_model(lined, s), s)
    assert np.all(np.isfinite(kf.L)) and kf.Aa.shape[0] > 40
    m = discrete_model(bench, s)
    blind = SimpleNamespace(A=m.A, B=m.B, Bv=m.Bv, Cy=np.zeros_like(m.Cy), bench=bench)
    with pytest.raises(ValueError, match=r"Kalman filter cannot be built for bench 'bertolino2025': the mode "
                                         r"z = 1 .*PBH"):
        KalmanEstimator(blind, s)


def test_the_step_times_are_counted_whether_or_not_the_deadline_is_enforced(bench):
    """With the deadline not enforced (the report's run) no miss is counted or acted on, the steps over Ts are
    counted as timing only; the figures then do not depend on the machine's load, and the summary says which."""
    sc = load_mpc_spec(Path(__file__).parents[1] / "synthesis" / "mpc_sine.toml")
    run = run_mpc(replace(sc, duration=0.02), controllers=("mpc", "pi"), check_deadline=False, progress=False)
    s = run.summary()
    ct = run.logs["mpc"]["controller_time_s"].to_numpy()
    assert s["deadline_checked"] is False and s["deadline_misses"] == 0
    assert s["steps_over_Ts"] == int((ct > sc.settings.Ts).sum())
    assert s["fallbacks"] == {}  # no miss acted on, no injected failure in this spec


def test_a_fresh_copy_solves_as_a_new_build(mpc_setup):
    """``LinearMPC.fresh``: the problem and extracted QP shared, the warm start its own: a sequence of steps on the
    copy gives what a newly built controller gives, bit for bit, whatever the original solved before."""
    _, s, m, mpc = mpc_setup
    rng = np.random.default_rng(5)
    for _ in range(3):  # the original's active set moved by problems of its own
        mpc.solve(rng.normal(0, 0.01, m.A.shape[0]), rng.normal(0, 0.01, 2), np.full(s.N, 5.0), 0.0)
    assert np.any(mpc._sense)  # limits active: the original has a working set to warm-start from
    copy, new = mpc.fresh(), LinearMPC(m, s)
    assert copy._H is mpc._H and not np.any(copy._sense)
    for scale in (0.01, 1.0, 10.0):
        x, d = rng.normal(0, 0.01, m.A.shape[0]), rng.normal(0, 0.01, 2)
        r, u_prev = rng.uniform(-scale, scale) * np.ones(s.N), rng.uniform(-0.1, 0.1)
        (ua, sa), (ub, sb) = copy.solve(x, d, r, u_prev), new.solve(x, d, r, u_prev)
        assert sa == sb == "optimal"
        np.testing.assert_array_equal(ua, ub)
