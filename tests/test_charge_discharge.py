"""Richer and Hurmuzlu's chambers (chamber = "charge-discharge", docs/assumptions.md A13) against closed forms."""

import math

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.model.plant import plant_for

B = pf.load_bench("bertolino2025")
CD = B.replace(chamber="charge-discharge")


def random_states(pl, op, seed=0, k=5):
    rng = np.random.default_rng(seed)
    return [op.x + rng.normal(size=pl.nx) * pl.x_scale * 0.05 for _ in range(k)]


@pytest.mark.parametrize("loop", ["open", "closed"])
def test_unit_exponents_are_the_isothermal_chambers(loop):
    """alpha_in = alpha_out = alpha_v = 1 with the rod moving: the same rates as the polytropic plant with n = 1 at
    perturbed states (to 1e-12 relative: the same terms, summed in another order)."""
    iso = B.replace(n=1.0)
    cd = iso.replace(chamber="charge-discharge", alpha_in=1.0, alpha_out=1.0, alpha_v=1.0)
    pa, pb = plant_for(iso, loop=loop), plant_for(cd, loop=loop)
    op = pf.paper_point(iso, loop=loop, plant=pa)
    u = np.array(op.u, float)
    u[pa.input_names.index("v_rod")] = 0.05
    for x in random_states(pa, op):
        ra = pa.evaluate(x, op.z, u, pa.param_vector(iso))["ode"]
        rb = pb.evaluate(x, op.z, u, pb.param_vector(cd))["ode"]
        np.testing.assert_allclose(rb, ra, rtol=1e-12, atol=1e-12 * np.max(np.abs(ra)))


def test_charging_and_discharging_take_their_own_exponents():
    """The valve open towards chamber 1 (supply -> 1, 2 -> exhaust, leak-free), rod still: chamber 1 only charges
    and dP1/dt = alpha_in R T G1 / V1; chamber 2 only discharges and dP2/dt = -alpha_out R T G2 / V2 (to 1e-12)."""
    b = CD.replace(alpha_in=1.37, alpha_out=1.05)
    pl = plant_for(b, loop="open")
    op = pf.paper_point(b, loop="open", plant=pl)
    p = pl.param_vector(b)
    ev = pl.evaluate(op.x, op.z, op.u, p)
    ode, y = dict(zip(pl.state_names, ev["ode"], strict=True)), dict(zip(pl.output_names, ev["y"], strict=True))
    assert y["G1"] > 0 and y["G2"] > 0  # 1 charges, 2 discharges (G2 is the flow out of chamber 2)
    V1, V2 = b.A_1 * (b.x_0 + b.x_m), b.A_2 * (b.x_0 + b.x_m)
    assert ode["P1"] == pytest.approx(1.37 * b.R * b.T * y["G1"] / V1, rel=1e-12)
    assert ode["P2"] == pytest.approx(-1.05 * b.R * b.T * y["G2"] / V2, rel=1e-12)


def test_a_closed_chamber_follows_its_volume_exponent():
    """Valve shut and leak-free, the rod moved by 20 mm at 1 Hz: P V^alpha_v stays constant in each chamber (to
    1e-7: the integration), while the pressure swings by more than 0.1 bar."""
    b = CD.replace(C_leak=0.0, alpha_v=1.25)
    scen = pf.Scenario(pf.Constant(0.0), pf.RodSine(amplitude=0.02, omega=2 * math.pi))
    r = pf.simulate(b, scen, 1.0, dt=1e-3, loop="open", x0={"P1": 4.5e5, "P2": 4.5e5}, rtol=1e-10, atol=1e-10)
    x = np.asarray(r["x"])
    for P, V in ((r["P1"], b.A_1 * (b.x_0 + b.x_m + x)), (r["P2"], b.A_2 * (b.x_0 + b.x_m - x))):
        inv = np.asarray(P) * V**1.25
        assert np.ptp(inv) / inv[0] < 1e-7
        assert np.ptp(np.asarray(P)) > 1e4


def test_the_jacobian_against_finite_differences(jacobian_matches_fd):
    """The exact Jacobian of the closed-loop charge-discharge plant at a trimmed point against central differences
    (step 1e-6 of each state's scale; agreement to 1e-5 of each column's largest entry)."""
    pl = plant_for(CD)
    op = pf.trim(CD, 2000.0, plant=pl)
    p = pl.param_vector(CD)
    jacobian_matches_fd(pl, op.x, op.z, op.u, p)


def test_a_bench_file_chooses_it_and_its_exponents_are_checked(tmp_path):
    from pneuforce.errors import ParameterError
    from pneuforce.model.benchfile import models_dir

    text = (models_dir() / "bertolino2025.toml").read_text()
    f = tmp_path / "b.toml"
    f.write_text('chamber = "charge-discharge"\nalpha_in = 1.35\n' + text)
    b = pf.load_bench(f)
    assert b.chamber == "charge-discharge" and b.alpha_in == 1.35 and b.provenance["alpha_out"] == "assumed"
    f.write_text('chamber = "charge-discharge"\nalpha_in = 0.9\n' + text)
    with pytest.raises(ParameterError, match="alpha_in"):
        pf.load_bench(f)
