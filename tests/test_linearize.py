"""Exact linearization, the secant check, margins, trim and sensitivities, each against an independent route."""

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pneuforce import OperatingPointError, Scenario, Step, paper_point, plant_for, simulate, stall_force, trim
from pneuforce.analysis.check import AGREEMENT_RTOL, secant_check
from pneuforce.analysis.freqresp import bandwidth, freq_eval, loop_margins
from pneuforce.analysis.linearize import linearize
from pneuforce.analysis.loop import loop_model
from pneuforce.analysis.margins import PAPER_FIGURES, compare_to_paper, loop_figures
from pneuforce.analysis.operating import consistent_z
from pneuforce.analysis.secant import FORMULA_INPUTS, secant_coefficients, secant_formulas
from pneuforce.analysis.sensitivity import sensitivities


def _fd_jacobians(plant, point):
    """Central differences of the reduced ODE f(x, z(x, u), u) and outputs, steps scaled per state."""
    p = plant.param_vector(point.bench)

    def F(x, u):
        z = consistent_z(plant, x, u, p, point.z)
        r = plant.evaluate(x, z, u, p)
        return r["ode"], r["y"]

    nx, nu = plant.nx, plant.nu
    A = np.zeros((nx, nx))
    Cm = np.zeros((len(plant.output_names), nx))
    for i in range(nx):
        h = 1e-6 * plant.x_scale[i]
        e = np.zeros(nx)
        e[i] = h
        (fp, yp), (fm, ym) = F(point.x + e, point.u), F(point.x - e, point.u)
        A[:, i] = (fp - fm) / (2 * h)
        Cm[:, i] = (yp - ym) / (2 * h)
    B = np.zeros((nx, nu))
    scales = {"F_set": 1e3, "V_ref": 1.0, "x_rod": 1e-3, "v_rod": 1e-2, "a_rod": 1.0, "V_ff": 1.0}
    u_scale = np.array([scales[k] for k in plant.input_names])
    for j in range(nu):
        h = 1e-6 * u_scale[j]
        e = np.zeros(nu)
        e[j] = h
        (fp, _), (fm, _) = F(point.x, point.u + e), F(point.x, point.u - e)
        B[:, j] = (fp - fm) / (2 * h)
    return A, B, Cm


def _check_against_fd(plant, point):
    lin = linearize(plant, point)
    A_fd, B_fd, C_fd = _fd_jacobians(plant, point)
    # central differences with h = 1e-6 of each state's scale: truncation ~1e-12 relative, rounding ~1e-10;
    # compare each column relative to its own size
    for M, M_fd in ((lin.A, A_fd), (lin.B, B_fd), (lin.C, C_fd)):
        for j in range(M.shape[1]):
            scale = max(np.max(np.abs(M_fd[:, j])), 1e-300)
            assert_allclose(M[:, j], M_fd[:, j], rtol=0, atol=1e-6 * scale)


def test_jacobian_vs_central_differences_paper_point(any_bench):
    pt = paper_point(any_bench, loop="open")
    _check_against_fd(pt.plant, pt)


def test_jacobian_vs_central_differences_closed_loop_trim(bench):
    b = bench.replace(C_leak=1.8e-9, n=1.2)
    op = trim(b, 3000.0, x_rod=0.05)
    _check_against_fd(op.plant, op)


def test_paper_point_is_not_an_equilibrium(bench):
    pt = paper_point(bench)
    assert not pt.is_equilibrium
    i1 = pt.plant.state_names.index("P1")
    # the drift is the open valve's flow into chamber 1: R T G10 / V1 with G10 from the ISO law (hand-evaluated)
    u = (0.5 - 0.2) / 0.8
    G10 = 4.5e-8 * 1.2 * 8e5 * np.sqrt(1 - u**2)
    V1 = np.pi * 0.16**2 / 4 * (0.175 + 0.010)
    # the plant's regularised law differs from the exact one at r = 0.5 by 6.1e-7 (regularisation_error_bound)
    assert_allclose(pt.drift[i1], 287.5 * 293.15 * G10 / V1, rtol=1e-6)


