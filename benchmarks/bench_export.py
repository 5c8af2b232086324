"""Benchmark: the exported C MPC step (issue 15) against the Python fast path, on the same inputs.

The Python MPC runs the shipped ``mpc_sine`` spec in the sampled loop against the nonlinear plant; its
measurements and setpoint windows are recorded, then replayed (1) through the Python controller step
(Kalman update, QP vectors, DAQP through its wheel, fallback logic; and the QP solve alone) and (2)
through ``pf_mpc_step`` of the exported C library, timed in C with ``clock_gettime`` by
``benchmarks/mpc_step_timing.c``. Both see the same inputs in the same run; medians and p99 over every
step of every repeat.

Run: python benchmarks/bench_export.py [--quick]
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import machine

from pneuforce.control.export import export_mpc
from pneuforce.control.mpc_runner import _MPCController, load_mpc_spec, mpc_model, run_controller, sampled_loop
from pneuforce.control.sil import build, compiler
from pneuforce.model.params import synthesis_dir


def main(quick: bool = False) -> None:
    print(machine())
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    loop = sampled_loop(sc)
    model, settings = mpc_model(sc)
    N = settings.N
    ys = []

    class Rec:
        def __init__(self):
            self.inner = _MPCController(model, settings, sc.bench, True, ())

        def step(self, k, y, F):
            ys.append(np.array(y, float))
            return self.inner.step(k, y, F)

    rec = Rec()
    qp_args = []
    solve = rec.inner.mpc.solve

    def spy(*a, **kw):
        qp_args.append((a, kw))
        return solve(*a, **kw)

    rec.inner.mpc.solve = spy
    run_controller(sc, rec)
    F = loop["F_ref"]
    rows = np.array([np.concatenate([y, F[k:k + N + 1]]) for k, y in enumerate(ys)])
    reps = 2 if quick else 10
    py = []
    for _ in range(reps):
        ctrl = _MPCController(model, settings, sc.bench, True, ())
        for k, y in enumerate(ys):
            t0 = time.perf_counter()
            ctrl.step(k, y, F)
            py.append((time.perf_counter() - t0) * 1e6)
    qp = []
    for _ in range(reps):
        ctrl = _MPCController(model, settings, sc.bench, True, ())
        for a, kw in qp_args:
            t0 = time.perf_counter()
            ctrl.mpc.solve(*a, **kw)
            qp.append((time.perf_counter() - t0) * 1e6)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        export_mpc(sc, out)
        build(out, "libpneuforce_mpc.so")
        (out / "inputs.bin").write_bytes(rows.astype("<f8").tobytes())
        src = sorted(str(p) for p in (out / "daqp" / "src").glob("*.c"))
        exe = out / "timing"
        subprocess.run([compiler(), "-std=c99", "-O2", f"-I{out}", f"-I{out / 'daqp' / 'include'}", "-o", str(exe),
                        str(Path(__file__).with_name("mpc_step_timing.c")), str(out / "pneuforce_mpc.c"),
                        str(out / "pf_mpc_data.c"), str(out / "pf_pi_core.c"), *src, "-lm"], check=True)
        res = subprocess.run([str(exe), str(out / "inputs.bin"), str(reps)], capture_output=True, text=True,
                             check=True).stdout.split()
    c_med, c_p99, c_max = (float(v) for v in res[:3])
    p_med = statistics.median(py)
    p_p99 = float(np.percentile(py, 99))
    print(f"{len(ys)} steps x {reps} repeats, N = {N}, {sc.name}")
    print(f"{'controller step':<44} {'median us':>10} {'p99 us':>8} {'max us':>8}")
    print(f"{'C export (pf_mpc_step, DAQP C, -O2)':<44} {c_med:>10.2f} {c_p99:>8.2f} {c_max:>8.1f}")
    print(f"{'Python fast path (_MPCController.step)':<44} {p_med:>10.2f} {p_p99:>8.2f} {max(py):>8.1f}")
    print(f"{'Python fast path, the QP solve alone':<44} {statistics.median(qp):>10.2f} "
          f"{float(np.percentile(qp, 99)):>8.2f} {max(qp):>8.1f}")
    print(f"ratio Python / C: median {p_med / c_med:.1f}x, p99 {p_p99 / c_p99:.1f}x")
    print(f"targets: median <= 10 us {'met' if c_med <= 10 else 'MISSED'}, p99 <= 25 us "
          f"{'met' if c_p99 <= 25 else 'MISSED'}")


if __name__ == "__main__":
    main("--quick" in sys.argv)
