"""The sine-stream estimator on scipy's ``solve_ivp`` instead of IDAS: the peer of ``bench_freqresp``.

The same normalised-time right-hand side as the toolkit's estimator
(:func:`pneuforce.analysis.sinestream.sine_stream_dae`), with the algebraic force eliminated exactly
(it is affine) and the exact Jacobian, integrated chunk by chunk with the same settling logic, so the
benchmark compares integrators and nothing else. It lives here, not in the package: nothing but the
benchmark uses it.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from pneuforce.analysis.simulate import eliminate_affine_z
from pneuforce.analysis.sinestream import SineStreamOptions, estimate_fundamentals, sine_stream_dae

_BUILT: dict = {}


def _functions(system):
    """The right-hand side, its Jacobian and the outputs, built once per system structure."""
    if system.key not in _BUILT:
        d = sine_stream_dae(system)
        xs, zs, tau, pf = d["xs"], d["zs"], d["tau"], d["p"]
        ode, zsol = eliminate_affine_z(d["ode"], d["alg"], zs)
        y_expr = ca.substitute(d["y"], zs, zsol) if zsol is not None else d["y"]
        _BUILT[system.key] = (ca.Function("rhs", [tau, xs, pf], [ode]),
                              ca.Function("rhs_jac", [tau, xs, pf], [ca.jacobian(ode, xs)]),
                              ca.Function("out", [tau, xs, pf], [y_expr, d["s"]]))
    return _BUILT[system.key]


def scipy_sine_stream_point(system, omega: float, amplitude: float, method: str = "BDF",
                            options: SineStreamOptions | None = None) -> complex:
    """The fundamental response at ``omega`` by sine-stream with ``solve_ivp``; returns ``H``."""
    o = options or SineStreamOptions()
    rhs, jac, out = _functions(system)
    n = o.samples * o.chunk_periods
    grid = np.linspace(0.0, 2 * math.pi * o.chunk_periods, n + 1)
    x0, _ = system.initial()
    xcur = x0 / system.x_scale
    pv = system.param_values()
    env_on, H_prev, settled, meas_y, meas_s, done = 0.0, None, False, [], [], 0
    while done < o.max_periods:
        p = np.concatenate([pv, [omega, amplitude, env_on, o.ramp_periods]])

        def f(t, x, p=p):
            return rhs(t, x, p).full().ravel()

        def J(t, x, p=p):
            return jac(t, x, p).full()

        sol = solve_ivp(f, (grid[0], grid[-1]), xcur, method=method, t_eval=grid, rtol=o.rtol, atol=o.atol, jac=J)
        if not sol.success:
            raise RuntimeError(sol.message)
        Y = np.array([out(grid[i], sol.y[:, i], p)[0].full().item() for i in range(grid.size)])[:-1]
        S = np.array([out(grid[i], sol.y[:, i], p)[1].full().item() for i in range(grid.size)])[:-1]
        xcur = sol.y[:, -1]
        first = o.ramp_periods if env_on == 0.0 else 0
        env_on = 1.0
        Hk = estimate_fundamentals(Y, o.samples, 1)[:, 1] / estimate_fundamentals(S, o.samples, 1)[:, 1]
        for k in range(first, o.chunk_periods):
            if settled:
                meas_y.append(Y[k * o.samples:(k + 1) * o.samples])
                meas_s.append(S[k * o.samples:(k + 1) * o.samples])
            elif H_prev is not None and abs(Hk[k] - H_prev) <= o.settle_tol * abs(Hk[k]):
                settled = True
            H_prev = Hk[k]
        done += o.chunk_periods
        if len(meas_y) >= o.measure_periods:
            break
    ym, sm = np.concatenate(meas_y or [Y]), np.concatenate(meas_s or [S])
    return complex(estimate_fundamentals(ym, o.samples, 1).mean(axis=0)[1]
                   / estimate_fundamentals(sm, o.samples, 1).mean(axis=0)[1])
