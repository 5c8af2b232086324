"""Simulation of the nonlinear plant with IDAS (CasADi), one call for the whole output grid.

The integrator sees the plant in scaled variables (:attr:`Plant.x_scale`), with the
bench parameters and the scenario's signal parameters as its parameter vector, so one
integrator per plant structure, signal kind and output grid serves every bench and
every amplitude or frequency: the caches are keyed on the scenario's structure, never on
its values (:func:`simulator`).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .. import threads
from ..errors import InputError, renamed
from ..fastcall import BufferedCall, buffered
from ..jit import build_integrator, jit_available, jit_directory, jit_options
from ..model.params import Bench, require_bench
from ..model.plant import Plant, plant_for
from ..model.sampled import integration_grid
from ..model.signals import Scenario
from ..threads import built_once
from .operating import consistent_z
from .simcheck import check_run_memory, check_sampled_span, check_scenario, initial_state, output_grid
from .simfailure import locate_failure
from .simresult import SimulationResult, outputs_on_grid

__all__ = ["SimulationResult", "simulate", "simulator", "ode_simulator", "dae_functions", "explicit_ode",
           "stretch_integrator", "ByStructure", "piece_simulator", "grid_pieces",
           "eliminate_affine_z", "compiled_core", "jit_available",
           "jit_directory", "jit_options"]

#: IDAS's default tolerances: relative, and absolute on the scaled states
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-7  # on the scaled states (order one): 0.01 Pa, 1e-4 N, ...
#: integration grids longer than this many points are integrated in pieces of at most :data:`PIECE_POINTS`
#: points, each on an integrator and buffers of its own, freed after the piece (docs/signals.md S3)
LONG_GRID = 20_000
PIECE_POINTS = 10_000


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
    return _dae_functions(plant, ByStructure(scenario, compensator))


@built_once(maxsize=64)
def _dae_functions(plant: Plant, s: ByStructure):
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
    dae, _ = _dae_functions(plant, s)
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
    dae, _ = _dae_functions(plant, s)
    tk, h, tau = ca.SX.sym("t_k"), ca.SX.sym("h"), ca.SX.sym("s")
    sub = dict(dae)
    sub["ode"] = h * ca.substitute(dae["ode"], dae["t"], tk + h * tau)
    sub["alg"] = ca.substitute(dae["alg"], dae["t"], tk + h * tau)
    sub["t"] = tau
    sub["p"] = ca.vertcat(dae["p"], tk, h)
    sub.pop("ff", None)
    if not s.n_u:
        sub.pop("u", None)
    return build_integrator("stretch", "idas", sub, 0.0, 1.0, _options(rtol, atol, 0.0, nx=plant.nx), jit)


def _integrable(dae: dict) -> dict:
    """The DAE dict as ``casadi.integrator`` takes it (without the feedforward Function; ``u`` only when a signal
    is sampled)."""
    return {k: v for k, v in dae.items() if k != "ff" and not (k == "u" and v.numel() == 0)}


#: from this many states on IDAS's Newton systems are solved by sparse LU (CasADi's csparse) instead of its
#: default sparse QR: a plant with connecting lines (53 states) ran 12-30 % faster (BENCHMARKS.md), the
#: 13-state plant 10 % slower
SPARSE_LU_STATES = 30


def _options(rtol, atol, max_step, max_num_steps=200000, nx: int = 0, sens_err: bool = True, dae: bool = True):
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


def simulator(plant: Plant, scenario: Scenario, grid, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
              max_step: float = 0.0, max_num_steps: int = 200000, compensator=None,
              sensitivity_error_control: bool = True, jit: bool | str = False):
    """The IDAS integrator for one plant, scenario structure and output grid (built once, any signal values).

    ``sensitivity_error_control=False`` leaves forward sensitivities out of IDAS's error test (they then
    follow the states' steps) and solves their Newton systems with the states' Jacobian alone (CasADi's
    ``second_order_correction`` off): for a Gauss-Newton Jacobian, several times faster with the
    sensitivities still close to a tight-tolerance reference (tests/test_calibrate.py holds the accuracy,
    BENCHMARKS.md "Calibration" the speed). ``jit`` compiles with the system C compiler (CasADi's just-in-time option);
    without a compiler it is ignored:

    * ``True`` or ``"structure"``: the whole DAE of the scenario's structure, the signals' expressions
      included, once per structure (its cost and gain: BENCHMARKS.md, "Load simulation"). A sampled signal's
      samples are the integrator's input, not part of the structure (docs/signals.md S1): recordings of one
      shape share the compiled code.
    * ``"plant"``: the plant once per plant and process (:func:`compiled_core`; a compensator's feedforward once
      per structure), its inputs an argument evaluated by CasADi's virtual machine: every scenario and recording
      shares the code. Each evaluation pays a call through the virtual machine, which the compiled derivatives of
      forward sensitivities repay; in a plain simulation it may or may not (BENCHMARKS.md, "Calibration" and
      "Load simulation").
    """
    return _simulator(plant, ByStructure(scenario, compensator), _Grid(grid), float(rtol),
                      float(atol), float(max_step), int(max_num_steps), bool(sensitivity_error_control),
                      _jit_mode(jit))


def _jit_mode(jit) -> bool | str:
    """:func:`simulator`'s ``jit`` as False, ``"structure"`` or ``"plant"`` (False without a C compiler)."""
    mode = {False: False, None: False, True: "structure", "structure": "structure", "plant": "plant"}.get(jit)
    if mode is None:
        raise InputError(f"jit = {jit!r}: False, True ('structure') or 'plant'")
    return mode if jit_available() else False


class _Grid:
    """An output grid as a cache key: its float64 bytes (8 bytes a point; a tuple of Python floats took 32 and is
    what the cache kept for each long recording's grid)."""

    __slots__ = ("values", "_key")

    def __init__(self, grid):
        self.values = np.array(grid, dtype=float).ravel()
        self._key = self.values.tobytes()

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other) -> bool:
        return isinstance(other, _Grid) and self._key == other._key


