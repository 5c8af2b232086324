"""The sine-stream estimator on known systems, and the nonlinear plant against its own Jacobian."""

import math

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pneuforce import trim
from pneuforce.analysis.freqresp import freq_eval
from pneuforce.analysis.linearize import linearize
from pneuforce.analysis.loop import loop_model
from pneuforce.analysis.operating import stall_force
from pneuforce.analysis.sinestream import (
    LinearPath,
    PlantPath,
    SineStreamOptions,
    StaticPath,
    frequency_response,
    multisine_point,
    plot_validity_map,
    sine_stream_point,
    validity_map,
)
from pneuforce.analysis.sinestream.response import VALIDITY_OPTIONS, _plant_path
from pneuforce.jit import jit_available


def _db(H):
    return 20 * np.log10(np.abs(H))


def test_linear_system_recovered_exactly(bench):
    """The closed secant loop as a state space: the estimate equals the exact response."""
    T = loop_model(bench, "secant").T
    sys = LinearPath(T.A, T.B, T.C, T.D)
    opts = SineStreamOptions(settle_tol=1e-6, rtol=1e-10, atol=1e-12)
    for w in (0.3, 3.0, 30.0, 300.0):
        pt = sine_stream_point(sys, w, 1.0, opts)
        ex = freq_eval(T, [w])[0]
        assert pt.settled
        assert abs(_db(pt.H) - _db(ex)) < 0.01  # the bound; observed ~1e-6 dB
        assert abs(math.degrees(np.angle(pt.H / ex))) < 0.1
        assert pt.thd < 1e-5  # a linear system makes no harmonics


@pytest.mark.parametrize("A", [1.5, 2.0, 5.0])
def test_saturation_describing_function(A):
    """y = sat(u) with unit limits: N(A) = (2/pi) (asin(1/A) + sqrt(1 - 1/A^2)/A), phase 0."""
    sys = StaticPath(lambda e: ca.fmin(ca.fmax(e, -1.0), 1.0), "sat1")
    opts = SineStreamOptions(samples=512, settle_tol=1e-6)
    pt = sine_stream_point(sys, 7.0, A, opts)
    a = 1.0 / A
    N = 2 / np.pi * (np.arcsin(a) + a * np.sqrt(1 - a * a))
    # 512 samples per period: aliasing of the clipped sine's odd harmonics is below 1e-5 relative
    assert_allclose(pt.H.real, N, rtol=1e-4)
    assert abs(pt.H.imag) < 1e-6
    assert pt.thd > 0.01  # and the estimator reports the distortion


def _smooth_point_bench(bench):
    # a leaky valve and a narrow port switch: at 5 kN the conductance stays positive for small signals
    return bench.replace(C_leak=0.02 * bench.C_max, C_eps=1e-6)


def test_small_amplitude_converges_to_jacobian(bench):
    b = _smooth_point_bench(bench)
    op = trim(b, 5000.0)
    lin = linearize(op.plant, op, inputs=["F_set"], outputs=["F_e"])
    system = PlantPath(b, offset=5000.0)
    for w in (1.0, 10.0, 50.0, 200.0):
        pt = sine_stream_point(system, w, 5.0)
        ex = freq_eval(lin.sys, [w])[0]
        # 5 N about 5 kN: second-order terms ~1e-3; the settling check leaves ~5e-4
        assert abs(_db(pt.H) - _db(ex)) < 0.02
        assert abs(math.degrees(np.angle(pt.H / ex))) < 0.2


def test_multisine_agrees_with_sine_stream_at_small_amplitude(bench):
    b = _smooth_point_bench(bench)
    system = PlantPath(b, offset=5000.0)
    for w0, db_tol, deg_tol in ((1.0, 0.005, 0.02), (10.0, 0.005, 0.02), (100.0, 0.05, 0.1)):
        oms, H, _ = multisine_point(system, w0, range(1, 11), 5.0)
        ref = np.array([sine_stream_point(system, w, 5.0).H for w in oms])
        # the top decade's upper lines sit 40 dB down, where both estimates carry IDAS noise
        assert np.max(np.abs(_db(H) - _db(ref))) < db_tol
        assert np.max(np.abs(np.degrees(np.angle(H / ref)))) < deg_tol


