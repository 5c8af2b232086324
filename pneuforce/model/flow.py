"""Mass flow through a pneumatic orifice: the ISO 6358 law and the paper's secant laws.

The law is written once, in CasADi operations. Called with CasADi symbols it returns
an expression (the plant builds on it); called with floats or numpy arrays it
evaluates the same expression numerically and returns numpy values.

Conventions: flow runs from port ``a`` (pressure ``p_up``) to port ``b``
(pressure ``p_down``) and is positive when ``p_up > p_down``; when the pressures are
the other way round the flow reverses and the upstream conditions are those of port
``b`` (docs/departures.md D1-D2: pressure *ratios* downstream/upstream, upstream temperature).

With ``s = (p_a - p_b) / (p_hi (1 - b))`` (the normalised pressure drop, ``p_hi`` the
higher pressure) and ``u = 1 - |s|`` the ISO 6358 factor is
``Psi = ((2 - |s|) |s|)^m = (1 - u^2)^m`` for ``|s| < 1`` and ``1`` (choked) beyond.
The exact law has an infinite slope at ``s = 0``; the smooth regularisation replaces
``|s|^m`` by ``s (s^2 + e^2)^((m-1)/2)`` (odd in ``s``, smooth, unchanged far from
``s = 0``), with ``e = (1 - b_lam)/(1 - b)``, renormalised so that the choked value
stays exactly ``1`` (the join with the choked branch stays continuous).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import InputError

__all__ = [
    "conductance_from_nominal_flow",
    "conductance_from_flow_coefficient",
    "iec60534_choked_mass_flow",
    "NOMINAL_P1_GAUGE",
    "NOMINAL_P2_GAUGE",
    "iso6358_mass_flow",
    "iso6358_psi",
    "regularisation_error_bound",
    "secant_charge_flow",
    "secant_discharge_flow",
]

_CASADI_TYPES = (ca.SX, ca.MX)


def _is_symbolic(*args) -> bool:
    return any(isinstance(a, _CASADI_TYPES) for a in args)


def iso6358_psi(s, b, m=0.5, b_lam=None):
    """ISO 6358 flow factor as a function of the signed normalised pressure drop ``s``.

    ``s`` is ``(p_a - p_b) / (p_hi (1 - b))``; the factor is odd in ``s`` and equals
    ``+-1`` for ``|s| >= 1`` (choked). CasADi types in, CasADi types out.
    """
    sc = ca.fmin(ca.fmax(s, -1.0), 1.0)
    a = ca.fabs(sc)
    if b_lam is None:
        core = ca.sign(sc) * a**m
    else:
        e = (1.0 - b_lam) / (1.0 - b)
        core = sc * (sc**2 + e**2) ** ((m - 1.0) / 2.0) / (1.0 + e**2) ** ((m - 1.0) / 2.0)
    return (2.0 - a) ** m * core


#: the catalogue's nominal-flow conditions (VDMA 24575 / ISO 6358): 6 bar gauge upstream, 5 bar gauge downstream
NOMINAL_P1_GAUGE = 6e5
NOMINAL_P2_GAUGE = 5e5


def conductance_from_nominal_flow(Qn, b, m=0.5, *, p1, p2, T_up=293.15, T_ANR=293.15):
    """The sonic conductance ``C`` [m^3/(s Pa)] of an orifice that passes the nominal (ANR) volume flow ``Qn``
    [m^3/s] from ``p1`` to ``p2`` [Pa, absolute] at the upstream temperature ``T_up``: the ISO 6358 law solved
    for ``C``, ``C = Qn / (p1 sqrt(T_ANR/T_up) psi)``, with ``psi = (1 - ((r - b)/(1 - b))^2)^m`` at
    ``r = p2/p1`` (:func:`iso6358_psi`; 1 when choked). A catalogue's ``Qn`` alone cannot give ``b``: it is the
    bench's (docs/assumptions.md A12).
    """
    if not (p1 > p2 > 0.0):
        raise InputError(f"the nominal flow needs p1 > p2 > 0 Pa, got p1 = {p1!r} Pa, p2 = {p2!r} Pa")
    if not Qn > 0.0:
        raise InputError(f"Qn = {Qn!r} m^3/s (ANR): must be positive")
    psi = float(iso6358_psi((p1 - p2) / (p1 * (1.0 - b)), b, m))
    return Qn / (p1 * math.sqrt(T_ANR / T_up) * psi)


#: IEC 60534-2-1 numerical constants N6 for the gas equation in mass flow (W [kg/h], p1 [kPa], rho1 [kg/m^3]):
#: with the flow coefficient as Kv [m^3/h] or as Cv [US gal/min]
IEC_N6 = {"Kv": 3.16, "Cv": 2.73}


def iec60534_choked_mass_flow(coefficient, kind, xT, p1, T1, R=287.5, F_gamma=1.0):
    """The choked mass flow [kg/s] of a valve of flow coefficient ``coefficient`` (``kind`` "Kv" in m^3/h or
    "Cv" in US gal/min) by IEC 60534-2-1's gas equation ``W = N6 C Y sqrt(x p1 rho1)`` at the choked
    ``x = F_gamma xT``, where the expansion factor ``Y = 1 - x/(3 F_gamma xT)`` is 2/3; ``p1`` [Pa],
    ``T1`` [K], ``rho1 = p1/(R T1)``."""
    x = F_gamma * xT
    W_kg_h = IEC_N6[kind] * coefficient * (2.0 / 3.0) * math.sqrt(x * (p1 / 1e3) * p1 / (R * T1))
    return W_kg_h / 3600.0


def conductance_from_flow_coefficient(coefficient, kind, xT, *, R=287.5, rho_ANR=1.2, T_ANR=293.15,
                                      F_gamma=1.0):
    """The ISO 6358 sonic conductance ``C`` [m^3/(s Pa)] and critical ratio ``b`` of a valve given by its flow
    coefficient (``kind`` "Kv" [m^3/h] or "Cv" [US gal/min]) and its pressure differential ratio factor ``xT``.

    Both standards make the choked flow proportional to ``p1 / sqrt(T1)``; equating IEC 60534-2-1's
    (:func:`iec60534_choked_mass_flow`) with ISO 6358's ``C rho_ANR p1 sqrt(T_ANR/T1)`` gives ``C`` for every
    ``p1`` and ``T1``, and IEC's choking at ``x = F_gamma xT`` is ISO's ``b = 1 - F_gamma xT``. Below choking the
    two laws' curves differ (docs/assumptions.md A12 gives by how much)."""
    if kind not in IEC_N6:
        raise InputError(f"kind = {kind!r}: 'Kv' or 'Cv'")
    if not coefficient > 0.0:
        raise InputError(f"{kind} = {coefficient!r}: must be positive")
    if not 0.0 < F_gamma * xT < 1.0:
        raise InputError(f"xT = {xT!r}: F_gamma xT must lie in (0, 1)")
    p1, T1 = 1e5, T_ANR  # any: both laws scale alike
    G = iec60534_choked_mass_flow(coefficient, kind, xT, p1, T1, R, F_gamma)
    return G / (rho_ANR * p1 * math.sqrt(T_ANR / T1)), 1.0 - F_gamma * xT


