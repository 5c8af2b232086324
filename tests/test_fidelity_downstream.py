"""Every consumer runs on the plant with each fidelity option (docs/assumptions.md A10-A14): trim, the
three-way check, sine-stream, PI tuning, the MPC in closed loop, calibration, and the C export of the plant."""

import dataclasses

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.analysis.calibrate import calibrate
from pneuforce.analysis.check import secant_check
from pneuforce.analysis.loop import loop_model
from pneuforce.analysis.recordings import make_recording, read_recording, write_recording
from pneuforce.analysis.sinestream import frequency_response
from pneuforce.control.mpc_runner import load_mpc_spec, run_mpc
from pneuforce.control.plant_export import export_plant
from pneuforce.control.sil import CompilerMissing, ExportedPlant, build, compiler
from pneuforce.control.tuning import tune_pi
from pneuforce.model.benchfile import synthesis_dir

B = pf.load_bench("bertolino2025")
OPTIONS = {"lines": B.replace(L_line=1.0, n_seg=4), "thermal": B.replace(chamber="thermal"),
           "charge-discharge": B.replace(chamber="charge-discharge"),
           "supply": B.replace(C_reg=2e-7, V_res=0.05, L_sup=2.0, n_seg=4)}


#: sine-stream against the paper point's Jacobian [dB, deg]: with a regulated supply the two differ more, by
#: physics: at the paper's point the valve draws and the regulator is part-open, while the sine-stream oscillates
#: about an equilibrium with the valve and the regulator closed (measured 0.50 dB, 3.3 deg)
SINE_TOL = {"supply": (0.6, 4.0)}