@built_once(maxsize=16)
def compiled_core(plant: Plant) -> ca.Function:
    """The plant's scaled DAE residual ``(xs, zs, u, p) -> (ode, alg)`` compiled to machine code, once per plant.

    The inputs ``u`` (the command and the rod motion) are an argument, not expressions of time: one compiled
    Function serves every scenario of the plant, whatever its signals -- a recording's samples included, which
    would otherwise be baked into the code and cost a compilation per recording (BENCHMARKS.md "Calibration").
    Its derivatives (the Jacobian IDAS's Newton iterations need and the forward directions of its sensitivity
    equations) are compiled by CasADi the first time an integrator asks for them.
    """
    xs = ca.SX.sym("xs", plant.nx)
    zs = ca.SX.sym("zs", plant.nz)
    u = ca.SX.sym("u", plant.u.numel())
    ode, alg, _ = plant.f(xs * ca.DM(plant.x_scale), zs * ca.DM(plant.z_scale), u, plant.p)
    return ca.Function("dae_core", [xs, zs, u, plant.p], [ca.cse(ode / ca.DM(plant.x_scale)), ca.cse(alg)],
                       ["xs", "zs", "u", "p"], ["ode", "alg"], jit_options())


def _compiled_dae(plant: Plant, s: ByStructure) -> dict:
    """The DAE of :func:`dae_functions` (same variables, same parameter vector) as calls of compiled code: the
    plant once per plant (:func:`compiled_core`), a feedforward compensator once per structure; the scenario's
    inputs are evaluated by CasADi's virtual machine."""
    _, inputs = _dae_functions(plant, s)
    xs, zs, t = ca.MX.sym("xs", plant.nx), ca.MX.sym("zs", plant.nz), ca.MX.sym("t")
    p, theta, w = ca.MX.sym("p", plant.p.numel()), ca.MX.sym("theta", s.n_theta), ca.MX.sym("w", s.n_u)
    u = inputs(t, theta, w)
    if s.compensator is not None:  # V_ff, zero in the scenario's inputs, is the compensator's output
        e = np.zeros(plant.u.numel())
        e[plant.input_names.index("V_ff")] = 1.0
        u = u + ca.DM(e) * _compiled_feedforward(plant, s)(t, theta, w, xs * ca.DM(plant.x_scale),
                                                            zs * ca.DM(plant.z_scale), p)
    ode, alg = compiled_core(plant)(xs, zs, u, p)
    return {"x": xs, "z": zs, "t": t, "p": ca.vertcat(p, theta), "u": w, "ode": ode, "alg": alg}


