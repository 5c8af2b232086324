"""What the valve can do for the pressure force: its slew rate and the rod speed it can feed.

:func:`pressure_force_rate` evaluates ``A1 dP1/dt - A2 dP2/dt`` through the plant's own chamber equations
with the spool held at a given conductance; :func:`valve_limits` takes it at a blocked-rod trim. The
load-simulation compensators invert the same function, :func:`pneuforce.simulate` warns of a rod motion
faster than the valve can feed, and the load simulation refuses one.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..model.params import Bench, piston_areas
from ..model.plant import Plant, plant_for
from ..threads import built_once
from .operating import trim

__all__ = ["reversal_surplus", "rate_limited", "seal_friction", "load_bounds", "pressure_force_rate", "valve_limits",
           "plant_param"]


def plant_param(plant: Plant, name: str):
    """The plant's symbol of one bench parameter."""
    return plant.p[plant.param_names.index(name)]


def pressure_force_rate(plant: Plant, x, z, u, C):
    """``A1 dP1/dt - A2 dP2/dt`` [N/s] of the plant with its valve conductance held at ``C`` [m^3/(s Pa)].

    The spool state ``Cv`` is set to ``C`` (at rest) and the chamber equations are those of
    :attr:`Plant.f`: the one place they are written.
    """
    i_c, i_cd = plant.state_names.index("Cv"), plant.state_names.index("Cv_dot")
    rows = [x[k] for k in range(plant.nx)]
    rows[i_c], rows[i_cd] = C, 0.0
    ode, _, _ = plant.f(ca.vertcat(*rows), z, u, plant.p)
    A1, A2 = piston_areas(plant_param(plant, "D"), plant_param(plant, "d_rod"))
    return A1 * ode[plant.state_names.index("P1")] - A2 * ode[plant.state_names.index("P2")]


@built_once(maxsize=8)
def _rates(plant: Plant) -> ca.Function:
    """``(x, z, x_rod, p) -> (rate at +C_max, at 0, at -C_max, d rate/d v at 0)`` for a still rod, built once."""
    v = ca.SX.sym("v")
    x_rod = ca.SX.sym("x_rod")
    u = plant.input_vector(x_rod=x_rod, v_rod=v)
    C_max = plant_param(plant, "C_max")
    r0 = pressure_force_rate(plant, plant.x, plant.z, u, 0.0)
    out = [pressure_force_rate(plant, plant.x, plant.z, u, C_max), r0,
           pressure_force_rate(plant, plant.x, plant.z, u, -C_max), ca.jacobian(r0, v)]
    return ca.Function("valve_rates", [plant.x, plant.z, x_rod, plant.p],
                       [ca.substitute(o, v, 0.0) for o in out])


def valve_limits(bench: Bench, force: float, x_rod: float = 0.0) -> dict:
    """What the valve can do for a moving rod at the blocked-rod trim holding ``force`` [N].

    ``slew_up_N_per_s``/``slew_down_N_per_s``: the largest rate of the pressure force with the valve fully
    open either way; ``speed_capacity_m_per_s``: the rod speed at which the pneumatic stiffness alone asks
    for all of it (above it no feedforward can hold the force); all from the plant's own chamber equations.
    """
    plant = plant_for(bench, loop="open")
    op = trim(bench, force, x_rod, loop="open", plant=plant)
    up, zero, down, stiff = (float(r) for r in _rates(plant)(op.x, op.z, x_rod, plant.param_vector(bench)))
    cap = min(up - zero, zero - down) / abs(stiff)  # stiff: N/s per m/s, minus the pneumatic stiffness
    return {"slew_up_N_per_s": up - zero, "slew_down_N_per_s": zero - down, "pneumatic_stiffness_N_per_m": -stiff,
            "speed_capacity_m_per_s": cap}


@built_once(maxsize=8)
def _friction(plant: Plant) -> ca.Function:
    """``(v, p) -> F_fr``: the plant's own seal friction at a rod speed (it depends on nothing else)."""
    v = ca.SX.sym("v")
    F = plant.f(plant.x, plant.z, plant.input_vector(v_rod=v), plant.p)[2][plant.output_names.index("F_fr")]
    return ca.Function("friction", [v, plant.p], [F])


def rate_limited(g: np.ndarray, step: np.ndarray) -> np.ndarray:
    """The rate-limited follower of ``g``: ``p[0] = g[0]``, ``p[i] = p[i-1] + clip(g[i] - p[i-1], -step[i-1],
    step[i-1])``. Sequential by definition, evaluated by segments: where the follower holds ``g`` it is ``g``; a
    departure (``g`` moving faster than the step allows) is a ramp of cumulative steps until ``g`` is back within
    one step of it. numpy has no such filter and the loop over every sample cost 0.3 s on 150,000 points; the
    segments are as many as the departures (a test holds this to the loop)."""
    g, step = np.asarray(g, float), np.asarray(step, float)
    n = g.size
    p = np.empty(n)
    if n == 0:
        return p
    c = np.concatenate([[0.0], np.cumsum(step)])  # c[i]: the steps' budget from sample 0 to sample i
    p[0] = g[0]
    i = 1  # p[i - 1] is known; the follower holds g there unless a ramp is under way
    ramp = 0.0  # 0 while holding g, else the ramp's direction (+1, -1)
    while i < n:
        if ramp == 0.0:  # holding: the next sample where g jumps by more than a step
            j = _first(lambda a, b: np.abs(g[a:b] - g[a - 1:b - 1]) > step[a - 1:b - 1], i, n)
            p[i:j] = g[i:j]
            if j >= n:
                break
            ramp, i0, p0 = np.sign(g[j] - g[j - 1]), j - 1, g[j - 1]
            i = j
        # ramping from p0 at sample i0: p[m] = p0 + ramp (c[m] - c[i0]) while ramp (g[m] - that) > 0
        j = _first(lambda a, b, r=ramp, q=p0, k=i0: r * (g[a:b] - (q + r * (c[a:b] - c[k]))) <= 0.0, i, n)
        p[i:j] = p0 + ramp * (c[i:j] - c[i0])
        if j >= n:
            break
        prev = p[j - 1]
        if abs(g[j] - prev) <= step[j - 1]:
            p[j], ramp = g[j], 0.0  # caught up: holding again from the next sample
        else:  # g has turned past the follower by more than a step: a ramp the other way from here
            ramp = np.sign(g[j] - prev)
            p[j] = prev + ramp * step[j - 1]
            i0, p0 = j, p[j]
        i = j + 1
    return p


