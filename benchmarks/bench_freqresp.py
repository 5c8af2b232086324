"""Benchmark: the default 40-frequency sine-stream sweep (issue 4).

Serial vs parallel (processes) with IDAS, the same sweep with scipy's solve_ivp (BDF) on the same
normalised-time right-hand side, and the multisine (one Schroeder multisine per decade) against the
sine-stream on the same lines.

Run: python benchmarks/bench_freqresp.py [--skip-scipy]
"""

from __future__ import annotations

import sys

import numpy as np
from _common import machine, median_time
from scipy_sinestream import scipy_sine_stream_point

from pneuforce import load_bench
from pneuforce.analysis.sinestream import PlantPath, frequency_response, multisine_response


def main(argv) -> int:
    bench = load_bench("bertolino2025")
    omegas = np.logspace(-1, 3, 40)
    frequency_response(bench, omegas[:2], 1000.0, workers=1, progress=False)  # build the integrator once
    print(f"machine: {machine()}")
    t1, fr1 = median_time(lambda: frequency_response(bench, omegas, 1000.0, workers=1, progress=False), repeat=3,
                          warmup=0)
    t2, fr2 = median_time(lambda: frequency_response(bench, omegas, 1000.0, workers=2, progress=False), repeat=3,
                          warmup=0)
    same = np.max(np.abs(fr1.frame["nonlinear_mag_db"] - fr2.frame["nonlinear_mag_db"]))
    print(f"{'sweep (40 frequencies, 1000 N)':<44} {'wall [s]':>9} {'ratio':>8}")
    print(f"{'IDAS, serial':<44} {t1:>9.2f} {1.0:>8.2f}")
    print(f"{'IDAS, 2 processes':<44} {t2:>9.2f} {t1 / t2:>8.2f}  (speed-up; results equal to {same:.1e} dB)")
    if "--skip-scipy" not in argv:
        system = PlantPath(bench, "closed")

        def scipy_sweep():
            return np.array([scipy_sine_stream_point(system, float(w), 1000.0, "BDF") for w in omegas])

        t3, H3 = median_time(scipy_sweep, repeat=1, warmup=0)
        d = np.max(np.abs(20 * np.log10(np.abs(H3)) - fr1.frame["nonlinear_mag_db"].to_numpy()))
        print(f"{'scipy solve_ivp BDF, serial':<44} {t3:>9.2f} {t3 / t1:>8.1f}x slower (max |dmag| {d:.1e} dB)")
    ms_omegas = multisine_response(bench, amplitude=1000.0)["omega_rad_s"].to_numpy()
    t4, _ = median_time(lambda: multisine_response(bench, amplitude=1000.0), repeat=3)
    t5, _ = median_time(lambda: frequency_response(bench, ms_omegas, 1000.0, workers=1, progress=False), repeat=3,
                        warmup=0)
    print(f"{f'multisine, 4 decades x 10 lines ({ms_omegas.size} lines)':<44} {t4:>9.2f} {t5 / t4:>8.1f}x faster "
          f"than the sine-stream on the same lines ({t5:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
