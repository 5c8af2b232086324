"""Benchmark: batch tuning (issue 5).

1. Cases per second of a 1000-case linear sweep (secant model, GM >= 10 dB, PM >= 60 deg, no
   nonlinear check) on a LocalCluster of 2 worker processes, and serially in this process.
2. The vectorised margin evaluation (:func:`pneuforce.control.tuning.batch_margins`) against a loop of
   ``control.tf`` + ``control.stability_margins`` on the same 1000 designs.

Run: python benchmarks/bench_sweep.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import control
import numpy as np
from _common import machine, median_time

from pneuforce import load_bench
from pneuforce.analysis.loop import loop_model
from pneuforce.batch.sweep import run_case, run_sweep
from pneuforce.control.tuning import LoopResponse, batch_margins

JOB = """
[job]
name = "bench_1000"
bench = "bertolino2025"
model = "secant"
chunk_size = 25
[targets]
gm = 10.0
pm = 60.0
[verify]
enabled = false
[grid]
P_s = [{ps}]
b_a = [0.4, 0.45, 0.5, 0.55, 0.6]
b_s = [0.22, 0.24, 0.26, 0.28, 0.3]
x_m = ["5 mm", "10 mm", "20 mm", "40 mm"]
"""


def main() -> int:
    print(f"machine: {machine()}")
    ps = ", ".join(f'"{p:.2f} bar"' for p in np.linspace(4, 10, 10))
    with tempfile.TemporaryDirectory() as d:
        job = Path(d) / "job.toml"
        job.write_text(JOB.format(ps=ps))
        t0 = time.perf_counter()
        df = run_sweep(job, Path(d) / "out", workers=2, progress=False)
        wall = time.perf_counter() - t0
        n = len(df)
        t_cases = df["wall_time_s"].sum()
    spec = {"bench": "bertolino2025", "model": "secant", "targets": {"gm": 10.0, "pm": 60.0, "ms": None,
            "crossover": None}, "verify": {"enabled": False}, "overrides": {}}
    run_case(spec, {"P_s": "6 bar"})
    t_one, _ = median_time(lambda: run_case(spec, {"P_s": "6 bar"}), repeat=50)
    print(f"sweep of {n} linear cases, LocalCluster 2 workers: {wall:.1f} s wall incl. cluster start-up = "
          f"{n / wall:.0f} cases/s; {n / t_cases * 2:.0f} cases/s of worker time on 2 workers; "
          f"one case serially {t_one * 1e3:.1f} ms ({1 / t_one:.0f} cases/s on one core)")
    # vectorised margins vs python-control on the same designs
    bench = load_bench("bertolino2025")
    loop = loop_model(bench, "secant")
    rng = np.random.default_rng(0)
    kp = 10 ** rng.uniform(0, 1.3, 1000)
    ki = kp / 10 ** rng.uniform(-2, 0, 1000)
    resp = LoopResponse.of(loop)
    t_vec, mg = median_time(lambda: batch_margins(resp, kp, ki, closed_loop=False), repeat=7)
    Gtf = control.ss2tf(control.series(loop.delay, loop.plant[1, 0]))

    def peer():
        out = []
        for a, b in zip(kp, ki, strict=True):
            L = control.tf([a, b], [1.0, 0.0]) * Gtf
            out.append(control.stability_margins(L))
        return out

    t_peer, res = median_time(peer, repeat=1, warmup=0)
    gm_peer = np.array([20 * np.log10(r[0]) for r in res])
    pm_peer = np.array([r[1] for r in res])
    ok = np.isfinite(gm_peer) & np.isfinite(mg["gain_margin_db"])
    print(f"margins of 1000 designs: vectorised {t_vec * 1e3:.1f} ms, python-control loop {t_peer:.2f} s: "
          f"{t_peer / t_vec:.0f}x; max |dGM| {np.max(np.abs(gm_peer - mg['gain_margin_db'])[ok]):.3f} dB, "
          f"max |dPM| {np.max(np.abs(pm_peer - mg['phase_margin_deg'])[ok]):.3f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
