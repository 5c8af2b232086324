"""The plant over one sample period of a sampled-data loop: Radau IIA collocation in fixed steps, compiled.

A digital controller holds its command over each period, so the loop integrates the plant period by period, each
from the state the last one ended in (:mod:`pneuforce.control.sampled_loop`). IDAS restarts at every call: order
one, a tiny first step, a consistent-initialisation solve, so a 1 ms period of the bench cost about 28 steps, and
every evaluation of its residual passes CasADi's timers (two ``clock()`` system calls each; a third of the time
was system time). Here a period is ``steps`` steps of the three-stage Radau IIA method (order 5, L-stable and
stiffly accurate: the spool's and the load cell's fast modes are damped, not resolved), each step's collocation
equations solved by Newton's method, each step's local error estimated as RADAU5 does, the whole period one
Function compiled to C (docs/signals.md S5).

The collocation coefficients are CasADi's (``collocation_points``, ``collocation_coeff``); the equations are written
here rather than taken from CasADi's ``collocation`` integrator because that one has no error estimate and its
Newton solver, compiled, returns its last iterate without a word when it has not converged. This Function returns
the period's largest Newton residual and largest error estimate beside the state, and :class:`PeriodIntegrator`
integrates a period whose estimate is above the tolerances, or whose residual is not small, again in halves, then
with IDAS: a result is never a silent non-convergence. The tests hold the method against IDAS at tight tolerances
and against CasADi's collocation integrator (tests/test_periods.py); the cost against both is in BENCHMARKS.md
"Sampled signals".
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..fastcall import buffered
from ..jit import jit_available, jit_options
from ..model.plant import Plant
from ..threads import built_once

__all__ = ["PeriodIntegrator", "period_integrator", "period_dae", "radau_period", "period_steps", "RADAU_STEP",
           "NEWTON_TOL", "RADAU5_DD", "RADAU5_GAMMA", "radau5_tolerances"]

#: the longest Radau step [s]: a 1 ms period in three steps (a sampled loop of the bench, a rod sine and a jumping
#: command: the force and the pressures within 2e-9 of their ranges of IDAS at rtol 1e-11, every state within
#: 2.4e-8; IDAS at the loop's rtol 1e-7 was within 2.4e-5; tests/test_periods.py)
RADAU_STEP = 3.4e-4
#: the Newton iterations of one step stop at this largest residual (scaled states, order one) ...
NEWTON_TOL = 1e-11
#: ... or after this many iterations; a period whose largest residual is above :data:`ACCEPT_TOL` is integrated
#: again in halves
NEWTON_MAX_ITER = 30
ACCEPT_TOL = 1e-8
#: the local error tolerances of a step (on the scaled states, order one; the sampled loop's IDAS had the same): a
#: period whose estimate is above them is integrated again in two halves, down to :data:`MAX_HALVINGS` times, then
#: by IDAS with the same tolerances
RTOL, ATOL = 1e-7, 1e-8
MAX_HALVINGS = 5


def period_steps(h: float) -> int:
    """The number of Radau steps for a period of ``h`` seconds."""
    return max(1, math.ceil(h / RADAU_STEP - 1e-9))


#: Radau IIA's embedded error estimate (Hairer and Wanner's RADAU5): the stage weights and the real eigenvalue of
#: the inverse of the method's matrix (the one home of both: :mod:`pneuforce.analysis.radau_run` uses them too)
_SQ6 = math.sqrt(6.0)
RADAU5_DD = ((-13.0 - 7.0 * _SQ6) / 3.0, (-13.0 + 7.0 * _SQ6) / 3.0, -1.0 / 3.0)
RADAU5_GAMMA = 30.0 / (6.0 + 81.0 ** (1.0 / 3.0) - 9.0 ** (1.0 / 3.0))


def radau5_tolerances(rtol: float, atol: float) -> tuple[float, float]:
    """The tolerances RADAU5 weighs its estimate with: the estimate is of the embedded third-order solution, the
    step's of the fifth, so ``rtol -> 0.1 rtol^(2/3)`` and ``atol`` in the same ratio."""
    rt = 0.1 * rtol ** (2.0 / 3.0)
    return rt, rt * atol / rtol


