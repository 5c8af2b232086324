"""A whole run by Radau IIA: the intervals of the integration grid, many of them in one compiled call.

IDAS is a multistep method: it carries the solution's history from step to step, so a sampled input whose
polynomial changes at every sample (a spline's jerk, a line's slope, a held value) breaks that history at every
stop of the grid, and IDAS pays with error-test failures and small steps after each one (docs/signals.md S1). A
one-step method starts every interval afresh at no cost. This module integrates each interval of the grid (the
output times and the samples' stops, so each interval lies inside one piece of every sampled signal and the input
is a polynomial there) by the three-stage Radau IIA method, the method of :mod:`pneuforce.analysis.periods`, in
the form Hairer and Wanner's RADAU5 solves it:

* the plant's algebraic variable eliminated first (its residual is affine in it, :func:`eliminate_affine_z`, so
  the ODE is exact); a plant where it is not is refused (then IDAS);
* the ODE's parts of the parameters alone computed once a call and its parts of the time alone (a measured
  speed's noise) at each step's stages only (:func:`time_parts`);
* each step's collocation equations by simplified Newton iterations on the Jacobian at the interval's start, the
  stage system split by the eigenvalues of the method's matrix into one real and one complex system of the size of
  the state, each factorised once a step by a sparse LU written out on CasADi scalars, a fixed number of
  iterations, and RADAU5's convergence test on the last increments;
* each step's local error by RADAU5's embedded estimate, its second, stiff-proof evaluation, weighed as RADAU5
  weighs it (the tolerances transformed to ``0.1 rtol^(2/3)``);
* an interval as equal pieces of at most the sample period's step (:func:`first_level`), twice as many where the
  sampled input's piece changes; a piece whose step fails the error or convergence test taken as two halves, each
  the same way, down to :data:`LEVELS` halvings (:func:`_bisection`), all inside the compiled call; an interval
  that still fails is flagged, and the caller integrates it by IDAS and goes on from there.

A chunk of :data:`CHUNK` intervals is one call of a compiled ``mapaccum``: no Python between intervals. Accuracy and
cost: docs/signals.md S6, tests/test_radau_run.py, BENCHMARKS.md "Sampled signals".
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from ..errors import InputError
from ..fastcall import buffered, on_columns
from ..jit import jit_available, jit_options
from ..model.plant import Plant
from ..threads import built_once
from .dae import ByStructure, dae_functions, eliminate_affine_z, stretch_integrator
from .periods import RADAU5_DD, RADAU_STEP, radau5_tolerances
from .simfailure import raise_failed

__all__ = ["radau_tableau", "radau_step", "jacobian_function", "time_parts", "first_level", "newton_tolerance",
           "RadauRun", "radau_run", "RadauFailure", "integrate_on_grid", "run_radau", "LEVELS", "CHUNK",
           "NEWTON_ITERATIONS"]

#: simplified Newton iterations of a step (unrolled; the last two increments give RADAU5's convergence test)
NEWTON_ITERATIONS = 2
#: a last Newton increment at most this (in the weighted norm, where 1 is the step's transformed error tolerance)
#: has converged to rounding: the contraction test, meaningless there, is skipped
ROUNDING = 1e-6
#: the halvings a piece of an interval may take toward where its steps fail before the interval is handed to IDAS
LEVELS = 8
#: intervals per compiled call
CHUNK = 256


def radau_tableau() -> dict:
    """The three-stage Radau IIA method: nodes ``c``, matrix ``A`` (``Z_i = h sum_j A_ij f(Y_j)``), the real
    eigenvalue ``gamma`` and the complex pair ``alpha +- i beta`` of ``A^-1``, the real basis ``T`` with
    ``T^-1 A^-1 T = [[gamma, 0, 0], [0, alpha, beta], [0, -beta, alpha]]``, and RADAU5's error weights ``dd``. Computed
    from CasADi's collocation coefficients (the derivative matrix of the stages), not copied digits."""
    tau = np.asarray(ca.collocation_points(3, "radau"), float)
    C, _, _ = ca.collocation_coeff(list(tau))
    Ainv = np.asarray(C)[1:, :].T  # h f(Y_j) = sum_i C[i, j] Z_i
    w, V = np.linalg.eig(Ainv)
    ir = int(np.argmin(np.abs(w.imag)))
    ic = next(i for i in range(3) if i != ir and w[i].imag > 0)
    T = np.column_stack([V[:, ir].real, V[:, ic].real, V[:, ic].imag])
    dd = np.array(RADAU5_DD)
    return {"c": tau, "A": np.linalg.inv(Ainv), "Ainv": Ainv, "gamma": float(w[ir].real), "alpha": float(w[ic].real),
            "beta": float(w[ic].imag), "T": T, "Tinv": np.linalg.inv(T), "dd": dd}


