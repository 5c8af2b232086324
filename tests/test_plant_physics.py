"""The full plant in open loop against the closed-form cases of docs/closed_forms.md, and mass balance.

Set-up for the closed forms: valve held fully open (C = C_max from t = 0, V_ref = V_max),
rod still at mid-stroke (rigid volumes), isothermal (n = 1), no leakage, exact ISO 6358
law (no regularisation). Chamber 1 fills from the supply, chamber 2 empties to the exhaust.
The chambers start 1 Pa away from the port pressures: the exact law has an infinite slope
at zero pressure drop, which the closed orifices would otherwise put into the Jacobian
(0 times infinity).
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pneuforce import PlantOptions, RodSine, Scenario, Sine, build_plant, simulate, stall_force
from pneuforce.model.signals import Constant

EPS_P = 1.0  # Pa


def _open_valve_run(bench, T, t_end, n=401):
    b = bench.replace(n=1.0, T=T, C_leak=0.0)
    plant = build_plant(PlantOptions(loop="open", regularise=False))
    x0 = {"Cv": b.C_max, "Cv_dot": 0.0, "P1": b.P_d + EPS_P, "P2": b.P_s - EPS_P}
    res = simulate(b, Scenario(Constant(b.V_max)), t_end, t=np.linspace(0, t_end, n), plant=plant, x0=x0,
                   rtol=1e-10, atol=1e-10)
    return b, res


@pytest.mark.parametrize("T", [293.15, 330.0])
def test_filling_and_choked_discharge_closed_forms(any_bench, T):
    b, res = _open_valve_run(any_bench, T, 0.4)
    t = res.t
    V1 = b.A_1 * (b.x_0 + b.x_m)
    V2 = b.A_2 * (b.x_0 + b.x_m)
    tf = np.sqrt(b.T_ANR / T)
    # case 1: choked filling at the constant rate K while P1 <= b P_s
    K = b.R * T * b.C_max * b.rho_ANR * b.P_s * tf / V1
    P10 = b.P_d + EPS_P
    t_ch = (b.b * b.P_s - P10) / K
    # case 2: the whole isothermal filling curve (m = 0.5), up to 90 % of the time to full
    t_full = t_ch + 0.5 * np.pi * (1 - b.b) * b.P_s / K
    keep = t <= 0.9 * t_full
    expected1 = np.where(
        t <= t_ch,
        P10 + K * t,
        b.P_s * (b.b + (1 - b.b) * np.sin(K * (t - t_ch) / (b.P_s * (1 - b.b)))),
    )
    # IDAS at rtol 1e-10 on a smooth solution: 1e-7 relative leaves room for the kink at t_ch
    assert_allclose(res["P1"][keep], expected1[keep], rtol=1e-7)
    # case 3: choked isothermal discharge while P2 >= P_d / b
    k2 = b.R * T * b.C_max * b.rho_ANR * tf / V2
    choked = res["P2"] >= b.P_d / b.b
    assert choked.sum() > 50
    assert_allclose(res["P2"][choked], (b.P_s - EPS_P) * np.exp(-k2 * t[choked]), rtol=1e-7)


def test_regularised_filling_differs_only_near_full(bench):
    """The regularised law changes the filling curve only where r -> 1 (the last 0.2 % of pressure)."""
    b = bench.replace(n=1.0, C_leak=0.0)
    x0 = {"Cv": b.C_max, "Cv_dot": 0.0, "P1": b.P_d + EPS_P, "P2": b.P_s - EPS_P}
    t = np.linspace(0, 0.4, 201)
    exact_plant = build_plant(PlantOptions("open", regularise=False))
    exact = simulate(b, Scenario(Constant(b.V_max)), 0.4, t=t, plant=exact_plant, x0=x0, rtol=1e-10, atol=1e-10)
    reg = simulate(b, Scenario(Constant(b.V_max)), 0.4, t=t, plant=build_plant(PlantOptions("open")), x0=x0,
                   rtol=1e-10, atol=1e-10)
    # up to r = 0.98 the law differs by < 0.1 % (test_flow), so the pressure by less than that
    assert_allclose(reg["P1"], exact["P1"], rtol=1e-3)
    # ... but it does differ (measured 2.2e-6 at the end of the run): with the regularisation switched off
    # the two runs would agree to the integrators' 1e-10
    assert np.max(np.abs(reg["P1"] / exact["P1"] - 1.0)) > 1e-7


def test_regularisation_makes_the_jacobian_finite_at_zero_pressure_drop(bench):
    """Its purpose: chamber 1 at supply pressure with the valve open has dG/dP1 = -inf under the exact law."""
    from pneuforce.analysis.linearize import jacobian_functions

    b = bench.replace(n=1.0, C_leak=0.0)
    slopes = {}
    for reg in (False, True):
        plant = build_plant(PlantOptions("open", regularise=reg))
        x = np.zeros(plant.nx)
        for k, v in {"Cv": b.C_max, "P1": b.P_s, "P2": b.P_d}.items():
            x[plant.state_names.index(k)] = v
        A = np.asarray(jacobian_functions(plant)(x, [0.0], plant.input_vector(V_ref=b.V_max), plant.param_vector(b))[0])
        i = plant.state_names.index("P1")
        slopes[reg] = A[i, i]
    assert not np.isfinite(slopes[False])
    assert np.isfinite(slopes[True]) and slopes[True] < 0.0  # more pressure, less inflow: a stable pole


@pytest.mark.parametrize("n_poly", [1.0, 1.25])
def test_mass_balance(any_bench, n_poly):
    """The integral of each chamber's net flow equals its change of mass rho V."""
    b = any_bench.replace(n=n_poly)
    F = stall_force(b)
    scen = Scenario(Sine(amplitude=0.14 * F, omega=20.0, offset=0.07 * F), RodSine(amplitude=0.1 * b.L, omega=6.0))
    t = np.linspace(0.0, 0.5, 20001)
    res = simulate(b, scen, 0.5, t=t, rtol=1e-9, atol=1e-9)
    x = res["x_rod"]
    rho_i = b.P_i / (b.R * b.T)  # the polytropic reference state, computed here from the bench

    def mass(P, V):
        return rho_i * (P / b.P_i) ** (1.0 / n_poly) * V

    m1 = mass(res["P1"], b.A_1 * (b.x_0 + b.x_m + x))
    m2 = mass(res["P2"], b.A_2 * (b.x_0 + b.x_m - x))
    dt = t[1] - t[0]
    int1 = np.concatenate([[0], np.cumsum(0.5 * (res["G1"][1:] + res["G1"][:-1]) * dt)])
    int2 = np.concatenate([[0], np.cumsum(0.5 * (res["G2"][1:] + res["G2"][:-1]) * dt)])
    span = max(np.ptp(m1), np.ptp(m2))
    # trapezoid error at dt = 25 us on flows varying at <= 100 rad/s is ~1e-6 of the span
    assert_allclose(int1, m1 - m1[0], rtol=0, atol=1e-4 * span)
    assert_allclose(-int2, m2 - m2[0], rtol=0, atol=1e-4 * span)