def test_secant_formulas_vs_hand_computation(bench):
    """Table I numbers through an independent route: the actuator transfer function built from polynomials."""
    rho, C0, ba, bs, b = 1.2, 4.5e-8, 0.5, 0.24, 0.2
    Ps, Pd = 8e5, 1e5
    P10, P20 = ba * Ps, Pd / bs
    A = np.pi * 0.160**2 / 4
    w = (0.175 + 0.010) / (1.0 * 287.5 * 293.15)  # x_0 + x_m over n R T (docs/departures.md D5)
    # the flow gains from the geometry of the two secant lines (docs/departures.md, facts about the secant
    # model), not from the formulas: Eq. (10) joins (Ps, 0) to (P10, rho C Ps), Eq. (14) joins (Pd, 0) to
    # (P20, rho C Pd/b); each line's value at its reference point is linear in C
    GQ1 = rho * Ps                        # dG1/dC at P10: the line's value per unit conductance
    GPQ1 = (0.0 - rho * C0 * Ps) / (Ps - P10)      # the slope of the line through both points
    GQ2 = rho * Pd / b
    GPQ2 = (rho * C0 * Pd / b - 0.0) / (P20 - Pd)
    assert_allclose([GQ1, GPQ1], [960000.0, -1.08e-7], rtol=1e-12)
    # Chamber balances with the rod blocked, in s (ascending-power polynomials avoided: numpy poly1d)
    s = np.poly1d([1.0, 0.0])
    n1, d1 = np.poly1d([A * GQ1]), A * w * s - GPQ1  # A1 dP1 = A1 GQ1/(A1 w s - GPQ1) dC
    n2, d2 = np.poly1d([A * GQ2]), A * w * s + GPQ2  # -A2 dP2 = A2 GQ2/(A2 w s + GPQ2) dC
    num = n1 * d2 + n2 * d1
    den = d1 * d2
    num, den = num / den.coeffs[-1], den / den.coeffs[-1]
    k_v = 9e-8 / 10.0
    c = secant_coefficients(bench)
    assert_allclose(c.G_Q1, GQ1, rtol=1e-13)
    assert_allclose(c.G_PQ1, GPQ1, rtol=1e-13)
    assert_allclose(c.G_Q2, GQ2, rtol=1e-13)
    assert_allclose(c.G_PQ2, GPQ2, rtol=1e-13)
    assert_allclose(c.K_f, k_v * num.coeffs[-1], rtol=1e-12)
    assert_allclose(c.tau, num.coeffs[0] / num.coeffs[-1], rtol=1e-12)
    assert_allclose(c.sigma_A, 1 / np.sqrt(den.coeffs[0]), rtol=1e-12)
    assert_allclose(c.xi_A, den.coeffs[1] / 2 * c.sigma_A, rtol=1e-12)


def test_three_way_check(any_bench):
    chk = secant_check(any_bench)
    assert chk.findings == []
    for k, v in chk.relative_differences["secant_jacobian"].items():
        assert abs(v) <= AGREEMENT_RTOL, k  # (a) and (b) are the same rational numbers: rounding only
    # (c) differs: the tangent of the elliptic law is flatter than the secant at P10 (Fig. 2)
    assert abs(chk.relative_differences["iso_jacobian"]["G_PQ1"]) > 0.5
    d = chk.max_differences["secant_formula vs secant_jacobian"]
    assert d["plant_mag_db"] < 1e-9 and d["plant_phase_deg"] < 1e-9
    js = chk.to_dict()
    for key in ("secant_formula", "secant_jacobian", "iso_jacobian"):
        assert set(js[key]) == {"G_Q1", "G_PQ1", "G_Q2", "G_PQ2", "K_f", "tau", "sigma_A", "xi_A"}
    assert "P_s" in js["bench"] and js["operating_point"]["is_equilibrium"] is False
    # the disturbance the paper leaves out: hand form (a) vs the secant Jacobian's speed and acceleration
    # columns, both exact rational functions; ss -> tf conversion rounding only
    assert chk.disturbance["speed_terms_max_rel_diff"] < 1e-9
    # the drift at the paper's point adds a position term (large at low frequency) the hand model cannot have
    assert chk.disturbance["position_term_max_rel_size"] > 0.1


@pytest.mark.parametrize("model", ["secant", "jacobian", "secant_jacobian"])
def test_margins_vs_python_control(bench, model):
    lm = loop_model(bench, model)
    m = loop_margins(lm.L)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(lm.L)
    assert_allclose(m.gain_margin_db, 20 * np.log10(gm), rtol=1e-6)
    assert_allclose(m.phase_margin_deg, pm, rtol=1e-6)
    assert_allclose(m.phase_crossover_rad_s, wpc, rtol=1e-6)
    assert_allclose(m.gain_crossover_rad_s, wgc, rtol=1e-6)
    # the vectorised evaluation against python-control's own frequency response
    w = np.logspace(-1, 3, 50)
    assert_allclose(freq_eval(lm.T, w), control.frequency_response(lm.T, w).complex.ravel(), rtol=1e-9)


