"""The worst case over the uncertainty box, by optimisation with exact gradients (docs/robustness.md RB3).

The loop of one bench at ``s = j w`` is a CasADi expression of the box's parameters: the trim and the exact
Jacobian of :func:`~pneuforce.analysis.robust.loop_function` (the rootfinder differentiated by the implicit
function theorem), the frequency response as the real system ``[[-A, -w I], [w I, -A]] [X_r; X_i] = [B; 0]``
(CasADi has no complex type), the PI and the Pade delay as the blocks of :mod:`~pneuforce.analysis.fig4`. Over
the box scaled to the unit cube and the logarithm of the frequency, IPOPT (``nlpsol``) finds

- the smallest gain margin: ``min -20 log10 |L|`` subject to ``Im L = 0``, ``Re L <= 0`` (a phase crossover);
- the smallest phase margin: ``min 180 deg + arg L`` subject to ``|L| = 1`` (a gain crossover);
- the largest ``Ms``: ``min |1 + L|`` over the box and the frequency;
- the smallest disk margin: ``max |S - 1/2| = |1 - L| / (2 |1 + L|)``;

from several starts: the worst corners of the box (every corner, up to 2^10, evaluated at once) and the nominal
bench, each start's frequency its own crossing or peak on the margins' grid. Every optimum is then evaluated the
one way every margin of the toolkit is (:func:`~pneuforce.analysis.robust.evaluate`), and that figure is the one
reported, so an optimum on another branch of the response (another crossing than the margin rule's first) cannot
pass for the worst case; the corners stay candidates, so the result is never above the worst corner.
"""

from __future__ import annotations

import math
import time
from itertools import product

import casadi as ca
import numpy as np

from ..errors import InputError
from ..model.params import PARAM_NAMES
from ..model.uncertainty import UncertaintySet
from .fig4 import block_jw, cdiv, cmul
from .freqresp import margins_on_grid
from .robust import GRID, evaluate, loop_function

__all__ = ["worst_case", "loop_response_function", "MEASURES"]

#: the measures the optimiser knows: (sense of "worse", what the frequency starts from)
MEASURES = {"gain_margin_db": (1.0, "phase_crossover_rad_s"), "phase_margin_deg": (1.0, "gain_crossover_rad_s"),
            "ms": (-1.0, "peak"), "disk_margin": (1.0, "peak")}


def loop_response_function(unc: UncertaintySet) -> tuple[ca.Function, list, np.ndarray, np.ndarray]:
    """``(F, names, lo, hi)``: ``F(theta, w) -> (Re L, Im L)`` of the bench's exact Jacobian loop at its own
    blocked-rod equilibrium holding the set's force, ``theta`` the box's parameters scaled to [0, 1]
    (``names``, from ``lo`` to ``hi`` in SI) and ``w`` [rad/s]; the other parameters at the nominal bench's."""
    from ..model.plant import plant_for

    bench = unc.bench
    box = unc.box()
    names = [k for k in box if k in PARAM_NAMES]
    if len(names) != len(box) or not names:
        raise InputError(f"worst case: the box's parameters must be bench parameters; got {', '.join(box) or 'none'}")
    lo, hi = (np.array([box[k][i] for k in names], float) for i in (0, 1))
    plant = plant_for(bench, loop="open")
    p0 = plant.param_vector(bench)
    theta, w = ca.MX.sym("theta", len(names)), ca.MX.sym("w")
    idx = [PARAM_NAMES.index(k) for k in names]
    E = np.zeros((p0.size, len(names)))
    E[idx, range(len(names))] = 1.0
    keep = p0.copy()
    keep[idx] = 0.0
    p = ca.DM(keep) + ca.mtimes(ca.DM(E), ca.DM(lo) + theta * ca.DM(hi - lo))
    A, B, C, D, *_ = loop_function(plant, bench, float(unc.force))(p)
    n = plant.nx
    # the states in their own scales (Pa beside m^3/(s Pa)): the response unchanged, the solve well conditioned
    S, Si = ca.diag(ca.DM(plant.x_scale)), ca.diag(ca.DM(1.0 / plant.x_scale))
    A, B, C = ca.mtimes([Si, A, S]), ca.mtimes(Si, B), ca.mtimes(C, S)
    M = ca.vertcat(ca.horzcat(-A, -w * ca.DM.eye(n)), ca.horzcat(w * ca.DM.eye(n), -A))
    X = ca.solve(M, ca.vertcat(B, ca.DM.zeros(n)))
    G = (ca.mtimes(C[1, :], X[:n]) + D[1], ca.mtimes(C[1, :], X[n:]))  # V_ref -> V_fb
    q = {k: p[PARAM_NAMES.index(k)] for k in ("K_p", "K_i", "tau_d")}
    from ..model.delay import pade_tf_coefficients
    from ..model.pi import pi_tf_coefficients

    L = cmul(cmul(block_jw(pi_tf_coefficients(q["K_p"], q["K_i"]), w),
                  block_jw(pade_tf_coefficients(q["tau_d"], bench.effective_pade_order), w)), G)
    return ca.Function("loop_jw", [theta, w], [L[0], L[1]], ["theta", "w"], ["re", "im"]), names, lo, hi