def _wnorm(v, scale):
    return ca.sqrt(ca.sumsqr(v / scale) / v.numel())


# Sparse LU factorisations written out on SX scalars: the structural zeros of the plant's Jacobian (22 of 81 entries
# are not) stay zeros, so a factorisation and its solves cost a few hundred operations, where CasADi's symbolic
# ``solve`` of a 9 x 9 matrix costs about 2,400 and an explicit inverse's products more again. No pivoting: the
# matrices are ``c/h I - J`` (c = gamma, or alpha + i beta, both with positive real parts) for a stable Jacobian, so
# every pivot is away from zero; a factorisation gone wrong shows as iterations that do not contract, and the step
# is refused (the convergence test), never taken.

def _lu(A: list) -> list:
    """Doolittle's LU of a square matrix given as rows of SX scalars, in place of a copy (unit lower part)."""
    n = len(A)
    A = [row[:] for row in A]
    for k in range(n):
        inv = 1.0 / A[k][k]
        for i in range(k + 1, n):
            if A[i][k].is_zero():
                continue
            A[i][k] = A[i][k] * inv
            for j in range(k + 1, n):
                if not A[k][j].is_zero():
                    A[i][j] = A[i][j] - A[i][k] * A[k][j]
    return A


def _lu_solve(LU: list, b: list) -> list:
    n = len(LU)
    y = list(b)
    for i in range(n):
        for j in range(i):
            if not LU[i][j].is_zero():
                y[i] = y[i] - LU[i][j] * y[j]
    for i in reversed(range(n)):
        for j in range(i + 1, n):
            if not LU[i][j].is_zero():
                y[i] = y[i] - LU[i][j] * y[j]
        y[i] = y[i] / LU[i][i]
    return y


def _cmul(a, b):
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def _csub(a, b):
    return (a[0] - b[0], a[1] - b[1])


def _nz(a) -> bool:
    return not (a[0].is_zero() and a[1].is_zero())


def _clu(A: list) -> tuple:
    """:func:`_lu` in complex arithmetic, entries as ``(re, im)`` pairs; also the pivots' reciprocals."""
    n = len(A)
    A = [row[:] for row in A]
    inv = []
    for k in range(n):
        d = A[k][k][0] * A[k][k][0] + A[k][k][1] * A[k][k][1]
        inv.append((A[k][k][0] / d, -A[k][k][1] / d))
        for i in range(k + 1, n):
            if not _nz(A[i][k]):
                continue
            A[i][k] = _cmul(A[i][k], inv[k])
            for j in range(k + 1, n):
                if _nz(A[k][j]):
                    A[i][j] = _csub(A[i][j], _cmul(A[i][k], A[k][j]))
    return A, inv


def _clu_solve(fac: tuple, b: list) -> list:
    LU, inv = fac
    n = len(LU)
    y = list(b)
    for i in range(n):
        for j in range(i):
            if _nz(LU[i][j]):
                y[i] = _csub(y[i], _cmul(LU[i][j], y[j]))
    for i in reversed(range(n)):
        for j in range(i + 1, n):
            if _nz(LU[i][j]):
                y[i] = _csub(y[i], _cmul(LU[i][j], y[j]))
        y[i] = _cmul(y[i], inv[i])
    return y


def _entries(v) -> list:
    return [v[i] for i in range(v.numel())]


def jacobian_function(ode: ca.SX, x: ca.SX, t: ca.SX, args: list) -> ca.Function:
    """``(x0, t0, *args) -> J``: the Jacobian of ``ode`` in ``x`` (its structural nonzeros)."""
    return ca.Function("ode_jacobian", [x, t, *args], [ca.jacobian(ode, x)], {"cse": True})