def test_one_response_at_a_grid_and_at_single_points_and_its_ms_against_python_control(bench):
    """:class:`Response` (the system balanced once for a root search's many points) against python-control's own
    ``frequency_response`` of the same loop, independent of the balancing and the modal sum: on a grid (the modal
    path) and at single points (the direct path) to 1e-9 relative; the peak sensitivity ``loop_margins(...,
    ms=True)`` takes from its grid against ``max |1/(1 + L)|`` of python-control's response on that grid."""
    from pneuforce.analysis.freqresp import Response, _grid

    lm = loop_model(bench, "jacobian")
    R = Response(lm.L)
    w = np.logspace(-2, 5, 300)
    assert_allclose(R(w), control.frequency_response(lm.L, w).complex.ravel(), rtol=1e-9)
    for wq in (0.3, 36.0, 425.0, 9e4):
        assert_allclose(R.at(wq), control.frequency_response(lm.L, [wq]).complex.ravel()[0], rtol=1e-9)
    g = _grid()
    ms_ref = np.max(1.0 / np.abs(1.0 + control.frequency_response(lm.L, g).complex.ravel()))
    assert_allclose(loop_margins(lm.L, ms=True).ms, ms_ref, rtol=1e-9)


def test_bandwidth_is_the_minus_3db_point(bench):
    lm = loop_model(bench, "secant")
    f = bandwidth(lm.T)
    mag0 = abs(freq_eval(lm.T, [1e-3])[0])
    assert_allclose(abs(freq_eval(lm.T, [2 * np.pi * f])[0]) / mag0, 10 ** (-3 / 20), rtol=1e-9)


def test_paper_figures_reproduced(bench):
    """GM, PM and both crossovers within the paper's tolerances; the bandwidth is reported as differing."""
    cmp = compare_to_paper(loop_figures(bench, "secant"))
    for k in ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s", "phase_crossover_rad_s"):
        assert cmp[k]["within"], (k, cmp[k])
    # 6.8 Hz is not reachable together with a 35.4 rad/s crossover at 87.5 deg (docs/departures.md D7, README)
    assert not cmp["bandwidth_hz"]["within"]
    assert cmp["bandwidth_hz"]["toolkit"] < PAPER_FIGURES["bandwidth_hz"]


def test_trim_is_an_equilibrium(bench):
    for b, F in ((bench, 1000.0), (bench, -6000.0), (bench.replace(C_leak=1e-9), 3000.0)):
        op = trim(b, F)
        r = op.plant.evaluate(op.x, op.z, op.u, op.plant.param_vector(b))
        assert np.max(np.abs(r["ode"] / op.plant.x_scale)) < 1e-9
        assert np.max(np.abs(r["alg"])) < 1e-9
        assert_allclose(op.outputs["F_e"], F, rtol=1e-10)
        assert op.is_equilibrium
    op = trim(bench, 2000.0, loop="open")
    assert op.is_equilibrium and abs(op.outputs["F_e"] - 2000.0) < 1e-6


@pytest.mark.parametrize("fraction", [-0.7, -0.2, 0.0, 0.4, 0.9])
def test_trim_across_the_force_range(any_bench, fraction):
    F = fraction * stall_force(any_bench)
    op = trim(any_bench, F)
    r = op.plant.evaluate(op.x, op.z, op.u, op.plant.param_vector(any_bench))
    assert np.max(np.abs(r["ode"] / op.plant.x_scale)) < 1e-9  # Newton's tolerance on scaled residuals
    assert_allclose(op.outputs["F_e"], F, rtol=1e-9, atol=1e-6)
    for k in ("P1", "P2"):
        assert any_bench.P_d <= op.state[k] <= any_bench.P_s


def test_trim_errors(bench):
    with pytest.raises(OperatingPointError, match="cannot be held"):
        trim(bench, 2e4)
    with pytest.raises(OperatingPointError, match="leaves the stroke"):
        trim(bench, 0.0, x_rod=0.5)
    with pytest.raises(ValueError, match="leak-free"):
        trim(bench.replace(C_leak=1e-9), 0.0, P_sum=9e5)


def test_small_step_linear_vs_nonlinear(bench):
    """About a trimmed equilibrium a 5 N step of the nonlinear loop follows the Jacobian model.

    A leaky valve (2 % of C_max per orifice) and a narrow port switch keep the conductance on
    one side of C = 0 during the step, where the plant is smooth.
    """
    b = bench.replace(C_leak=0.02 * bench.C_max, C_eps=1e-6)
    F0, dF = 5000.0, 5.0
    op = trim(b, F0)
    lin = linearize(op.plant, op, inputs=["F_set"], outputs=["F_e"])
    scen = Scenario(Step(final=F0 + dF, initial=F0, t_step=0.01))
    t = np.linspace(0, 0.5, 1001)
    nl = simulate(b, scen, 0.5, t=t, rtol=1e-10, atol=1e-10)
    u = scen.command.evaluate(t) - F0
    lr = control.forced_response(lin.sys, T=t, U=u)
    dF_lin = np.ravel(lr.outputs)
    dF_nl = nl["F_e"] - F0
    # second-order terms of a 5 N step about 5 kN are ~1e-3 of the step; 1 % leaves room
    assert_allclose(dF_nl, dF_lin, rtol=0, atol=0.01 * dF)
    assert abs(dF_nl[-1] - dF) < 0.05 * dF


