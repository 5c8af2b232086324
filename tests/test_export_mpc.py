"""The exported MPC: built with the system compiler, loaded through ctypes, against the Python MPC (docs K6)."""

import dataclasses
import subprocess

import numpy as np
import pytest

from pneuforce.control.export import daqp_sources, export_mpc
from pneuforce.control.mpc_runner import load_mpc_spec, mpc_model, run_controller, sampled_loop
from pneuforce.control.sil import CompilerMissing, ExportedMPC, build, compiler
from pneuforce.model.benchfile import synthesis_dir

try:
    CC = compiler()
except CompilerMissing as exc:  # CI installs gcc and make, so this never skips there
    CC, WHY = None, str(exc)
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler or make: the export is not compiled here")

SPECS = ("mpc_sine", "mpc_steps", "mpc_rod_speed")

#: each shipped MPC spec is exported and compiled once for the module (40 s): tests of the full suite's;
#: the fast tier covers its parts (tests/test_export.py, the analysis tests)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Each shipped MPC spec exported and built once (-std=c99 -Wall -Wextra -Werror -O2, DAQP included)."""
    if CC is None:
        pytest.skip(WHY)
    out = {}
    for name in SPECS:
        sc = load_mpc_spec(synthesis_dir() / f"{name}.toml")
        d = tmp_path_factory.mktemp(name)
        export_mpc(sc, d)
        build(d)
        out[name] = (sc, d)
    return out


class Recorder:
    """A controller that passes through to another and keeps what it was given and what it returned."""

    def __init__(self, inner):
        self.inner, self.y, self.V, self.fallback = inner, [], [], []

    def step(self, k, y_meas, F_ref):
        V, info = self.inner.step(k, y_meas, F_ref)
        self.y.append(np.array(y_meas, float))
        self.V.append(V)
        self.fallback.append(info["fallback"])
        return V, info


def python_mpc(sc, preview, loop):
    from pneuforce.control.mpc_runner import MPCController  # the runner's own controller, as run_mpc builds it

    model, settings = mpc_model(sc)
    # no deadline check: a step that a busy machine makes late must not change the commands compared
    return MPCController(model, settings, sc.bench, preview, sc.inject_failures, loop["v_rod"] if preview else None,
                          check_deadline=False)


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("name", SPECS)
@pytest.mark.parametrize("preview", [True, False])
def test_the_c_mpc_gives_the_python_commands_on_the_same_measurements(built, name, preview):
    """Replay: the Python MPC in the loop against IDAS, its measurements fed to the C MPC. Same commands to
    1e-9 V (measured 1e-12: the same data, the same solver; only the order of floating-point sums differs)."""
    sc, d = built[name]
    if name == "mpc_steps":  # saturation and a run of failed solves: the whole fallback chain (plan, then PI)
        sc = dataclasses.replace(sc, inject_failures=tuple(range(300, 330)) + (700,))
    loop = sampled_loop(sc)
    rec = Recorder(python_mpc(sc, preview, loop))
    run_controller(sc, rec)
    c = ExportedMPC(d / "libpneuforce_mpc.so", preview, loop["v_rod"] if preview else None, sc.inject_failures)
    got, fb = [], []
    for k, y in enumerate(rec.y):
        V, info = c.step(k, y, loop["F_ref"])
        got.append(V)
        fb.append(info["fallback"])
    np.testing.assert_allclose(got, rec.V, rtol=0, atol=1e-9)
    assert fb == rec.fallback
    if name == "mpc_steps":
        assert {"shifted_plan", "pi"} <= set(fb)  # both fallbacks ran
        assert max(abs(v) for v in got) == pytest.approx(sc.bench.V_max)  # the D/A limit reached


@needs_cc
def test_software_in_the_loop_on_the_nonlinear_plant(built):
    """The C MPC against the nonlinear plant on the shipped sine: the Python MPC's commands to 1e-8 V of 10 V
    (measured 1.5e-12 V). The two controllers agree to rounding on the same input (the replay test), and the plant's
    sample periods are Radau steps (docs/signals.md S5), a smooth map of the command: rounding-level differences
    stay at rounding level in the loop. (On IDAS, whose adaptive steps turned them into differences at its
    tolerance, the bound was 1e-6 V, measured 2.6e-7 V.)"""
    sc, d = built["mpc_sine"]
    sc = dataclasses.replace(sc, duration=0.4)
    loop = sampled_loop(sc)
    ref = run_controller(sc, python_mpc(sc, True, loop))
    log = run_controller(sc, ExportedMPC(d / "libpneuforce_mpc.so", True, loop["v_rod"]))
    np.testing.assert_allclose(log["V_ref_V"], ref["V_ref_V"], rtol=0.0, atol=1e-8)


