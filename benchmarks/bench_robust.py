"""Benchmark: Monte Carlo of the loop's margins over the shipped uncertainty set (docs/robustness.md RB2).

1. ``monte_carlo`` of 10,000 samples of ``models/bertolino2025_uncertainty.toml`` with the trims (one process,
   the mapped CasADi Function), cold: the wall time from the call to the result, median of 3.
2. The worst gain margin over a 6-parameter box (the shipped set without ``n`` and ``K_tf``) by
   ``worstcase.worst_case`` (IPOPT on the AD gradients from the worst corners), cold and warm, against the minimum
   of 100,000 Monte Carlo samples of the same box's parameters drawn uniformly over it.
3. The margins alone, side by side on the same linearised samples (2,000 of them): pneuforce's batched
   evaluation (median of 7, on its two threads and on one) against a loop of python-control's
   ``stability_margins`` on each sample's ``LoopModel.L`` (the loops built beforehand, not timed; timed on 200,
   scaled to 2,000). Agreement on the first 200: the largest difference.

Run: python benchmarks/bench_robust.py
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import control
import numpy as np
from _common import machine

from pneuforce.analysis import loopgrid
from pneuforce.analysis.loop import jacobian_loop
from pneuforce.analysis.operating import trim
from pneuforce.analysis.robust import batch_margins, monte_carlo, sample_loop
from pneuforce.model.uncertainty import load_uncertainty

UNC = Path(__file__).parents[1] / "models" / "bertolino2025_uncertainty.toml"


def main() -> None:
    print(machine())
    unc = load_uncertainty(UNC)
    times = []
    for seed in range(3):
        t0 = time.perf_counter()
        res = monte_carlo(unc, 10_000, seed=seed)
        times.append(time.perf_counter() - t0)
    print(f"monte_carlo 10,000 samples with trims (one mapped CasADi Function): "
          f"median {statistics.median(times):.1f} s "
          f"(runs {', '.join(f'{t:.1f}' for t in times)}); failed {res.summary()['failed']}")

    worst_six(unc)

    threads = loopgrid._THREAD_MIN
    samples = unc.sample(2000, seed=7)
    mats = [sample_loop(unc, v)[0] for v in samples]
    stacked = {k: np.array([m[k] for m in mats]) for k in mats[0]}
    ours = batch_margins(stacked)  # the compiled pass loaded (or compiled, on a first run) before timing
    t_ours = median_time(lambda: batch_margins(stacked))
    loopgrid._THREAD_MIN = 10**9  # the same on one thread
    t_one = median_time(lambda: batch_margins(stacked))
    loopgrid._THREAD_MIN = threads
    benches = [unc.bench.replace(**v) for v in samples]
    loops = [jacobian_loop(b, trim(b, unc.force, loop="open")) for b in benches[:200]]
    t0 = time.perf_counter()
    peer = [control.stability_margins(lm.L) for lm in loops]
    t_peer = (time.perf_counter() - t0) / len(loops) * len(samples)
    dgm = max(abs(ours["gain_margin_db"][i] - 20 * np.log10(p[0])) for i, p in enumerate(peer))
    dpm = max(abs(ours["phase_margin_deg"][i] - p[1]) for i, p in enumerate(peer))
    print(f"margins of 2,000 linearised samples: pneuforce batched {t_ours:.3f} s (median of 7; one thread "
          f"{t_one:.3f} s), python-control stability_margins loop {t_peer:.1f} s (extrapolated from 200) -> ratio "
          f"{t_peer / t_ours:.0f}x (one thread {t_peer / t_one:.0f}x); largest difference on 200: {dgm:.2e} dB, "
          f"{dpm:.2e} deg")


def median_time(run, repeat: int = 7) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def worst_six(unc) -> None:
    import tempfile

    from pneuforce.analysis.robust import evaluate
    from pneuforce.analysis.worstcase import worst_case

    text = UNC.read_text().split("[parameters]")[0] + "[parameters]\n" + "\n".join(
        line for line in UNC.read_text().split("[parameters]")[1].splitlines()
        if line.split("=")[0].strip() in ("C_max", "b", "xi_n", "sigma_n", "T", "tau_d"))
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "six.toml"
        path.write_text(text)
        six = load_uncertainty(path)
    box = six.box()
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        wc = worst_case(six, "gain_margin_db")
        times.append(time.perf_counter() - t0)
    rng = np.random.default_rng(0)
    draws = [{k: float(rng.uniform(*box[k])) for k in box} for _ in range(100_000)]
    t0 = time.perf_counter()
    cols, status, *_ = evaluate(six, draws)
    t_mc = time.perf_counter() - t0
    mc = float(np.min(cols["gain_margin_db"][status == "ok"]))
    print(f"worst gain margin over the 6-parameter box: {wc['value']:.4f} dB "
          f"(optimiser {wc['optimiser']['value']:.4f}, worst corner {wc['worst_corner']:.4f}) in {times[0]:.2f} s "
          f"cold, {statistics.median(times[1:]):.2f} s warm; "
          f"Monte Carlo minimum of 100,000 uniform draws {mc:.4f} dB ({t_mc:.1f} s) -> "
          f"{'at or below' if wc['value'] <= mc + 1e-9 else 'ABOVE'} it by {mc - wc['value']:.3f} dB")


if __name__ == "__main__":
    main()
