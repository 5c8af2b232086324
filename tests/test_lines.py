"""Connecting lines valve -> chambers as lumped segments (docs/assumptions.md A11) against their closed forms."""

import math

import casadi as ca
import numpy as np
import pytest

import pneuforce as pf
from pneuforce.model.lines import friction_drop, line_rates, lumped_first_mode_hz, quarter_wave_hz
from pneuforce.model.plant import plant_for

B = pf.load_bench("bertolino2025")
KAPPA, R, T, L, D_LINE = 1.4, 287.5, 293.15, 1.0, 0.012
C_SOUND = math.sqrt(KAPPA * R * T)
P0 = 5e5


def lone_line(N, mu=1e-12):
    """One line fed by a mass flow ``u`` at node 1 and open into a constant pressure P0 at its far end."""
    p, G, u = ca.SX.sym("p", N), ca.SX.sym("G", N), ca.SX.sym("u")
    dp, dG, _ = line_rates([p[k] for k in range(N)], [G[k] for k in range(N)], u, P0, kappa=KAPPA, R=R, T=T, L=L,
                           d=D_LINE, mu=mu)
    return ca.vertcat(p, G), u, ca.vertcat(*dp, *dG)


def first_mode_hz(N):
    x, u, f = lone_line(N)
    A = np.asarray(ca.Function("A", [x, u], [ca.jacobian(f, x)])(np.r_[np.full(N, P0), np.zeros(N)], 0.0))
    ev = np.linalg.eigvals(A)
    return float(np.min(np.abs(ev.imag[ev.imag > 1e-6]))) / (2 * math.pi)


def test_the_first_resonance_is_the_quarter_wave():
    """Lossless (mu = 1e-12), fed by a flow and open at the far end: the lumped line's lowest mode is its own
    closed form 2 (c/dx) sin(pi/(4N)) to 1e-9 (the wall losses left at mu = 1e-12 shift it by ~1e-12), and tends
    to the quarter wave c/(4L) = 85.9 Hz of 1 m of air at second order in 1/N (the error falls by 4 +- 0.1 per
    doubling; 0.1 % at N = 10)."""
    q = quarter_wave_hz(L, KAPPA, R, T)
    assert q == pytest.approx(85.875, abs=1e-3)
    errs = []
    for N in (5, 10, 20, 40):
        f1 = first_mode_hz(N)
        assert f1 == pytest.approx(lumped_first_mode_hz(L, N, KAPPA, R, T), rel=1e-9)
        errs.append(abs(f1 / q - 1.0))
    assert errs[1] < 1.1e-3
    for a, b in zip(errs, errs[1:], strict=False):
        assert a / b == pytest.approx(4.0, abs=0.1)


def test_a_front_takes_L_over_c_to_cross_the_line():
    """A flow step into the lossless line: at the open far end the flow jumps from 0 to twice the step when the
    front arrives, at L/c = 2.91 ms for 1 m. The lumped line smears the jump (its short waves are slow); the time
    the far-end flow passes the step's value, the jump's middle, is L/c to 5 % at N = 10 and closer as N grows
    (4.1, 2.7, 1.75 % at 10, 20, 40: the dispersion's spread shrinks like N^-2/3)."""
    G0 = 1e-3
    errs = []
    for N in (10, 20, 40):
        x, u, f = lone_line(N)
        grid = np.linspace(0.0, 2 * L / C_SOUND, 4001)
        integ = ca.integrator("front", "cvodes", {"x": x, "ode": ca.substitute(f, u, G0)}, 0.0, grid,
                              {"reltol": 1e-10, "abstol": 1e-12})
        G_end = np.asarray(integ(x0=np.r_[np.full(N, P0), np.zeros(N)])["xf"])[2 * N - 1]
        assert np.max(G_end[grid < 0.8 * L / C_SOUND]) < 0.05 * G0  # nothing arrives early
        errs.append(grid[np.argmax(G_end >= G0)] / (L / C_SOUND) - 1.0)
    assert 0 < errs[0] < 0.05
    assert errs[0] > errs[1] > errs[2] > 0


