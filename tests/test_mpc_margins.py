"""The MPC's loop at its rate, away from its limits (docs/controllers.md K2): the unconstrained law as a state
space, checked against the runner's own recursion, python-control's margins and a gain-only closed form."""

from dataclasses import replace

import control
import numpy as np
import pytest

from pneuforce.control.mpc import KalmanEstimator, MPCSettings, discrete_model, lq_first_move
from pneuforce.control.mpc_margins import mpc_loop, mpc_loop_check, mpc_margins, unconstrained_controller


@pytest.fixture(scope="module")
def model(bench):
    s = MPCSettings()
    return discrete_model(bench, s), s


def test_the_state_space_law_is_the_runners_recursion(model):
    """Kalman update, unconstrained first move, time update with the applied command -- the MPC runner's order,
    through its own classes -- against the assembled state space, on a plant started off its point: equal to
    1e-12 of the command's size over 60 samples (both are the same arithmetic reordered)."""
    m, s = model
    kf, n = KalmanEstimator(m, s), m.A.shape[0]
    K = unconstrained_controller(m, s)
    x = np.random.default_rng(1).normal(size=n) * 0.01
    xs, xp, xc, u_prev = x.copy(), x.copy(), np.zeros(K.nstates), 0.0
    u_rec, u_ss = [], []
    for _ in range(60):
        xa = kf.update(m.Cy @ xs)
        u = float(lq_first_move(m, s, xa[:n], xa[n:], np.zeros(s.N), u_prev)[0])
        kf.predict(u)
        u_prev = u
        xs = m.A @ xs + m.B * u
        y = m.Cy @ xp
        v = float((K.C @ xc + K.D @ y)[0])
        xc = K.A @ xc + K.B @ y
        xp = m.A @ xp + m.B * v
        u_rec.append(u)
        u_ss.append(v)
    u_rec, u_ss = np.array(u_rec), np.array(u_ss)
    assert np.max(np.abs(u_rec)) > 1e-3  # the law acts
    assert np.max(np.abs(u_rec - u_ss)) <= 1e-12 * np.max(np.abs(u_rec))


def test_the_margins_agree_with_python_control_and_move_with_a_gain_as_the_closed_form(model):
    """The grid margins against python-control's ``stability_margins`` on the same loop (0.05 dB / 0.05 deg: the
    4000-point grid's interpolation); a plant whose gain is k times the model's lowers the gain margin by exactly
    20 log10 k and leaves the phase crossover where it was; k beyond the margin destabilises the loop."""
    m, s = model
    mg = mpc_margins(m, s)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(mpc_loop(m, s), method="frd")
    assert mg["gain_margin_db"] == pytest.approx(20 * np.log10(gm), abs=0.05)
    assert mg["phase_margin_deg"] == pytest.approx(pm, abs=0.05)
    assert mg["phase_crossover_rad_s"] == pytest.approx(wpc, rel=2e-3)
    assert mg["stable"] and mg["fixed_modes_on_unit_circle"] >= 0
    k = 1.5
    hot = mpc_margins(m, s, plant=replace(m, B=m.B * k, Bc=m.Bc * k))
    assert hot["gain_margin_db"] == pytest.approx(mg["gain_margin_db"] - 20 * np.log10(k), abs=0.02)
    assert hot["phase_crossover_rad_s"] == pytest.approx(mg["phase_crossover_rad_s"], rel=2e-3)
    k_over = 10 ** ((mg["gain_margin_db"] + 1.0) / 20)
    assert not mpc_margins(m, s, plant=replace(m, B=m.B * k_over, Bc=m.Bc * k_over))["stable"]


def test_the_runner_and_the_export_state_the_mpcs_margins(model, bench, tmp_path, capsys):
    """Below the PI's targets (10 dB, 60 deg) the shipped MPC tuning is stated, not refused: in the run's summary
    and warnings, and in the export's JSON."""
    import json
    from pathlib import Path

    from pneuforce.app import cli

    m, s = model
    mg, warnings = mpc_loop_check(m, s)
    assert mg["gain_margin_db"] < 10 and any("gain margin" in w for w in warnings)
    spec = Path(__file__).parents[1] / "synthesis" / "mpc_sine.toml"
    rc = cli.main(["export", "bertolino2025", "--controller", "mpc", "--spec", str(spec), "--out",
                   str(tmp_path / "mpc"), "--json"])
    out = capsys.readouterr()
    assert rc == 0 and "away from its limits the MPC's loop" in out.err
    obj = json.loads(out.out)
    assert obj["unconstrained_margins"]["gain_margin_db"] == pytest.approx(mg["gain_margin_db"], rel=1e-6)
