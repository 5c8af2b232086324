"""The paper's hand-derived linear model (Section IV, Eqs. 8-26), kept as printed.

The flow gains (Eqs. 12, 13, 16, 17) and the actuator's static gain, zero, natural
frequency and damping (Eqs. 22-25) are written here from the formulas, with
``docs/departures.md`` D5 (``w = (x_0 + x_m)/(n R T)``). :func:`coefficients_from_linear` extracts the
same numbers from any linearization of the plant, so the formulas (a) can be
checked against the exact Jacobian of the secant plant (b) and of the ISO 6358
plant (c).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import control
import numpy as np

from ..model.params import Bench, piston_areas
from .fig4 import actuator_block, sensor_block, to_tf, valve_block

__all__ = ["COEFFICIENT_NAMES", "FORMULA_INPUTS", "SecantCoefficients", "secant_coefficients", "secant_formulas",
           "coefficients_from_linear",
           "secant_plant_tf", "secant_disturbance_tf"]

COEFFICIENT_NAMES = ("G_Q1", "G_PQ1", "G_Q2", "G_PQ2", "K_f", "tau", "sigma_A", "xi_A")


@dataclass(frozen=True)
class SecantCoefficients:
    """Flow gains [kg/(s m^3/(s Pa))= kg Pa/m^3, kg/(s Pa)] and actuator coefficients.

    ``G_Q1, G_Q2`` [kg/(s) per m^3/(s Pa)], ``G_PQ1, G_PQ2`` [kg/(s Pa)], ``K_f`` [N/V],
    ``tau`` [s], ``sigma_A`` [rad/s], ``xi_A`` [-].
    """

    G_Q1: float
    G_PQ1: float
    G_Q2: float
    G_PQ2: float
    K_f: float
    tau: float
    sigma_A: float
    xi_A: float

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def secant_coefficients(bench: Bench) -> SecantCoefficients:
    """The paper's closed-form coefficients, Eqs. (12), (13), (16), (17), (22)-(25).

    Evaluated at the bench's linearization point ``P10 = b_a P_s``, ``P20 = P_d/b_s``,
    ``C_0``, with ``w = (x_0 + x_m)/(n R T)`` (``docs/departures.md`` D5).

    Examples
    --------
    >>> from pneuforce import load_bench
    >>> c = secant_coefficients(load_bench("bertolino2025"))
    >>> round(c.G_PQ1 * 1e7, 4)   # -rho C_0/(1 - b_a)
    -1.08
    """
    vals = secant_formulas({k: getattr(bench, k) for k in FORMULA_INPUTS})
    return SecantCoefficients(*(float(vals[k]) for k in COEFFICIENT_NAMES))


#: the bench symbols the closed-form coefficients depend on
FORMULA_INPUTS = ("rho_ANR", "C_0", "b_a", "b_s", "b", "P_s", "P_d", "D", "d_rod", "x_0", "x_m", "n", "R", "T",
                  "C_max", "V_max")


def secant_formulas(q, x_rod=None):
    """Eqs. (12), (13), (16), (17), (22)-(25) on plain arithmetic.

    ``q`` maps the names of :data:`FORMULA_INPUTS` to floats or CasADi symbols, so the
    same formulas serve numbers and automatic differentiation. With ``x_rod=None`` they
    are the paper's printed forms (rod at mid-stroke, one ``w`` for both chambers);
    with a rod position the chambers get ``w_1 = (x_0 + x_m + x)/(n R T)`` and
    ``w_2 = (x_0 + x_m - x)/(n R T)`` (the same derivation, unequal volumes).
    """
    rho, C0, ba, bs, bb = q["rho_ANR"], q["C_0"], q["b_a"], q["b_s"], q["b"]
    Ps, Pd = q["P_s"], q["P_d"]
    P10, P20 = ba * Ps, Pd / bs
    A1, A2 = piston_areas(q["D"], q["d_rod"])
    k_v = q["C_max"] / q["V_max"]
    nRT = q["n"] * q["R"] * q["T"]
    G_Q1 = rho * (Ps - P10) / (1.0 - ba)
    G_PQ1 = -rho * C0 / (1.0 - ba)
    G_Q2 = rho * bs * (P20 - Pd) / (bb * (1.0 - bs))
    G_PQ2 = rho * bs * C0 / (bb * (1.0 - bs))
    D1, D2 = Ps - P10, P20 - Pd
    K_f = k_v * (A1 * D1 + A2 * D2) / C0  # Eq. (22)
    if x_rod is None:
        w = (q["x_0"] + q["x_m"]) / nRT
        # Eq. (23)
        tau = (A1 * A2 * w * (D1 * (1.0 - bs) * bb / bs + D2 * (1.0 - ba))) / (rho * C0 * (A1 * D1 + A2 * D2))
        # Eq. (24)
        sigma_A = rho * C0 / w * (bs / (A1 * A2 * bb * (1.0 - ba) * (1.0 - bs))) ** 0.5
        # Eq. (25)
        xi_A = (0.5 * (A1 * bs * (1.0 - ba) / bb + A2 * (1.0 - bs))
                / (bs * A1 * A2 / bb * (1.0 - ba) * (1.0 - bs)) ** 0.5)
    else:
        w1 = (q["x_0"] + q["x_m"] + x_rod) / nRT
        w2 = (q["x_0"] + q["x_m"] - x_rod) / nRT
        a, c = -G_PQ1, G_PQ2
        tau = A1 * A2 * (a * D1 * w2 + c * D2 * w1) / (a * c * (A1 * D1 + A2 * D2))
        sigma_A = (a * c / (A1 * A2 * w1 * w2)) ** 0.5
        xi_A = sigma_A * (A1 * w1 * c + A2 * w2 * a) / (2.0 * a * c)
    return {"G_Q1": G_Q1, "G_PQ1": G_PQ1, "G_Q2": G_Q2, "G_PQ2": G_PQ2, "K_f": K_f, "tau": tau,
            "sigma_A": sigma_A, "xi_A": xi_A}


def coefficients_from_linear(lin, bench: Bench) -> SecantCoefficients:
    """Extract the eight coefficients from a linearization of the open-loop plant.

    The flow gains are the output Jacobians of ``G1``, ``G2`` with respect to ``C``,
    ``P1``, ``P2``; the actuator coefficients come from the transfer function from
    the conductance state ``Cv`` to ``F_e`` with the pressure states alone
    (``num = b1 s + b0``, ``den = s^2 + a1 s + a0``: ``K_f = k_v b0/a0``,
    ``tau = b1/b0``, ``sigma_A = sqrt(a0)``, ``xi_A = a1/(2 sqrt(a0))``).

    ``lin`` must be a :class:`~pneuforce.analysis.linearize.LinearModel` whose outputs include
    ``G1``, ``G2`` and ``F_e`` (all states are kept by :func:`linearize`).
    """
    sys = lin.sys
    states = list(sys.state_labels)
    outs = list(sys.output_labels)
    iC, i1, i2 = states.index("Cv"), states.index("P1"), states.index("P2")
    Cm = np.asarray(sys.C)
    A = np.asarray(sys.A)
    G_Q1 = Cm[outs.index("G1"), iC]
    G_PQ1 = Cm[outs.index("G1"), i1]
    G_Q2 = Cm[outs.index("G2"), iC]
    G_PQ2 = Cm[outs.index("G2"), i2]
    idx = [i1, i2]
    Ap = A[np.ix_(idx, idx)]
    Bp = A[idx, iC].reshape(2, 1)
    Cp = Cm[outs.index("F_e"), idx].reshape(1, 2)
    # num/den of Cp (sI - Ap)^-1 Bp: den = s^2 - tr(Ap) s + det(Ap); num = Cp adj(sI - Ap) Bp
    a1 = -np.trace(Ap)
    a0 = np.linalg.det(Ap)
    b1 = (Cp @ Bp).item()
    adjA = np.array([[Ap[1, 1], -Ap[0, 1]], [-Ap[1, 0], Ap[0, 0]]])
    b0 = -(Cp @ adjA @ Bp).item()
    # at a leak-free valve's C = 0 the flow-pressure gains vanish (a0 = 0): the actuator is a pure integrator
    # there and these coefficients are undefined; they are NaN then, not an error (the loop itself is fine)
    def ratio(a, b):
        return float(a / b) if b != 0 else math.nan

    K_f = bench.k_v * ratio(b0, a0)
    return SecantCoefficients(float(G_Q1), float(G_PQ1), float(G_Q2), float(G_PQ2), float(K_f), ratio(b1, b0),
                              float(np.sqrt(a0)) if a0 > 0 else math.nan,
                              ratio(a1, 2.0 * np.sqrt(a0)) if a0 > 0 else math.nan)


def secant_plant_tf(bench: Bench, coeffs: SecantCoefficients | None = None) -> dict[str, control.TransferFunction]:
    """Transfer functions of Fig. 4 (from :mod:`~pneuforce.analysis.fig4`): servovalve ``V_ref -> C``,
    actuator ``C -> F_e``, sensor ``F_e -> V_fb``."""
    c = coeffs or secant_coefficients(bench)
    return {
        "valve": to_tf(valve_block(bench.k_v, bench.sigma_n, bench.xi_n), inputs="V_ref", outputs="C", name="valve"),
        "actuator": to_tf(actuator_block(c.K_f, bench.k_v, c.tau, c.sigma_A, c.xi_A), inputs="C", outputs="F_e",
                          name="actuator"),
        "sensor": to_tf(sensor_block(bench.K_tf, bench.sigma_R, bench.xi_R), inputs="F_e", outputs="V_fb",
                        name="sensor"),
    }


def secant_disturbance_tf(bench: Bench, coeffs: SecantCoefficients | None = None) -> control.TransferFunction:
    """Open-loop (valve held) transfer from rod speed ``v`` [m/s] to ``F_e`` [N], which the paper omits.

    From Eqs. (19)-(21) with the velocity terms kept: chamber ``j`` takes
    ``P_j0 A_j/(R T) dx/dt`` (polytropic density at the point, ``docs/departures.md`` D6), and the rod
    adds ``-(M s + gamma)``. Improper because of the inertia term.
    """
    c = coeffs or secant_coefficients(bench)
    w = (bench.x_0 + bench.x_m) / (bench.n * bench.R * bench.T)
    A1, A2 = bench.A_1, bench.A_2
    k1 = bench.P_10 * A1 / (bench.R * bench.T)
    k2 = bench.P_20 * A2 / (bench.R * bench.T)
    s = control.tf("s")
    g1 = -A1 * k1 / (A1 * w * s - c.G_PQ1)
    g2 = -A2 * k2 / (A2 * w * s + c.G_PQ2)
    return g1 + g2 - (bench.M * s + bench.gamma)
