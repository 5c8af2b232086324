"""The exported PI: compiled with the system C compiler, loaded through ctypes, against the Python PI."""

import shutil
import subprocess

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.control.export import export_pi
from pneuforce.control.mpc_runner import load_mpc_spec, run_controller, run_mpc
from pneuforce.control.sil import ExportedPI, build
from pneuforce.model.benchfile import synthesis_dir
from pneuforce.model.pi import DiscretePI

CC = shutil.which("gcc") or shutil.which("cc")
MAKE = shutil.which("make")
needs_cc = pytest.mark.skipif(CC is None or MAKE is None,
                              reason="no C compiler (gcc or cc) or no make on PATH: the export is not compiled here")


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    """The exported PI, built by its Makefile (-std=c99 -Wall -Wextra -Werror -O2); its path."""
    if CC is None or MAKE is None:
        pytest.skip("no C compiler (gcc or cc) or no make on PATH: the export is not compiled here")
    out = tmp_path_factory.mktemp("pi")
    export_pi(pf.load_bench("bertolino2025"), out, 1e-3)
    build(out)
    run = subprocess.run([str(out / "pi_main")], capture_output=True, text=True)
    assert run.returncode == 0 and len(run.stdout.splitlines()) == 5
    return out / "libpneuforce_pi.so"


@needs_cc
def test_exported_pi_equals_the_python_pi(lib):
    b = pf.load_bench("bertolino2025")
    assert ExportedPI(lib).Ts == 1e-3
    rng = np.random.default_rng(5)
    c, py = ExportedPI(lib), DiscretePI.of_bench(b, 1e-3)
    for k in range(2000):  # setpoints and forces that drive the output into both limits and back
        F_set, F_m, ff = rng.uniform(-12e3, 12e3), rng.uniform(-12e3, 12e3), rng.uniform(-3, 3)
        applied = rng.uniform(-10, 10) if k % 7 == 0 else None
        u_c = c.law(F_set, F_m, ff, applied)
        u_py = py.step(b.K_tf * (F_set - F_m), ff=ff, applied=applied)
        # the same CasADi expression, compiled by gcc here and evaluated by CasADi's virtual machine there
        assert u_c == pytest.approx(u_py, rel=1e-12, abs=1e-12)
        assert c.state.value == pytest.approx(py.q, rel=1e-12, abs=1e-12)


@needs_cc
def test_software_in_the_loop_on_the_nonlinear_plant(lib):
    """The C PI in the sampled loop against the IDAS plant on the shipped sine: the Python PI's commands to 1e-9."""
    from dataclasses import replace

    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    sc = replace(sc, duration=0.3)
    ref = run_mpc(sc, controllers=("pi",)).logs["pi"]

    log = run_controller(sc, ExportedPI(lib))
    np.testing.assert_allclose(log["V_ref_V"], ref["V_ref_V"], rtol=1e-9, atol=1e-12)


def test_the_python_solver_is_the_vendored_one():
    """The MPC's Python fast path calls the daqp wheel, the exported C compiles the vendored sources: one version
    (pyproject pins the wheel to the vendored release; the vendored README names its sdist)."""
    import importlib.metadata

    from pneuforce.control.export import DAQP_VERSION, daqp_sources

    assert importlib.metadata.version("daqp") == DAQP_VERSION
    assert f"`daqp` {DAQP_VERSION} source distribution" in (daqp_sources() / "README.md").read_text()
