"""Benchmark: the exported C MPC step (issue 15) against the Python fast path, on the same inputs.

The Python MPC runs the shipped ``mpc_sine`` spec in the sampled loop against the nonlinear plant; its
measurements and setpoint windows are recorded, then replayed (1) through the Python controller step
(Kalman update, QP vectors, DAQP through its wheel, fallback logic; and the QP solve alone) and (2)
through ``pf_mpc_step`` of the exported C library, timed in C with ``clock_gettime`` by
``benchmarks/mpc_step_timing.c``. Both see the same inputs in the same run; medians and p99 over every
step of every repeat.

Second part, the exported plant at 100 kHz: its speed against real time (backward Euler and Radau IIA, open
and closed loop; IDAS through ``simulate()`` on the same 1 s as the peer), and the amplitude and phase error
of backward Euler (the paper's ode1be) against IDAS on the closed loop's 1000 N sine at frequencies across
Fig. 6 (a least-squares fit of the fundamental over the last whole periods).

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
from pneuforce.control.mpc_runner import MPCController, load_mpc_spec, mpc_model, run_controller, sampled_loop
from pneuforce.control.sil import build, compiler
from pneuforce.model.benchfile import synthesis_dir


def main(quick: bool = False) -> None:
    print(machine())
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    loop = sampled_loop(sc)
    model, settings = mpc_model(sc)
    N = settings.N
    ys = []

    class Rec:
        def __init__(self):
            self.inner = MPCController(model, settings, sc.bench, True, ())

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
        ctrl = MPCController(model, settings, sc.bench, True, ())
        for k, y in enumerate(ys):
            t0 = time.perf_counter()
            ctrl.step(k, y, F)
            py.append((time.perf_counter() - t0) * 1e6)
    qp = []
    for _ in range(reps):
        ctrl = MPCController(model, settings, sc.bench, True, ())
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
    print(f"{'Python fast path (MPCController.step)':<44} {p_med:>10.2f} {p_p99:>8.2f} {max(py):>8.1f}")
    print(f"{'Python fast path, the QP solve alone':<44} {statistics.median(qp):>10.2f} "
          f"{float(np.percentile(qp, 99)):>8.2f} {max(qp):>8.1f}")
    print(f"ratio Python / C: median {p_med / c_med:.1f}x, p99 {p_p99 / c_p99:.1f}x")
    print(f"targets: median <= 10 us {'met' if c_med <= 10 else 'MISSED'}, p99 <= 25 us "
          f"{'met' if c_p99 <= 25 else 'MISSED'}")


def _fundamental(t, y, omega):
    """Amplitude and phase [deg] of the sine at ``omega`` in ``y(t)`` (least squares with an offset)."""
    M = np.column_stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)])
    a, b, _ = np.linalg.lstsq(M, y, rcond=None)[0]
    return float(np.hypot(a, b)), float(np.degrees(np.arctan2(b, a)))


def plant(quick: bool = False) -> None:
    import pneuforce as pf
    from pneuforce.control.plant_export import METHODS, export_plant
    from pneuforce.control.sil import ExportedPlant

    b = pf.load_bench("bertolino2025")
    rate, T = 1e5, 1.0
    h = 1.0 / rate
    t = np.arange(1, int(rate * T) + 1) * h
    print(f"\nexported plant at {rate:g} Hz, 1 s of a sine on the command (1000 N closed loop, 1 V open loop)")
    print(f"{'plant':<28} {'C wall s':>9} {'x real time':>12} {'IDAS wall s':>12} {'C vs IDAS':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        libs = {}
        for loop in ("open", "closed"):
            for scheme in METHODS:
                d = Path(tmp) / f"{loop}_{scheme}"
                export_plant(b, d, rate, loop, scheme)
                build(d, "libpneuforce_plant.so")
                libs[loop, scheme] = ExportedPlant(d / "libpneuforce_plant.so")
        for (loop, scheme), c in libs.items():
            amp = 1000.0 if loop == "closed" else 1.0
            U = np.zeros((t.size, c.stages, c.nu))
            for i, ci in enumerate(METHODS[scheme][1]):
                U[:, i, 0] = amp * np.sin(10.0 * (t - h + ci * h))
            walls = []
            for _ in range(3 if quick else 7):
                c.reset()
                t0 = time.perf_counter()
                c.run(U, outputs=False)
                walls.append(time.perf_counter() - t0)
            scen = pf.Scenario(pf.Sine(amplitude=amp, omega=10.0))
            t0 = time.perf_counter()
            pf.simulate(b, scen, T, loop=loop, t=np.linspace(0, T, 1001))
            idas = time.perf_counter() - t0
            w = statistics.median(walls)
            print(f"{loop + ' loop, ' + scheme:<28} {w:>9.4f} {T / w:>11.1f}x {idas:>12.3f} {idas / w:>9.1f}x")
        print("\nbackward Euler at 100 kHz against IDAS, closed loop, 1000 N sine (F_m fundamental)")
        print(f"{'omega rad/s':>11} {'amplitude IDAS N':>17} {'amplitude error %':>18} {'phase error deg':>16}")
        c = libs["closed", "be"]
        for omega in ((10.0, 100.0) if quick else (10.0, 30.0, 100.0, 300.0)):
            periods = max(2, int(omega * T / (2 * np.pi)) - 1)
            keep = t >= T - periods * 2 * np.pi / omega
            c.reset()
            x, _ = c.run(np.column_stack([1000.0 * np.sin(omega * t), np.zeros((t.size, c.nu - 1))]))
            ref = pf.simulate(b, pf.Scenario(pf.Sine(amplitude=1000.0, omega=omega)), T, t=np.concatenate([[0], t]))
            iF = 4
            a_c, p_c = _fundamental(t[keep], x[keep, iF], omega)
            a_i, p_i = _fundamental(t[keep], ref["F_m"][1:][keep], omega)
            print(f"{omega:>11g} {a_i:>17.2f} {100 * (a_c - a_i) / a_i:>18.4f} {p_c - p_i:>16.4f}")


if __name__ == "__main__":
    main("--quick" in sys.argv)
    plant("--quick" in sys.argv)