@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_linear_analyses_and_sine_stream(option):
    """The check's three models; the sine-stream at 100 rad/s (500 N) settles and its nonlinear response agrees
    with the option's exact Jacobian at the paper's point to 0.3 dB and 1.5 deg (the paper's own bench: 0.17 dB,
    0.04 deg; measured 0.09-0.26 dB, 0.3-0.8 deg with the options); PI tuning meets its 10 dB gain margin."""
    b = OPTIONS[option]
    assert pf.trim(b, 1000.0).is_equilibrium
    chk = secant_check(b)
    assert set(chk.loops) == {"secant_formula", "secant_jacobian", "iso_jacobian"}
    fr = frequency_response(b, [100.0], 500.0, progress=False, workers=1).frame
    assert bool(fr["settled"][0])
    tol_db, tol_deg = SINE_TOL.get(option, (0.3, 1.5))
    assert fr["nonlinear_mag_db"][0] == pytest.approx(fr["jacobian_mag_db"][0], abs=tol_db)
    assert fr["nonlinear_phase_deg"][0] == pytest.approx(fr["jacobian_phase_deg"][0], abs=tol_deg)
    res = tune_pi(loop_model(b, "jacobian"))
    assert res.to_dict()["gain_margin_db"] == pytest.approx(10.0, abs=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_mpc_and_calibration(option, tmp_path):
    """The MPC of synthesis/mpc_sine.toml for 0.1 s in closed loop against the option's nonlinear plant (its model
    the option's own linearisation): every solve optimal, the sine tracked to 1 % rms; and xi_n recovered from a
    noise-free step recording made with the option (to 1e-5: the recording integrated at 1e-10, the fit at 1e-8)."""
    b = OPTIONS[option]
    sc = dataclasses.replace(load_mpc_spec(synthesis_dir() / "mpc_sine.toml"), bench=b, duration=0.1)
    run = run_mpc(sc, check_deadline=False)  # not a race against the clock
    c = run.summary["controllers"]
    # every QP solved, and the MPC tracks the 1000 N sine to 1 % rms on the option's nonlinear plant (measured
    # 1.0-2.8 N), where the bench's PI on the same plant and samples trails by about 310 N
    assert run.summary["solver_failures"] == 0 and not run.summary["fallbacks"]
    assert c["mpc"]["rms_error_N"] < 10.0 < c["pi"]["rms_error_N"]
    f = tmp_path / "step.csv"
    write_recording(make_recording(b.replace(xi_n=0.4), pf.Scenario(pf.Step(final=2000.0, t_step=0.05)), 0.3,
                   rate=1000.0, interpolation="spline"), f)
    res = calibrate(b, [read_recording(f)], ["xi_n"], suggest=False)
    assert res.values[0] == pytest.approx(0.4, rel=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("option", sorted(OPTIONS))
def test_the_exported_plant_holds_its_equilibrium(option, tmp_path):
    """The option's plant exported as C (backward Euler at 100 kHz), compiled and run for 10 ms at the equilibrium
    it was exported at: the states stay within 1e-6 of their scales (the Newton tolerance)."""
    try:
        compiler()
    except CompilerMissing as exc:  # CI installs gcc, so this never skips there
        pytest.skip(str(exc))
    b = OPTIONS[option]
    export_plant(b, tmp_path, 1e5, "closed", "be", force=1000.0)
    build(tmp_path)
    plant = ExportedPlant(tmp_path / "libpneuforce_plant.so")
    u = np.zeros((1000, plant.nu))
    u[:, 0] = 1000.0
    x, _ = plant.run(u)
    pl = pf.plant_for(b)
    x0 = pf.trim(b, 1000.0, plant=pl).x
    assert np.max(np.abs(x - x0) / pl.x_scale) < 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("option", ["lines", "supply"])
def test_the_exported_mpc_gives_the_python_commands(option, tmp_path):
    """The MPC of synthesis/mpc_sine.toml on the option's plant (for the supply: its observable part, the supply
    states dropped) exported as C, compiled and fed the measurements of 0.1 s of the Python MPC in the loop: the
    same commands to 1e-9 V (as for the paper's plant, tests/test_export_mpc.py)."""
    try:
        compiler()
    except CompilerMissing as exc:  # CI installs gcc, so this never skips there
        pytest.skip(str(exc))
    from pneuforce.control.export import export_mpc
    from pneuforce.control.mpc_runner import MPCController, mpc_model, run_controller, sampled_loop
    from pneuforce.control.sil import ExportedMPC

    sc = dataclasses.replace(load_mpc_spec(synthesis_dir() / "mpc_sine.toml"), bench=OPTIONS[option], duration=0.1)
    export_mpc(sc, tmp_path)
    build(tmp_path)
    loop = sampled_loop(sc)
    model, settings = mpc_model(sc)
    inner = MPCController(model, settings, sc.bench, True, (), loop["v_rod"], check_deadline=False)
    seen, sent = [], []

    class Recorder:
        def step(self, k, y, F_ref):
            V, info = inner.step(k, y, F_ref)
            seen.append(np.array(y, float))
            sent.append(V)
            return V, info

    run_controller(sc, Recorder())
    c = ExportedMPC(tmp_path / "libpneuforce_mpc.so", True, loop["v_rod"], ())
    got = [c.step(k, y, loop["F_ref"])[0] for k, y in enumerate(seen)]
    np.testing.assert_allclose(got, sent, rtol=0, atol=1e-9)


def test_the_line_length_sweep_spec():
    """synthesis/pi_line_length.toml, its 0, 1 and 2 m cases run as the sweep runs them: each meets GM 10 dB, and
    the best bandwidth falls as the hose grows (22, 7.9, 2.4 Hz measured)."""
    from pneuforce.batch.sweep import case_spec, load_job, run_case

    job = load_job(synthesis_dir() / "pi_line_length.toml")
    spec = case_spec(job)
    cases = [dict(c) for c in job.cases if c["L_line"] in ("0 m", "1 m", "2 m")]
    rows = [run_case(spec, c) for c in cases]
    assert [r["status"] for r in rows] == ["ok"] * 3
    assert all(abs(r["gain_margin_db"] - 10.0) < 0.05 for r in rows)
    bw = [r["bandwidth_hz"] for r in rows]
    assert bw[0] > 2 * bw[1] > 4 * bw[2]
