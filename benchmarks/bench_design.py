"""Benchmark: the design record (issue 43) -- its commands from a fresh process, the one margin routine against
python-control, and what the loop delay costs the sampled runner.

* ``tune --out``, ``check``, ``export`` of a design, each a fresh ``pneuforce`` process (cold: the first use of
  everything in the process; the compiled-code cache of docs/conventions.md U10 warm after the first round), the
  median of ``--rounds``; the JSON's own ``command_wall_s`` where the command has one;
* the refined margins (:func:`~pneuforce.control.tuning.confirmed_margins`) against python-control's
  ``stability_margins`` on the same loops: time (median of 20, in process, warm) and error against a 100,000-point
  reference grid;
* the sampled runner with the bench's 0.1 ms loop delay against no delay (each period then integrated in two
  parts): in-process, warm, every controller of ``mpc_sine`` (median of 3).

Run: python benchmarks/bench_design.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import machine


def _cold(cmd: list[str], cwd: Path) -> tuple[float, dict | None]:
    tic = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "pneuforce", *cmd], cwd=cwd, capture_output=True, text=True,
                         check=True)
    wall = time.perf_counter() - tic
    try:
        return wall, json.loads(out.stdout)
    except json.JSONDecodeError:
        return wall, None


def commands(rounds: int) -> None:
    print("\nthe design's commands, each a fresh process (median of", rounds, "rounds) [s]")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rows = {"tune --out (default targets, nonlinear check)": ["tune", "bertolino2025", "--out", "d.toml", "--json"],
                "check (every model, nonlinear step)": ["check", "d.toml", "--json"],
                "check --no-nonlinear": ["check", "d.toml", "--no-nonlinear", "--json"],
                "export DESIGN.toml": ["export", "d.toml", "--out", "c", "--overwrite", "--json"]}
        times = {k: [] for k in rows}
        for _ in range(rounds):
            for k, cmd in rows.items():
                times[k].append(_cold(cmd, tmp)[0])
        for k, v in times.items():
            print(f"  {k:<48} {statistics.median(v):6.2f}   (all: {', '.join(f'{x:.2f}' for x in v)})")


def margins() -> None:
    import control

    from pneuforce.analysis.freqresp import freq_eval, margins_on_grid
    from pneuforce.analysis.loop import loop_model
    from pneuforce.control.tuning import confirmed_margins
    from pneuforce.model.benchfile import load_bench

    print("\nthe refined margins against python-control's stability_margins (in process, warm, median of 20)")
    dense = np.logspace(-5, 5, 100_000)
    for name, model, gains in (("bertolino2025", "secant", (17.58, 646.4)),
                               ("bertolino2025", "jacobian", (17.58, 646.4)), ("d63_rod", "jacobian", None)):
        b = load_bench(name)
        kp, ki = gains or (b.K_p, b.K_i)
        lm = loop_model(b, model)
        L = lm.with_gains(kp, ki).L
        ref = {k: float(v[0]) for k, v in margins_on_grid(dense, freq_eval(L, dense)[None, :]).items()}
        t_ours, t_pc = [], []
        for _ in range(20):
            tic = time.perf_counter()
            ours = confirmed_margins(lm, kp, ki)
            t_ours.append(time.perf_counter() - tic)
            tic = time.perf_counter()
            gm, pm, *_ = control.stability_margins(L)
            t_pc.append(time.perf_counter() - tic)
        e_o = (abs(ours["gain_margin_db"] - ref["gain_margin_db"]),
               abs(ours["phase_margin_deg"] - ref["phase_margin_deg"]))
        e_p = (abs(20 * np.log10(gm) - ref["gain_margin_db"]), abs(pm - ref["phase_margin_deg"]))
        to, tp = statistics.median(t_ours), statistics.median(t_pc)
        print(f"  {name} {model:<8}: pneuforce {1e3 * to:6.1f} ms (error {e_o[0]:.1e} dB, {e_o[1]:.1e} deg; with Ms "
              f"and bandwidth), python-control {1e3 * tp:6.1f} ms (error {e_p[0]:.1e} dB, {e_p[1]:.1e} deg); ratio "
              f"{to / tp:.2f}")


def loop_delay() -> None:
    from pneuforce.control.mpc_runner import load_mpc_spec, run_mpc
    from pneuforce.model.benchfile import synthesis_dir

    print("\nthe sampled runner with the bench's loop delay against none (mpc_sine, 1 s, in process, warm, median "
          "of 3) [s of run_s]")
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    ctrls = ("pi", "mpc", "smc")
    for tau in (0.0, sc.bench.tau_d):
        s2 = dataclasses.replace(sc, bench=sc.bench.replace(tau_d=tau))
        run_mpc(s2, controllers=ctrls, check_deadline=False)  # warm
        runs = [run_mpc(s2, controllers=ctrls, check_deadline=False).summary() for _ in range(3)]
        line = ", ".join(f"{c} {statistics.median(r['controllers'][c]['run_s'] for r in runs):.3f} "
                         f"(RMS {runs[0]['controllers'][c]['rms_error_N']:.2f} N)" for c in ctrls)
        print(f"  tau_d = {tau * 1e3:g} ms: {line}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    print(machine())
    margins()
    loop_delay()
    commands(a.rounds)
