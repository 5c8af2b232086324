"""The thermal chamber model (chamber = "thermal", docs/assumptions.md A10) against its closed forms."""

import math

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.model.plant import plant_for

B = pf.load_bench("bertolino2025")


def closed_valve_run(h_w, T=1.0):
    """Open loop, valve shut and leak-free, the rod moved by 20 mm at 1 Hz: the chambers are closed volumes."""
    b = B.replace(chamber="thermal", h_w=h_w, C_leak=0.0)
    pl = plant_for(b, loop="open")
    x0 = {"P1": 4.5e5, "P2": 4.5e5, "T1": b.T_w, "T2": b.T_w}
    scen = pf.Scenario(pf.Constant(0.0), pf.RodSine(amplitude=0.02, omega=2 * math.pi))
    r = pf.simulate(b, scen, T, dt=1e-3, loop="open", x0=x0, rtol=1e-10, atol=1e-10)
    x = np.asarray(r["x"])
    V1 = b.A_1 * (b.x_0 + b.x_m + x)
    V2 = b.A_2 * (b.x_0 + b.x_m - x)
    return b, pl, r, V1, V2


def test_without_heat_transfer_a_closed_chamber_is_adiabatic():
    """h_w = 0: P V^kappa and T V^(kappa - 1) stay constant in each chamber (to 1e-7: the integration)."""
    b, _, r, V1, V2 = closed_valve_run(0.0)
    for P, Tc, V in ((r["P1"], r["T1"], V1), (r["P2"], r["T2"], V2)):
        inv = np.asarray(P) * V**b.kappa
        tinv = np.asarray(Tc) * V ** (b.kappa - 1.0)
        assert np.ptp(inv) / inv[0] < 1e-7 and np.ptp(tinv) / tinv[0] < 1e-7
        assert np.ptp(np.asarray(P)) > 1e4  # the motion compresses the air by a tenth of a bar or more


def test_with_strong_heat_transfer_a_closed_chamber_is_isothermal():
    """h_w = 1e6 W/(m^2 K): the thermal time constant m c_v / (h_w A_w) is about 0.01 ms against a 1 s motion, so
    P V is constant to the ratio of the two (bound 1e-4) and T stays at the wall's within 0.01 K."""
    b, _, r, V1, V2 = closed_valve_run(1e6)
    for P, Tc, V in ((r["P1"], r["T1"], V1), (r["P2"], r["T2"], V2)):
        pv = np.asarray(P) * V
        assert np.ptp(pv) / pv[0] < 1e-4
        assert np.max(np.abs(np.asarray(Tc) - b.T_w)) < 0.01


def test_mass_balance_of_a_charging_chamber():
    """The valve opened by a 2 V step: the air mass P V / (R T) of chamber 1 grows by the time integral of its net
    inflow G1 (Simpson on a 10 us grid; to 1e-6 of the mass taken in)."""
    from scipy.integrate import simpson

    b = B.replace(chamber="thermal")
    scen = pf.Scenario(pf.Step(final=2.0, t_step=0.01))
    t = np.linspace(0.0, 0.1, 10001)
    x0 = {"P1": 4.5e5, "P2": 4.5e5, "T1": b.T_w, "T2": b.T_w}
    r = pf.simulate(b, scen, 0.1, t=t, loop="open", x0=x0, rtol=1e-10, atol=1e-10)
    V1 = b.A_1 * (b.x_0 + b.x_m)
    m = np.asarray(r["P1"]) * V1 / (b.R * np.asarray(r["T1"]))
    taken = simpson(np.asarray(r["G1"]), x=t)
    assert m[-1] - m[0] == pytest.approx(taken, rel=1e-6)
    assert np.max(r["T1"]) > b.T_w + 5.0  # charging heats the chamber: the model is not isothermal


def test_the_jacobian_against_finite_differences(jacobian_matches_fd):
    """The exact Jacobian of the thermal plant at a trimmed point against central differences (step 1e-6 of each
    state's scale; agreement to 1e-5 of the largest entry of each column)."""
    b = B.replace(chamber="thermal")
    pl = plant_for(b)
    op = pf.trim(b, 2000.0, plant=pl)

    jacobian_matches_fd(pl, op.x, op.z, op.u, pl.param_vector(b))


def test_the_margins_shift_by_the_adiabatic_stiffness():
    """Near the phase crossover (about 425 rad/s) the thermal time constant (seconds, at h_w = 30) is long: the air
    is compressed adiabatically, kappa times stiffer than the isothermal polytropic bench (n = 1); the loop gain
    grows by kappa there, the gain margin shrinks by 20 log10(1.4) = 2.92 dB (to 0.05 dB)."""
    iso = pf.loop_figures(B, "jacobian")
    th = pf.loop_figures(B.replace(chamber="thermal"), "jacobian")
    assert iso["gain_margin_db"] - th["gain_margin_db"] == pytest.approx(20 * math.log10(B.replace(
        chamber="thermal").kappa), abs=0.05)


def test_a_bench_file_chooses_the_chamber_model(tmp_path):
    from pneuforce.errors import ParameterError
    from pneuforce.model.benchfile import models_dir

    text = (models_dir() / "bertolino2025.toml").read_text()
    f = tmp_path / "b.toml"
    f.write_text('chamber = { value = "thermal", provenance = "assumed", note = "energy balance" }\n' + text)
    b = pf.load_bench(f)
    assert b.chamber == "thermal" and "T1" in plant_for(b).state_names
    f.write_text('chamber = "thermic"\n' + text)
    with pytest.raises(ParameterError, match="chamber = 'thermic'; did you mean 'thermal'"):
        pf.load_bench(f)


def test_energy_balance_of_both_chambers():
    """The valve opened by a 2 V step while the rod moves (20 mm, 5 Hz) and the walls exchange heat: the internal
    energy P V / (kappa - 1) of each chamber changes by the time integral of its enthalpy inflow, minus the work
    P dV/dt, plus the heat from the walls (Simpson on a 10 us grid; to 1e-6 of the energy exchanged)."""
    from scipy.integrate import simpson

    b = B.replace(chamber="thermal", h_w=200.0)
    scen = pf.Scenario(pf.Step(final=2.0, t_step=0.01), pf.RodSine(amplitude=0.02, omega=2 * math.pi * 5))
    t = np.linspace(0.0, 0.1, 10001)
    x0 = {"P1": 4.5e5, "P2": 4.5e5, "T1": b.T_w, "T2": b.T_w}
    r = pf.simulate(b, scen, 0.1, t=t, loop="open", x0=x0, rtol=1e-10, atol=1e-10)
    x, v = np.asarray(r["x"]), np.asarray(r["v"])
    for i, (V, Vd) in enumerate(((b.A_1 * (b.x_0 + b.x_m + x), b.A_1 * v),
                                 (b.A_2 * (b.x_0 + b.x_m - x), -b.A_2 * v)), start=1):
        P = np.asarray(r[f"P{i}"])
        U = P * V / (b.kappa - 1.0)
        rate = np.asarray(r[f"H{i}"]) - P * Vd + np.asarray(r[f"Q{i}"])
        exchanged = simpson(np.abs(rate), x=t)
        assert U[-1] - U[0] == pytest.approx(simpson(rate, x=t), abs=1e-6 * exchanged)
