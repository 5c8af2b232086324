"""Benchmark: controller time per MPC step at N = 20 (issue 6).

The same problem (the exact Jacobian model at the paper's bench, 1 ms, horizon 20) solved
* by the fast path (QP extracted from cvxpy once, DAQP on the updated vectors),
* by the same extracted QP through OSQP (warm-started),
* by plain ``cvxpy.Problem.solve`` (DPP, warm start, OSQP),
* by do-mpc on the same linear model (IPOPT; input and rate bounds only), if do-mpc is installed.
The parameters follow a closed-loop-like sequence: a 1000 N sine reference, the state moving along.

Run: python benchmarks/bench_mpc.py
"""

from __future__ import annotations

import sys
import time

import numpy as np
from _common import machine

from pneuforce import load_bench
from pneuforce.control.mpc import LinearMPC, MPCSettings, discrete_model


def _times(fn, n):
    out = []
    for k in range(n):
        t0 = time.perf_counter()
        fn(k)
        out.append(time.perf_counter() - t0)
    return np.array(out)


def main() -> int:
    bench = load_bench("bertolino2025")
    s = MPCSettings(point_force=0.0)
    m = discrete_model(bench, s)
    mpc = LinearMPC(m, s)
    rng = np.random.default_rng(0)
    n = m.A.shape[0]
    X = rng.normal(0, 0.01, (2000, n))
    R = np.array([np.sin(2 * np.pi * (k + np.arange(s.N)) / 300) for k in range(2000)])  # kN

    def fast(k, backend="daqp"):
        return mpc.solve(X[k], np.zeros(2), R[k], 0.0, backend=backend)

    for k in range(50):
        fast(k)
    t_fast = _times(fast, 2000)
    t_osqp = _times(lambda k: fast(k, "osqp"), 500)
    t_cvx = _times(lambda k: mpc.solve_cvxpy(X[k], np.zeros(2), R[k], 0.0), 200)
    print(f"machine: {machine()}")
    print(f"{'controller step, N = 20':<46} {'median [us]':>12} {'p99 [us]':>10} {'vs fast':>9}")
    med = np.median(t_fast)
    for name, t in (("fast path: extracted QP + DAQP", t_fast), ("extracted QP + OSQP (warm)", t_osqp),
                    ("plain cvxpy Problem.solve (DPP, warm, OSQP)", t_cvx)):
        print(f"{name:<46} {np.median(t) * 1e6:>12.0f} {np.percentile(t, 99) * 1e6:>10.0f} "
              f"{np.median(t) / med:>8.1f}x")
    try:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
    except ImportError:
        print("do-mpc: not installed (pip install do-mpc), skipped")
        return 0
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", (n, 1))
    u = model.set_variable("_u", "u")
    r = model.set_variable("_tvp", "r")
    model.set_rhs("x", m.A @ x + m.B.reshape(-1, 1) * u)
    model.setup()
    dm = do_mpc.controller.MPC(model)
    dm.settings.n_horizon = s.N
    dm.settings.t_step = s.Ts
    dm.settings.store_full_solution = False
    dm.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"}
    F = (m.Cf.reshape(1, -1) @ x)[0]
    dm.set_objective(lterm=s.q_force * (F - r) ** 2, mterm=s.q_force * (F - r) ** 2)
    dm.set_rterm(u=s.r_du)
    dm.bounds["lower", "_u", "u"] = -1.0 - m.u0 / m.V_max
    dm.bounds["upper", "_u", "u"] = 1.0 - m.u0 / m.V_max
    tvp = dm.get_tvp_template()
    state = {"k": 0}

    def tvp_fun(t_now):
        for j in range(s.N + 1):
            tvp["_tvp", j, "r"] = R[state["k"]][min(j, s.N - 1)]
        return tvp

    dm.set_tvp_fun(tvp_fun)
    dm.setup()
    dm.x0 = X[0]
    dm.set_initial_guess()

    def dostep(k):
        state["k"] = k
        return dm.make_step(X[k].reshape(-1, 1))

    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        for k in range(5):
            dostep(k)
        t_do = _times(dostep, 100)
    print(f"{'do-mpc on the same linear model (IPOPT)':<46} {np.median(t_do) * 1e6:>12.0f} "
          f"{np.percentile(t_do, 99) * 1e6:>10.0f} {np.median(t_do) / med:>8.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