def radau_step(ode: ca.SX, x: ca.SX, t: ca.SX, args: list, rtol: float, atol: float,
               iterations: int = NEWTON_ITERATIONS, jacobian_input: bool = False, tau: ca.SX | None = None
               ) -> ca.Function:
    """``(x0, t0, h, *args) -> (x1, error, newton)``: one Radau IIA step of ``x' = ode(x, t, *args)`` from ``(t0,
    x0)``. ``error``: RADAU5's estimate in its weighted RMS norm (at most 1 is within the tolerances);
    ``newton``: RADAU5's convergence measure of the simplified Newton iterations (``theta / (1 - theta)`` times the
    last increment's norm, infinite when they do not contract), to be at most :func:`newton_tolerance`.
    ``jacobian_input``: the Jacobian is an input ``J`` after ``h``. ``tau``: symbols in ``ode`` for its parts of
    time and parameters alone (:func:`time_parts`), then an input ``T`` after ``J``, their values at ``t0`` and
    at the three stages (a column each), so that a step's last column serves the next step's first."""
    tb = radau_tableau()
    n = x.numel()
    lead_args = [tau] if tau is not None else []
    f = ca.Function("f", [x, t, *lead_args, *args], [ode])
    Tv = ca.SX.sym("T", tau.numel(), 4) if tau is not None else None

    def at(k):  # the time parts at point k (0: t0, 1-3: the stages)
        return [Tv[:, k]] if Tv is not None else []
    x0, t0, h = ca.SX.sym("x0", n), ca.SX.sym("t0"), ca.SX.sym("h")
    Jx = ca.jacobian(ode, x)
    if tau is not None and not jacobian_input:
        raise ValueError("time parts need the Jacobian as an input")
    J = ca.SX.sym("J", Jx.sparsity()) if jacobian_input else ca.substitute(Jx, ca.vertcat(x, t), ca.vertcat(x0, t0))
    g, a, b = tb["gamma"] / h, tb["alpha"] / h, tb["beta"] / h
    E1 = _lu([[(g if i == j else 0.0) - J[i, j] for j in range(n)] for i in range(n)])
    E2 = _clu([[((a if i == j else 0.0) - J[i, j], (-b if i == j else ca.SX(0.0))) for j in range(n)]
               for i in range(n)])
    rt, ab = radau5_tolerances(rtol, atol)  # the relative and the absolute tolerance of the estimate
    scale = ab + rt * ca.fabs(x0)
    T, Ti = tb["T"], tb["Tinv"]
    W = [ca.SX.zeros(n) for _ in range(3)]
    Z = [ca.SX.zeros(n) for _ in range(3)]
    dn = []
    for _ in range(iterations):
        F = [f(x0 + Z[i], t0 + tb["c"][i] * h, *at(i + 1), *args) for i in range(3)]
        G = [sum(Ti[k, i] * F[i] for i in range(3)) for k in range(3)]
        r1 = G[0] - g * W[0]
        r2, r3 = G[1] - (a * W[1] + b * W[2]), G[2] - (a * W[2] - b * W[1])
        d1 = ca.vertcat(*_lu_solve(E1, _entries(r1)))
        w = _clu_solve(E2, list(zip(_entries(r2), _entries(r3), strict=True)))  # (B - i b) w = r2 + i r3
        d2, d3 = ca.vertcat(*[e[0] for e in w]), ca.vertcat(*[e[1] for e in w])
        W = [W[0] + d1, W[1] + d2, W[2] + d3]
        Z = [sum(T[i, k] * W[k] for k in range(3)) for i in range(3)]
        dn.append(ca.sqrt((ca.sumsqr(d1 / scale) + ca.sumsqr(d2 / scale) + ca.sumsqr(d3 / scale)) / (3 * n)))
    theta = dn[-1] / ca.fmax(dn[-2], 1e-300)
    # increments that stall at rounding (theta near 1 on increments of 1e-9 of the tolerance) are converged too
    newton = ca.if_else(dn[-1] <= ROUNDING, 0.0, ca.if_else(theta < 1.0, theta / (1.0 - theta) * dn[-1], ca.inf))
    x1 = x0 + Z[2]  # stiffly accurate: the step ends at its last stage
    lead = sum(tb["dd"][i] * Z[i] for i in range(3)) / h
    e = ca.vertcat(*_lu_solve(E1, _entries(f(x0, t0, *at(0), *args) + lead)))
    e = ca.vertcat(*_lu_solve(E1, _entries(f(x0 + e, t0, *at(0), *args) + lead)))  # RADAU5's second, stiff-proof
    w = ab + rt * ca.fmax(ca.fabs(x0), ca.fabs(x1))
    head, names = ([x0, t0, h, J], ["x0", "t0", "h", "J"]) if jacobian_input else ([x0, t0, h], ["x0", "t0", "h"])
    if Tv is not None:
        head, names = head + [Tv], names + ["T"]
    return ca.Function("radau_step", [*head, *args], [x1, _wnorm(e, w), newton],
                       names + [f"a{i}" for i in range(len(args))], ["x1", "error", "newton"], {"cse": True})