def test_friction_is_poiseuille_when_laminar_and_blasius_when_turbulent():
    """The blended friction drop against the two laws evaluated separately: Hagen-Poiseuille 32 mu dx v / d^2 at
    Re = 10 (to 1e-3: the turbulent term's share there, 4e-4) and Blasius' f = 0.3164 Re^-1/4 at Re = 1e5 (to 1e-3: the
    laminar term's share, (64/Re)^2 / f^2 / 2); odd in
    the flow, and its slope at zero flow Poiseuille's."""
    mu, d, dx, rho = 1.81e-5, D_LINE, 0.1, 6.0
    A = math.pi * d**2 / 4
    for Re, rel in ((10.0, 1e-3), (1e5, 1e-3)):
        G = Re * A * mu / d
        v = G / (rho * A)
        got = float(friction_drop(G, rho, mu, d, dx))
        want = 32 * mu * dx * v / d**2 if Re < 2000 else 0.3164 * Re**-0.25 * dx / d * rho * v**2 / 2
        assert got == pytest.approx(want, rel=rel)
        assert float(friction_drop(-G, rho, mu, d, dx)) == pytest.approx(-got, rel=1e-12)
    g = ca.SX.sym("g")  # smooth through zero flow: the slope there is Poiseuille's, finite
    slope = float(ca.Function("s", [g], [ca.jacobian(friction_drop(g, rho, mu, d, dx), g)])(0.0))
    assert slope == pytest.approx(32 * mu * dx / (rho * A * d**2), rel=1e-9)


def plant_point(bench):
    pl = plant_for(bench, loop="open")
    op = pf.paper_point(bench, loop="open", plant=pl)
    return pl, op


def test_the_line_states_and_mass_balance_in_the_plant():
    """At a perturbed state of the open-loop plant with 1 m lines: the rates of the node masses sum to what the
    valve feeds minus what the last segment hands the chamber, on each side (to 1e-12, rounding); the chamber
    takes exactly the last segment's flow."""
    b = B.replace(L_line=1.0, n_seg=6)
    pl, op = plant_point(b)
    rng = np.random.default_rng(1)
    x = op.x + rng.normal(size=pl.nx) * pl.x_scale * 0.01
    ev = pl.evaluate(x, op.z, op.u, pl.param_vector(b))
    ode, y = dict(zip(pl.state_names, ev["ode"], strict=True)), dict(zip(pl.output_names, ev["y"], strict=True))
    st = dict(zip(pl.state_names, x, strict=True))
    Vs = math.pi * b.d_line**2 / 4 * b.L_line / b.n_seg
    for j, sign in ((1, 1.0), (2, -1.0)):
        dm = sum((0.5 if k == 1 else 1.0) * Vs * ode[f"P{j}_l{k}"] for k in range(1, 7)) / (b.kappa * b.R * b.T)
        assert dm == pytest.approx(y[f"Gv{j}"] - st[f"G{j}_l6"], rel=1e-12, abs=1e-15)
        assert sign * y[f"G{j}"] == pytest.approx(st[f"G{j}_l6"], rel=1e-12)


def test_the_plant_with_lines_against_finite_differences(jacobian_matches_fd):
    """The exact Jacobian of the closed-loop plant with 1 m lines at a trimmed point against central differences
    (step 1e-6 of each state's scale; agreement to 1e-5 of each column's largest entry)."""
    b = B.replace(L_line=1.0)
    pl = plant_for(b)
    op = pf.trim(b, 2000.0, plant=pl)
    p = pl.param_vector(b)
    jacobian_matches_fd(pl, op.x, op.z, op.u, p)