def _objective(what: str, re, im):
    """``(objective, constraints, their bounds)`` of the measure at ``L = re + j im``."""
    if what == "gain_margin_db":
        return -10.0 * ca.log10(re**2 + im**2), ca.vertcat(im / ca.sqrt(re**2 + im**2), re), ([0.0, -ca.inf],
                                                                                              [0.0, 0.0])
    if what == "phase_margin_deg":
        return None, ca.vertcat(ca.log(re**2 + im**2)), ([0.0], [0.0])  # the phase is set per start (its branch)
    if what == "ms":
        return (1.0 + re) ** 2 + im**2, ca.DM.zeros(0), ([], [])
    s = cdiv((1.0, 0.0), (1.0 + re, im))  # S; the disk margin's |S - 1/2| is maximised
    return -((s[0] - 0.5) ** 2 + s[1] ** 2), ca.DM.zeros(0), ([], [])


def _start_frequency(F, theta0, what: str) -> float:
    """The start's own crossing (GM, PM) or the peak of ``|S|`` / ``|S - 1/2|`` on the margins' grid."""
    re, im = (np.asarray(v).ravel() for v in F.map(GRID.size)(np.repeat(theta0[:, None], GRID.size, 1), GRID[None, :]))
    HL = (re + 1j * im)[None]
    key = MEASURES[what][1]
    if key != "peak":
        wk = float(margins_on_grid(GRID, HL)[key][0])
        return wk if np.isfinite(wk) else float("nan")
    S = 1.0 / (1.0 + HL[0])
    return float(GRID[np.argmax(np.abs(S if what == "ms" else S - 0.5))])


def _solve_from(F, theta0, w0: float, what: str) -> tuple[np.ndarray, float]:
    """IPOPT from ``(theta0, w0)``; returns the optimum's ``(theta, w)`` (the start's if IPOPT fails)."""
    z = ca.MX.sym("z", theta0.size + 1)
    re, im = F(z[:-1], ca.exp(z[-1]))
    f, g, (lbg, ubg) = _objective(what, re, im)
    if what == "phase_margin_deg":  # arg L on the start's branch: the phase of L rotated by the start's phase
        r0, i0 = (float(v) for v in F(theta0, w0))
        ph0 = math.atan2(i0, r0)
        f = 180.0 + 180.0 / math.pi * (ph0 + ca.atan2(im * math.cos(ph0) - re * math.sin(ph0),
                                                      re * math.cos(ph0) + im * math.sin(ph0)))
    lw = math.log(w0)
    solver = ca.nlpsol("worst", "ipopt", {"x": z, "f": f, "g": g},
                       {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 80, "tol": 1e-8,
                                                       "hessian_approximation": "limited-memory"}})
    try:
        sol = solver(x0=np.append(theta0, lw), lbx=np.append(np.zeros(theta0.size), lw - 1.0),
                     ubx=np.append(np.ones(theta0.size), lw + 1.0), lbg=lbg, ubg=ubg)
    except RuntimeError:  # an iterate CasADi could not evaluate (a trim that does not converge there)
        return theta0, w0
    x = np.asarray(sol["x"]).ravel()
    if not solver.stats()["success"]:
        return theta0, w0
    return np.clip(x[:-1], 0.0, 1.0), float(np.exp(x[-1]))