def first_level(tg) -> int:
    """The halvings of an interval's first try: its first steps are at most :data:`~pneuforce.analysis.periods.
    RADAU_STEP` long (the sample period's step, S5: a 1 ms interval begins with four steps, a 0.2 ms one with one),
    for the grid's median interval (one compiled chunk serves every interval of a run)."""
    h = np.diff(np.asarray(tg, float))
    if not h.size:
        return 0
    return max(0, math.ceil(math.log2(float(np.median(h)) / RADAU_STEP) - 1e-9))


def newton_tolerance(rtol: float) -> float:
    """RADAU5's bound on the Newton iterations' convergence measure (``fnewt``), for the transformed tolerance."""
    rt, _ = radau5_tolerances(rtol, 1.0)
    return max(10.0 * np.finfo(float).eps / rt, min(0.03, math.sqrt(rt)))


def _one_step(step: ca.Function, parts: ca.Function, nargs: int, fnewt: float) -> ca.Function:
    """``(x0, tk, h, J, T0, *args) -> (x1, ok, T1)``: one step over ``[tk, tk + h]``, its Newton iterations on the
    Jacobian ``J`` (the interval's, at its start); ``T0`` the time parts at ``tk`` (:func:`time_parts`), ``T1`` at
    ``tk + h``: a step evaluates them at its three stages only, its start's being the step before's last stage.
    ``ok`` when the step passed the error and the convergence tests and the state is finite."""
    x0, tk, h = ca.MX.sym("x0", step.size1_in(0)), ca.MX.sym("tk"), ca.MX.sym("h")
    J, T0 = ca.MX.sym("J", step.sparsity_in(3)), ca.MX.sym("T0", step.size1_in(4))
    args = [ca.MX.sym(f"a{i}", step.sparsity_in(5 + i)) for i in range(nargs)]
    c = radau_tableau()["c"]
    T = ca.horzcat(T0, *[parts(tk + c[i] * h, args[0], args[1]) for i in range(3)])
    x1, err, newt = step(x0, tk, h, J, T, *args)
    ok = (err <= 1.0) * (newt <= fnewt) * (ca.sum1(x1 - x1) == 0)  # NaN and inf fail (x - x is NaN for both)
    return ca.Function("one_step", [x0, tk, h, J, T0, *args], [x1, ok, T[:, 3]])


def _select(cond, value, alternative: ca.Function, args: list):
    """``value`` where ``cond``, else ``alternative(*args)``, evaluated only then. CasADi's short-circuit
    ``if_else`` builds each branch as a Function of the branch's symbols, so a branch that uses a value computed
    outside it (a try whose test is the condition) computes that value again inside: measured, a try accepted cost
    twice its steps. Here the value enters the switch as an input."""
    v = ca.MX.sym("v", value.sparsity())
    a = [ca.MX.sym(f"a{i}", x.sparsity()) for i, x in enumerate(args)]
    keep = ca.Function("keep", [v, *a], [v])
    other = ca.Function("other", [v, *a], [alternative(*a)])
    return ca.Function.if_else("select", keep, other)(cond, value, *args)


