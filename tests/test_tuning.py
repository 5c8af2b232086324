"""PI tuning: targets met (checked by python-control), clear errors, nonlinear verification."""

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pneuforce.analysis.loop import loop_model
from pneuforce.control.tuning import LoopResponse, TuningError, batch_margins, tune_pi, verify_nonlinear


@pytest.mark.parametrize("model", ["secant", "jacobian"])
@pytest.mark.parametrize("variant", [{}, {"P_s": 5e5}, {"D": 0.1, "L": 0.2, "x_0": 0.1}, {"sigma_n": 250.0}],
                         ids=["paper", "5bar", "small-bore", "slow-valve"])
def test_tuner_meets_targets(bench, model, variant):
    b = bench.replace(**variant)
    loop = loop_model(b, model)
    res = tune_pi(loop, gm=10.0, pm=60.0, ms=1.6)
    gm, pm, _, _, _, _ = control.stability_margins(loop.with_gains(res.K_p, res.K_i).L)
    # python-control's exact crossings against the targets; the grid search sits on the boundary, so
    # allow the grid's interpolation error (0.05 dB, 0.2 deg)
    assert 20 * np.log10(gm) >= 10.0 - 0.05
    assert pm >= 60.0 - 0.2
    # the reported figures (the toolkit's loop_margins on the state space) are python-control's, to 1e-4
    assert res.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-4)
    assert res.phase_margin_deg == pytest.approx(pm, abs=1e-4)
    assert res.ms <= 1.6 + 0.01
    assert res.K_p > 0 and res.K_i > 0 and res.bandwidth_hz > 0
    # at least one target binds: the design is on the boundary (maximal bandwidth)
    assert min(res.gain_margin_db - 10.0, res.phase_margin_deg - 60.0, 100 * (1.6 - res.ms)) < 0.1


def test_bandwidth_is_maximal(bench):
    """No other gains on a dense brute-force grid do better while meeting the same targets."""
    loop = loop_model(bench, "secant")
    res = tune_pi(loop, gm=10.0, pm=60.0)
    kp, ki = np.meshgrid(np.linspace(1, 40, 120), np.geomspace(0.1, 2000, 120))
    mg = batch_margins(LoopResponse.of(loop), kp, ki)
    ok = (mg["gain_margin_db"] >= 10.0) & (mg["phase_margin_deg"] >= 60.0)
    assert np.nanmax(np.where(ok, mg["bandwidth_hz"], np.nan)) <= res.bandwidth_hz * 1.01


def test_batch_margins_match_python_control(bench):
    loop = loop_model(bench, "secant")
    kp = np.array([2.0, 7.76, 15.0])
    ki = np.array([1.0, 12.95, 80.0])
    mg = batch_margins(LoopResponse.of(loop, np.logspace(-2, 4.5, 4000)), kp, ki)
    for i in range(3):
        gm, pm, _, wpc, wgc, _ = control.stability_margins(loop.with_gains(kp[i], ki[i]).L)
        # grid of 4000 points: interpolation error well below 0.5 % in frequency and 0.05 dB
        assert abs(mg["gain_margin_db"][i] - 20 * np.log10(gm)) < 0.02
        assert abs(mg["phase_margin_deg"][i] - pm) < 0.05
        assert mg["gain_crossover_rad_s"][i] == pytest.approx(wgc, rel=2e-3)
        assert mg["phase_crossover_rad_s"][i] == pytest.approx(wpc, rel=2e-3)


def test_the_closed_loop_rule_is_the_state_space_loop(bench):
    """``closed_loop_jw`` (the one ``T = K_tf forward/(1 + L)``) against python-control's ``feedback`` of the
    same loop: complex arrays and (Re, Im) pairs to 1e-9 relative (both evaluate one rational function; each
    response by ``freq_eval``'s modal sum, whose own accuracy it checks to 1e-9 against direct solves); the tuner's
    bandwidth at the bench's own gains against ``freqresp.bandwidth`` of the state-space ``T`` within the tuner's
    grid accuracy (0.2 %, its docstring)."""
    from pneuforce.analysis.fig4 import closed_loop_jw
    from pneuforce.analysis.freqresp import bandwidth, freq_eval

    loop = loop_model(bench, "secant")
    w = np.logspace(-1, 3.5, 200)
    fwd = freq_eval(control.series(loop.forward, loop.plant[0, 0]), w)  # error -> F_e
    L = freq_eval(loop.L, w)
    T_ref = freq_eval(loop.T, w)
    assert_allclose(closed_loop_jw(loop.K_tf, fwd, L), T_ref, rtol=1e-9)
    re, im = closed_loop_jw(loop.K_tf, (fwd.real, fwd.imag), (L.real, L.imag))
    assert_allclose(re + 1j * im, T_ref, rtol=1e-9)
    K_p, K_i = bench.K_p, bench.K_i
    mg = batch_margins(LoopResponse.of(loop), K_p, K_i)
    assert float(mg["bandwidth_hz"]) == pytest.approx(bandwidth(loop.T), rel=2e-3)


def test_crossover_objective(bench):
    loop = loop_model(bench, "secant")
    res = tune_pi(loop, crossover=50.0, pm=60.0, gm=10.0)
    assert res.gain_crossover_rad_s == pytest.approx(50.0, rel=1e-6)
    assert res.phase_margin_deg >= 60.0 - 0.2


def test_infeasible_targets_name_the_binding_one(bench):
    loop = loop_model(bench, "secant")
    with pytest.raises(TuningError, match="PM >= 60 deg") as ei:
        tune_pi(loop, crossover=400.0, pm=60.0, gm=None)
    assert "PM" in ei.value.binding
    # |S| -> 1 at high frequency, so Ms >= 1 always: refused before any work
    with pytest.raises(ValueError, match=r"target ms = 0.99: allowed \(1, 100\]"):
        tune_pi(loop, gm=10.0, pm=60.0, ms=0.99)
    # a phase margin the loop cannot have (the plant's phase falls below -90 deg before any useful crossover):
    # an error, never a design that misses it and is reported as a success
    with pytest.raises(TuningError, match="PM >= 179"):
        tune_pi(loop, gm=10.0, pm=179.0)


def test_nonlinear_verification(bench):
    res = tune_pi(loop_model(bench, "secant"), gm=10.0, pm=60.0)
    nl = verify_nonlinear(bench, res.K_p, res.K_i)
    # the widest-band design at PM 60 deg puts the PI zero low and overshoots: on the nonlinear plant within 4 points
    # of the exact-Jacobian loop's own step overshoot, taken by python-control's step_response with the same gains
    # (measured 25.4 % against 23.1 %: the 1000 N step moves the valve off the point the Jacobian is taken at)
    lm = loop_model(bench.replace(K_p=res.K_p, K_i=res.K_i), "jacobian")
    y = np.squeeze(control.step_response(lm.T, np.linspace(0.0, 1.0, 20001)).outputs)
    linear_overshoot = 100.0 * (y.max() / y[-1] - 1.0)
    assert 15.0 < linear_overshoot < 35.0
    assert abs(nl.overshoot_pct - linear_overshoot) < 4.0
    assert 0.0 < nl.settling_time_s < 1.0
    assert abs(nl.final_error_N) < 20.0
    assert nl.iae > 0 and nl.sine_rms_error_N > 0
    # the tuned loop (17 Hz bandwidth) tracks 10 rad/s within 1 dB on the nonlinear plant
    assert abs(nl.sine_gain_db) < 1.0
