"""What :func:`~pneuforce.analysis.simulate.simulate` checks before it integrates: the output grid, the initial
state against the physics, the span of the sampled signals, the rod against the stroke and the valve's capacity.
"""

from __future__ import annotations

import math

import numpy as np

from ..budget import MAX_SAMPLES, check_count, check_memory
from ..errors import InputError, OperatingPointError, suggest
from ..model.params import Bench
from ..model.plant import Plant
from ..model.signals import Scenario
from ..specfile import quantity
from .capacity import valve_limits
from .operating import blocked_force, trim
from .simresult import MAP_CHUNK, on_columns

__all__ = ["MAX_GRID_POINTS", "output_grid", "check_run_memory", "initial_state", "check_physical",
           "check_sampled_span", "check_scenario"]

#: the longest run the API takes [s], as ``simulate --duration`` (an hour of simulated time)
MAX_DURATION = 3600.0

#: the largest output grid a simulation accepts: about 40 signals of 8 bytes each per point, 0.3 GB
MAX_GRID_POINTS = MAX_SAMPLES


def output_grid(t, t_end, dt) -> np.ndarray:
    """The output grid: ``t`` as given, or ``0, dt, ..`` up to ``t_end`` [s] (``dt`` default ``t_end/2000``);
    checked: 1-D, finite, increasing, within :data:`MAX_GRID_POINTS`."""
    if t is None:
        # the command line's door: a number in s or a unit string, the same range and words as --duration and --dt
        t_end = quantity("duration", t_end, "s", 0.0, MAX_DURATION, lo_open=True)
        if dt is not None:
            dt = quantity("dt", dt, "s", 0.0, MAX_DURATION, lo_open=True)
        dt = dt or t_end / 2000.0
        if dt > t_end:
            raise InputError(f"dt = {dt:g} s is longer than duration = {t_end:g} s: the output grid needs two points "
                             f"or more; allowed dt in (0, {t_end:g}] s")
        n = int(round(t_end / dt))
        check_count("output points", n + 1, MAX_GRID_POINTS, f"duration {t_end:g} s / dt {dt:g} s",
                    f"dt >= {t_end / (MAX_GRID_POINTS - 1):.3g} s fits this duration")
        t = np.linspace(0.0, n * dt, n + 1)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError("the output grid t must be 1-D, finite, strictly increasing, with >= 2 points")
    if t.size > MAX_GRID_POINTS:
        raise InputError(f"the output grid has {t.size} points; at most {MAX_GRID_POINTS:.0e}")
    return t


#: arrays a simulation holds per point and signal on the way (the integrator's output, the signals evaluated in
#: chunks, the result's columns), a rounded-up count
COPIES = 3


def check_run_memory(plant: Plant, n_integration: int, n_output: int) -> None:
    """Refuse a simulation whose arrays would not fit the memory budget (docs/conventions.md U8): the states
    over the integration grid, the signals over the output grid, :data:`COPIES` copies of each."""
    n_x = len(plant.state_names) + len(plant.alg_names)
    n_sig = len(plant.output_names) + len(plant.input_names)
    nbytes = 8.0 * COPIES * (n_integration * n_x + n_output * (n_sig + n_x))
    check_memory("the simulation", nbytes, f"{n_integration:,} integration points x {n_x} states and "
                 f"{n_output:,} output points x {n_sig + n_x} signals, 8 B each, {COPIES} copies",
                 "a larger dt or a shorter duration")


def initial_state(bench: Bench, plant: Plant, x0, u0) -> np.ndarray:
    """``x0`` as given (an array in the plant's order), or the blocked-rod equilibrium holding the initial
    command with the states of a dict ``x0`` on top (closed loop: ``F_set(0)``; open loop: the valve closed)."""
    if x0 is None or isinstance(x0, dict):
        if plant.options.loop == "closed":
            u_named = dict(zip(plant.input_names, u0.tolist(), strict=True))
            op = trim(bench, u_named["F_set"], u_named["x_rod"], plant=plant)
        else:
            op = trim(bench, 0.0, float(u0[plant.input_names.index("x_rod")]), loop="open", plant=plant)
        x_init = op.x.copy()
        if isinstance(x0, dict):
            for k, v in x0.items():
                if k not in plant.state_names:
                    raise InputError(f"x0: no state {k!r}{suggest(k, plant.state_names)} (states: "
                                     f"{', '.join(plant.state_names)})")
                x_init[plant.state_names.index(k)] = v
    else:
        x_init = np.asarray(x0, dtype=float).ravel()
        if x_init.size != plant.nx:
            raise InputError(f"x0 has {x_init.size} entries; expected {plant.nx} ({', '.join(plant.state_names)})")
    check_physical(bench, plant, x_init)
    return x_init


