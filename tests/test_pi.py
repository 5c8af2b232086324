"""The PI written once (docs/controllers.md): discrete forms, anti-windup, and every consumer agreeing."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pneuforce as pf
from pneuforce.analysis.fig4 import block_jw
from pneuforce.analysis.freqresp import freq_eval
from pneuforce.analysis.loop import pi_controller
from pneuforce.control.tuning import pi_response
from pneuforce.model.pi import DiscretePI, pi_law, pi_tf_coefficients, tracking_time


def _max_error(method, Ts, K_p=2.0, K_i=30.0, w=7.0, T=1.0):
    """The sampled PI driven by e = sin(w t) against the exact continuous output K_p e + K_i (1 - cos w t)/w."""
    pi = DiscretePI(K_p, K_i, V_max=1e9, T_aw=1.0, Ts=Ts, method=method)
    t = np.arange(int(round(T / Ts)) + 1) * Ts
    u = np.array([pi.step(math.sin(w * tk)) for tk in t])
    exact = K_p * np.sin(w * t) + K_i * (1.0 - np.cos(w * t)) / w
    return np.max(np.abs(u - exact))


@pytest.mark.parametrize("method, order", [("zoh", 1), ("tustin", 2)])
def test_discrete_pi_converges_to_the_continuous_one(method, order):
    errors = [_max_error(method, Ts) for Ts in (1e-3, 5e-4, 2.5e-4)]
    observed = [math.log2(errors[k] / errors[k + 1]) for k in range(2)]
    # halving the sample time divides the error by 2 (ZOH: the integral is a left Riemann sum) or by 4
    # (Tustin: the trapezoid rule); within 0.1 of the order
    assert all(abs(p - order) < 0.1 for p in observed), observed
    assert errors[-1] < (0.05 if order == 1 else 1e-4)


def test_clamping_holds_the_integrator_while_saturated_in_the_error_direction():
    pi = DiscretePI(K_p=50.0, K_i=10.0, V_max=10.0, T_aw=0.1, Ts=1e-3, anti_windup="clamping", q0=0.5)
    for _ in range(100):
        assert pi.step(1.0) == 10.0  # saturated high by a positive error
    assert pi.q == 0.5  # held: no integration in the direction that drives the output further into the limit
    u = pi.step(-0.1)  # the error reverses while the output is still limited (K_p e + q = -4.5: not limited)
    assert u == pytest.approx(-4.5) and pi.q == pytest.approx(0.5 - 1e-3 * 10.0 * 0.1)
    # saturated high, error still positive but small: still held; back-calculation would unwind instead
    bc = DiscretePI(K_p=50.0, K_i=10.0, V_max=10.0, T_aw=0.1, Ts=1e-3, q0=0.5)
    bc.step(1.0)
    assert bc.q == pytest.approx(0.5 + 1e-3 * (10.0 * 1.0 + (10.0 - 50.5) / 0.1))


def test_default_anti_windup_recovers_a_large_step(bench):
    """12 kN (85 % of the stall force) on the nonlinear plant: the valve saturates for a while."""
    assert bench.T_aw == pytest.approx(tracking_time(bench.K_p, bench.K_i), rel=1e-12)  # the cited rule

    def t90(b):
        r = pf.simulate(b, pf.Scenario(pf.Step(final=12000.0, t_step=0.01)), 1.01, dt=1e-3)
        above = np.nonzero(r["F_e"] >= 0.9 * 12000.0)[0]
        return r.t[above[0]] - 0.01 if above.size else math.inf

    assert t90(bench) <= 0.4  # measured 0.27 s (4 % overshoot)
    assert t90(bench.replace(anti_windup="clamping")) <= 0.4
    assert t90(bench.replace(T_aw=0.01)) == math.inf  # the old 10 ms: wound far negative, never reaches 90 %


finite = dict(allow_nan=False, allow_infinity=False)
BENCH = pf.load_bench("bertolino2025")


@settings(max_examples=60, deadline=None)
@given(e=st.floats(-5.0, 5.0, **finite), q=st.floats(-12.0, 12.0, **finite), K_p=st.floats(0.0, 50.0, **finite),
       K_i=st.floats(0.01, 100.0, **finite), T_aw=st.floats(1e-3, 2.0, **finite),
       aw=st.sampled_from(["back-calculation", "clamping"]))
def test_every_consumer_runs_the_same_pi(e, q, K_p, K_i, T_aw, aw):
    """The plant's PI, the law and the sampled PI give the same output and integrator rate, and all three the PI
    written out here from docs/controllers.md K1 in plain Python (not through :func:`pi_law`, which the plant and
    the sampled PI both call): ``v = K_p e + q``, limited to ``V_max``; ``dq/dt = K_i e + (v_sat - v)/T_aw``
    (back-calculation) or ``K_i e`` except while the limited output is driven further out (clamping)."""
    bench = BENCH.replace(K_p=K_p, K_i=K_i, T_aw=T_aw, anti_windup=aw, tau_d=0.0)
    plant = pf.plant_for(bench)
    x = np.zeros(plant.nx)
    x[plant.state_names.index("q")] = q
    u = plant.input_vector(F_set=e / bench.K_tf)  # F_m = 0: the error is e
    p = plant.param_vector(bench)
    z = pf.analysis.operating.consistent_z(plant, x, u, p)
    r = plant.evaluate(x, z, u, p)
    y = dict(zip(plant.output_names, r["y"], strict=True))
    dq_plant = r["ode"][plant.state_names.index("q")]
    v, v_sat, dq = (float(a) for a in pi_law(e, q, K_p, K_i, bench.V_max, T_aw, aw))
    v_hand = K_p * e + q
    vs_hand = min(max(v_hand, -bench.V_max), bench.V_max)
    if aw == "back-calculation":
        dq_hand = K_i * e + (vs_hand - v_hand) / T_aw
    else:
        dq_hand = 0.0 if (abs(v_hand) > bench.V_max and e * v_hand > 0) else K_i * e
    assert (v, v_sat) == (pytest.approx(v_hand, rel=1e-12, abs=1e-12), pytest.approx(vs_hand, rel=1e-12, abs=1e-12))
    assert dq == pytest.approx(dq_hand, rel=1e-12, abs=1e-9)
    assert y["V_pi"] == pytest.approx(v, rel=1e-12, abs=1e-12)
    assert y["V_ref"] == pytest.approx(v_sat, rel=1e-12, abs=1e-12)  # no delay: the limited output
    assert dq_plant == pytest.approx(dq, rel=1e-12, abs=1e-9)
    Ts = 1e-4
    pi = DiscretePI(K_p, K_i, bench.V_max, T_aw, Ts, anti_windup=aw, q0=q)
    assert pi.step(e) == pytest.approx(v_sat, rel=1e-12, abs=1e-12)
    assert pi.q == pytest.approx(q + Ts * dq, rel=1e-12, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(K_p=st.floats(0.0, 50.0, **finite), K_i=st.floats(0.01, 100.0, **finite), w=st.floats(1e-2, 1e4, **finite))
def test_every_frequency_domain_consumer_has_the_same_pi(K_p, K_i, w):
    """Loops (python-control), the tuner's vectorised response and the Fig. 4 block: all K_p + K_i/(j w)."""
    exact = K_p + K_i / (1j * w)
    re, im = block_jw(pi_tf_coefficients(K_p, K_i), w)
    assert complex(re, im) == pytest.approx(exact, rel=1e-12)
    assert complex(pi_response(K_p, K_i, w)) == pytest.approx(exact, rel=1e-12)
    assert complex(freq_eval(pi_controller(K_p, K_i), [w])[0]) == pytest.approx(exact, rel=1e-9)
