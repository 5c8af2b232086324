"""Benchmark: what one Gauss-Newton evaluation costs with single shooting (the calibration's choice) and what it
would cost with multiple shooting, on the calibration benchmark's rod-sine recording (2 s at 1 kHz, rtol 1e-8,
the plant compiled as ``calibrate`` compiles it; docs/calibration.md R3).

Single shooting needs the trajectory's sensitivities to the fitted parameters: 5 forward directions. Multiple
shooting cuts the horizon into segments, each started from a state of its own that the optimiser also moves: every
segment then needs the sensitivities to the parameters and to its 13 initial states, 18 directions over the same
horizon in all. The peers for scale: the states alone (one simulation), and forward differences (6 simulations).

Run: python benchmarks/bench_shooting.py
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np
from _common import machine, median_time

import pneuforce as pf
from pneuforce.analysis.operating import trim
from pneuforce.analysis.recordings import make_recording, read_recording, write_recording
from pneuforce.analysis.simulate import simulator
from pneuforce.model.params import PARAM_NAMES
from pneuforce.model.plant import plant_for

NAMES = ["xi_n", "x_m", "C_max", "F_C", "sigma_R"]


def main() -> None:
    print(machine())
    b = pf.load_bench("bertolino2025")
    sc = pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=0.02, omega=2 * math.pi))
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "rod_sine.csv"
        write_recording(make_recording(b, sc, 2.0, rate=1000.0, noise={"F_m": 2.0, "P1": 300.0, "P2": 300.0}, seed=2,
                                       interpolation="spline"), f)
        rec = read_recording(f)
    plant = plant_for(b, loop="closed")
    scen = rec.scenario()
    integ = simulator(plant, scen, tuple(rec.t - rec.t[0]), 1e-8, 1e-9, 0.0, 10**6,
                      sensitivity_error_control=False, jit="plant")
    nominal = plant.param_vector(b)
    th, x0 = ca.MX.sym("theta", len(NAMES)), ca.MX.sym("x0", plant.nx)
    p = ca.vertcat(*[th[NAMES.index(k)] if k in NAMES else nominal[i] for i, k in enumerate(PARAM_NAMES)])
    X = integ(x0=x0, z0=np.zeros(plant.nz), p=ca.vertcat(p, scen.params()))["xf"][:]
    runs = {"states alone (1 simulation)": ca.Function("x", [th, x0], [X]),
            "single shooting, 5 directions": ca.Function("j5", [th, x0], [ca.jacobian(X, th)]),
            "multiple shooting, 18 directions": ca.Function("j18", [th, x0], [ca.jacobian(X, ca.vertcat(th, x0))])}
    args = (np.array([getattr(b, n) for n in NAMES]), np.asarray(trim(b, 2000.0).x) / plant.x_scale)
    times = {k: median_time(lambda F=F: F(*args), repeat=5, warmup=1)[0] for k, F in runs.items()}
    one = times["states alone (1 simulation)"]
    single = times["single shooting, 5 directions"]
    print(f"{'one evaluation':<36} {'wall [s]':>9} {'simulations':>12} {'vs single shooting':>19}")
    for k, v in times.items():
        print(f"{k:<36} {v:>9.3f} {v / one:>12.1f} {v / single:>18.2f}x")
    print(f"{'forward differences (6 simulations)':<36} {6 * one:>9.3f} {6.0:>12.1f} {6 * one / single:>18.2f}x")


if __name__ == "__main__":
    main()