def radau_period(dae: dict, steps: int, *, rtol: float = RTOL, atol: float = ATOL, max_iter: int = NEWTON_MAX_ITER,
                 opts: dict | None = None) -> ca.Function:
    """``(x0, z0, p, u) -> (xf, zf, residual, error)``: ``steps`` Radau IIA steps over ``[0, h]``, ``h`` the last
    entry of ``p`` and ``dae`` the period's DAE in the local time ``t`` (``x``, ``z``, ``p`` without ``h``, ``u``,
    ``ode``, ``alg``, as the integrators of :mod:`pneuforce.analysis.simulate` take it). ``residual``: the largest
    collocation residual left by Newton's method; ``error``: the largest of the steps' local error estimates
    (RADAU5's, in the weighted RMS norm of ``rtol`` and ``atol`` on the scaled states, as SUNDIALS measures: at
    most 1 is within the tolerance); ``opts``: the Function's options (the compiler's)."""
    x, z, t = dae["x"], dae["z"], dae["t"]
    u = dae.get("u", ca.SX(0, 1))
    nx, nz = x.numel(), z.numel()
    p = ca.vertcat(dae["p"], ca.SX.sym("h"))
    f = ca.Function("f", [x, z, t, dae["p"], u], [dae["ode"], dae["alg"]])
    tau = ca.collocation_points(3, "radau")
    C, _, _ = ca.collocation_coeff(tau)
    C = np.asarray(C)
    # one step's unknowns: the states and algebraic variables at the three collocation points
    X, Z = ca.SX.sym("X", nx, 3), ca.SX.sym("Z", nz, 3)
    xa, za, ta, ha = ca.SX.sym("xa", nx), ca.SX.sym("za", nz), ca.SX.sym("ta"), ca.SX.sym("ha")
    pts = ca.horzcat(xa, X)
    res = []
    for j in range(3):
        ode, alg = f(X[:, j], Z[:, j], ta + tau[j] * ha, dae["p"], u)
        res += [ha * ode - ca.mtimes(pts, ca.DM(C[:, j])), alg]
    V = ca.vertcat(ca.vec(X), ca.vec(Z))
    prm = ca.vertcat(xa, ta, ha, dae["p"], u)
    G = ca.Function("G", [V, prm], [ca.vertcat(*res)])
    # the local error estimate: (U1/h M - J)^-1 (f(y0) + M sum_j DD_j (X_j - x0)/h), M = diag(I, 0)
    ode0, alg0 = f(xa, za, ta, dae["p"], u)
    y0 = ca.vertcat(xa, za)
    J = ca.jacobian(ca.vertcat(ode0, alg0), y0)
    M = ca.diag(ca.vertcat(ca.DM.ones(nx), ca.DM.zeros(nz)))
    lead = sum(RADAU5_DD[j] * (X[:, j] - xa) for j in range(3)) / ha
    E1 = RADAU5_GAMMA / ha * M - J
    err = ca.solve(E1, ca.vertcat(ode0 + lead, alg0))
    # RADAU5's second estimate, the one it trusts on stiff components: f at the first estimate's point
    ode1, alg1 = f(xa + err[:nx], za + err[nx:], ta, dae["p"], u)
    err = ca.solve(E1, ca.vertcat(ode1 + lead, alg1))[:nx]
    # the estimate is of the embedded third-order solution, the step's is of the fifth: RADAU5 compares it with
    # tolerances transformed so (rtol -> 0.1 rtol^(2/3), atol in the same ratio), and so does this
    rt, at = radau5_tolerances(rtol, atol)
    w = at + rt * ca.fmax(ca.fabs(xa), ca.fabs(X[:, 2]))
    E = ca.Function("E", [V, za, prm], [ca.sqrt(ca.sumsqr(err / w) / nx)])
    # not converged is the residual's to tell, the same interpreted as compiled (where the solver cannot raise)
    newton = ca.rootfinder("radau_newton", "fast_newton", G, {"abstol": NEWTON_TOL, "abstolStep": 0.0,
                                                               "max_iter": int(max_iter), "error_on_fail": False})
    # the period as an MX graph of calls (the step's Newton solver is a Function)
    x0, z0, pm = ca.MX.sym("x0", nx), ca.MX.sym("z0", nz), ca.MX.sym("p", p.numel())
    um = ca.MX.sym("u", u.numel())
    pp, hm = pm[:-1], pm[-1]
    xk, zk, worst, est = x0, z0, ca.MX(0.0), ca.MX(0.0)
    hs = hm / steps
    for k in range(steps):
        guess = ca.vertcat(ca.repmat(xk, 3, 1), ca.repmat(zk, 3, 1))  # the step's start at every point
        pk = ca.vertcat(xk, k * hs, hs, pp, um)
        Vk = newton(guess, pk)
        worst = ca.fmax(worst, ca.norm_inf(G(Vk, pk)))
        est = ca.fmax(est, E(Vk, zk, pk))
        xk = Vk[2 * nx:3 * nx]  # stiffly accurate: the step ends at its last collocation point
        zk = Vk[3 * nx + 2 * nz:] if nz else zk
    return ca.Function("radau_period", [x0, z0, pm, um], [xk, zk, worst, est], ["x0", "z0", "p", "u"],
                       ["xf", "zf", "residual", "error"], opts or {})


