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
from . import INTEGRATORS
from .dae import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    ByStructure,
    dae_functions,
    eliminate_affine_z,
    explicit_ode,
    integrable,
    stretch_integrator,
    structure_dae,
    sundials_options,
)
from .operating import consistent_z
from .radau_run import run_radau
from .simcheck import check_run_memory, check_sampled_span, check_scenario, initial_state, output_grid
from .simfailure import locate_failure
from .simresult import SimulationResult, outputs_on_grid

__all__ = ["SimulationResult", "simulate", "simulator", "ode_simulator", "dae_functions", "explicit_ode",
           "stretch_integrator", "ByStructure", "piece_simulator", "grid_pieces",
           "eliminate_affine_z", "compiled_core", "jit_available", "INTEGRATORS",
           "jit_directory", "jit_options"]

#: integration grids longer than this many points are integrated in pieces of at most :data:`PIECE_POINTS`
#: points, each on an integrator and buffers of its own, freed after the piece (docs/signals.md S3)
LONG_GRID = 20_000
PIECE_POINTS = 10_000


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
    _, inputs = structure_dae(plant, s)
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
    ff = structure_dae(plant, s)[0]["ff"]
    ins = ff.sx_in()
    return ca.Function("ff_compiled", ins, ff.call(ins), ff.name_in(), ff.name_out(), jit_options())


def _build_simulator(plant: Plant, s: ByStructure, grid: np.ndarray, rtol: float, atol: float, max_step: float,
                     max_num_steps: int, sens_err: bool = True, jit: bool | str = False):
    grid = np.asarray(grid, float).tolist()
    dae, _ = structure_dae(plant, s)
    opts = sundials_options(rtol, atol, max_step, max_num_steps, nx=plant.nx, sens_err=sens_err)
    if jit == "plant":  # the plant compiled once, the inputs an argument of it
        dae = _compiled_dae(plant, s)
    return build_integrator("sim", "idas", integrable(dae), grid[0], grid, opts, jit == "structure")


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
    dae, _ = structure_dae(plant, s)
    try:
        ode, _ = eliminate_affine_z(dae["ode"], dae["alg"], dae["z"])
    except InputError:
        return None
    opts = sundials_options(rtol, atol, max_step, max_num_steps, nx=plant.nx, sens_err=sens_err, dae=False)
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
    integrator: str = "idas",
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
    integrator : {"idas", "radau"}
        IDAS over the whole grid, or Radau IIA interval by interval of the integration grid, many
        intervals in one compiled call (:mod:`pneuforce.analysis.radau_run`, docs/signals.md S6): for sampled
        signals with a stop every millisecond, where IDAS's history breaks at every stop; the same ``rtol`` and
        ``atol`` (``max_step`` and ``max_num_steps`` are IDAS's: Radau IIA takes its steps per interval).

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
    _integrator(integrator)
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
    tic = time.perf_counter()
    xs, zs, stats = _integration(integrator, bench, plant, scenario, compensator, t, (tg, out), (x_init, z_init),
                                 (p, theta), inputs_fun, tols, jit, tic)
    wall = time.perf_counter() - tic
    sig = _grid_signals(plant, scenario, compensator, dae, xs, zs, t, (p, theta), inputs_fun, jit)
    return SimulationResult(t, sig, bench, given, wall, meta=_result_meta(given, warnings, stats))


def _integration(integrator, bench, plant, scenario, compensator, t, grid, start, params, inputs_fun, tols, jit, tic):
    """The run on the chosen integrator: IDAS over the integration grid (:func:`_run`) or Radau IIA interval by
    interval (:func:`~pneuforce.analysis.radau_run.run_radau`, which takes ``rtol`` and ``atol`` of ``tols``). The
    scaled states and algebraic variables at the output times and the Radau run's statistics (None on IDAS)."""
    tg, out = grid
    if integrator == "radau":
        return run_radau(bench, plant, scenario, compensator, t, tg, out, start[0], params, inputs_fun, tols[:2],
                         bool(jit) and jit_available(), tic)
    integ = simulator(plant, scenario, tg, *tols, compensator, jit=jit) if tg.size <= LONG_GRID else None
    xs, zs = _run(integ, bench, plant, scenario, compensator, t, tg, out, start, params, inputs_fun, tols, jit, tic)
    return xs, zs, None


def _grid_signals(plant, scenario, compensator, dae, xs, zs, t, params, inputs_fun, jit):
    """The named signals on the output grid; a compiled run's outputs and feedforward by compiled code too."""
    p, theta = params
    compiled = bool(jit) and jit_available()
    ff = (_compiled_feedforward(plant, ByStructure(scenario, compensator)) if compiled and "ff" in dae
          else dae.get("ff"))
    return outputs_on_grid(plant, xs, zs, t, theta, p, inputs_fun, ff, scenario.u_columns(t), compiled)


def _as_run(scenario: Scenario, compensator) -> Scenario:
    """The scenario as the run integrates it: with the late copy of a sampled rod motion when the compensator reads
    the motion late (its ``delay`` [s], docs/signals.md S4)."""
    return scenario.with_late_rod(float(getattr(compensator, "delay", 0.0) or 0.0))


#: the integrators :func:`simulate` offers (docs/signals.md S6)


def _integrator(name: str) -> str:
    if name not in INTEGRATORS:
        raise InputError(f"simulate: integrator = {name!r} is not one of {', '.join(map(repr, INTEGRATORS))}")
    return name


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