def _bisection(step: ca.Function, parts: ca.Function, nargs: int, fnewt: float, depth: int) -> ca.Function:
    """``(x0, tk, h, J, T0, *args) -> [x1; ok; T1; used]``: ``[tk, tk + h]`` in one step; where that step fails the
    error or the convergence test, each half of it the same way, down to ``depth`` halvings. Only the part that
    needs the small steps gets them: a jump inside the interval (a friction reversal of a noisy speed) is closed in
    by halving toward it, a transient at the interval's start by refining its first half. ``ok`` when every step
    passed; ``used``: the deepest halving taken; ``T0``, ``T1`` the time parts at the ends (:func:`time_parts`)."""
    nx, nt = step.size1_in(0), step.size1_in(4)
    x0, tk, h = ca.MX.sym("x0", nx), ca.MX.sym("tk"), ca.MX.sym("h")
    J, T0 = ca.MX.sym("J", step.sparsity_in(3)), ca.MX.sym("T0", nt)
    args = [ca.MX.sym(f"a{i}", step.sparsity_in(5 + i)) for i in range(nargs)]
    ins = [x0, tk, h, J, T0, *args]
    one = _one_step(step, parts, nargs, fnewt)
    below = None
    for d in reversed(range(depth + 1)):
        x1, ok, T1 = one(*ins)
        passed = ca.vertcat(x1, 1.0, T1, 0.0)
        if below is None:  # the deepest: what this step gives
            out = ca.vertcat(x1, ok, T1, 0.0)
        else:
            r = below(x0, tk, 0.5 * h, J, T0, *args)
            xa, oka, Ta, ua = r[:nx], r[nx], r[nx + 1:nx + 1 + nt], r[nx + 1 + nt]
            xm, Tm = ca.MX.sym("xm", nx), ca.MX.sym("Tm", nt)  # the second half's start
            second = ca.Function(f"second{d}", ins + [xm, Tm], [below(xm, tk + 0.5 * h, 0.5 * h, J, Tm, *args)])
            rb = _select(1 - oka, ca.vertcat(xa, 0.0, Ta, 0.0), second, ins + [xa, Ta])  # no second after a fail
            halves = ca.vertcat(rb[:nx], oka * rb[nx], rb[nx + 1:nx + 1 + nt], 1.0 + ca.fmax(ua, rb[nx + 1 + nt]))
            split = ca.Function(f"halves{d}", ins, [halves])
            out = _select(ok, passed, split, ins)
        below = ca.Function(f"bisect{d}", ins, [out])
    return below


def _interval(step: ca.Function, jac: ca.Function, parts: ca.Function, nargs: int, fnewt: float, levels: int,
              base: int) -> ca.Function:
    """``(x0, [tk, h, knot], *args) -> (x1, level)`` on the state extended by ``dead`` and the time parts at ``tk``
    (:func:`time_parts`; at ``tk + h`` in ``x1``): the interval as ``2**base`` equal pieces (twice as many where
    ``knot``), each by :func:`_bisection` down to ``levels`` halvings, every step on the Jacobian at the interval's
    start (simplified Newton iterations, as RADAU5 keeps a Jacobian while its iterations contract; the convergence
    test refuses a step where it does not serve); ``level``: the deepest halving taken (a knot's first split
    counted). When a piece fails at the deepest halving, or the state comes in dead (an interval before it in the
    chunk failed), ``x1`` is ``x0``, dead, and ``level`` is ``levels + 1``: the rest of the chunk costs nothing
    and the caller goes on from the failed interval."""
    nx, nt = step.size1_in(0), step.size1_in(4)
    xd, th = ca.MX.sym("x0", nx + 1 + nt), ca.MX.sym("th", 3)
    x0, T0 = xd[:nx], xd[nx + 1:]
    J = ca.MX.sym("J", step.sparsity_in(3))
    args = [ca.MX.sym(f"a{i}", step.sparsity_in(5 + i)) for i in range(nargs)]
    piece = _bisection(step, parts, nargs, fnewt, levels)
    dead = ca.vertcat(x0, 1.0, T0, levels + 1.0)

    def pieces(n: int) -> ca.Function:
        """The interval as ``n`` equal pieces, each after the one before passed: ``[x1; dead; T1; level]``."""
        xs, ts = ca.MX.sym("xs", nx), ca.MX.sym("ts", nt)
        rest = None
        for j in reversed(range(n)):
            r = piece(xs, th[0] + j * th[1] / n, th[1] / n, J, ts, *args)
            x1, ok, T1, used = r[:nx], r[nx], r[nx + 1:nx + 1 + nt], r[nx + 1 + nt]
            failed = ca.vertcat(xs, 1.0, ts, levels + 1.0)  # dead from here
            if rest is None:
                out = ca.if_else(ok, ca.vertcat(x1, 0.0, T1, used), failed)
            else:
                tail = _select(1 - ok, failed, rest, [x1, T1, th, J, *args])
                out = ca.vertcat(tail[:nx + 1 + nt], ca.fmax(used, tail[nx + 1 + nt]))
            rest = ca.Function(f"pieces{n}_{j}", [xs, ts, th, J, *args], [out])
        return rest

    first, knotted = pieces(2 ** base), pieces(2 ** (base + 1))
    r_knot = knotted(x0, T0, th, J, *args)
    r_knot = ca.vertcat(r_knot[:nx + 1 + nt], ca.fmin(r_knot[nx + 1 + nt] + 1.0, levels + 1.0))  # the first split
    out = ca.if_else(th[2] > 0, r_knot, first(x0, T0, th, J, *args), True)
    body = ca.Function("body", [xd, th, J, *args], [out])
    out = body(xd, th, jac(x0, th[0], T0, *args), *args)
    live = ca.Function("live", [xd, th, *args], [out])
    out = ca.if_else(th[1] > 0, live(xd, th, *args), ca.vertcat(xd, 0.0), True)  # no length: the padding
    out = ca.if_else(xd[nx] > 0, dead, out, True)
    return ca.Function("interval", [xd, th, *args], [out[:nx + 1 + nt], out[nx + 1 + nt]])