def test_paper_case_sweep(bench):
    omegas = np.logspace(-1, 3, 8)
    fr = frequency_response(bench, omegas, 1000.0, workers=2, progress=False)
    df = fr.frame
    assert list(df["omega_rad_s"]) == pytest.approx(list(omegas))
    assert (df["error"] == "").all()
    # 1000 N about the paper's point: the nonlinear response within 0.2 dB and 0.8 deg of the Jacobian model over
    # 0.1-1000 rad/s, as the README states (measured 0.193 dB and 0.76 deg, both at the top of the band, where the
    # valve's flow law is furthest from its tangent)
    assert (df["nonlinear_mag_db"] - df["jacobian_mag_db"]).abs().max() < 0.2
    dphase = (df["nonlinear_phase_deg"] - df["jacobian_phase_deg"] + 180.0) % 360.0 - 180.0
    assert dphase.abs().max() < 0.8
    s = fr.summary(5.9)
    assert {"secant", "jacobian", "failed_points"} <= set(s)
    fig = fr.plot()
    assert len(fig.axes) == 2
    serial = frequency_response(bench, omegas[:3], 1000.0, workers=1, progress=False)
    assert_allclose(serial.frame["nonlinear_mag_db"], df["nonlinear_mag_db"][:3], rtol=0, atol=1e-9)


def test_validity_map_small(bench):
    df = validity_map(bench, (0.01, 0.4), np.logspace(0, 2.5, 4), workers=1, progress=False)
    assert len(df) == 8 and {"secant_valid", "jacobian_valid", "secant_dmag_db"} <= set(df.columns)
    small, large = df[df["fraction_of_stall"] == 0.01], df[df["fraction_of_stall"] == 0.4]
    # at 1 % of the stall force the plant is linear enough: the Jacobian model holds at every frequency
    assert small["jacobian_valid"].all() and (small["thd"] < 0.01).all()
    # at 40 % the valve saturates at high frequency: the model fails exactly where the response distorts
    # (THD above 5 %), and holds at low frequency, where the loop follows the setpoint slowly
    assert large["jacobian_valid"].iloc[0] and not large["jacobian_valid"].iloc[-1]
    assert ((large["thd"] > 0.05) == ~large["jacobian_valid"]).all()
    assert len(plot_validity_map(df).axes) >= 2


@pytest.mark.skipif(not jit_available(), reason="no C compiler")
def test_compiled_and_interpreted_estimates_agree(bench):
    """The driven DAE compiled by gcc against CasADi's interpreter, on the plant at 40 % of the stall force, where
    the valve saturates (the hardest case for the integrator): the same arithmetic, so the same estimate to well
    inside the integration's tolerance (rtol 1e-7; observed identical to the last digit here, but a compiler may
    order or fuse operations differently)."""
    system = _plant_path(bench, "closed", None)
    amp = 0.4 * stall_force(bench)
    for w in (3.0, 200.0):
        a = sine_stream_point(system, w, amp, SineStreamOptions(jit=True))
        b = sine_stream_point(system, w, amp, SineStreamOptions(jit=False))
        assert a.settle_periods == b.settle_periods
        assert abs(_db(a.H) - _db(b.H)) < 1e-5 and abs(math.degrees(np.angle(a.H / b.H))) < 1e-4
        assert abs(a.thd - b.thd) < 1e-6


