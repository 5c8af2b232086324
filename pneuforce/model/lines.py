"""Pneumatic lines as lumped segments: the connecting hoses between valve and chambers (docs/assumptions.md A11).

A line of length ``L`` and inner diameter ``d`` is cut into ``N`` equal segments of length ``dx = L/N``. The
pressures live at the segment boundaries and the mass flows at the segment centres (a staggered grid, the
discrete form of the acoustic equations that keeps the first resonance second-order accurate in ``1/N``):

* node 1, at the valve, holds half a segment's volume ``V_s/2``; nodes 2..N hold ``V_s = A dx`` each; the last
  half volume belongs to the far end (the chamber adds it to its own);
* mass balance of each node with the isentropic pressure-density relation about the line's temperature ``T``
  (the wall holds the mean temperature of a thin hose; the fast acoustic swings are adiabatic):
  ``dp_k/dt = kappa R T / V_k (G_{k-1} - G_k)``, so the wave speed is ``c = sqrt(kappa R T)``;
* momentum of each segment: ``dG_k/dt = A/dx (p_k - p_{k+1} - dp_f)``, with the friction drop ``dp_f`` of
  :func:`friction_drop` (Hagen-Poiseuille when laminar, Blasius when turbulent).

Closed forms (tests/test_lines.py): lossless, fed by a flow at the valve end and open into a large volume at the
other, the line's first resonance is the quarter wave ``c/(4L)`` (85.8 Hz for 1 m of air at 20 degC) and a front
takes ``L/c`` (2.9 ms) to cross it; the lumped form gives ``omega_1 = 2 (c/dx) sin(pi/(4N))``.
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["friction_drop", "line_rates", "quarter_wave_hz", "lumped_first_mode_hz"]

#: Blasius' smooth-pipe friction factor 0.3164 Re^-1/4 (turbulent, 4e3 < Re < 1e5)
BLASIUS = 0.3164


def friction_drop(G, rho, mu, d, dx):
    """Friction pressure drop [Pa] of a pipe segment of length ``dx`` [m] and diameter ``d`` [m] carrying the
    mass flow ``G`` [kg/s] (signed) at density ``rho`` [kg/m^3], viscosity ``mu`` [Pa s].

    Darcy's ``dp = f (dx/d) rho v^2/2`` with the friction factor blended smoothly between the laminar
    ``64/Re`` and Blasius' turbulent law, ``f = sqrt((64/Re)^2 + (0.3164 Re^-1/4)^2)``, written so that it is
    smooth (and odd) through ``G = 0``: ``dp = dx mu^2/(2 rho d^3) Re sqrt(64^2 + 0.3164^2 ((Re^2+1)^(3/4) - 1))``.
    Hand-written: the two laws are textbook (Hagen-Poiseuille; Blasius 1913) and the blend is two lines.
    """
    A = math.pi * d**2 / 4.0
    Re = G * d / (A * mu)
    q = ca.sqrt(Re**2 + 1.0)  # (Re^2 + 1)^(3/4) as q sqrt(q): two square roots are cheaper than a power
    return dx * mu**2 / (2.0 * rho * d**3) * Re * ca.sqrt(64.0**2 + BLASIUS**2 * (q * ca.sqrt(q) - 1.0))


def line_rates(p, G, G_in, p_end, *, kappa, R, T, L, d, mu):
    """Rates of one lumped line.

    ``p``: the N node pressures [Pa] (node 1 at the feeding end), ``G``: the N segment mass flows [kg/s]
    (positive away from the feeding end), ``G_in``: the mass flow fed into node 1, ``p_end``: the pressure at
    the far end. Returns ``(dp/dt, dG/dt, V_end)``: lists of N rates each and the half segment's volume [m^3]
    that the far end holds.
    """
    N = len(p)
    dx = L / N
    A = math.pi * d**2 / 4.0
    Vs = A * dx
    c2 = kappa * R * T
    c = ca.sqrt(c2)
    w1 = math.pi * c / (2.0 * L)  # the quarter wave
    dp, dG = [], []
    for k in range(N):
        inflow = G_in if k == 0 else G[k - 1]
        dp.append(c2 / (0.5 * Vs if k == 0 else Vs) * (inflow - G[k]))
    for k in range(N):
        p_next = p_end if k == N - 1 else p[k + 1]
        rho = (p[k] + p_next) / (2.0 * R * T)
        # the wall's viscothermal losses as an axial diffusion of momentum, matched to Kirchhoff's attenuation at
        # the quarter wave (see wall_loss_diffusivity); the far end is free of stress
        nu_a = wall_loss_diffusivity(rho, mu, d, c, w1, kappa)
        G_prev = G_in if k == 0 else G[k - 1]
        G_next = G[k] if k == N - 1 else G[k + 1]
        dG.append(A / dx * (p[k] - p_next - friction_drop(G[k], rho, mu, d, dx))
                  + nu_a * (G_prev - 2.0 * G[k] + G_next) / dx**2)
    return dp, dG, 0.5 * Vs


#: Prandtl number of air
PRANDTL = 0.71


def wall_loss_diffusivity(rho, mu, d, c, omega, kappa):
    """The axial momentum diffusivity [m^2/s] that damps a sound wave of angular frequency ``omega`` in a tube of
    diameter ``d`` as Kirchhoff's viscothermal wall losses do.

    Kirchhoff's attenuation of a wide tube (the Stokes layer ``sqrt(2 nu/omega)`` thin against the radius ``r``):
    ``alpha = sqrt(nu omega/2) (1 + (kappa - 1)/sqrt(Pr)) / (r c)`` [1/m], so a mode decays at ``alpha c`` [1/s]. A
    diffusion ``nu_a d^2 G/dx^2`` in the momentum equation decays it at ``nu_a (omega/c)^2 / 2``; equal at
    ``omega``: ``nu_a = 2 alpha c^3 / omega^2``. Above ``omega`` the diffusion damps more than the wall does
    (as ``omega`` rather than ``sqrt(omega)``): it damps the lumped line's upper modes, which the segments cannot
    represent anyway (docs/assumptions.md A11).
    """
    nu = mu / rho
    alpha = ca.sqrt(nu * omega / 2.0) * (1.0 + (kappa - 1.0) / math.sqrt(PRANDTL)) / (0.5 * d * c)
    return 2.0 * alpha * c**3 / omega**2


def quarter_wave_hz(L: float, kappa: float, R: float, T: float) -> float:
    """First resonance [Hz] of a lossless line closed at one end and open at the other, ``c/(4L)``."""
    return math.sqrt(kappa * R * T) / (4.0 * L)


def lumped_first_mode_hz(L: float, N: int, kappa: float, R: float, T: float) -> float:
    """First resonance [Hz] of the lossless N-segment lumped line of :func:`line_rates` in the same setting:
    ``2 (c/dx) sin(pi/(4N)) / (2 pi)``, which tends to :func:`quarter_wave_hz` as ``1 - (pi/(4N))^2/6``."""
    c = math.sqrt(kappa * R * T)
    return 2.0 * c * N / L * math.sin(math.pi / (4 * N)) / (2.0 * math.pi)
