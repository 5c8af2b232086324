"""The regulated supply (docs/assumptions.md A14): regulator, reservoir and supply line against closed forms."""

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.errors import ParameterError
from pneuforce.model.flow import iso6358_mass_flow
from pneuforce.model.plant import plant_for

B = pf.load_bench("bertolino2025")
SUP = B.replace(C_reg=2e-7, dP_reg=5e4, P_res=1e6)


def outputs_at(bench, **states):
    pl = plant_for(bench, loop="open")
    op = pf.paper_point(bench, loop="open", plant=pl)
    x = np.array(op.x, float)
    for k, v in states.items():
        x[pl.state_names.index(k)] = v
    ev = pl.evaluate(x, op.z, op.u, pl.param_vector(bench))
    return (dict(zip(pl.state_names, ev["ode"], strict=True)), dict(zip(pl.output_names, ev["y"], strict=True)), pl,
            op)


def iso(bench, pa, pb, C):
    return float(iso6358_mass_flow(pa, pb, C, bench.b, bench.T, m=bench.m_sub, rho_ANR=bench.rho_ANR,
                                   T_ANR=bench.T_ANR, b_lam=bench.b_lam))


def test_the_regulator_opens_in_proportion_to_the_droop_and_relieves_above_the_set_pressure():
    """Outlet dP_reg/2 below P_s: half the regulator's conductance from P_res; dP_reg/4 above: a quarter of it
    venting to the atmosphere; the ISO 6358 law evaluated separately (to 1e-12)."""
    b = SUP
    _, y, _, _ = outputs_at(b, P_sup=b.P_s - 0.5 * b.dP_reg)
    assert y["G_reg"] == pytest.approx(iso(b, b.P_res, b.P_s - 0.5 * b.dP_reg, 0.5 * b.C_reg), rel=1e-12)
    _, y, _, _ = outputs_at(b, P_sup=b.P_s + 0.25 * b.dP_reg)
    assert y["G_reg"] == pytest.approx(-iso(b, b.P_s + 0.25 * b.dP_reg, b.P_amb, 0.25 * b.C_reg), rel=1e-12)
    _, y, _, _ = outputs_at(b, P_sup=b.P_s)
    assert y["G_reg"] == 0.0


def test_the_outlet_droops_until_the_regulator_passes_the_draw():
    """At the paper's point (the valve open at C_0) the supply settles where the regulator passes what the valve
    draws (to 1e-9 relative), the outlet below P_s by less than the band, the valve's port lower still at the end
    of a 2 m supply line (the line's friction); the reservoir held."""
    b = SUP.replace(L_sup=2.0, n_seg=5, V_res=0.05)
    ode, y, pl, op = outputs_at(b)
    st = dict(zip(pl.state_names, op.x, strict=True))
    assert y["G_reg"] == pytest.approx(y["G_draw"], rel=1e-9)
    assert b.P_s - b.dP_reg < st["P_sup"] < b.P_s
    assert st["Ps_l1"] < st["P_sup"]
    assert st["P_res"] == b.P_res and ode["P_res"] < 0  # the reservoir is being drawn down


def test_the_reservoir_loses_what_the_regulator_passes():
    """Open loop, the valve opened by a 2 V step with a 20 l reservoir: the tank's air mass V P / (R T) falls by
    the time integral of the regulator's flow (Simpson on a 10 us grid; to 1e-6 of the mass passed)."""
    from scipy.integrate import simpson

    b = SUP.replace(V_res=0.02)
    t = np.linspace(0.0, 0.1, 10001)
    x0 = {"P1": 4.5e5, "P2": 4.5e5, "P_sup": b.P_s, "P_res": b.P_res}
    r = pf.simulate(b, pf.Scenario(pf.Step(final=2.0, t_step=0.01)), 0.1, t=t, loop="open", x0=x0, rtol=1e-10,
                    atol=1e-10)
    assert np.max(r["P_sup"]) <= b.P_s + 1.0  # charging: no relief flow
    lost = b.V_res / (b.R * b.T) * (r["P_res"][0] - r["P_res"][-1])
    assert lost == pytest.approx(simpson(np.asarray(r["G_reg"]), x=t), rel=1e-6)
    assert r["P_res"][0] - r["P_res"][-1] > 1e3  # it does drain