def test_validity_map_tolerance_against_the_tighter_estimate(bench):
    """The map's looser integration (VALIDITY_OPTIONS, rtol 1e-6) against Fig. 6's (rtol 1e-7) at the two points of
    the report's map (six amplitudes x 24 frequencies) where they differ most: the smallest amplitude near the
    crossover, where atol weighs, and 40 % of the stall force at 1000 rad/s, deep in saturation. Within 0.01 dB and
    0.2 deg, a hundredth and a 25th of the map's 1 dB / 5 deg classification (observed 0.0019 dB there and
    0.0022 dB / 0.056 deg)."""
    system = _plant_path(bench, "closed", None)
    for frac, w in ((0.01, 90.47357242349293), (0.4, 1000.0)):
        amp = frac * stall_force(bench)
        a = sine_stream_point(system, w, amp, VALIDITY_OPTIONS)
        b = sine_stream_point(system, w, amp, SineStreamOptions())
        assert abs(_db(a.H) - _db(b.H)) < 0.01 and abs(math.degrees(np.angle(a.H / b.H))) < 0.2


def test_the_ode_on_cvodes_is_the_dae_on_idas(bench, monkeypatch):
    """The driven plant as an ODE on CVODES (its algebraic variable solved for, ``ODE_WHERE_AFFINE``) against the DAE
    on IDAS, at the same tolerances (Fig. 6's, rtol 1e-7): the estimates within 1e-4 dB and 1e-3 deg at a small and
    a saturating amplitude (measured 1e-6 dB and 1.2e-5 deg: two integrators of other families, their difference
    is the tolerance's); the validity map's 144 points, at its rtol 1e-6, within 0.0022 dB and 0.056 deg
    (BENCHMARKS.md)."""
    from pneuforce.analysis.sinestream import estimator

    system = _plant_path(bench, "closed", None)
    got = {}
    for flag in (True, False):
        monkeypatch.setattr(estimator, "ODE_WHERE_AFFINE", flag)
        estimator._CACHE._d.clear()
        got[flag] = [sine_stream_point(system, w, f * stall_force(bench), SineStreamOptions())
                     for f, w in ((0.01, 40.0), (0.4, 200.0))]
    estimator._CACHE._d.clear()
    for a, b in zip(got[True], got[False], strict=True):
        assert a.settled and b.settled
        assert a.settle_periods == b.settle_periods
        assert abs(_db(a.H) - _db(b.H)) < 1e-4 and abs(math.degrees(np.angle(a.H / b.H))) < 1e-3


def _lin_at(op, inputs):
    return linearize(op.plant, op, inputs=inputs, outputs=["F_e"])


def test_open_loop_path_matches_jacobian(bench):
    """V_ref -> F_e about a leaky, smooth open-loop equilibrium (finite DC gain: it settles)."""
    b = _smooth_point_bench(bench)
    system = PlantPath(b, "open", offset=5000.0)
    lin = _lin_at(system.op, ["V_ref"])
    for w in (1.0, 30.0, 300.0):
        pt = sine_stream_point(system, w, 0.005)  # 5 mV: the conductance stays on one side of 0
        ex = freq_eval(lin.sys, [w])[0]
        assert abs(_db(pt.H) - _db(ex)) < 0.02
        assert abs(math.degrees(np.angle(pt.H / ex))) < 0.2


def test_disturbance_path_matches_jacobian(bench):
    """Rod speed -> F_e in closed loop, friction off: G_v + G_x/s + G_a s of the closed-loop Jacobian."""
    b = _smooth_point_bench(bench).replace(F_C=0.0, F_brk=0.0, f_v=0.0)
    system = PlantPath(b, "disturbance", offset=5000.0)
    lin = _lin_at(system.op, ["x_rod", "v_rod", "a_rod"])
    for w in (3.0, 30.0):
        pt = sine_stream_point(system, w, 1e-4)  # 0.1 mm/s
        Gx, Gv, Ga = (freq_eval(lin.sys[0, j], [w])[0] for j in range(3))
        ex = Gv + Gx / (1j * w) + Ga * 1j * w
        assert abs(_db(pt.H) - _db(ex)) < 0.05
        assert abs(math.degrees(np.angle(pt.H / ex))) < 0.5