def time_parts(ode: ca.SX, t: ca.SX, p: ca.SX):
    """``ode`` with its parts of the parameters alone and of the time and the parameters replaced by symbols
    (CasADi's ``extract_parametric``): ``(ode_tau, tau, parts, kappa, constants)``. ``constants(p) -> kappa``, the
    parameters' own combinations, once a run; ``parts(t, p, kappa) -> tau``, what depends on the time but not on
    the states (the speed noise's cosines, an analytic signal), which a step evaluates at its stages only
    (:func:`_one_step`): the noise of a measured speed, 32 cosines at each time point, was half of a flow-feedforward
    step evaluated at four."""
    ode_k, ksyms, kvals = ca.extract_parametric(ode, p)
    kappa = ca.vertcat(*ksyms) if ksyms else ca.SX(0, 1)
    ode_t, tsyms, tvals = ca.extract_parametric(ode_k, ca.vertcat(t, p, kappa))
    timed = [ca.depends_on(v, t) for v in tvals]
    back = [(sy, v) for sy, v, d in zip(tsyms, tvals, timed, strict=True) if not d]  # the step's own, as before
    if back:
        ode_t = ca.substitute([ode_t], [ca.vertcat(*[b[0] for b in back])], [ca.vertcat(*[b[1] for b in back])])[0]
    tau = [sy for sy, d in zip(tsyms, timed, strict=True) if d]
    tv = [v for v, d in zip(tvals, timed, strict=True) if d]
    tau = ca.vertcat(*tau) if tau else ca.SX(0, 1)
    parts = ca.Function("time_parts", [t, p, kappa], [ca.vertcat(*tv) if tv else ca.SX(0, 1)])
    constants = ca.Function("constants", [p], [ca.vertcat(*kvals) if kvals else ca.SX(0, 1)])
    return ode_t, tau, parts, kappa, constants


@built_once(maxsize=16)
def _chunk_function(plant: Plant, s, rtol: float, atol: float, jit: bool, base: int = 0):
    dae, _ = dae_functions(plant, s.scenario, s.compensator)
    try:
        ode, zsol = eliminate_affine_z(dae["ode"], dae["alg"], dae["z"])
    except InputError as exc:
        raise InputError("integrator 'radau' needs a plant whose algebraic equation is affine in its algebraic "
                         "variable; use integrator 'idas'") from exc
    x, t, pp, uu = dae["x"], dae["t"], dae["p"], dae["u"]
    ode_tau, tau, parts, kappa, constants = time_parts(ode, t, pp)
    args = [pp, kappa, uu]  # the parameters first: the time parts are a function of them (_one_step)
    step = radau_step(ode_tau, x, t, args, rtol, atol, jacobian_input=True, tau=tau)
    jac = jacobian_function(ode_tau, x, t, [tau, *args])
    interval = _interval(step, jac, parts, len(args), newton_tolerance(rtol), LEVELS, base)
    chunk = interval.mapaccum("radau_chunk", CHUNK, [0], [0])
    opts = jit_options() if jit and jit_available() else {}
    x0, th = ca.MX.sym("x0", plant.nx + 1 + tau.numel()), ca.MX.sym("th", 3, CHUNK)
    p, w = ca.MX.sym("p", pp.numel()), ca.MX.sym("w", uu.numel(), CHUNK)
    k = constants(p)  # once a call
    xs, lev = chunk(x0, th, ca.repmat(p, 1, CHUNK), ca.repmat(k, 1, CHUNK), w)
    fun = ca.Function("radau_chunk", [x0, th, p, w], [xs, lev], ["x0", "th", "p", "w"], ["x", "level"], opts)
    zs = zsol if zsol is not None else ca.SX(0, 1)
    zfun = ca.Function("z_of_x", [x, t, pp, uu], [zs], opts)
    return fun, zfun, ca.Function("time_parts_c", [t, pp], [parts(t, pp, constants(pp))], opts)