def period_dae(plant: Plant, scenario) -> dict:
    """The plant's scaled DAE under ``scenario``'s signals (:func:`~pneuforce.analysis.simulate.dae_functions`) in the
    period's local time ``tau = t - t_k``: ``x, z, t`` (``tau``), ``p = [p, theta, t_k]``, ``u``, ``ode``, ``alg``, as
    :func:`radau_period` and CasADi's integrators take it."""
    from .dae import dae_functions

    dae, _ = dae_functions(plant, scenario)
    tk, tau = ca.SX.sym("t_k"), ca.SX.sym("tau")
    return {"x": dae["x"], "z": dae["z"], "t": tau, "p": ca.vertcat(dae["p"], tk), "u": dae["u"],
            "ode": ca.substitute(dae["ode"], dae["t"], tk + tau), "alg": ca.substitute(dae["alg"], dae["t"], tk + tau)}


@built_once(maxsize=32)
def _compiled_period(plant: Plant, s, steps: int, jit: bool) -> ca.Function:
    return radau_period(period_dae(plant, s.scenario), steps, rtol=RTOL, atol=ATOL, max_iter=NEWTON_MAX_ITER,
                        opts=jit_options() if jit and jit_available() else None)


class PeriodIntegrator:
    """The plant over a period ``[t_k, t_k + h]`` with the command held: ``(xf, zf)`` from ``(x0, z0)`` (scaled), the
    parameters ``[p, theta]``, ``t_k``, ``h`` and the sampled signals' piece ``u``. Radau IIA (:func:`radau_period`);
    a period whose error estimate is above the tolerances, or whose Newton iterations did not converge, is integrated
    again in two halves (counted in :attr:`halvings`), down to :data:`MAX_HALVINGS` times, and then by IDAS (counted in
    :attr:`fallbacks`); a failure of IDAS raises its ``RuntimeError``. Each thread calls on buffers of its own."""

    def __init__(self, plant: Plant, scenario, h: float, jit: bool = True):
        from .dae import ByStructure

        self.plant, self.scenario, self.h = plant, scenario, float(h)
        self.steps = period_steps(self.h)
        self._s = ByStructure(scenario)
        self._fun = _compiled_period(plant, self._s, self.steps, bool(jit))
        self._idas = None
        self.fallbacks = self.halvings = 0

    def __call__(self, x0, z0, p, tk: float, h: float | None = None, u=None):
        h = self.h if h is None else float(h)
        return self._advance(x0, z0, p, float(tk), h, np.zeros(0) if u is None else u, 0)

    def _advance(self, x0, z0, p, tk, h, u, depth):
        r = buffered(self._fun)(x0=x0, z0=z0, p=np.concatenate([p, [tk, h]]), u=u, copy=False)  # this thread's
        res, err = float(r["residual"][0, 0]), float(r["error"][0, 0])
        if res <= ACCEPT_TOL and err <= 1.0 and np.all(np.isfinite(r["xf"])):
            return r["xf"].ravel().copy(), (r["zf"].ravel().copy() if "zf" in r else np.zeros(0))
        if depth < MAX_HALVINGS and np.isfinite(res):  # the period again in two halves
            self.halvings += 1
            x1, z1 = self._advance(x0, z0, p, tk, 0.5 * h, u, depth + 1)
            return self._advance(x1, z1, p, tk + 0.5 * h, 0.5 * h, u, depth + 1)
        self.fallbacks += 1
        return self._fallback(x0, z0, p, tk, h, u)

    def _fallback(self, x0, z0, p, tk, h, u):
        from .dae import stretch_integrator

        if self._idas is None:
            self._idas = stretch_integrator(self.plant, self.scenario, RTOL, ATOL)
        args = {"u": u} if u.size else {}
        r = buffered(self._idas)(x0=x0, z0=z0, p=np.concatenate([p, [tk, h]]), **args)
        return r["xf"].ravel(), r["zf"].ravel()


def period_integrator(plant: Plant, scenario, h: float, *, jit: bool = True) -> PeriodIntegrator:
    """The :class:`PeriodIntegrator` of ``plant`` under ``scenario``'s signals (the command a held parameter) for
    periods of ``h`` seconds."""
    return PeriodIntegrator(plant, scenario, h, jit)
