"""The plant's scaled DAE under a scenario's signals, as every integrator of the toolkit takes it.

One home for the expressions the integrators share: the DAE of a plant driven by a scenario of one structure (and a
feedforward compensator), its algebraic variable eliminated where it is affine, the DAE over an interval in
stretched time, and the SUNDIALS options. :mod:`pneuforce.analysis.simulate` (IDAS over an output grid),
:mod:`pneuforce.analysis.periods` (a sample period by Radau collocation) and :mod:`pneuforce.analysis.radau_run` (a
whole grid by Radau IIA) build on it; it builds on none of them.
"""

from __future__ import annotations

import casadi as ca

from ..errors import InputError
from ..jit import build_integrator, jit_available
from ..model.plant import Plant
from ..model.signals import Scenario
from ..threads import built_once

__all__ = ["ByStructure", "dae_functions", "eliminate_affine_z", "explicit_ode", "stretch_integrator", "integrable",
           "sundials_options", "structure_dae", "DEFAULT_RTOL", "DEFAULT_ATOL", "SPARSE_LU_STATES"]

#: IDAS's default tolerances: relative, and absolute on the scaled states
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-7  # on the scaled states (order one): 0.01 Pa, 1e-4 N, ...

class ByStructure:
    """A scenario as a cache key: equal to every scenario of the same structure, whatever its values.

    The integrators take the signal values as parameters, so one build serves every amplitude,
    frequency or step size of one kind of signal; the wrapped scenario is only the template the
    expressions are built from.
    """

    __slots__ = ("scenario", "compensator", "key", "n_theta", "n_scenario", "n_u")

    def __init__(self, scenario: Scenario, compensator=None):
        self.scenario, self.compensator = scenario, compensator
        self.n_scenario = int(scenario.params().size)
        self.n_u = int(scenario.n_u)
        n_c = int(compensator.params().size) if compensator is not None else 0
        self.key = (scenario.structure_key(), compensator.key if compensator is not None else None)
        self.n_theta = self.n_scenario + n_c

    def __hash__(self) -> int:
        return hash((self.key, self.n_theta, self.n_u))

    def __eq__(self, other) -> bool:
        return isinstance(other, ByStructure) and ((self.key, self.n_theta, self.n_u)
                                                    == (other.key, other.n_theta, other.n_u))


def dae_functions(plant: Plant, scenario: Scenario, compensator=None):
    """The scaled DAE of ``plant`` driven by a scenario of one structure (built once per structure).

    Returns a dict of SX expressions (``x, z, p, t, u, ode, alg``) with ``p = [bench p, theta]`` and ``u`` the
    sampled signals' piecewise input (:meth:`Scenario.integrator_u`, no entries for analytic signals), and a
    Function ``inputs(t, theta, w) -> u_plant`` (the scenario's inputs, no feedforward; ``w`` the piecewise input at
    that time). ``theta`` holds the scenario's values, then the compensator's.
    With a ``compensator`` (an object with ``key``, ``params()``, ``v_ff(plant, x, z, inputs, t, theta_c)`` and,
    where it reads the rod motion late, ``delay`` [s]; see :mod:`pneuforce.control.compensators`) the
    closed loop's ``V_ff`` input is its feedforward, an expression of the states and the rod motion, and
    the dict has ``ff``, a Function ``(t, theta, x, z, p) -> V_ff`` in SI.
    """
    return structure_dae(plant, ByStructure(scenario, compensator))


@built_once(maxsize=64)
def structure_dae(plant: Plant, s: ByStructure):
    """:func:`dae_functions` for a scenario's structure already wrapped (:class:`ByStructure`), built once."""
    xs = ca.SX.sym("xs", plant.nx)
    zs = ca.SX.sym("zs", plant.nz)
    t = ca.SX.sym("t")
    theta = ca.SX.sym("theta", s.n_theta)
    w = ca.SX.sym("w", s.n_u)
    d = s.scenario.input_exprs(t, theta[:s.n_scenario], w)
    named = {plant.input_names[0]: d["command"], "x_rod": d["x_rod"], "v_rod": d["v_rod"], "a_rod": d["a_rod"]}
    u_plain = plant.input_vector(**named)
    inputs = ca.Function("inputs", [t, theta, w], [u_plain])
    x = xs * ca.DM(plant.x_scale)
    z = zs * ca.DM(plant.z_scale)
    dae = {}
    u = u_plain
    if s.compensator is not None:
        if "V_ff" not in plant.input_names:
            raise InputError("a feedforward compensator needs the closed-loop plant (its V_ff input)")
        # common subexpressions merged: a compensator evaluates the chamber equations at several trial points
        ff = ca.cse(s.compensator.v_ff(plant, plant.x, plant.z, {**d, "t": t}, t, theta[s.n_scenario:]))
        ff_fun = ca.Function("ff", [t, theta, w, plant.x, plant.z, plant.p], [ff])
        u = plant.input_vector(**named, V_ff=ff_fun(t, theta, w, x, z, plant.p))
        dae["ff"] = ff_fun
    ode, alg, _ = plant.f(x, z, u, plant.p)
    pf = ca.vertcat(plant.p, theta)
    # common subexpressions merged once here: fewer operations in every residual and Jacobian IDAS evaluates
    dae.update({"x": xs, "z": zs, "p": pf, "t": t, "u": w, "ode": ca.cse(ode / ca.DM(plant.x_scale)),
                "alg": ca.cse(alg)})
    return dae, inputs


