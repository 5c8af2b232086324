"""The PI checked at its sampling rate (issue 26 item 4): the discrete loop's margins against closed forms and
python-control, an unstable rate refused by export, a weak one warned by export and by the MPC comparison."""

import dataclasses
import math

import control
import numpy as np
import pytest

import pneuforce as pf
from pneuforce.analysis.freqresp import freq_eval, loop_margins
from pneuforce.analysis.loop import loop_model, sampled_loop, sampled_margins
from pneuforce.app import cli

B = pf.load_bench("bertolino2025")
LOOP = loop_model(B, "secant")


def test_a_discrete_systems_response_is_evaluated_on_the_unit_circle():
    """freq_eval of a discrete system against python-control's own evaluation at z = exp(j w Ts) (to 1e-9: the
    modal sum's accuracy that freq_eval checks against direct solves; where it falls short, the solves)."""
    L = sampled_loop(LOOP, 1e-3)
    w = np.logspace(-1, 3, 50)
    ours = freq_eval(L, w)
    theirs = np.array([complex(L(np.exp(1j * wk * 1e-3))) for wk in w])
    np.testing.assert_allclose(ours, theirs, rtol=1e-9)


def test_sampling_lags_the_phase_margin_by_half_a_sample():
    """At a sample time well below the loop's time constants, the ZOH acts as a delay of Ts/2: the phase margin
    falls by w_c Ts/2 (a closed form; 0.1 deg allows for the discrete PI's own small phase change, measured
    0.003 deg at 1 ms), and the margins tend to the continuous ones as Ts -> 0."""
    cont = loop_margins(LOOP.L)
    for Ts in (5e-4, 1e-3, 2e-3):
        m = sampled_margins(LOOP, Ts)
        lag = math.degrees(cont.gain_crossover_rad_s * Ts / 2)
        assert cont.phase_margin_deg - m["phase_margin_deg"] == pytest.approx(lag, abs=0.1)
        assert m["stable"]
    m = sampled_margins(LOOP, 1e-5)
    assert m["phase_margin_deg"] == pytest.approx(cont.phase_margin_deg, abs=0.02)
    assert m["gain_margin_db"] == pytest.approx(cont.gain_margin_db, abs=0.02)


def test_the_discrete_margins_agree_with_python_control():
    """python-control's stability_margins on the same discrete loop (its own crossing search): 0.05 deg."""
    for Ts in (1e-3, 0.02, 0.05):
        L = sampled_loop(LOOP, Ts)
        _, pm, _, _, wpm, _ = control.stability_margins(L, method="frd")  # its own grid and crossing search
        m = sampled_margins(LOOP, Ts)
        assert m["phase_margin_deg"] == pytest.approx(pm, abs=0.05)
        assert m["gain_crossover_rad_s"] == pytest.approx(wpm, rel=1e-3)


def test_export_refuses_a_rate_that_destabilises_the_loop_and_warns_of_a_weak_one(tmp_path, capsys):
    assert cli.main(["export", "bertolino2025", "--ts", "0.1", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "does not stabilise the loop (a closed-loop pole at |z| = " in err and not (tmp_path / "a").exists()
    assert cli.main(["export", "bertolino2025", "--ts", "0.05", "--out", str(tmp_path / "b"), "--json"]) == 0
    out = capsys.readouterr()
    assert "phase margin is 40.3 deg, below the design target 60 deg" in out.err
    import json

    assert json.loads(out.out)["warnings"] == [out.err.strip().split("warning: ", 1)[1]]


def test_the_mpc_comparison_warns_when_its_pi_is_weak_at_the_mpcs_rate():
    from pneuforce.control.mpc_runner import load_mpc_spec, run_mpc
    from pneuforce.model.benchfile import synthesis_dir

    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    sc = dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, Ts=0.05), duration=0.2)
    run = run_mpc(sc, controllers=("pi",), check_deadline=False)
    assert any("phase margin is 40.3 deg" in w for w in run.summary()["warnings"])
