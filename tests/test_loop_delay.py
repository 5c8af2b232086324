"""The one sampled-data loop applies every controller's command the bench's loop delay after its sample (issue 43,
item 5; docs/controllers.md K10).

Independent reference: the open-loop plant on IDAS (``simulate(loop="open")``) driven by the same command sequence
held from ``t_k + tau_d`` -- a ``Sampled`` zero-order-hold signal whose samples are moved by the delay, integrated by
another integrator over a grid it chooses, sharing with the runner only the plant's equations. The runner's periods
are Radau IIA at the loop's tolerances; the two agree to 1e-5 of the force's range (IDAS at rtol 1e-9 is within
1e-8 of its converged value here; Radau's period error is held to 2e-9 of the ranges in tests/test_periods.py, the
rest is the trim's tolerance).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pneuforce.analysis.loop import loop_delay_split
from pneuforce.control.mpc_runner import load_mpc_spec, run_controller
from pneuforce.model.benchfile import synthesis_dir

TS = 1e-3


class Playback:
    """A controller that plays a fixed command sequence whatever it measures (open loop through the runner)."""

    def __init__(self, V):
        self.V = V

    def step(self, k, y_meas, F_ref):
        return float(self.V[k]), {"controller_time_s": 0.0, "solver_status": "optimal", "deadline_miss": False,
                                  "fallback": "", "d_valve": 0.0, "d_force_N": 0.0}


def _scenario(tau_d: float, n: int = 40):
    sc = load_mpc_spec(synthesis_dir() / "mpc_steps.toml")
    b = sc.bench.replace(tau_d=tau_d)
    return dataclasses.replace(sc, bench=b, duration=n * TS, settings=dataclasses.replace(sc.settings, Ts=TS))


@pytest.mark.parametrize("tau_d", [0.0, 0.3e-3, 1.0e-3, 1.7e-3])
def test_the_runner_applies_the_command_after_the_delay(tau_d):
    from pneuforce.analysis.operating import trim
    from pneuforce.analysis.simulate import simulate
    from pneuforce.model.signals import RodStill, Sampled, Scenario

    n = 40
    sc = _scenario(tau_d, n)
    rng = np.random.default_rng(3)
    V = np.clip(3.0 * rng.standard_normal(n), -8, 8)
    log = run_controller(sc, Playback(V))
    b = sc.bench
    op = trim(b, float(sc.setpoint.evaluate([0.0])[0]), loop="open")
    V0 = float(op.u[op.plant.input_names.index("V_ref")])
    # the command as the valve sees it: V0 until the first command arrives at tau_d, then each V_k from k Ts + tau_d
    t_cmd = np.concatenate([[0.0], np.arange(n) * TS + tau_d])
    v_cmd = np.concatenate([[V0], V])
    if tau_d == 0.0:
        t_cmd, v_cmd = t_cmd[1:], v_cmd[1:]
    ref = simulate(b, Scenario(Sampled(tuple(t_cmd), tuple(v_cmd), "zoh"), RodStill()), n * TS, loop="open",
                   t=np.arange(n) * TS, x0=op.x, rtol=1e-9, atol=1e-9)
    F_run, F_ref = log["F_e_N"].to_numpy(), np.asarray(ref["F_e"])
    span = np.ptp(F_ref)
    assert span > 10.0  # the commands move the force
    np.testing.assert_allclose(F_run, F_ref, atol=1e-5 * span)


def test_a_whole_sample_delay_is_a_shift_by_one_sample():
    """tau_d = Ts gives the run of tau_d = 0 with every command one sample later (the trim's first)."""
    n = 30
    rng = np.random.default_rng(5)
    V = np.clip(3.0 * rng.standard_normal(n), -8, 8)
    a = run_controller(_scenario(TS, n), Playback(V))
    from pneuforce.analysis.operating import trim

    sc0 = _scenario(0.0, n)
    op = trim(sc0.bench, float(sc0.setpoint.evaluate([0.0])[0]), loop="open")
    V0 = float(op.u[op.plant.input_names.index("V_ref")])
    b = run_controller(sc0, Playback(np.concatenate([[V0], V[:-1]])))
    np.testing.assert_allclose(a["F_e_N"].to_numpy(), b["F_e_N"].to_numpy(), rtol=0, atol=1e-9)


def test_the_delay_splits_into_samples_and_a_fraction():
    assert loop_delay_split(0.0, 1e-3) == (0, 0.0)
    assert loop_delay_split(1e-4, 1e-3) == (0, pytest.approx(1e-4))
    assert loop_delay_split(2e-3, 1e-3) == (2, 0.0)
    w, f = loop_delay_split(2.5e-3, 1e-3)
    assert w == 2 and f == pytest.approx(5e-4)


def test_the_run_reports_its_loop_delay():
    from pneuforce.control.mpc_runner import run_mpc

    sc = _scenario(1e-4, 10)
    s = run_mpc(sc, controllers=("pi",), check_deadline=False).summary()
    assert s["loop_delay_s"] == 1e-4