def test_adiabatic_choked_discharge_closed_form(any_bench):
    """docs/closed_forms.md C4: n = 1.4, the chamber temperature follows the pressure and enters the flow."""
    k = 1.4
    P0 = any_bench.P_s - EPS_P
    b = any_bench.replace(n=k, P_i=P0, C_leak=0.0)  # chamber 2 starts at the polytropic reference (T_2 = T)
    plant = build_plant(PlantOptions(loop="open", regularise=False))
    x0 = {"Cv": b.C_max, "Cv_dot": 0.0, "P1": b.P_d + EPS_P, "P2": P0}
    t = np.linspace(0.0, 0.2, 401)
    res = simulate(b, Scenario(Constant(b.V_max)), 0.2, t=t, plant=plant, x0=x0, rtol=1e-10, atol=1e-10)
    V2 = b.A_2 * (b.x_0 + b.x_m)
    a = b.R * b.C_max * b.rho_ANR * np.sqrt(b.T_ANR * b.T) / V2
    expected = P0 * (1.0 + 0.5 * (k - 1.0) * a * t) ** (-2.0 * k / (k - 1.0))
    choked = res["P2"] >= b.P_d / b.b
    assert choked.sum() > 50
    # the same IDAS tolerances as the isothermal cases: 1e-7 relative
    assert_allclose(res["P2"][choked], expected[choked], rtol=1e-7)
