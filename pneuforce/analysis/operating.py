"""Operating points: the paper's linearization point and trimmed equilibria.

Every :class:`OperatingPoint` carries the drift ``f(x0, z0, u0)``; the paper's point of
Section IV (``P10 = b_a P_s``, ``P20 = P_d/b_s``, ``C = C_0``, rod still at mid-stroke)
is *not* an equilibrium of the nonlinear plant (``docs/departures.md`` D8: with the rod
blocked and ``C_0 != 0`` air keeps flowing), and says so. Trimmed equilibria are found with a
CasADi rootfinder on the plant's own expressions, in scaled variables.

A leak-free, critically lapped valve can hold the blocked rod only at ``C = 0``, where
both chambers are sealed: any pressure pair with the requested force is then an
equilibrium. The trim fixes the free pressure level by ``P1 + P2 = P_sum`` (default
``P_s + P_d``, which puts both chambers at ``(P_s + P_d)/2`` at zero force with equal
areas). With leakage (``C_leak > 0``) the equilibrium is unique and ``P_sum`` is not used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import InputError, OperatingPointError
from ..fastcall import buffered
from ..model.delay import pade_realization
from ..model.params import Bench, require_bench
from ..model.plant import Plant, PlantOptions, build_plant, plant_for
from ..threads import built_once

__all__ = ["OperatingPoint", "paper_point", "trim", "consistent_z", "linear_model_bench", "blocked_force",
           "stall_force", "equilibrium_function", "trim_function", "physical_equilibrium", "PRESSURE_SLACK"]


@dataclass(frozen=True)
class OperatingPoint:
    """A point ``(x0, z0, u0)`` of one plant structure with one bench.

    Attributes
    ----------
    plant : Plant
    bench : Bench
        The bench the point was computed with (for the paper's point: ``n = 1`` and
        friction off, as Section IV assumes).
    x, z, u : ndarray
        States, algebraic variables and inputs [SI], in the plant's order.
    drift : ndarray
        ``dx/dt`` at the point [SI]; zero at an equilibrium.
    kind : str
        ``"paper"`` or ``"trim"``.
    """

    plant: Plant
    bench: Bench
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    drift: np.ndarray
    kind: str
    description: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def is_equilibrium(self) -> bool:
        """True when the scaled drift is below 1e-8 (numerical zero of the trim)."""
        return bool(np.max(np.abs(self.drift / self.plant.x_scale)) < 1e-8)

    @property
    def state(self) -> dict[str, float]:
        """The states by name [SI]."""
        return dict(zip(self.plant.state_names, self.x.tolist(), strict=True))

    @property
    def inputs(self) -> dict[str, float]:
        """The inputs by name [SI]."""
        return dict(zip(self.plant.input_names, self.u.tolist(), strict=True))

    @property
    def outputs(self) -> dict[str, float]:
        return self.plant.outputs_dict(self.x, self.z, self.u, self.plant.param_vector(self.bench))

    def to_dict(self) -> dict:
        """JSON-ready summary (SI)."""
        return {
            "kind": self.kind,
            "description": self.description,
            "is_equilibrium": self.is_equilibrium,
            "states": self.state,
            "algebraic": dict(zip(self.plant.alg_names, self.z.tolist(), strict=True)),
            "inputs": dict(zip(self.plant.input_names, self.u.tolist(), strict=True)),
            "drift": dict(zip(self.plant.state_names, self.drift.tolist(), strict=True)),
            "outputs": self.outputs,
        }


def blocked_force(bench: Bench, P1: float, P2: float, x_rod: float = 0.0) -> float:
    """Load-cell force [N] of the still rod with chamber pressures ``P1``, ``P2`` [Pa].

    Evaluated through the plant's own rod equilibrium (the rigid open-loop plant), not restated.
    """
    plant = build_plant(PlantOptions(loop="open"))
    b = bench.replace(k_lc=0.0) if bench.k_lc > 0 else bench
    p = plant.param_vector(b)
    x = np.zeros(plant.nx)
    x[plant.state_names.index("P1")], x[plant.state_names.index("P2")] = P1, P2
    u = plant.input_vector(x_rod=x_rod)
    z = consistent_z(plant, x, u, p)
    return float(plant.evaluate(x, z, u, p)["y"][plant.output_names.index("F_e")])


def stall_force(bench: Bench) -> float:
    """Blocked-rod force with chamber 1 at ``P_s`` and chamber 2 at ``P_d`` [N] (the plant's rod equilibrium).

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> round(stall_force(load_bench("bertolino2025")))
    14074
    """
    require_bench(bench, "stall_force")
    return blocked_force(bench, bench.P_s, bench.P_d)


@built_once(maxsize=32)
def _z_solver(plant: Plant):
    zs = ca.SX.sym("zs", plant.nz)
    res = ca.substitute(plant.alg, plant.z, zs * ca.DM(plant.z_scale))
    g = ca.Function("g", [zs, ca.vertcat(plant.x, plant.u, plant.p)], [res])
    return ca.rootfinder("zsolve", "newton", g, {"abstol": 1e-12, "max_iter": 20, "error_on_fail": True})


def consistent_z(plant: Plant, x, u, p, z_guess=None) -> np.ndarray:
    """Algebraic variables consistent with ``(x, u, p)`` (solves the plant's ``alg = 0``)."""
    if plant.nz == 0:
        return np.zeros(0)
    z0 = np.zeros(plant.nz) if z_guess is None else np.asarray(z_guess, float) / plant.z_scale
    (zs,) = buffered(_z_solver(plant))(z0, np.concatenate([np.ravel(x), np.ravel(u), np.ravel(p)])).values()
    return zs.ravel() * plant.z_scale


def linear_model_bench(bench: Bench) -> Bench:
    """The bench as Section IV linearizes it: ``n = 1``, friction off, a leak-free valve (Eq. 7)."""
    return bench.replace(n=1.0, F_C=0.0, F_brk=0.0, f_v=0.0, C_leak=0.0)


def paper_point(bench: Bench, loop: str = "open", orifice_law: str = "iso6358",
                plant: Plant | None = None) -> OperatingPoint:
    """The linearization point of Section IV.

    ``P10 = b_a P_s``, ``P20 = P_d/b_s``, ``C = C_0``, rod still at ``x = 0``, valve
    and sensor at rest, with ``n = 1``, friction off and no leakage (:func:`linear_model_bench`).
    In the closed loop the PI holds ``V_ref = C_0/k_v`` with zero error. The point is
    not an equilibrium: its drift is the flow the open valve keeps passing.
    """
    lb = linear_model_bench(bench)
    plant = plant or plant_for(lb, loop=loop, orifice_law=orifice_law)
    p = plant.param_vector(lb)
    V0 = lb.C_0 / lb.k_v
    vals = {"Cv": lb.C_0, "Cv_dot": 0.0, "P1": lb.P_10, "P2": lb.P_20, "F_m_dot": 0.0, "T1": lb.T, "T2": lb.T}
    F0 = blocked_force(lb, lb.P_10, lb.P_20)
    vals["F_m"] = F0
    if plant.options.loop == "closed":
        vals["q"] = V0
        if plant.options.pade_order:
            A, B, _, _ = pade_realization(plant.options.pade_order)
            xd = -np.linalg.solve(A, B[:, 0] * V0)
            for k, v in enumerate(xd):
                vals[f"d{k + 1}"] = float(v)
        u = plant.input_vector(F_set=F0)
    else:
        u = plant.input_vector(V_ref=V0)
    x = plant.state_vector(vals, lb)
    z = consistent_z(plant, x, u, p, z_guess=[F0] if plant.nz else None)
    x = _settle_supply(plant, x, z, u, p)
    drift = plant.evaluate(x, z, u, p)["ode"]
    return OperatingPoint(plant, lb, x, z, u, drift, "paper",
                          "Section IV point: P10 = b_a P_s, P20 = P_d/b_s, C = C_0, rod still at mid-stroke")


def _supply_index(plant: Plant) -> list[int]:
    return [i for i, k in enumerate(plant.state_names) if k == "P_sup" or k[:4] in ("Ps_l", "Gs_l")]


@built_once(maxsize=32)
def _supply_solver(plant: Plant):
    """Rootfinder over the supply's scaled states with every other state, z, u and p held (built once per plant)."""
    idx = _supply_index(plant)
    w, xs = ca.SX.sym("w", len(idx)), ca.SX.sym("xs", plant.nx)
    z, u = ca.SX.sym("z", plant.nz), ca.SX.sym("u", plant.nu)
    xw = ca.vertcat(*[w[idx.index(i)] if i in idx else xs[i] for i in range(plant.nx)])
    ode = plant.f(xw * ca.DM(plant.x_scale), z, u, plant.p)[0] / ca.DM(plant.x_scale)
    g = ca.Function("supply_res", [w, ca.vertcat(xs, z, u, plant.p)], [ca.vertcat(*[ode[i] for i in idx])])
    return ca.rootfinder("supply", "newton", g, {"abstol": 1e-12, "max_iter": 60, "error_on_fail": False})


def _settle_supply(plant: Plant, x, z, u, p) -> np.ndarray:
    """``x`` with a regulated supply (docs/assumptions.md A14) in its steady state under the valve's draw at that
    point: the regulator's outlet drooped and the supply line's flows equal to the draw (the reservoir held)."""
    idx = _supply_index(plant)
    if not idx:
        return x
    xs = np.asarray(x, float) / plant.x_scale
    solver = buffered(_supply_solver(plant))  # this thread's own work memory (pneuforce.fastcall)
    (sol,) = solver(xs[idx], np.concatenate([xs, np.asarray(z, float).ravel(), np.asarray(u, float), p])).values()
    sol = sol.ravel()
    if not solver.stats().get("success", False) or not np.all(np.isfinite(sol)):
        raise OperatingPointError(
            f"the supply does not settle under the valve's draw at this point ({solver.stats().get('return_status')})"
            f": the regulator (C_reg = {p[plant.param_names.index('C_reg')]:g} m^3/(s Pa)) may be too small for it")
    out = np.array(x, float)
    out[idx] = sol * plant.x_scale[idx]
    return out


@built_once(maxsize=32)
def _trim_equations(plant: Plant, leak_free: bool, integral: bool):
    """``(w, [p, force, x_rod, P_sum]) -> residuals``: the equilibrium's equations in the scaled states (and
    V_ref in open loop)."""
    nx = plant.nx
    open_loop = plant.options.loop == "open"
    xs = ca.SX.sym("xs", nx)
    zs = ca.SX.sym("zs", plant.nz)
    vs = ca.SX.sym("vs", 1 if open_loop else 0)
    force = ca.SX.sym("force")
    x_rod = ca.SX.sym("x_rod")
    P_sum = ca.SX.sym("P_sum")
    x = xs * ca.DM(plant.x_scale)
    z = zs * ca.DM(plant.z_scale)
    if open_loop:
        u = plant.input_vector(V_ref=vs * plant.p[plant.param_names.index("V_max")], x_rod=x_rod)
    else:
        u = plant.input_vector(F_set=force, x_rod=x_rod)
    ode, alg, y = plant.f(x, z, u, plant.p)
    res = ode / ca.DM(plant.x_scale)
    rows = [res[k] for k in range(nx)]
    i1, i2 = plant.state_names.index("P1"), plant.state_names.index("P2")
    if leak_free:
        rows[i2] = (x[i1] + x[i2] - P_sum) / 1e5
    if plant.options.loop == "closed" and not integral:
        iq = plant.state_names.index("q")
        rows[iq] = xs[iq]
    if "P_res" in plant.state_names:  # a reservoir is not refilled: at rest any pressure is an equilibrium, so
        ir = plant.state_names.index("P_res")  # the trim holds it at its starting value P_res
        rows[ir] = (x[ir] - plant.p[plant.param_names.index("P_res")]) / 1e5
    eqs = ca.vertcat(*rows, alg)
    if open_loop:
        iF = plant.output_names.index("F_e")
        eqs = ca.vertcat(eqs, (y[iF] - force) / 1e3)
    w = ca.vertcat(xs, zs, vs)
    return ca.Function("trim_res", [w, ca.vertcat(plant.p, force, x_rod, P_sum)], [eqs])


@built_once(maxsize=32)
def _trim_solver(plant: Plant, leak_free: bool, integral: bool):
    """Rootfinder over the scaled states (and V_ref in open loop) for an equilibrium."""
    g = _trim_equations(plant, leak_free, integral)
    return ca.rootfinder("trim", "newton", g, {"abstol": 1e-11, "max_iter": 60, "error_on_fail": False})


def equilibrium_function(plant: Plant, bench: Bench, force: float, x_rod: float = 0.0):
    """The closed-loop blocked-rod equilibrium as a function of the plant's parameters, for derivatives.

    Returns ``f(p) -> (xs, zs)`` (a CasADi Function of the parameter vector, scaled states and algebraic
    variables): :func:`trim_function`'s equilibrium in the scales IDAS holds the states in; CasADi differentiates
    it by the implicit function theorem (a calibration's sensitivities of the initial state).
    """
    if plant.options.loop != "closed":
        raise InputError("equilibrium_function is the closed loop's (the setpoint fixes the equilibrium)")
    p = ca.MX.sym("p", plant.p.numel())
    x, z, _, _ = trim_function(plant, bench, force, x_rod)(p)
    return ca.Function("equilibrium", [p], [x / ca.DM(plant.x_scale), z / ca.DM(plant.z_scale)])


def trim_function(plant: Plant, bench: Bench, force: float, x_rod: float = 0.0):
    """The blocked-rod equilibrium holding ``force`` as a CasADi Function of the parameter vector, for batches and
    optimisers (docs/robustness.md RB2-RB3).

    Returns ``f(p) -> (x, z, u, residual)`` (SI; ``residual`` the largest scaled residual of the trim's equations at
    the returned point, so that a caller can refuse a point the rootfinder did not reach) on the same rootfinder and
    equations as :func:`trim`, started from ``bench``'s own equilibrium; with a leak-free valve the pressure sum is
    ``P_s + P_d`` of ``p``. It can be mapped over many parameter vectors and is differentiated by the implicit
    function theorem. The request's checks of :func:`trim` (the stroke, the force range) are the caller's.
    """
    op = trim(bench, force, x_rod, loop=plant.options.loop, plant=plant)
    leak_free = bench.C_leak == 0.0
    solver = _trim_solver(plant, leak_free, bench.K_i > 0)
    open_loop = plant.options.loop == "open"
    w0 = np.concatenate([op.x / plant.x_scale, op.z / plant.z_scale,
                         [op.u[plant.input_names.index("V_ref")] / bench.V_max] if open_loop else []])
    p = ca.MX.sym("p", plant.p.numel())
    names = plant.param_names
    pars = ca.vertcat(p, force, x_rod, p[names.index("P_s")] + p[names.index("P_d")])
    w = solver(ca.DM(w0), pars)
    residual = ca.mmax(ca.fabs(_trim_equations(plant, leak_free, bench.K_i > 0)(w, pars)))
    x = w[:plant.nx] * ca.DM(plant.x_scale)
    z = w[plant.nx:plant.nx + plant.nz] * ca.DM(plant.z_scale)
    if open_loop:
        u = plant.input_vector(V_ref=w[-1] * p[names.index("V_max")], x_rod=x_rod)
    else:
        u = plant.input_vector(F_set=force, x_rod=x_rod)
    return ca.Function("trim_at", [p], [x, z, u, residual], ["p"], ["x", "z", "u", "residual"])


def trim(bench: Bench, force: float = 0.0, x_rod: float = 0.0, *, loop: str = "closed",
         P_sum: float | None = None, plant: Plant | None = None) -> OperatingPoint:
    """A blocked-rod equilibrium that holds the load-cell force ``force`` [N] at ``x_rod`` [m].

    Parameters
    ----------
    bench : Bench
    force : float
        Requested load-cell force [N]; in the closed loop the setpoint ``F_set``.
    x_rod : float
        Rod position [m], within ``+-L/2``.
    loop : {"closed", "open"}
        In open loop the valve voltage ``V_ref`` is solved for as well.
    P_sum : float, optional
        ``P1 + P2`` [Pa] for a leak-free valve (default ``P_s + P_d``); not used with leakage.
    plant : Plant, optional
        The plant structure; by default the one the bench calls for.

    Raises
    ------
    OperatingPointError
        The force is beyond what the supply can hold, the rod position is outside the
        stroke, or the rootfinder did not converge; the message says which.

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> op = trim(load_bench("bertolino2025"), force=1000.0)
    >>> op.is_equilibrium
    True
    """
    require_bench(bench, "trim")
    force, x_rod = _quantities(force, x_rod)
    plant = plant or plant_for(bench, loop=loop)
    P_sum = _check_trim_request(bench, force, x_rod, P_sum)
    leak_free = bench.C_leak == 0.0
    p = plant.param_vector(bench)
    # initial guess: valve closed, pressures splitting the force about P_sum / 2
    A = 0.5 * (bench.A_1 + bench.A_2)
    guess = {"P1": 0.5 * P_sum + 0.5 * force / A, "P2": 0.5 * P_sum - 0.5 * force / A, "F_m": force,
             "T1": bench.T_w, "T2": bench.T_w}
    x_guess = plant.state_vector(guess, bench) / plant.x_scale
    w0 = np.concatenate([x_guess, np.full(plant.nz, force / 1e3),
                         np.zeros(1 if plant.options.loop == "open" else 0)])
    solver = buffered(_trim_solver(plant, leak_free, bench.K_i > 0))  # this thread's own work memory
    (w,) = solver(w0, np.concatenate([p, [force, x_rod, P_sum]])).values()
    w = w.ravel()
    x = w[: plant.nx] * plant.x_scale
    z = w[plant.nx: plant.nx + plant.nz] * plant.z_scale
    if plant.options.loop == "open":
        u = plant.input_vector(V_ref=w[-1] * bench.V_max, x_rod=x_rod)
    else:
        u = plant.input_vector(F_set=force, x_rod=x_rod)
    _check_trim_solution(bench, plant, w, x, solver.stats(), force, x_rod, P_sum)
    desc = f"blocked-rod equilibrium at F = {force:g} N, x = {x_rod:g} m"
    if leak_free:
        desc += f", P1 + P2 = {P_sum:g} Pa"
    return OperatingPoint(plant, bench, x, z, u, plant.evaluate(x, z, u, p)["ode"], "trim", desc,
                          {"P_sum": P_sum if leak_free else None})


def _quantities(force, x_rod) -> tuple[float, float]:
    """``force`` [N] and ``x_rod`` [m] as the command line reads them (numbers, or unit strings such as "1 kN");
    a value that is no quantity, or not finite, is an ``OperatingPointError`` naming it."""
    from ..specfile import quantity

    out = []
    for name, v, unit, bound in (("force", force, "N", 1e8), ("x_rod", x_rod, "m", 10.0)):
        try:  # the ranges of the command line's --offset/--force and --rod-position
            out.append(quantity(name, v, unit, -bound, bound))
        except InputError as exc:
            raise OperatingPointError(str(exc)) from None
    return out[0], out[1]


def _check_trim_request(bench: Bench, force, x_rod, P_sum) -> float:
    """``OperatingPointError`` for a request no equilibrium can meet (not finite, beyond the stroke, beyond the
    blocked-rod force range); returns the pressure sum (``P_s + P_d`` unless given, leak-free valves only)."""
    for name, v, unit in (("force", force, "N"), ("x_rod", x_rod, "m")):
        if not (isinstance(v, int | float | np.floating) and np.isfinite(v)):
            raise OperatingPointError(f"{name} = {v!r} {unit}: must be a finite number")
    try:
        bench.check_stroke(x_rod)
    except InputError as exc:
        raise OperatingPointError(str(exc)) from None
    F_lo = blocked_force(bench, bench.P_d, bench.P_s, x_rod)
    F_hi = blocked_force(bench, bench.P_s, bench.P_d, x_rod)
    if not F_lo < force < F_hi:
        raise OperatingPointError(
            f"force = {force!r} N cannot be held: with P_s = {bench.P_s:g} Pa and P_d = {bench.P_d:g} Pa "
            f"the blocked-rod force lies in ({F_lo:.6g}, {F_hi:.6g}) N"
        )
    leak_free = bench.C_leak == 0.0
    if not leak_free and P_sum is not None:
        raise InputError("P_sum applies to a leak-free valve only (C_leak = 0); with leakage the "
                         "equilibrium pressures are unique")
    return bench.P_s + bench.P_d if P_sum is None else P_sum


#: how far past the supply or the exhaust a trimmed pressure may lie, as a share of ``P_s`` (the rootfinder's rounding)
PRESSURE_SLACK = 1e-6


def physical_equilibrium(P1, P2, Cv, P_s, P_d, C_max):
    """``(pressures inside [P_d, P_s], conductance within the stroke)`` of trimmed points: floats, or arrays of many
    (the one rule :func:`trim` and the robustness batch's mapped trims are held to)."""
    tol = PRESSURE_SLACK * np.asarray(P_s, float)
    inside = (P1 >= P_d - tol) & (P1 <= P_s + tol) & (P2 >= P_d - tol) & (P2 <= P_s + tol)
    return inside, np.abs(Cv) <= C_max


def _check_trim_solution(bench: Bench, plant: Plant, w, x, stats: dict, force, x_rod, P_sum) -> None:
    """``OperatingPointError`` unless the rootfinder converged to a physical equilibrium
    (:func:`physical_equilibrium`)."""
    st = dict(zip(plant.state_names, x, strict=True))
    if not stats.get("success", False) or not np.all(np.isfinite(w)):
        raise OperatingPointError(
            f"the trim for force = {force!r} N at x_rod = {x_rod!r} m did not converge "
            f"({stats.get('return_status', 'unknown')}); last iterate P1 = {st['P1']:.6g} Pa, "
            f"P2 = {st['P2']:.6g} Pa, Cv = {st['Cv']:.6g} m^3/(s Pa)"
        )
    inside, within = physical_equilibrium(st["P1"], st["P2"], st["Cv"], bench.P_s, bench.P_d, bench.C_max)
    if not inside:
        raise OperatingPointError(
            f"no equilibrium for force = {force!r} N with P1 + P2 = {P_sum:g} Pa: it needs P1 = {st['P1']:.6g} Pa "
            f"and P2 = {st['P2']:.6g} Pa, outside [P_d, P_s] = [{bench.P_d:g}, {bench.P_s:g}] Pa"
        )
    if not within:
        raise OperatingPointError(f"no equilibrium for force = {force!r} N: it needs |C| > C_max")