def test_the_plant_shows_the_line_resonance():
    """The open-loop plant at the paper's point with 1 m lines of 20 segments has a lightly damped pole pair
    within 5 % of the quarter wave 2 pi 85.9 rad/s (the valve's orifice is nearly a flow source, the chamber
    nearly a pressure node: about 30 times the line's volume)."""
    b = B.replace(L_line=1.0, n_seg=20)
    pl, op = plant_point(b)
    lin = pf.linearize(pl, op, inputs=["V_ref"], outputs=["F_e"])
    ev = np.linalg.eigvals(lin.sys.A)
    w = 2 * math.pi * quarter_wave_hz(1.0, b.kappa, b.R, b.T)
    near = ev[(np.abs(ev.imag) > 0.95 * w) & (np.abs(ev.imag) < 1.05 * w)]
    assert near.size >= 2 and np.all(-near.real / np.abs(near) < 0.2)


def test_a_high_order_roll_off_is_evaluated_where_the_modal_sum_cancels():
    """The Jacobian loop of a 1 m line in 10 segments (49 states) rolls off by 13 decades over the margins' grid;
    there the modal sum's terms cancel to nothing (it returned exact zeros at 26 points, and the margins took the
    log of them): ``freq_eval`` solves those points directly. Against direct solves at every 20th point: 1e-6."""
    from pneuforce.analysis.freqresp import _grid, freq_eval
    from pneuforce.analysis.loop import loop_model

    L = loop_model(B.replace(L_line=1.0, n_seg=10), "jacobian").L
    w = _grid()
    H = freq_eval(L, w)
    A, Bm, C, D = (np.asarray(x, float) for x in (L.A, L.B, L.C, L.D))
    ref = np.array([(C @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, Bm))[0, 0] + D[0, 0] for wi in w[::20]])
    assert np.all(np.abs(H) > 0)
    np.testing.assert_allclose(H[::20], ref, rtol=1e-6)


@pytest.mark.slow
def test_a_short_line_is_the_valve_on_the_cylinder_and_the_margins_settle_in_N():
    """A 1 mm line changes the Jacobian loop's margins by < 0.01 dB / 0.01 deg. With a 1 m line the gain margin
    settles as the segments grow: from 5 segments on within 0.1 dB of 40, from 10 within 0.05 dB (measured 10.43,
    10.54, 10.60, 10.62, 10.63, 10.64 dB at 2, 3, 5, 10, 20, 40), 8 dB under the valve on the cylinder."""
    base = pf.loop_figures(B, "jacobian")
    short = pf.loop_figures(B.replace(L_line=1e-3, n_seg=2), "jacobian")
    assert short["gain_margin_db"] == pytest.approx(base["gain_margin_db"], abs=0.01)
    assert short["phase_margin_deg"] == pytest.approx(base["phase_margin_deg"], abs=0.01)
    gm = {N: pf.loop_figures(B.replace(L_line=1.0, n_seg=N), "jacobian")["gain_margin_db"] for N in (5, 10, 20, 40)}
    assert all(abs(gm[N] - gm[40]) < 0.1 for N in (5, 10, 20))
    assert abs(gm[10] - gm[40]) < 0.05 and abs(gm[20] - gm[40]) < 0.05
    assert gm[40] < base["gain_margin_db"] - 5.0  # the line costs margin: the effect the report shows


def test_the_line_damping_grows_with_the_amplitude():
    """1 m lines, the closed loop's response at 387 rad/s (near its line resonance): a 200 N setpoint sine follows
    the exact Jacobian to 0.1 dB (measured 0.001 dB); a 1000 N sine comes out more than 2 dB lower (measured
    3.9 dB): the lines' turbulent friction, growing with the flow, damps the resonance."""
    from pneuforce.analysis.sinestream import frequency_response

    b = B.replace(L_line=1.0)
    small = frequency_response(b, [387.038], 200.0, progress=False, workers=1).frame
    large = frequency_response(b, [387.038], 1000.0, progress=False, workers=1).frame
    assert small["nonlinear_mag_db"][0] == pytest.approx(small["jacobian_mag_db"][0], abs=0.1)
    assert large["nonlinear_mag_db"][0] < large["jacobian_mag_db"][0] - 2.0