@built_once(maxsize=32)
def _compiled_feedforward(plant: Plant, s: ByStructure) -> ca.Function:
    """The compensator's ``ff(t, theta, w, x, z, p) -> V_ff`` of :func:`dae_functions`, compiled."""
    ff = _dae_functions(plant, s)[0]["ff"]
    ins = ff.sx_in()
    return ca.Function("ff_compiled", ins, ff.call(ins), ff.name_in(), ff.name_out(), jit_options())


def _build_simulator(plant: Plant, s: ByStructure, grid: np.ndarray, rtol: float, atol: float, max_step: float,
                     max_num_steps: int, sens_err: bool = True, jit: bool | str = False):
    grid = np.asarray(grid, float).tolist()
    dae, _ = _dae_functions(plant, s)
    opts = _options(rtol, atol, max_step, max_num_steps, nx=plant.nx, sens_err=sens_err)
    if jit == "plant":  # the plant compiled once, the inputs an argument of it
        dae = _compiled_dae(plant, s)
    return build_integrator("sim", "idas", _integrable(dae), grid[0], grid, opts, jit == "structure")


@built_once(maxsize=64)
def _simulator(plant: Plant, s: ByStructure, g: _Grid, rtol: float, atol: float, max_step: float,
               max_num_steps: int, sens_err: bool = True, jit: bool | str = False):
    return _build_simulator(plant, s, g.values, rtol, atol, max_step, max_num_steps, sens_err, jit)


def ode_simulator(plant: Plant, scenario: Scenario, grid, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                  max_step: float = 0.0, max_num_steps: int = 200000, sensitivity_error_control: bool = True,
                  jit: bool = False):
    """CVODES on the plant's DAE with its algebraic variable eliminated (:func:`eliminate_affine_z`: the residual
    is affine in ``z``, so the ODE is exact), for one plant, scenario structure and output grid (built once);
    inputs ``x0`` (scaled states), ``p`` (as :func:`simulator`'s) and ``u`` where a signal is sampled, output
    ``xf`` on the grid. None where the algebraic equation is not affine in ``z`` (then :func:`simulator`).

    Why a second integrator: with forward sensitivities of a few parameters over a long recording (a calibration's
    Jacobian), CVODES on the ODE cost 0.57-0.72x of IDAS on the DAE (a 2 s rod-sine recording, five directions,
    both compiled: 356 ms against 498 ms), the trajectories within 2e-7 of each other's range at rtol 1e-8
    (tests/test_calibrate.py; BENCHMARKS.md "Calibration"). ``sensitivity_error_control`` and ``jit`` (True: the
    whole ODE compiled where there is a C compiler) as :func:`simulator`'s.
    """
    return _ode_simulator(plant, ByStructure(scenario), _Grid(grid), float(rtol), float(atol), float(max_step),
                          int(max_num_steps), bool(sensitivity_error_control), bool(jit) and jit_available())


@built_once(maxsize=64)
def _ode_simulator(plant: Plant, s: ByStructure, g: _Grid, rtol: float, atol: float, max_step: float,
                   max_num_steps: int, sens_err: bool, jit: bool):
    dae, _ = _dae_functions(plant, s)
    try:
        ode, _ = eliminate_affine_z(dae["ode"], dae["alg"], dae["z"])
    except InputError:
        return None
    opts = _options(rtol, atol, max_step, max_num_steps, nx=plant.nx, sens_err=sens_err, dae=False)
    d = {"x": dae["x"], "t": dae["t"], "p": dae["p"], "ode": ode}
    if dae["u"].numel():
        d["u"] = dae["u"]
    grid = g.values.tolist()
    return build_integrator("ode_sim", "cvodes", d, grid[0], grid, opts, jit)


