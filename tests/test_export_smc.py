"""The exported sliding-mode law (docs/controllers.md K6-K7): compiled with -Werror, loaded through ctypes, against
the Python controller in replay and in the sampled loop against the nonlinear plant."""

import dataclasses
import shutil
import subprocess

import numpy as np
import pytest

from pneuforce.control.export_smc import export_smc
from pneuforce.control.mpc_runner import load_mpc_spec, run_controller, run_mpc, sampled_loop
from pneuforce.control.sil import ExportedSMC, build
from pneuforce.control.smc import SlidingModeController
from pneuforce.control.smc_design import design_smc
from pneuforce.model.benchfile import synthesis_dir

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None or
                                shutil.which("make") is None, reason="no C compiler or make: the export is not built")


def _case(bench, spec, variant, rod_preview, tmp, **kw):
    sc = load_mpc_spec(synthesis_dir() / spec)
    sc = dataclasses.replace(sc, duration=0.3, settings=dataclasses.replace(sc.settings, rod_preview=rod_preview,
                                                                            point_force=0.0 if spec == "mpc_sine.toml"
                                                                            else 3000.0))
    d = design_smc(bench, sc.settings.Ts, variant=variant, point_force=sc.settings.point_force, **kw)
    loop = sampled_loop(sc)
    export_smc(d, bench, tmp, x_fix=loop["x0"])
    build(tmp)
    run = subprocess.run([str(tmp / "smc_main")], capture_output=True, text=True)
    assert run.returncode == 0 and len(run.stdout.splitlines()) == 5
    ref = run_mpc(sc, controllers=(variant,), smc_designs={variant: d}).logs[variant]
    rod = {k: loop[k] for k in ("x_rod", "v_rod", "a_rod")} if rod_preview else None
    py = SlidingModeController(d, bench, loop["x0"], rod=rod)
    return sc, ref, py, tmp / "libpneuforce_smc.so"


@pytest.mark.slow
@pytest.mark.parametrize("spec,variant,rod_preview,kw", [
    ("mpc_sine.toml", "smc", False, {}),
    ("mpc_rod_speed.toml", "smc_st", True, {"adaptive": True, "speed": 0.05}),
])
def test_the_c_law_is_the_python_law(bench, tmp_path, spec, variant, rod_preview, kw):
    """Replay: the Python controller's measurements and references into the C law give its commands, sliding
    variable and asked rate to 1e-9 (the same CasADi expression, compiled by gcc here and evaluated by CasADi's
    virtual machine there, the gains and bench values folded in as constants); then the C law in the sampled loop
    against the nonlinear plant (its sample periods on Radau steps, docs/signals.md S5) gives the Python run's
    commands to 1e-9."""
    sc, ref, py, lib = _case(bench, spec, variant, rod_preview, tmp_path, **kw)
    c = ExportedSMC(lib, rod_at=py.rod_at)
    y = ref[["F_m_N", "P1_Pa", "P2_Pa"]].to_numpy()
    F = ref["F_set_N"].to_numpy()
    for k in range(len(ref)):
        V, (s, rate, _) = c.law(y[k], py.rod_at(k), F[k])
        assert V == pytest.approx(ref["V_ref_V"].iloc[k], rel=1e-9, abs=1e-9)
        assert s == pytest.approx(ref["s_N"].iloc[k], rel=1e-9, abs=1e-9)
        assert rate == pytest.approx(ref["rate_N_s"].iloc[k], rel=1e-9, abs=1e-6)
    log = run_controller(sc, ExportedSMC(lib, rod_at=py.rod_at))
    np.testing.assert_allclose(log["V_ref_V"], ref["V_ref_V"], rtol=1e-9, atol=1e-9)


def test_the_cli_exports_the_designed_law(tmp_path, capsys):
    from pneuforce.app.cli import main

    assert main(["export", "bertolino2025", "--controller", "smc", "--out", str(tmp_path / "c"), "--json"]) == 0
    out = capsys.readouterr().out
    assert '"controller": "smc"' in out
    build(tmp_path / "c")
    assert (tmp_path / "c" / "libpneuforce_smc.so").exists()
