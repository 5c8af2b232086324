"""The ISO 6358 law against its closed form, and the regularisation's error bound."""

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pneuforce.model.flow import (
    iso6358_mass_flow,
    regularisation_error_bound,
    secant_charge_flow,
    secant_discharge_flow,
)

RHO, T0 = 1.2, 293.15
C, B = 9e-8, 0.2


def closed_form(p_up, p_down, C, b, T_up, m=0.5):
    """ISO 6358-1 written directly from the standard (ratio form, docs/departures.md D1)."""
    r = p_down / p_up
    if r <= b:
        psi = 1.0
    else:
        psi = (1.0 - ((r - b) / (1.0 - b)) ** 2) ** m
    return C * RHO * p_up * np.sqrt(T0 / T_up) * psi


@pytest.mark.parametrize(
    "p_up, p_down, T_up",
    [(8e5, 1e5, 293.15), (8e5, 1.6e5, 293.15), (8e5, 4e5, 293.15), (8e5, 7.9e5, 293.15), (5e5, 1e5, 353.15),
     (4.2e5, 1e5, 250.0), (2e5, 1.9e5, 320.0)],
)
def test_exact_law_matches_closed_form(p_up, p_down, T_up):
    got = iso6358_mass_flow(p_up, p_down, C, B, T_up)
    # same formula in another arrangement: only rounding differs
    assert_allclose(got, closed_form(p_up, p_down, C, B, T_up), rtol=1e-13)


def test_reversed_flow_uses_the_other_port():
    # flow from b to a: negative, with the b-side pressure and temperature upstream (docs/departures.md D2)
    got = iso6358_mass_flow(1e5, 8e5, C, B, T_up=293.15, T_down=353.15)
    assert_allclose(got, -closed_form(8e5, 1e5, C, B, 353.15), rtol=1e-13)
    assert iso6358_mass_flow(3e5, 3e5, C, B) == 0.0


def test_subsonic_index_parameter():
    got = iso6358_mass_flow(8e5, 5e5, C, B, m=0.6)
    assert_allclose(got, closed_form(8e5, 5e5, C, B, 293.15, m=0.6), rtol=1e-13)


def test_arrays_and_symbols_agree():
    """The law on numpy arrays and as a CasADi expression against the closed form written from the standard, at 11
    pressures from choked to nearly no drop (rtol 1e-13, rounding), the array's shape kept."""
    p = np.linspace(1e5, 7.9e5, 11)
    arr = iso6358_mass_flow(8e5, p, C, B)
    x = ca.SX.sym("p")
    f = ca.Function("f", [x], [iso6358_mass_flow(8e5, x, C, B)])
    sym = np.array([float(f(v)) for v in p])
    exact = np.array([closed_form(8e5, v, C, B, T0) for v in p])
    assert_allclose(arr, exact, rtol=1e-13)
    assert_allclose(sym, exact, rtol=1e-13)
    assert arr.shape == p.shape


def test_continuous_slope_at_critical_ratio():
    """Value and first derivative are continuous at r = b (the choked/subsonic join)."""
    x = ca.SX.sym("p")
    g = iso6358_mass_flow(8e5, x, C, B)
    dg = ca.Function("dg", [x], [ca.jacobian(g, x)])
    pb = B * 8e5
    h = 1e-3  # Pa
    assert abs(float(dg(pb - h))) < 1e-14
    # just above r = b the subsonic slope grows linearly with u = (r - b)/(1 - b), here u = 1.6e-9
    assert abs(float(dg(pb + h))) < 1e-8 * abs(float(dg(6e5)))
    assert_allclose(iso6358_mass_flow(8e5, pb - h, C, B), iso6358_mass_flow(8e5, pb + h, C, B), rtol=1e-12)


def test_regularisation_error_bound():
    b_lam = 0.999
    r = np.concatenate([np.linspace(0.0, 0.99, 200), np.linspace(0.99, 0.9999, 200)])
    exact = iso6358_mass_flow(1e6, r * 1e6, C, B)
    reg = iso6358_mass_flow(1e6, r * 1e6, C, B, b_lam=b_lam)
    rel = np.abs(reg - exact) / np.maximum(np.abs(exact), 1e-300)
    bound = regularisation_error_bound(r, B, 0.5, b_lam)
    # the bound is the exact relative deviation (an analytic identity): it holds to rounding
    assert np.all(rel <= bound + 1e-12)
    # and away from r = 1 it is small: below 0.1 % for r <= 0.98, zero in the choked range
    assert np.all(bound[r <= 0.98] < 1e-3)
    assert np.all(rel[r <= B] < 1e-15)
    # the regularised law is smooth and finite at zero pressure drop, with a finite slope
    x = ca.SX.sym("p")
    f = ca.Function("d", [x], [ca.jacobian(iso6358_mass_flow(1e6, x, C, B, b_lam=b_lam), x)])
    slope = float(f(1e6))
    assert np.isfinite(slope) and slope < 0


def test_secant_laws_pass_through_their_reference_points():
    Ps, Pd, C0, ba, bs = 8e5, 1e5, 4.5e-8, 0.5, 0.24
    # Eq. (10): the line through (Ps, 0) and (b_a Ps, rho C Ps)
    assert secant_charge_flow(Ps, Ps, C0, ba) == 0.0
    assert_allclose(secant_charge_flow(Ps, ba * Ps, C0, ba), RHO * C0 * Ps, rtol=1e-15)
    # Eq. (14): the line through (Pd, 0) and (Pd/b_s, rho C Pd/b)
    assert secant_discharge_flow(Pd, Pd, C0, B, bs) == 0.0
    assert_allclose(secant_discharge_flow(Pd / bs, Pd, C0, B, bs), RHO * C0 * Pd / B, rtol=1e-14)