def _start(bench: Bench, plant: Plant, scenario: Scenario, compensator, t, x0, p):
    """What a run starts from, checked: the scenario's (and the compensator's) parameters, the DAE and its inputs'
    Function, the scenario against the bench (spans, stroke, capacity: its warnings), the initial state and its
    consistent algebraic variables."""
    theta = scenario.params()
    if compensator is not None:
        theta = np.concatenate([theta, compensator.params()])
    if not np.all(np.isfinite(theta)):
        raise InputError(f"the scenario has a non-finite value: {scenario!r}")
    dae, inputs_fun = dae_functions(plant, scenario, compensator)
    if scenario.n_u:
        check_sampled_span(scenario, t)
    u0 = np.asarray(inputs_fun(t[0], theta, scenario.u_columns(t[:1]))).ravel()
    warnings = check_scenario(bench, plant, scenario, inputs_fun, theta, t)
    x_init = initial_state(bench, plant, x0, u0)
    return theta, dae, inputs_fun, warnings, x_init, consistent_z(plant, x_init, u0, p)


def simulate(
    bench: Bench,
    scenario: Scenario,
    duration: float | None = None,
    *,
    dt: float | None = None,
    t: np.ndarray | None = None,
    loop: str = "closed",
    plant: Plant | None = None,
    x0: np.ndarray | dict | None = None,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_step: float = 0.0,
    max_num_steps: int = 200000,
    compensator=None,
    jit: bool | str = False,
    t_end: float | None = None,
    method: str = "idas",
) -> SimulationResult:
    """Simulate the nonlinear plant over an output grid.

    Parameters
    ----------
    bench : Bench
    scenario : Scenario
        The loop input (``F_set`` [N] in closed loop, ``V_ref`` [V] in open loop) and
        the rod motion.
    duration : float
        Simulated time [s] from 0 (``t_end``: its old name, deprecated for one release).
    dt : float, optional
        Output step [s] (default: ``duration/2000``). Ignored when ``t`` is given.
    t : array, optional
        Explicit output grid [s], starting at 0.
    loop : {"closed", "open"}
    plant : Plant, optional
        A plant structure (default: the one the bench calls for, ISO 6358 orifices).
    x0 : array or dict, optional
        Initial states [SI] (array in the plant's order, or a dict of some states on top
        of the default). Default: the blocked-rod equilibrium (:func:`trim`) that
        holds the initial command (closed loop: ``F_set(0)``; open loop: the force of
        the valve closed at ``P1 + P2 = P_s + P_d``).
    rtol, atol : float
        IDAS tolerances; ``atol`` applies to the scaled states.
    max_step : float
        IDAS maximum step [s] (0: no limit).
    max_num_steps : int
        IDAS step budget per output interval.
    compensator : optional
        A feedforward of the rod motion added to the PI's output (closed loop only), e.g.
        :class:`pneuforce.control.compensators.FlowFeedforward`; its signal is the output ``V_ff``.
    jit : bool or str
        Compile the DAE with the system C compiler (``True`` or ``"structure"``, or ``"plant"``; see
        :func:`simulator`): for long or repeated runs of one structure; the results are those of the interpreted
        DAE to the integration's tolerance (the operations run in another order).
    method : {"idas", "radau"}
        The integrator: IDAS over the whole grid, or Radau IIA interval by interval of the integration grid, many
        intervals in one compiled call (:mod:`pneuforce.analysis.radau_run`, docs/signals.md S6): for sampled
        signals with a stop every millisecond, where IDAS's history breaks at every stop; the same tolerances.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        IDAS failed; the error gives the last time reached, the state there and the
        partial result up to it.

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> from pneuforce.model.signals import Scenario, Step
    >>> res = simulate(load_bench("bertolino2025"), Scenario(Step(final=1000.0, t_step=0.01)), 3.0)
    >>> bool(abs(res["F_e"][-1] - 1000.0) < 1.0)
    True
    """
    t_end = renamed("t_end", "duration", t_end, duration, "simulate")
    require_bench(bench, "simulate")
    if not isinstance(scenario, Scenario):
        raise InputError(f"simulate: scenario = {scenario!r} is a {type(scenario).__name__}, not a Scenario; e.g. "
                         "Scenario(Step(final=1000.0, t_step=0.01))")
    plant = plant or plant_for(bench, loop=loop)
    p = plant.param_vector(bench)
    t = output_grid(t, t_end, dt)
    given, scenario = scenario, _as_run(scenario, compensator)  # the result records the scenario as given
    theta, dae, inputs_fun, warnings, x_init, z_init = _start(bench, plant, scenario, compensator, t, x0, p)
    tg, out = integration_grid(t, scenario.knots())
    check_run_memory(plant, tg.size, t.size)
    tols = (rtol, atol, _sampled_max_step(max_step, scenario), max_num_steps)
    stats = None
    tic = time.perf_counter()
    if _method(method) == "radau":
        from .radau_run import run_radau

        xs, zs, stats = run_radau(bench, plant, scenario, compensator, t, tg, out, x_init, (p, theta), inputs_fun,
                                  (rtol, atol), bool(jit) and jit_available(), tic)
    else:
        integ = simulator(plant, scenario, tg, *tols, compensator, jit=jit) if tg.size <= LONG_GRID else None
        xs, zs = _run(integ, bench, plant, scenario, compensator, t, tg, out, (x_init, z_init), (p, theta),
                      inputs_fun, tols, jit, tic)
    wall = time.perf_counter() - tic
    sig = outputs_on_grid(plant, xs, zs, t, theta, p, inputs_fun, dae.get("ff"), scenario.u_columns(t))
    return SimulationResult(t, sig, bench, given, wall, meta=_result_meta(given, warnings, stats))


