"""The exported plant: a fixed-step implicit step in C against IDAS on the same CasADi plant (docs K6)."""

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.control.plant_export import METHODS, export_plant, step_equations
from pneuforce.control.sil import CompilerMissing, ExportedPlant, build, compiler
from pneuforce.model.plant import plant_for

try:
    compiler()
    NO_CC = None
except CompilerMissing as exc:  # CI installs gcc and make, so this never skips there
    NO_CC = str(exc)
needs_cc = pytest.mark.skipif(NO_CC is not None, reason=str(NO_CC))

B = pf.load_bench("bertolino2025")


def built(tmp_path, loop, scheme, rate):
    export_plant(B, tmp_path, rate, loop, scheme)
    build(tmp_path)
    return ExportedPlant(tmp_path / "libpneuforce_plant.so")


def run_sine(plant, rate, T, amp, omega, input_index=0):
    """The plant driven by a sine on one input, sampled at each stage's time (the method's full order)."""
    h = 1.0 / rate
    t = np.arange(1, int(round(T * rate)) + 1) * h
    U = np.zeros((t.size, plant.stages, plant.nu))
    c = METHODS["be" if plant.stages == 1 else "radau2"][1]
    for i, ci in enumerate(c):
        U[:, i, input_index] = amp * np.sin(omega * (t - h + ci * h))
    x, y = plant.run(U)
    return t, x, y


@pytest.mark.slow
@needs_cc
def test_closed_loop_sine_against_idas_backward_euler_and_radau(tmp_path):
    """The paper's 1000 N sine at 100 rad/s for 1 s at 100 kHz. Backward Euler (the paper's ode1be) is first
    order: 0.16 N off IDAS over 790 N peak to peak (bound 0.5 N); halving the rate doubles its error (order 1,
    ratio within [1.6, 2.5]). Radau IIA (order 3) lands at 0.004 N, IDAS's own tolerance (bound 0.02 N)."""
    T, amp, w = 1.0, 1000.0, 100.0
    ref = pf.simulate(B, pf.Scenario(pf.Sine(amplitude=amp, omega=w)), T, t=np.arange(0, 100001) * 1e-5)
    iF = plant_for(B, "closed").state_names.index("F_m")
    err = {}
    for scheme, rate in (("be", 1e5), ("be", 5e4), ("radau2", 1e5)):
        d = tmp_path / f"{scheme}_{int(rate)}"
        t, x, _ = run_sine(built(d, "closed", scheme, rate), rate, T, amp, w)
        step = int(round(1e5 / rate))
        err[scheme, rate] = np.abs(x[:, iF] - ref["F_m"][step::step]).max()
    assert err["be", 1e5] < 0.5
    assert 1.6 < err["be", 5e4] / err["be", 1e5] < 2.5
    assert err["radau2", 1e5] < 0.02
    assert np.ptp(ref["F_m"]) > 700.0


@pytest.mark.slow
@needs_cc
def test_open_loop_plant_for_hil_against_idas(tmp_path):
    """The HIL plant (input V_ref): a 1 V, 20 rad/s valve command for 0.3 s, Radau IIA at 100 kHz; the pressures
    and the load-cell force match IDAS to 1e-4 relative (the integrators' tolerances)."""
    pl = plant_for(B, "open")
    c = built(tmp_path, "open", "radau2", 1e5)
    t, x, y = run_sine(c, 1e5, 0.3, 1.0, 20.0, input_index=pl.input_names.index("V_ref"))
    ref = pf.simulate(B, pf.Scenario(pf.Sine(amplitude=1.0, omega=20.0)), 0.3, t=np.concatenate([[0.0], t]),
                      loop="open")
    for name in ("P1", "P2", "F_m"):
        i = pl.state_names.index(name)
        scale = np.ptp(ref[name])
        assert np.abs(x[:, i] - ref[name][1:]).max() < 1e-4 * scale, name
    iy = pl.output_names.index("F_e")
    assert np.abs(y[:, iy] - ref["F_e"][1:]).max() < 1e-4 * np.ptp(ref["F_e"])


@needs_cc
def test_a_failed_step_reports_when_and_the_state(tmp_path):
    c = built(tmp_path, "open", "be", 1e5)
    u = np.zeros((50, c.nu))
    u[30, 0] = np.nan  # a NaN command: Newton cannot converge
    with pytest.raises(RuntimeError, match=r"failed at step 30 \(t = 0.0003 s"):
        c.run(u)


def test_the_step_equations_hold_at_an_equilibrium_and_the_inverse_is_the_jacobians():
    """Independent of C: at a trimmed equilibrium the residual vanishes; the generated inverse times
    a finite-difference Jacobian is the identity (central differences, step 1e-7 on O(1) scaled unknowns)."""
    from pneuforce.analysis.operating import trim

    for loop in ("open", "closed"):
        pl = plant_for(B, loop)
        op = trim(B, 2000.0, 0.0, loop=loop, plant=pl)
        for scheme in METHODS:
            fres, fjinv, _ = step_equations(pl, pl.param_vector(B), scheme)
            s = METHODS[scheme][0].shape[0]
            xs, zs = op.x / pl.x_scale, op.z / pl.z_scale
            w = np.tile(np.concatenate([xs, zs]), s)
            u = np.tile(op.u, s)
            assert np.abs(np.asarray(fres(w, xs, u, 1e-5))).max() < 1e-9
            Ji = np.asarray(fjinv(w, xs, u, 1e-5)).T  # the Function gives the transpose: C's row-major inverse
            J = np.zeros_like(Ji)
            for j in range(w.size):
                e = np.zeros(w.size)
                e[j] = 1e-7
                J[:, j] = (np.asarray(fres(w + e, xs, u, 1e-5)) - np.asarray(fres(w - e, xs, u, 1e-5))).ravel() / 2e-7
            np.testing.assert_allclose(Ji @ J, np.eye(w.size), atol=1e-6)


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"rate = 10.0 Hz: allowed \[1e3, 1e7\] Hz"):
        export_plant(B, tmp_path, 10.0)
    with pytest.raises(ValueError, match="scheme = 'rk4'"):
        export_plant(B, tmp_path, 1e5, scheme="rk4")
    with pytest.warns(DeprecationWarning, match="method is now called scheme"), pytest.raises(
            ValueError, match="scheme = 'rk4'"):  # the old keyword still reaches the same check, and warns
        export_plant(B, tmp_path, 1e5, method="rk4")