def _check_inputs(**named) -> None:
    """``ValueError`` naming the first input that is not finite or out of its range."""
    for name, (value, unit, lo, hi, lo_open) in named.items():
        a = np.asarray(value, dtype=float)
        u = f" {unit}" if unit else ""
        bad = ~np.isfinite(a) | (a <= lo if lo_open else a < lo) | (a >= hi if name == "b" else a > hi)
        if np.any(bad):
            v = float(a[bad].flat[0]) if a.ndim else float(a)
            left = "(" if lo_open else "["
            right = ")" if name == "b" or not np.isfinite(hi) else "]"
            raise InputError(f"{name} = {v!r}{u}: allowed {left}{lo:g}, {hi:g}{right}{u}")


def _mass_flow_expr(p_up, p_down, C, b, T_up, T_down, m, rho_ANR, T_ANR, b_lam):
    dp = p_up - p_down
    p_hi = ca.fmax(p_up, p_down)
    s = dp / (p_hi * (1.0 - b))
    T_hi = ca.if_else(dp >= 0, T_up, T_down)
    return C * rho_ANR * p_hi * ca.sqrt(T_ANR / T_hi) * iso6358_psi(s, b, m, b_lam)


def iso6358_mass_flow(
    p_up,
    p_down,
    C,
    b,
    T_up=293.15,
    *,
    T_down=None,
    m=0.5,
    rho_ANR=1.2,
    T_ANR=293.15,
    b_lam=None,
    check: bool = True,
):
    """Mass flow rate through an ISO 6358 orifice [kg/s].

    Parameters
    ----------
    p_up, p_down : float, array or CasADi symbol
        Absolute pressures at the nominal inlet and outlet [Pa]. The flow is
        positive from ``p_up`` to ``p_down`` and negative when ``p_down > p_up``.
    C : float, array or CasADi symbol
        Sonic conductance [m^3/(s Pa)].
    b : float or CasADi symbol
        Critical pressure ratio [-], ``0 < b < 1``.
    T_up : float
        Temperature at the nominal inlet [K].
    T_down : float, optional
        Temperature at the nominal outlet [K], used when the flow reverses; defaults
        to ``T_up``.
    m : float
        Subsonic index [-] (0.5: the elliptic law of the paper).
    rho_ANR, T_ANR : float
        Density [kg/m^3] and temperature [K] of the reference atmosphere.
    b_lam : float, optional
        ``None`` gives the exact law; a ratio ``b < b_lam < 1`` gives the smooth
        regularisation near zero pressure drop (see :func:`regularisation_error_bound`).
    check : bool
        Check numeric inputs (finite, pressures and temperatures > 0, ``C >= 0``, ``0 <= b < 1``,
        ``0 < m <= 1``) and raise ``ValueError`` naming the first one out of range. Symbolic inputs
        (the plant's inner loop) are never checked; ``check=False`` skips it for numbers too.

    Returns
    -------
    float, ndarray or CasADi expression
        The mass flow [kg/s], of the type of the inputs.

    Examples
    --------
    Choked flow from 8 bar to 1 bar through 9e-8 m^3/(s Pa):

    >>> round(float(iso6358_mass_flow(8e5, 1e5, 9e-8, 0.2)), 6)
    0.0864
    """
    if T_down is None:
        T_down = T_up
    args = (p_up, p_down, C, b, T_up, T_down, m, rho_ANR, T_ANR)
    if _is_symbolic(*args) or _is_symbolic(b_lam):
        return _mass_flow_expr(*args, b_lam)
    if check:
        _check_inputs(p_up=(p_up, "Pa", 0.0, np.inf, False), p_down=(p_down, "Pa", 0.0, np.inf, False),
                      C=(C, "m^3/(s Pa)", 0.0, np.inf, False), b=(b, "", 0.0, 1.0, False),
                      T_up=(T_up, "K", 0.0, np.inf, True), T_down=(T_down, "K", 0.0, np.inf, True),
                      m=(m, "", 0.0, 1.0, True), rho_ANR=(rho_ANR, "kg/m^3", 0.0, np.inf, True),
                      T_ANR=(T_ANR, "K", 0.0, np.inf, True))
        if np.any(np.maximum(np.asarray(p_up, float), np.asarray(p_down, float)) <= 0.0):
            raise InputError("p_up = p_down = 0 Pa: at least one side of the orifice needs a pressure > 0")
        if b_lam is not None and not (b < b_lam < 1.0):
            raise InputError(f"b_lam = {b_lam!r}: must lie in (b, 1) = ({b!r}, 1)")
    arrays = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in args])
    shape = arrays[0].shape
    flat = [ca.DM(a.reshape(-1)) for a in arrays]
    out = _mass_flow_expr(*flat, b_lam)
    res = np.asarray(ca.DM(out)).reshape(shape)
    return float(res) if res.ndim == 0 else res


