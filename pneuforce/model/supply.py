"""The supply: a relieving pressure regulator fed by a reservoir (docs/assumptions.md A14).

The regulator is an ISO 6358 orifice from the pressure upstream ``P_up`` to its outlet ``P_sup`` whose opening
grows linearly as the outlet falls below the set pressure ``P_s`` (fully open at ``P_s - dP_reg``), and a relief
orifice of the same size to the atmosphere that opens as the outlet rises above it (fully open at
``P_s + dP_reg``): a proportional regulator whose outlet droops with the flow it passes. At zero flow the outlet
sits at ``P_s`` exactly, the paper's ideal supply being the limit of a large ``C_reg`` and small ``dP_reg``.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["regulator_flows", "regulator_opening"]


def regulator_opening(P_sup, P_s, dP_reg):
    """Openings (supply, relief) in [0, 1] of the regulator with its outlet at ``P_sup`` [Pa]."""
    e = (P_s - P_sup) / dP_reg
    return ca.fmin(ca.fmax(e, 0.0), 1.0), ca.fmin(ca.fmax(-e, 0.0), 1.0)


def regulator_flows(P_sup, P_up, P_s, dP_reg, C_reg, P_amb, orifice):
    """Mass flows [kg/s] into the regulator's outlet from upstream, and out of it through the relief.

    ``orifice(p_a, p_b, C)`` is the ISO 6358 law the plant uses (one home for the flow law).
    """
    a_in, a_out = regulator_opening(P_sup, P_s, dP_reg)
    return orifice(P_up, P_sup, a_in * C_reg), orifice(P_sup, P_amb, a_out * C_reg)