def test_the_supply_plant_against_finite_differences(jacobian_matches_fd):
    """The exact Jacobian with regulator, reservoir and a 2 m supply line at the paper's point (the regulator
    part-open, away from its kinks) against central differences (step 1e-6 of each state's scale; 1e-5)."""
    b = SUP.replace(L_sup=2.0, n_seg=4, V_res=0.05)
    _, _, pl, op = outputs_at(b)
    p = pl.param_vector(b)
    jacobian_matches_fd(pl, op.x, op.z, op.u, p)


def test_a_stiff_regulator_is_the_ideal_supply_and_a_weak_one_costs_bandwidth():
    """C_reg = 1e-5 with a 10 mbar band: the Jacobian loop's margins within 0.05 dB / 0.05 deg of the ideal supply.
    A regulator of twice the valve's conductance with a 0.5 bar band lowers the gain crossover."""
    ideal = pf.loop_figures(B, "jacobian")
    stiff = pf.loop_figures(B.replace(C_reg=1e-5, dP_reg=1e3), "jacobian")
    assert stiff["gain_margin_db"] == pytest.approx(ideal["gain_margin_db"], abs=0.05)
    assert stiff["phase_margin_deg"] == pytest.approx(ideal["phase_margin_deg"], abs=0.05)
    weak = pf.loop_figures(SUP, "jacobian")
    assert weak["gain_crossover_rad_s"] < ideal["gain_crossover_rad_s"] - 0.5


def test_supply_values_are_checked():
    with pytest.raises(ParameterError, match="P_res > P_s"):
        B.replace(C_reg=2e-7, P_res=7e5)
    with pytest.raises(ParameterError, match="supply line"):
        B.replace(L_sup=1.0)
    with pytest.raises(ParameterError, match="dP_reg"):
        B.replace(dP_reg=0.0)


def test_the_mpc_model_keeps_what_its_measurements_see():
    """Behind the closed valve of a blocked-rod equilibrium the supply's states (regulator outlet, reservoir,
    supply line) move nothing the load cell or the chamber gauges see: the MPC's model drops them (the observable
    subspace, grown by orthonormal Krylov steps in pneuforce.control.mpc.observable_part) and keeps its response
    from the valve command and the rod speed to the measured and tracked outputs: the discrete transfer functions
    of the full and the kept model agree at 12 points of the unit circle to 1e-9 of their size."""
    from pneuforce.control.mpc import MPCSettings, discrete_model, observable_part

    b = SUP.replace(V_res=0.05, L_sup=2.0, n_seg=4)
    m = discrete_model(b, MPCSettings(point_force=1000.0))
    n_full = plant_for(b, loop="open").nx
    assert m.A.shape[0] < n_full and m.state_names[0] == "mode1"
    # the same model without the reduction, built from the same pieces, for the comparison
    import pneuforce.control.mpc as mpc

    keep = mpc.observable_part
    try:
        mpc.observable_part = lambda A, Bs, Cs: (A, list(Bs), list(Cs), A.shape[0])
        full = discrete_model(b, MPCSettings(point_force=1000.0))
    finally:
        mpc.observable_part = keep
    assert full.A.shape[0] == n_full
    for z in np.exp(1j * np.linspace(0.05, np.pi, 12)):
        for Bf, Br in ((full.B, m.B), (full.Bv, m.Bv)):
            for Cf, Cr in ((full.Cy, m.Cy), (full.Cf[None, :], m.Cf[None, :])):
                Hf = Cf @ np.linalg.solve(z * np.eye(full.A.shape[0]) - full.A, Bf)
                Hr = Cr @ np.linalg.solve(z * np.eye(m.A.shape[0]) - m.A, Br)
                assert np.max(np.abs(Hf - Hr)) <= 1e-9 * np.max(np.abs(Hf))
    A, Bs, Cs, k = observable_part(np.eye(2) * 0.5, [np.ones(2)], [np.array([1.0, 0.0])])
    assert k == 1 and A.shape == (1, 1)
