"""Benchmark: writing the report's figures, the toolkit's ``write_png`` against matplotlib's own ``savefig``.

Each of the report's kinds of figure that is quick to build (the Bode overlay of the secant check, Figs. 2 and 3, the
robustness histograms) is built afresh and written both ways, alternated, at the toolkit's resolution
(``pneuforce.app.figures.DPI``). It is built once at 100 dpi (matplotlib's default: laid out at 100, written at 110)
and once at 110 dpi (the report's ``figure.dpi``). The bytes of the two ways are compared: they are the same.
Medians of ``--repeat`` runs (default 9).

Run: python benchmarks/bench_figures.py [--repeat N]
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from _common import machine  # noqa: E402

from pneuforce import load_bench  # noqa: E402
from pneuforce.analysis.check import secant_check  # noqa: E402
from pneuforce.analysis.freqresp import bode_overlay  # noqa: E402
from pneuforce.app.figures import DPI, fig2_charging, fig3_discharging, write_png  # noqa: E402


def makers():
    from pneuforce.analysis.robust import monte_carlo
    from pneuforce.model.benchfile import UNCERTAINTY_SUFFIX, models_dir
    from pneuforce.model.uncertainty import load_uncertainty

    bench = load_bench("bertolino2025")
    chk = secant_check(bench)
    iso = chk.coefficients["iso_jacobian"]
    loops = {k: lm.T for k, lm in chk.loops.items()}
    mc = monte_carlo(load_uncertainty(models_dir() / f"bertolino2025{UNCERTAINTY_SUFFIX}.toml", bench), 200, seed=0)
    return {"Bode overlay": lambda: bode_overlay(loops, title="closed loop F_set -> F_e"),
            "Fig. 2": lambda: fig2_charging(bench, iso["G_PQ1"]),
            "Fig. 3": lambda: fig3_discharging(bench, iso["G_PQ2"]),
            "robustness": mc.plot}


def one(make, how: str, path: Path) -> float:
    fig = make()
    t0 = time.perf_counter()
    if how == "savefig":
        fig.savefig(path, dpi=DPI)
    else:
        write_png(fig, path)
    dt = time.perf_counter() - t0
    plt.close(fig)
    return dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()
    print(machine())
    tmp = Path(tempfile.mkdtemp())
    for name, make in makers().items():
        for dpi in (100, DPI):
            with matplotlib.rc_context({"figure.dpi": dpi}):
                times = {"savefig": [], "write_png": []}
                one(make, "savefig", tmp / "warm.png")
                for _ in range(args.repeat):
                    for how in times:
                        times[how].append(one(make, how, tmp / f"{how}.png"))
                same = (hashlib.sha256((tmp / "savefig.png").read_bytes()).digest()
                        == hashlib.sha256((tmp / "write_png.png").read_bytes()).digest())
            s, w = statistics.median(times["savefig"]), statistics.median(times["write_png"])
            print(f"{name:13s} laid out at {dpi:3d} dpi: savefig {s * 1e3:6.1f} ms, write_png {w * 1e3:6.1f} ms "
                  f"(ratio {s / w:.2f}x), the same bytes: {same}")


if __name__ == "__main__":
    main()
