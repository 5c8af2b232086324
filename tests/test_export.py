"""The exported PI: compiled with the system C compiler, loaded through ctypes, against the Python PI."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.control.export import export_pi
from pneuforce.control.mpc_runner import load_mpc_spec, run_controller, run_mpc
from pneuforce.model.params import synthesis_dir
from pneuforce.model.pi import DiscretePI

CC = shutil.which("gcc") or shutil.which("cc")
MAKE = shutil.which("make")
needs_cc = pytest.mark.skipif(CC is None or MAKE is None,
                              reason="no C compiler (gcc or cc) or no make on PATH: the export is not compiled here")


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    if CC is None or MAKE is None:
        pytest.skip("no C compiler (gcc or cc) or no make on PATH: the export is not compiled here")
    out = tmp_path_factory.mktemp("pi")
    export_pi(pf.load_bench("bertolino2025"), out, 1e-3)
    p = subprocess.run(["make", "-C", str(out), f"CC={CC}"], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr  # -std=c99 -Wall -Wextra -Werror -O2
    run = subprocess.run([str(out / "pi_main")], capture_output=True, text=True)
    assert run.returncode == 0 and len(run.stdout.splitlines()) == 5
    so = ctypes.CDLL(str(out / "libpneuforce_pi.so"))
    so.pf_pi_step.restype = ctypes.c_double
    so.pf_pi_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                              ctypes.c_int]
    so.pf_pi_sample_time.restype = ctypes.c_double
    return so


class CPI:
    """The C PI behind the same step() as DiscretePI."""

    def __init__(self, so, q0=0.0):
        self.so, self.state = so, ctypes.c_double(q0)

    def step(self, F_set, F_m, V_ff=0.0, applied=None):
        return self.so.pf_pi_step(ctypes.byref(self.state), F_set, F_m, V_ff, 0.0 if applied is None else applied,
                                  0 if applied is None else 1)


@needs_cc
def test_exported_pi_equals_the_python_pi(lib):
    b = pf.load_bench("bertolino2025")
    assert lib.pf_pi_sample_time() == 1e-3
    rng = np.random.default_rng(5)
    c, py = CPI(lib), DiscretePI.of_bench(b, 1e-3)
    for k in range(2000):  # setpoints and forces that drive the output into both limits and back
        F_set, F_m, ff = rng.uniform(-12e3, 12e3), rng.uniform(-12e3, 12e3), rng.uniform(-3, 3)
        applied = rng.uniform(-10, 10) if k % 7 == 0 else None
        u_c = c.step(F_set, F_m, ff, applied)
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

    class CController:
        def __init__(self):
            self.c = CPI(lib)

        def step(self, k, y_meas, F_ref):
            info = {"controller_time_s": 0.0, "solver_status": "optimal", "deadline_miss": False, "fallback": "",
                    "d_valve": 0.0, "d_force_N": 0.0}
            return self.c.step(F_ref[k], y_meas[0]), info

    log = run_controller(sc, CController())
    np.testing.assert_allclose(log["V_ref_V"], ref["V_ref_V"], rtol=1e-9, atol=1e-12)