def eliminate_affine_z(ode, alg, zs):
    """Substitute ``z`` solved from an algebraic residual that is affine in it (one exact Newton step).

    Returns ``(ode(x), z(x))``; ``z(x)`` is None when there is no algebraic variable.
    """
    if zs.numel() == 0:
        return ode, None
    gz = ca.jacobian(alg, zs)
    if ca.depends_on(gz, zs):
        raise InputError("the algebraic equation is not affine in z; use IDAS")
    z0 = ca.DM.zeros(zs.numel())
    zsol = z0 - ca.solve(ca.substitute(gz, zs, z0), ca.substitute(alg, zs, z0))
    return ca.substitute(ode, zs, zsol), zsol


def explicit_ode(plant: Plant, scenario: Scenario):
    """The scaled DAE as an explicit ODE for other integrators (scipy's ``solve_ivp``).

    The algebraic residual of the rigid plant is affine in ``z`` (``z = F_e``), so one
    Newton step from ``z = 0`` eliminates it exactly. Returns Functions
    ``rhs(t, xs, p[, w]) -> dxs/dt`` and ``jac(t, xs, p[, w]) -> d(dxs/dt)/dxs`` (scaled states; ``w``, for a
    scenario with sampled signals only, their piecewise input at ``t``, :meth:`Scenario.u_columns`).
    """
    return _explicit_ode(plant, ByStructure(scenario))


@built_once(maxsize=32)
def _explicit_ode(plant: Plant, s: ByStructure):
    dae, _ = structure_dae(plant, s)
    xs, zs, t, pf, w = dae["x"], dae["z"], dae["t"], dae["p"], dae["u"]
    ode, _ = eliminate_affine_z(dae["ode"], dae["alg"], zs)
    ins, names = ([t, xs, pf, w], ["t", "xs", "p", "w"]) if s.n_u else ([t, xs, pf], ["t", "xs", "p"])
    rhs = ca.Function("rhs", ins, [ode], names, ["xdot"])
    jac = ca.Function("rhs_jac", ins, [ca.jacobian(ode, xs)], names, ["J"])
    return rhs, jac


def stretch_integrator(plant: Plant, scenario: Scenario, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, *,
                       jit: bool = True, compensator=None):
    """IDAS over an interval ``[t_k, t_k + h]`` of any length: the DAE in the stretched time ``s = (t - t_k)/h``
    over ``[0, 1]``, parameters ``[p, theta, t_k, h]`` (built once per structure). A sampled-data loop's period where
    its Radau steps do not converge (:mod:`pneuforce.analysis.periods`), and the reference the tests hold them to;
    ``jit``: the integrator compiled as a whole where there is a C compiler (docs/conventions.md U10)."""
    return _stretch_integrator(plant, ByStructure(scenario, compensator), float(rtol), float(atol),
                               bool(jit) and jit_available())


@built_once(maxsize=16)
def _stretch_integrator(plant: Plant, s: ByStructure, rtol: float, atol: float, jit: bool = False):
    dae, _ = structure_dae(plant, s)
    tk, h, tau = ca.SX.sym("t_k"), ca.SX.sym("h"), ca.SX.sym("s")
    sub = dict(dae)
    sub["ode"] = h * ca.substitute(dae["ode"], dae["t"], tk + h * tau)
    sub["alg"] = ca.substitute(dae["alg"], dae["t"], tk + h * tau)
    sub["t"] = tau
    sub["p"] = ca.vertcat(dae["p"], tk, h)
    sub.pop("ff", None)
    if not s.n_u:
        sub.pop("u", None)
    return build_integrator("stretch", "idas", sub, 0.0, 1.0, sundials_options(rtol, atol, 0.0, nx=plant.nx), jit)


def integrable(dae: dict) -> dict:
    """The DAE dict as ``casadi.integrator`` takes it (without the feedforward Function; ``u`` only when a signal
    is sampled)."""
    return {k: v for k, v in dae.items() if k != "ff" and not (k == "u" and v.numel() == 0)}


#: from this many states on IDAS's Newton systems are solved by sparse LU (CasADi's csparse) instead of its
#: default sparse QR: a plant with connecting lines (53 states) ran 12-30 % faster (BENCHMARKS.md), the
#: 13-state plant 10 % slower
SPARSE_LU_STATES = 30


def sundials_options(rtol, atol, max_step, max_num_steps=200000, nx: int = 0, sens_err: bool = True, dae: bool = True):
    """The SUNDIALS options of the toolkit's integrators; ``sens_err=False``: the Gauss-Newton settings of
    :func:`simulator` (forward sensitivities out of the error test, no second-order correction); ``dae=False``:
    for CVODES (no consistent initial algebraic variables to compute)."""
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_num_steps, "show_eval_warnings": False}
    if dae:
        opts["calc_ic"] = True
    if max_step:
        opts["max_step_size"] = max_step
    if nx >= SPARSE_LU_STATES:
        opts["linear_solver"] = "csparse"
    if not sens_err:
        opts["fsens_err_con"] = False
        opts["second_order_correction"] = False
    return opts