class RadauFailure(RuntimeError):
    """An interval that neither the halvings nor IDAS could integrate: ``k``, its index in the grid (it begins at
    ``tg[k]``), ``X`` and ``Z`` the scaled states and algebraic variables up to its start, ``cause`` IDAS's
    error."""

    def __init__(self, k: int, X: np.ndarray, Z: np.ndarray, cause: BaseException):
        self.k, self.X, self.Z, self.cause = int(k), X, Z, cause
        super().__init__(f"interval {k} of the grid: {cause}")


class RadauRun:
    """A run over an integration grid by Radau IIA (the module's text), for one plant, scenario structure and
    compensator; ``stats``: the intervals integrated at each level of halving, and those handed to IDAS."""

    def __init__(self, plant: Plant, scenario, compensator=None, rtol: float = 1e-6, atol: float = 1e-7,
                 jit: bool = True):
        self.plant, self.scenario, self.compensator = plant, scenario, compensator
        self.rtol, self.atol = float(rtol), float(atol)
        self._s = ByStructure(scenario, compensator)
        self.jit = bool(jit)
        self._fun = self._zfun = None  # built by the first call, for its grid's first steps
        self._idas = None
        self.stats = {"levels": [0] * (LEVELS + 1), "idas": 0}

    def __call__(self, tg: np.ndarray, x_init: np.ndarray, pf: np.ndarray, U: np.ndarray | None):
        """The scaled states at every point of ``tg`` from the scaled ``x_init``; ``U``: the integrator's
        piecewise input on ``tg`` (:meth:`Scenario.integrator_u`; column ``k`` holds over ``(tg[k-1], tg[k]]``)."""
        tg = np.asarray(tg, float)
        n = tg.size - 1
        base = first_level(tg)
        self._fun, self._zfun, parts = _chunk_function(self.plant, self._s, self.rtol, self.atol, self.jit, base)
        parts = buffered(parts)
        nu = self._fun.size1_in(3)
        U = np.zeros((nu, tg.size)) if U is None or not U.size else U
        # where the sampled input's piece changes (its polynomial's derivatives jump there; and the first interval,
        # from the trim) an interval begins with twice the steps: on the measured trajectory one step failed at 67 %
        # (the PI) and 97 % (the flow feedforward) of them (docs/signals.md S6)
        knot = np.concatenate([[1.0], np.any(U[:, 2:] != U[:, 1:-1], axis=0)]) if n > 0 else np.zeros(0)
        th = np.vstack([tg[:-1], np.diff(tg), knot])
        nx = self.plant.nx
        X = np.empty((nx, tg.size))
        X[:, 0] = x_init
        self.levels = np.zeros(n, dtype=np.int8)  # each interval's halvings; LEVELS + 1: integrated by IDAS
        call = buffered(self._fun)
        k, start = 0, None  # start: the extended state the next chunk begins with (the states, dead, time parts)
        while k < n:
            m = min(CHUNK, n - k)
            thc, wc = np.zeros((3, CHUNK)), np.zeros((nu, CHUNK))
            thc[:, :m], wc[:, :m] = th[:, k:k + m], U[:, k + 1:k + 1 + m]
            thc[0, m:] = tg[-1]  # padding: intervals of no length at the end
            if start is None:
                tau = parts(tg[k], pf).get("o0", np.zeros(0))  # (no entry when nothing depends on the time alone)
                start = np.concatenate([X[:, k], [0.0], np.ravel(tau)])
            r = call(x0=start, th=thc, p=pf, w=wc, copy=False)
            lev = r["level"].ravel()[:m]
            bad = np.flatnonzero(lev > LEVELS)
            good = m if not bad.size else int(bad[0])
            X[:, k + 1:k + 1 + good] = r["x"][:nx, :good]
            if good:
                start = r["x"][:, good - 1].copy()
            self.levels[k:k + good] = lev[:good]
            k += good
            if good < m:  # the interval after the good ones: by IDAS, then on from its end
                try:
                    X[:, k + 1] = self._by_idas(X[:, k], tg[k], tg[k + 1] - tg[k], pf, U[:, k + 1])
                except RuntimeError as exc:
                    Xk = X[:, :k + 1].copy()
                    raise RadauFailure(k, Xk, self.z_of(Xk, tg[:k + 1], pf, U[:, :k + 1]), exc) from exc
                self.levels[k] = LEVELS + 1
                k, start = k + 1, None
        counts = np.bincount(self.levels, minlength=LEVELS + 2)
        self.stats = {"first_steps": 2 ** base, "levels": counts[:LEVELS + 1].tolist(), "idas": int(counts[LEVELS + 1])}
        return X

    def z_of(self, X: np.ndarray, tg: np.ndarray, pf: np.ndarray, U: np.ndarray | None) -> np.ndarray:
        """The scaled algebraic variables at the states ``X`` (one column per point of ``tg``; ``U``: the piecewise
        input there, each column the piece that ends at its point, as IDAS sees it)."""
        if not self.plant.nz:
            return np.zeros((0, X.shape[1]))
        nu = self._zfun.size1_in(3)
        U = np.zeros((nu, tg.size)) if U is None or not U.size else U
        return on_columns(self._zfun, X, np.asarray(tg, float)[None, :], pf, U)

    def _by_idas(self, xs, tk, h, pf, w):
        if self._idas is None:
            self._idas = stretch_integrator(self.plant, self.scenario, self.rtol, self.atol,
                                            compensator=self.compensator)
        z = (buffered(self._zfun)(xs, tk, pf, w, copy=False)["o0"].ravel().copy() if self.plant.nz
             else np.zeros(0))
        args = {"u": w} if w.size else {}
        r = buffered(self._idas)(x0=xs, z0=z, p=np.concatenate([pf, [tk, h]]), **args)
        if not np.all(np.isfinite(r["xf"])):
            raise RuntimeError(f"non-finite state at t = {tk + h:.6g} s")
        return r["xf"].ravel()


