"""What the valve can do for the pressure force: its slew rate and the rod speed it can feed.

:func:`pressure_force_rate` evaluates ``A1 dP1/dt - A2 dP2/dt`` through the plant's own chamber equations
with the spool held at a given conductance; :func:`valve_limits` takes it at a blocked-rod trim. The
load-simulation compensators invert the same function, :func:`pneuforce.simulate` warns of a rod motion
faster than the valve can feed, and the load simulation refuses one.
"""

from __future__ import annotations

import casadi as ca

from ..model.params import Bench, piston_areas
from ..model.plant import Plant, plant_for
from ..threads import built_once
from .operating import trim

__all__ = ["pressure_force_rate", "valve_limits", "plant_param"]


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