def _as_run(scenario: Scenario, compensator) -> Scenario:
    """The scenario as the run integrates it: with the late copy of a sampled rod motion when the compensator reads
    the motion late (its ``delay`` [s], docs/signals.md S4)."""
    return scenario.with_late_rod(float(getattr(compensator, "delay", 0.0) or 0.0))


#: the integrators :func:`simulate` offers
METHODS = ("idas", "radau")


def _method(method: str) -> str:
    if method not in METHODS:
        raise InputError(f"simulate: method = {method!r} is not an integrator here; allowed: "
                         f"{', '.join(map(repr, METHODS))}")
    return method


def _result_meta(scenario: Scenario, warnings: list, stats: dict | None = None) -> dict:
    """What a result records beside its signals: the scenario's warnings, for sampled signals how each was rebuilt
    between its samples (docs/signals.md S2), and for a run by Radau IIA its intervals' halvings (``integrator``)."""
    meta = {"warnings": warnings}
    if stats is not None:
        meta["integrator"] = {"method": "radau", **stats}
    if scenario.n_u:
        meta["interpolation"] = {name: part.interpolation for name, part in
                                 (("command", scenario.command), ("rod", scenario.rod)) if part.n_u}
    return meta


def _run(integ, bench, plant, scenario, compensator, t, tg, out, start, params, inputs_fun, tols, jit, tic):
    """The run over the integration grid ``tg``: by ``integ`` at once, or, when ``integ`` is None (a grid of more
    than :data:`LONG_GRID` points), piece by piece (:func:`grid_pieces`), each piece on an integrator built for it
    and freed with it, started from the state the piece before ended in (docs/signals.md S3). The scaled states
    and algebraic variables at the output times ``t``; a failure located within its piece (SimulationError)."""
    x_init, z_init = start
    p, theta = params
    pf = np.concatenate([p, theta])
    xs, zs = np.empty((plant.nx, t.size)), np.empty((plant.nz, t.size))
    done = 0  # outputs filled
    for a, b in grid_pieces(tg.size, out):
        k = int(np.searchsorted(out, b))  # the output index of the piece's last point
        piece = integ if integ is not None else piece_simulator(plant, scenario, tg[a:b + 1], tols, compensator, jit)
        try:
            xp, zp = _integrate(piece, plant, scenario, tg[a:b + 1], out[done:k + 1] - a, x_init, z_init, pf,
                                kept=integ is not None)
        except RuntimeError as exc:
            locate_failure(plant, scenario, theta, t[done:], x_init, z_init, p, tols, bench, exc, inputs_fun,
                           time.perf_counter() - tic,
                           lambda g: piece_simulator(plant, scenario, g, tols, compensator, False),
                           dae_functions(plant, scenario, compensator)[0].get("ff"),
                           (t[:done], xs[:, :done], zs[:, :done]) if done else None)
            raise  # pragma: no cover - locate_failure always raises
        xs[:, done:k + 1], zs[:, done:k + 1] = xp, zp
        x_init, z_init = xp[:, -1] * plant.x_scale, zp[:, -1] * plant.z_scale
        done = k  # the next piece starts at this output point
        del piece, xp, zp
    return xs, zs