def radau_run(plant: Plant, scenario, compensator=None, *, rtol: float = 1e-6, atol: float = 1e-7,
              jit: bool = True) -> RadauRun:
    """The :class:`RadauRun` of ``plant`` under ``scenario``'s structure (and ``compensator``'s)."""
    return RadauRun(plant, scenario, compensator, rtol, atol, jit)


def integrate_on_grid(plant: Plant, scenario, compensator, tg, out, x_init, pf, rtol: float, atol: float,
                      jit: bool = True):
    """:func:`~pneuforce.analysis.simulate.simulate`'s run by Radau IIA: the scaled states and algebraic variables at
    the output points ``out`` of the integration grid ``tg`` from the SI state ``x_init``, and the run's statistics
    (the intervals at each level of halving, those integrated by IDAS). Raises :class:`RadauFailure`."""
    run = radau_run(plant, scenario, compensator, rtol=rtol, atol=atol, jit=jit)
    U = scenario.integrator_u(tg) if scenario.n_u else None
    X = run(tg, np.asarray(x_init, float) / plant.x_scale, pf, U)
    xs = X[:, out]
    zs = run.z_of(xs, np.asarray(tg)[out], pf, U[:, out] if U is not None else None)
    return xs, zs, run.stats


def run_radau(bench, plant: Plant, scenario, compensator, t, tg, out, x_init, params, inputs_fun, tols, jit, tic):
    """:func:`~pneuforce.analysis.simulate.simulate`'s run by Radau IIA (:func:`integrate_on_grid`); an interval that
    nothing integrates raises SimulationError with the time it begins at, the state there and the result up to
    it."""

    p, theta = params
    try:
        return integrate_on_grid(plant, scenario, compensator, tg, out, x_init, np.concatenate([p, theta]), *tols,
                                 jit=jit)
    except RadauFailure as exc:
        k = int(np.searchsorted(out, exc.k, side="right"))  # the output points up to the failed interval's start
        raise_failed(plant, scenario, theta, p, bench, t[:k], exc.X[:, out[:k]], exc.Z[:, out[:k]], inputs_fun,
                     dae_functions(plant, scenario, compensator)[0].get("ff"), time.perf_counter() - tic,
                     float(tg[exc.k + 1]), exc.cause, "Radau IIA and IDAS")