PARAMS_TO_CHECK = ["C_0", "b_a", "b_s", "D", "x_m", "P_s", "K_p", "K_i", "sigma_n", "xi_n", "sigma_R", "tau_d"]


def test_ad_sensitivities_vs_finite_differences(bench):
    tab = sensitivities(bench)
    base = loop_figures(bench, "secant")
    coef = secant_coefficients(bench).to_dict()
    for p in PARAMS_TO_CHECK:
        v = getattr(bench, p)
        h = 1e-5 * v
        up, dn = bench.replace(**{p: v + h}), bench.replace(**{p: v - h})
        cu, cd = secant_coefficients(up).to_dict(), secant_coefficients(dn).to_dict()
        for y in ("K_f", "tau", "sigma_A", "xi_A"):
            fd = (cu[y] - cd[y]) / (2 * h)
            # central differences at 1e-5 relative: error ~1e-10 of the derivative plus rounding
            assert_allclose(tab.absolute[y][p], fd, rtol=1e-6, atol=1e-9 * abs(coef[y] / v)), (y, p)
        fu, fdn = loop_figures(up, "secant"), loop_figures(dn, "secant")
        for y in ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s", "phase_crossover_rad_s",
                  "bandwidth_hz"):
            fd = (fu[y] - fdn[y]) / (2 * h)
            # the finite difference of root-found figures carries the root tolerance (1e-12 in log omega)
            assert_allclose(tab.absolute[y][p], fd, rtol=1e-4, atol=1e-6 * abs(base[y] / v)), (y, p)


def test_rod_position_sensitivity(bench):
    q = {k: getattr(bench, k) for k in FORMULA_INPUTS}
    printed, general = secant_formulas(q), secant_formulas(q, x_rod=0.0)
    for k in printed:
        assert_allclose(general[k], printed[k], rtol=1e-14)  # the general form reduces to Eqs. (23)-(25)
    tab = sensitivities(bench)
    h = 1e-5
    up, dn = secant_formulas(q, x_rod=h), secant_formulas(q, x_rod=-h)
    for y in ("tau", "sigma_A", "xi_A"):
        fd = (up[y] - dn[y]) / (2 * h)
        assert_allclose(tab.absolute[y]["x_rod"], fd, rtol=1e-5, atol=1e-12 * abs(printed[y]))
    # parameters outside the secant model have exactly zero sensitivity
    assert tab.absolute["K_f"]["M"] == 0.0 and tab.absolute["gain_margin_db"]["F_C"] == 0.0


def test_linearize_names_and_errors(bench):
    pt = paper_point(bench, loop="open")
    lin = linearize(pt.plant, pt, inputs=["V_ref"], outputs=["F_e", "P1"])
    assert list(lin.sys.state_labels) == list(pt.plant.state_names)
    assert list(lin.sys.output_labels) == ["F_e", "P1"] and list(lin.sys.input_labels) == ["V_ref"]
    with pytest.raises(KeyError, match="no input 'F_set'"):
        linearize(pt.plant, pt, inputs=["F_set"])
    with pytest.raises(ValueError, match="another plant"):
        linearize(plant_for(bench), pt)


def test_the_equilibriums_derivative_follows_each_parameter_through_the_trim(bench):
    """``equilibrium_function`` (a calibration's initial state, differentiated by the implicit function theorem)
    against central differences of ``trim`` itself on benches with one parameter moved: the supply pressure (the
    leak-free trim's pressure sum P_s + P_d moves with it), the valve's conductance and the friction. 1e-5 of the
    largest state sensitivity (the differences' truncation at a step of 1e-4 relative)."""
    import casadi as ca

    from pneuforce.analysis.operating import equilibrium_function

    plant = plant_for(bench)
    f = equilibrium_function(plant, bench, 800.0)
    p = ca.MX.sym("p", plant.p.numel())
    J = ca.Function("J", [p], [ca.jacobian(f(p)[0], p)])(plant.param_vector(bench)).full()
    for name in ("P_s", "C_max", "F_C"):
        k = plant.param_names.index(name)
        h = 1e-4 * getattr(bench, name)
        xp, xm = (trim(bench.replace(**{name: getattr(bench, name) + d}), 800.0).x / plant.x_scale for d in (h, -h))
        fd = (xp - xm) / (2 * h)
        assert np.max(np.abs(J[:, k] - fd)) <= 1e-5 * max(np.max(np.abs(fd)), 1e-12), name