@pytest.mark.slow
@needs_cc
def test_in_the_loop_through_saturation_the_integrator_sets_the_tolerance(built):
    """Through 12 kN steps (the valve saturated) the closed loops of the C and the Python MPC part by no more than
    the Python MPC against itself with its commands moved by 1e-12 V, and by under 1e-8 V (measured 1.8e-12 V and
    2.9e-12 V): the sample periods' Radau steps keep rounding-level input differences at rounding level where
    IDAS's adaptive steps had turned them into ~1e-7 V (docs/signals.md S5)."""
    sc, d = built["mpc_steps"]
    sc = dataclasses.replace(sc, duration=0.6)
    loop = sampled_loop(sc)
    ref = run_controller(sc, python_mpc(sc, True, loop))["V_ref_V"].to_numpy()

    class Nudged:
        def __init__(self):
            self.inner = python_mpc(sc, True, loop)

        def step(self, k, y, F):
            V, info = self.inner.step(k, y, F)
            return V + (1e-12 if abs(V) < sc.bench.V_max else 0.0), info

    nudged = run_controller(sc, Nudged())["V_ref_V"].to_numpy()
    c = run_controller(sc, ExportedMPC(d / "libpneuforce_mpc.so", True, loop["v_rod"]))["V_ref_V"].to_numpy()
    spread_py, spread_c = np.abs(nudged - ref).max(), np.abs(c - ref).max()
    assert spread_c < 1e-8  # V, on +-10 V
    assert spread_c < 100 * max(spread_py, 1e-11)  # of the order of the loop's own sensitivity to rounding


@pytest.mark.slow
@needs_cc
def test_no_allocation_after_init_and_the_smoke_run(built, tmp_path):
    """malloc/calloc/realloc wrapped by the linker: none after pf_mpc_init, over 2000 steps with a step setpoint."""
    _, d = built["mpc_steps"]
    harness = tmp_path / "count.c"
    harness.write_text("""
#include <stdio.h>
#include <stdlib.h>
#include "pneuforce_mpc.h"
static int counting = 0, calls = 0;
void *__real_malloc(size_t); void *__real_calloc(size_t, size_t); void *__real_realloc(void *, size_t);
void *__wrap_malloc(size_t n) { calls += counting; return __real_malloc(n); }
void *__wrap_calloc(size_t a, size_t b) { calls += counting; return __real_calloc(a, b); }
void *__wrap_realloc(void *p, size_t n) { calls += counting; return __real_realloc(p, n); }
static pf_mpc_state s;
int main(void) {
    double F[PF_MPC_N + 1], y[3] = {PF_MPC_F0, PF_MPC_P10, PF_MPC_P20};
    int k, i;
    if (pf_mpc_init(&s, 1) != 0) return 2;
    counting = 1;
    for (k = 0; k < 2000; ++k) {
        for (i = 0; i <= PF_MPC_N; ++i) F[i] = PF_MPC_F0 + ((k + i) % 400 < 200 ? 2000.0 : -2000.0);
        y[0] = PF_MPC_F0 + 0.5 * pf_mpc_step(&s, y, F, NULL, k % 97 == 0, NULL);
    }
    pf_mpc_reset(&s);
    counting = 0;
    pf_mpc_free(&s);
    printf("%d\\n", calls);
    return 0;
}
""")
    src = [str(p) for p in (d / "pneuforce_mpc.c", d / "pf_mpc_data.c", d / "pf_pi_core.c")]
    src += [str(p) for p in sorted((d / "daqp" / "src").glob("*.c"))]
    exe = tmp_path / "count"
    cmd = [CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", f"-I{d}", f"-I{d / 'daqp' / 'include'}",
           "-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc", "-o", str(exe), str(harness), *src, "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == "0"
    smoke = subprocess.run([str(d / "mpc_main")], capture_output=True, text=True)
    rows = [line.split() for line in smoke.stdout.splitlines()]
    assert smoke.returncode == 0 and len(rows) == 6
    assert float(rows[-1][2]) == pytest.approx(float(rows[0][2]) + 500.0, abs=5.0)  # the step is followed


def test_the_export_carries_daqp_and_its_licence(tmp_path):
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    files = export_mpc(sc, tmp_path)
    assert {"pneuforce_mpc.c", "pneuforce_mpc.h", "pf_mpc_data.c", "bench_params.h", "Makefile", "main.c"} <= set(files)
    assert (tmp_path / "daqp" / "LICENSE").read_text().startswith("MIT License")
    assert sorted(p.name for p in (tmp_path / "daqp" / "src").glob("*.c")) == sorted(
        p.name for p in (daqp_sources() / "src").glob("*.c"))
    header = (tmp_path / "bench_params.h").read_text()
    assert "PF_MPC_N 20" in header and "K_p [V/V]" in header and "PF_DAQP_VERSION" in header