def check_physical(bench: Bench, plant: Plant, x) -> None:
    """``InputError`` for an initial state the physics does not allow: a non-finite value, a chamber or line
    pressure outside [P_d, P_s] (exhaust to supply), a temperature <= 0 K, a piston beyond the stroke."""
    named = dict(zip(plant.state_names, np.asarray(x, float).tolist(), strict=True))
    for k, v in named.items():
        if not math.isfinite(v):
            raise InputError(f"x0: {k} = {v!r}: must be finite")
    P_hi = max(bench.P_s, bench.P_res) if plant.options.regulated else bench.P_s
    for k, v in named.items():
        if (k in ("P1", "P2") or k.startswith(("P1_l", "P2_l", "Ps_l", "P_sup", "P_res"))) and not (
                bench.P_d <= v <= P_hi):
            raise InputError(f"x0: {k} = {v:g} Pa: a pressure of the pneumatics lies within [P_d, "
                             f"{'P_res' if P_hi > bench.P_s else 'P_s'}] = [{bench.P_d:g}, {P_hi:g}] Pa (exhaust to "
                             "supply)")
        if k in ("T1", "T2") and not v > 0:
            raise InputError(f"x0: {k} = {v:g} K: a temperature is > 0 K")
    if "x_p" in named:
        bench.check_stroke(named["x_p"])


def check_sampled_span(scenario: Scenario, t) -> None:
    """A sampled rod motion must cover the run (unless it ends at rest); a sampled command may be held at its end
    (a setpoint kept, documented) but must not begin late."""
    if scenario.rod.n_u:
        scenario.rod.check_covers(float(t[0]), float(t[-1]), "the sampled rod motion")
    if scenario.command.n_u:
        scenario.command.check_covers(float(t[0]), float(t[-1]), "the sampled command", hold_end=True)


def check_scenario(bench: Bench, plant: Plant, scenario: Scenario, inputs_fun, theta, t) -> list[str]:
    """Refuse a rod motion that leaves the stroke; warn of a setpoint the bench cannot hold.

    The signals are evaluated on the output grid (and midway between its points, and at the samples of a
    sampled signal) through the same CasADi Function the integrator sees.
    """
    parts = scenario.sampled_parts()
    kn = np.concatenate([s.samples.t for s in parts]) if parts else None
    tt = np.concatenate([t, 0.5 * (t[1:] + t[:-1])] + ([kn[(kn >= t[0]) & (kn <= t[-1])]] if kn is not None else []))
    th = np.asarray(theta).reshape(-1, 1)
    U = np.hstack([on_columns(inputs_fun, tt[lo:lo + MAP_CHUNK].reshape(1, -1), th,
                              scenario.u_columns(tt[lo:lo + MAP_CHUNK])) for lo in range(0, tt.size, MAP_CHUNK)])
    x_rod = U[plant.input_names.index("x_rod")]
    bench.check_stroke(x_rod, tt)  # the one stroke check (Bench.check_stroke)
    warnings = []
    v_rod = U[plant.input_names.index("v_rod")]
    if np.max(np.abs(v_rod)) > 0 and not plant.options.compliant:
        F0 = float(U[plant.input_names.index("F_set"), 0]) if plant.options.loop == "closed" else 0.0
        try:
            cap = valve_limits(bench, F0, float(x_rod[0]))["speed_capacity_m_per_s"]
        except OperatingPointError:  # no blocked-rod trim at the initial command: nothing to compare with
            cap = math.inf
        if np.max(np.abs(v_rod)) > cap:
            warnings.append(f"the rod speed reaches {np.max(np.abs(v_rod)):.4g} m/s, beyond the {cap:.4g} m/s the "
                            "valve can feed at the operating pressures: the force cannot be held while it moves")
    if plant.options.loop == "open":
        V = U[plant.input_names.index("V_ref")]
        if np.max(np.abs(V)) > bench.V_max:
            order = np.argsort(tt)  # tt holds the grid, then its midpoints: the first crossing in time
            k = order[int(np.argmax(np.abs(V[order]) > bench.V_max))]
            peak = int(np.argmax(np.abs(V)))
            raise InputError(f"V_ref reaches {V[peak]:.6g} V (first beyond at t = {tt[k]:.6g} s), outside the "
                             f"valve's input range [-{bench.V_max:g}, {bench.V_max:g}] V (V_max)")
    if plant.options.loop == "closed":
        F = U[plant.input_names.index("F_set")]
        lo = blocked_force(bench, bench.P_d, bench.P_s)
        hi = blocked_force(bench, bench.P_s, bench.P_d)
        if F.max() >= hi or F.min() <= lo:
            worst = F.max() if F.max() >= hi else F.min()
            warnings.append(f"the setpoint reaches {worst:.6g} N, beyond the force the bench can hold at its supply "
                            f"pressure, ({lo:.6g}, {hi:.6g}) N: the valve saturates and the force cannot follow")
    return warnings
