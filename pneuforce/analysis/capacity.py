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

__all__ = ["reversal_surplus", "load_bounds", "pressure_force_rate", "valve_limits", "plant_param"]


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


def reversal_surplus(bench: Bench, t, v, slew: float, lag: float = 0.0) -> np.ndarray:
    """The surplus force [N] that the seal friction leaves along the rod speed ``v(t)`` [m/s] on the times ``t`` [s]
    for a controller without preview whose valve changes the pressure force at most at ``slew`` [N/s].

    Such a controller cannot change the pressure force before the friction starts to change; at best it follows the
    change at once and at the slew rate, with no valve dynamics and no other error. Its surplus is the friction's
    change less that slew-limited follower: zero while the friction changes slowly (the viscous and Stribeck slopes
    away from a reversal), a peak at each reversal where the friction's step is faster than the valve. Its RMS is a
    lower bound of what any no-preview controller leaves, and sets the load simulation's no-preview bound
    (docs/controllers.md K5). ``lag`` [s]: the follower sees the friction that late (the spool's own response time,
    which the plain bound leaves out)."""
    plant = plant_for(bench, loop="open")
    t, v = np.asarray(t, float), np.asarray(v, float)
    f = np.asarray(_friction(plant).map(v.size)(v[None, :], plant.param_vector(bench))).ravel()
    step = slew * np.diff(t)
    g = np.interp(t - lag, t, f) if lag > 0 else f
    p = np.empty_like(f)
    p[0] = g[0]
    for i in range(1, f.size):  # a rate-limited follower: sequential by nature (each sample starts from the last)
        p[i] = p[i - 1] + min(max(g[i] - p[i - 1], -step[i - 1]), step[i - 1])
    return f - p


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

    def rms_att(lag_s):
        e = reversal_surplus(bench, t, v, slew, lag_s)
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