def worst_case(unc: UncertaintySet, what: str = "gain_margin_db", *, starts: int = 3, corners: bool = True) -> dict:
    """The smallest ``what`` (the largest for ``ms``) over the box of :meth:`UncertaintySet.box` (RB3): IPOPT with
    the margins' AD gradients from the ``starts`` worst corners (every corner evaluated, up to 2^10; none with
    ``corners=False``) and from the nominal bench. Returns the value (as the margin rule evaluates it at the
    optimum), the parameters where it is reached and each one's place in the box (low, high, inside), the
    optimiser's own best and the corners' worst beside it, and the evaluations and time spent.

    With ``[choices]`` (parameters that change the plant's structure) the box is searched for every combination
    of them, each on its own plant, and the worst is reported with its choices among the parameters (``choices``;
    each combination's value under ``per_choice``)."""
    if what not in MEASURES:
        raise InputError(f"worst case of {what!r}: one of {', '.join(MEASURES)}")
    if not unc.choices:
        return _worst_on_box(unc, what, starts, corners)
    import dataclasses

    t0 = time.perf_counter()
    combos = [dict(zip(unc.choices, c, strict=True)) for c in product(*unc.choices.values())]
    found = []
    for combo in combos:
        sub = dataclasses.replace(unc, bench=unc.bench.replace(**combo), choices={})
        found.append((combo, _worst_on_box(sub, what, starts, corners) if unc.box() else _nominal(sub, what)))
    sign = MEASURES[what][0]
    combo, best = min(found, key=lambda cr: sign * cr[1]["value"])
    return {**best, "at": {**best["at"], **combo}, "choices": combo, "seconds": time.perf_counter() - t0,
            "per_choice": [{"choices": c, "value": r["value"]} for c, r in found]}


def _nominal(unc: UncertaintySet, what: str) -> dict:
    """The measure of the set's nominal bench (a set of choices alone has no box to search)."""
    cols, status, reasons, _ = evaluate(unc, [{}])
    if status[0] != "ok":
        raise InputError(f"worst case: the bench has no loop at {unc.force:g} N: {reasons[0]}")
    return {"what": what, "value": float(cols[what][0]), "at": {}, "where": {}, "optimiser": None,
            "worst_corner": None, "starts": 0, "evaluations": 1, "method": "the nominal bench of each choice"}


def _worst_on_box(unc: UncertaintySet, what: str, starts: int, corners: bool) -> dict:
    """:func:`worst_case` on one plant structure."""
    t0 = time.perf_counter()
    F, names, lo, hi = loop_response_function(unc)
    sign = MEASURES[what][0]

    def values(th) -> dict:
        return {k: float(v) for k, v in zip(names, lo + th * (hi - lo), strict=True)}

    def rate(thetas) -> np.ndarray:
        cols, status, *_ = evaluate(unc, [values(th) for th in thetas])
        v = np.where(status == "ok", sign * cols[what], np.inf)
        return np.where(np.isfinite(v), v, np.inf)

    box_corners = [np.array(c, float) for c in product((0.0, 1.0), repeat=len(names))] \
        if corners and len(names) <= 10 else []
    nominal = np.array([float(getattr(unc.bench, k)) for k in names])
    cand = box_corners + [np.clip((nominal - lo) / np.where(hi > lo, hi - lo, 1.0), 0.0, 1.0)]
    vals = rate(cand)
    picks = [cand[i] for i in np.argsort(vals[:-1])[:starts] if np.isfinite(vals[i])] + [cand[-1]]
    found = []
    for th in picks:
        w0 = _start_frequency(F, th, what)
        if np.isfinite(w0):
            found.append(_solve_from(F, th, w0, what)[0])
    fv = rate(found) if found else np.array([])
    allc, allv = cand + found, np.concatenate([vals, fv])
    i = int(np.argmin(allv))
    box = unc.box()

    def place(at: dict) -> dict:
        return {k: ("low" if math.isclose(at[k], box[k][0], rel_tol=1e-6, abs_tol=1e-12) else
                    "high" if math.isclose(at[k], box[k][1], rel_tol=1e-6, abs_tol=1e-12) else "inside")
                for k in names}

    at = values(allc[i])
    out = {"what": what, "value": float(sign * allv[i]), "at": at, "where": place(at),
           "optimiser": None, "worst_corner": float(sign * np.min(vals[:-1])) if box_corners else None,
           "starts": len(found), "evaluations": len(allc), "seconds": time.perf_counter() - t0,
           "method": "IPOPT (CasADi nlpsol) with the margins' AD gradients, from the worst corners and the nominal "
                     "bench; each optimum evaluated by the margin rule"}
    if found and np.isfinite(fv).any():
        j = int(np.argmin(fv))
        out["optimiser"] = {"value": float(sign * fv[j]), "at": values(found[j]), "where": place(values(found[j]))}
    return out