def _first(mask, start: int, n: int, block: int = 4096) -> int:
    """The first index ``>= start`` where ``mask(a, b)`` (a boolean array for the indices ``a`` to ``b - 1``) holds,
    or ``n``; searched in growing blocks, so a short wait costs little and a long one few calls."""
    a = start
    while a < n:
        b = min(n, a + block)
        hit = np.flatnonzero(mask(a, b))
        if hit.size:
            return a + int(hit[0])
        a, block = b, block * 2
    return n


def seal_friction(bench: Bench, v) -> np.ndarray:
    """The plant's own seal friction [N] at the rod speeds ``v`` [m/s] (the friction output of the plant's
    equations; it depends on the speed and the bench alone)."""
    from ..fastcall import on_columns

    plant = plant_for(bench, loop="open")
    v = np.asarray(v, float)
    return on_columns(_friction(plant), v[None, :], plant.param_vector(bench)).ravel()


def reversal_surplus(bench: Bench, t, v, slew: float, lag: float = 0.0, friction=None) -> np.ndarray:
    """The surplus force [N] that the seal friction leaves along the rod speed ``v(t)`` [m/s] on the times ``t`` [s]
    for a controller without preview whose valve changes the pressure force at most at ``slew`` [N/s].

    Such a controller cannot change the pressure force before the friction starts to change; at best it follows the
    change at once and at the slew rate, with no valve dynamics and no other error. Its surplus is the friction's
    change less that slew-limited follower: zero while the friction changes slowly (the viscous and Stribeck slopes
    away from a reversal), a peak at each reversal where the friction's step is faster than the valve. Its RMS is a
    lower bound of what any no-preview controller leaves, and sets the load simulation's no-preview bound
    (docs/controllers.md K5). ``lag`` [s]: the follower sees the friction that late (the spool's own response time,
    which the plain bound leaves out). ``friction``: :func:`seal_friction` along ``v`` if already evaluated."""
    t = np.asarray(t, float)
    f = seal_friction(bench, v) if friction is None else np.asarray(friction, float)
    g = np.interp(t - lag, t, f) if lag > 0 else f
    return f - rate_limited(g, slew * np.diff(t))


def load_bounds(bench: Bench, force: float, t, v, settle: float, pi_rms: float | None = None) -> dict:
    """The physical bounds of a load-simulation profile holding ``force`` [N] with the rod speed ``v(t)``:
    :func:`valve_limits`, the friction's jump at a reversal and the time the valve needs for it, and the
    no-preview bound -- the RMS after ``settle`` [s] of :func:`reversal_surplus` at the slower slew, and with the PI's
    surplus RMS ``pi_rms`` [N] the attenuation no controller without preview can pass."""
    lim = valve_limits(bench, force)
    slew = min(lim["slew_up_N_per_s"], lim["slew_down_N_per_s"])
    jump = 2.0 * bench.F_brk
    late = np.asarray(t) >= settle
    lag = 2.0 * bench.xi_n / bench.sigma_n  # the spool's group delay at low frequency

    friction = seal_friction(bench, v)

    def rms_att(lag_s):
        e = reversal_surplus(bench, t, v, slew, lag_s, friction)
        rms = float(np.sqrt(np.mean(e[late] ** 2))) if late.any() else float("nan")
        return rms, (20 * math.log10(pi_rms / rms) if pi_rms and rms > 0 else None)

    rms, att = rms_att(0.0)
    rms_l, att_l = rms_att(lag)
    return {**lim, "friction_jump_N": jump, "friction_reversal_time_s": jump / slew,
            "no_preview_surplus_rms_N": rms, "no_preview_attenuation_db": att, "valve_lag_s": lag,
            "no_preview_with_valve_lag_surplus_rms_N": rms_l, "no_preview_with_valve_lag_attenuation_db": att_l,
            "note": "each velocity reversal asks the pressure force for a jump of about 2 F_brk; the valve "
                    "delivers it at most at the slew rate, so a reversal leaves a surplus for about "
                    "friction_reversal_time_s unless the change starts before it (preview); no_preview_*: what a "
                    "controller without preview leaves at best, following the friction's change at the slew rate "
                    "from the moment it starts; *_with_valve_lag: the same follower valve_lag_s late (the spool's "
                    "group delay 2 xi_n/sigma_n)"}