def _integrate(integ, plant: Plant, scenario: Scenario, tg, out, x_init, z_init, pf, kept: bool = True):
    """One IDAS run over the integration grid ``tg``: the scaled states and algebraic variables at the output
    points ``out`` (scaled, as IDAS holds them); ``RuntimeError`` when IDAS fails or returns a non-finite state.
    ``kept``: the integrator is a cached one, whose buffers are kept for its next run (pneuforce.fastcall); a
    piece's integrator of a long grid is not, and its buffers (the inputs and every state at every point) go with
    the call."""
    args = {"u": scenario.integrator_u(tg)} if scenario.n_u else {}
    call = buffered(integ) if kept else BufferedCall(integ)
    r = call(x0=x_init / plant.x_scale, z0=z_init / plant.z_scale if plant.nz else [], p=pf, copy=False, **args)
    del args
    xs = r["xf"][:, out]  # copies: the views in r are the buffers'
    zs = r["zf"][:, out] if plant.nz else np.zeros((0, len(out)))
    del r, call
    if not np.all(np.isfinite(xs)):
        raise RuntimeError("non-finite state in the IDAS output")
    return xs, zs


def grid_pieces(n: int, out: np.ndarray, limit: int | None = None) -> list[tuple[int, int]]:
    """The pieces ``(first, last)`` an integration grid of ``n`` points is integrated in: the whole grid up to
    :data:`LONG_GRID` points, else pieces of at most ``limit`` (:data:`PIECE_POINTS`) points that meet at output
    points ``out`` (a piece reaches the next output point when none falls within the limit)."""
    if n <= LONG_GRID:
        return [(0, n - 1)]
    limit = PIECE_POINTS if limit is None else limit
    pieces, a = [], 0
    while a < n - 1:
        j = int(np.searchsorted(out, a + limit - 1, side="right")) - 1
        b = int(out[j]) if out[j] > a else int(out[np.searchsorted(out, a, side="right")])
        pieces.append((a, b))
        a = b
    return pieces


def piece_simulator(plant: Plant, scenario: Scenario, grid: np.ndarray, tols: tuple, compensator, jit):
    """An integrator over ``grid`` built as :func:`simulator` builds it (the same DAE and options; ``tols``: ``rtol,
    atol, max_step, max_num_steps``) but not kept: one piece of a long grid, or a prefix of a failed run's grid
    (:mod:`pneuforce.analysis.simfailure`). It holds memory in proportion to its grid (CasADi's dense patterns of
    the inputs and outputs, about 27 integers a point for the 13-state plant) until it is dropped."""
    with threads.BUILD_LOCK:  # read at call time: a forked child has its own
        return _build_simulator(plant, ByStructure(scenario, compensator), grid, *map(float, tols[:3]),
                                int(tols[3]), True, _jit_mode(jit))


def _sampled_max_step(max_step: float, scenario: Scenario) -> float:
    """The caller's step limit, tightened to what the sampled signals allow (0: none), docs/signals.md S1."""
    limit = scenario.max_step()
    if not limit:
        return max_step
    return min(max_step, limit) if max_step else limit