def regularisation_error_bound(r, b, m=0.5, b_lam=0.999):
    """Largest relative error of the regularised law against the exact one at ratio ``r``.

    For a pressure ratio ``r = p_down/p_up`` in ``(b, 1)`` the regularised factor
    differs from the exact one by the factor
    ``((1 + e^2/s^2)/(1 + e^2))^((m - 1)/2)`` with ``s = (1 - r)/(1 - b)`` and
    ``e = (1 - b_lam)/(1 - b)``; this returns ``|factor - 1|`` (0 in the choked range).
    The bound falls like ``(1 - m)/2 (e/s)^2`` away from ``r = 1``.
    """
    r = np.asarray(r, dtype=float)
    s = np.clip((1.0 - r) / (1.0 - b), 1e-300, 1.0)
    e = (1.0 - b_lam) / (1.0 - b)
    factor = ((1.0 + e**2 / s**2) / (1.0 + e**2)) ** ((m - 1.0) / 2.0)
    return np.abs(factor - 1.0)


def secant_charge_flow(P_s, P, C, b_a, rho_ANR=1.2):
    """The paper's secant law of the charging orifice, Eq. (10) [kg/s].

    The straight line through ``(P, G) = (P_s, 0)`` and ``(b_a P_s, rho_ANR C P_s)``:
    ``G = rho_ANR C (P_s - P) / (1 - b_a)``. No temperature factor (``T = T_ANR``).
    """
    return rho_ANR * C * (P_s - P) / (1.0 - b_a)


def secant_discharge_flow(P, P_d, C, b, b_s, rho_ANR=1.2):
    """The paper's secant law of the discharging orifice, Eq. (14) [kg/s].

    The straight line through ``(P, G) = (P_d, 0)`` and ``(P_d/b_s, rho_ANR C P_d/b)``:
    ``G = rho_ANR b_s C (P - P_d) / (b (1 - b_s))``.
    """
    return rho_ANR * b_s * C * (P - P_d) / (b * (1.0 - b_s))
