"""Benchmark: the sliding-mode laws beside the PI, the PI with feedforward and the MPC, in one run (issue 28).

* the 1000 N sine at 20 rad/s (``synthesis/mpc_sine.toml``), every controller of the MPC runner in the same
  sampled loop, over the mismatch set of docs/controllers.md K9 (the controllers keep the nominal model);
* the chattering figures of the two sliding-mode laws on the nominal sine;
* the law's step time: the exported C (``pf_smc_step``, timed by ``benchmarks/smc_step_timing.c`` on the run's
  recorded inputs) beside the Python controller (the CasADi Function through ``FastFunction``).

Run: python benchmarks/bench_smc.py [--quick]
"""

from __future__ import annotations

import dataclasses
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from _common import machine

from pneuforce.control.mismatch import mismatch_study
from pneuforce.control.mpc_runner import load_mpc_spec, run_mpc
from pneuforce.model.benchfile import synthesis_dir

CONTROLLERS = ("pi", "pi_ff", "mpc_no_preview", "mpc", "smc", "smc_st")


def main(quick: bool = False) -> None:
    print(machine())
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    if quick:
        sc = dataclasses.replace(sc, duration=0.3)
    run = run_mpc(sc, controllers=CONTROLLERS, check_deadline=False)
    s = run.summary()
    print(f"\n{sc.name}, nominal ({s['steps']} samples of {s['Ts_s'] * 1e3:g} ms; preview: mpc and pi_ff see "
          f"{s['N']} samples ahead, the others none)")
    for name, m in s["controllers"].items():
        t = run.logs[name]["controller_time_s"].to_numpy()
        print(f"  {name:<15} RMS {m['rms_error_N']:8.2f} N   max {m['max_error_N']:8.1f} N   step median "
              f"{1e6 * statistics.median(t):7.1f} us")
    for name, c in s["sliding_mode"].items():
        print(f"  {name:<15} layer {c['phi_N']:.4g} N, loop gain {c['omega_s_rad_s']:.4g} 1/s, inside "
              f"{100 * c['inside_layer_fraction']:.0f} %, power above {c['hf_hz']:g} Hz "
              f"{100 * c['hf_power_fraction']:.2g} %, spool {c['spool_travel_per_s']:.3g} strokes/s, command TV "
              f"{c['command_tv_V_per_s']:.3g} V/s")
    _c_timing(sc, run)
    if quick:
        return
    df, summ = mismatch_study(sc, CONTROLLERS)
    print("\nover the mismatch set (RMS error [N])")
    table = df.pivot(index="case", columns="controller", values="rms_error_N")[list(CONTROLLERS)]
    print(table.round(1).to_string())
    print("\nper controller: nominal, worst, worst/nominal")
    for name, v in summ.items():
        print(f"  {name:<15} {v['nominal_rms_N']:8.2f} N  {v['worst_rms_N']:8.2f} N  ({v['worst_case']})  "
              f"{v['worst_over_nominal']:.2f}x")
    pf = summ["pi_ff"]["worst_rms_N"]
    for name in ("smc", "smc_st"):
        print(f"  {name}: worst {summ[name]['worst_rms_N']:.1f} N vs the worst of PI + feedforward {pf:.1f} N: "
              f"{'below' if summ[name]['worst_rms_N'] < pf else 'not below'}")
    print(f"\nmedian over the set: {', '.join(f'{c} {np.median(table[c]):.1f} N' for c in CONTROLLERS)}")


def _c_timing(sc, run, reps: int = 20) -> None:
    """The exported law's step on the run's own inputs (measurements, a still rod, the reference)."""
    from pneuforce.control.export_smc import export_smc
    from pneuforce.control.mpc_runner import sampled_loop
    from pneuforce.control.sil import build, compiler

    d = run.summary()["sliding_mode"]["smc"]
    lg = run.logs["smc"]
    rows = np.column_stack([lg["F_m_N"], lg["P1_Pa"], lg["P2_Pa"], np.zeros((len(lg), 6)), lg["F_set_N"]])
    from pneuforce.control.mpc_runner import mpc_model
    from pneuforce.control.smc_design import designs_for_run

    _, settings = mpc_model(sc)
    design = designs_for_run(sc.bench, settings, ("smc",), {})["smc"]
    assert abs(design.phi - d["phi_N"]) < 1e-9 * d["phi_N"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        export_smc(design, sc.bench, out, x_fix=sampled_loop(sc)["x0"])
        build(out, "libpneuforce_smc.so")
        (out / "inputs.bin").write_bytes(rows.astype("<f8").tobytes())
        exe = out / "timing"
        subprocess.run([compiler(), "-std=c99", "-O2", f"-I{out}", "-o", str(exe),
                        str(Path(__file__).with_name("smc_step_timing.c")), str(out / "pneuforce_smc.c"),
                        str(out / "pf_smc_core.c"), "-lm"], check=True)
        res = subprocess.run([str(exe), str(out / "inputs.bin"), str(reps)], capture_output=True, text=True,
                             check=True).stdout.split()
    c_med, c_p99, c_max = (float(v) for v in res[:3])
    py = lg["controller_time_s"].to_numpy() * 1e6
    print(f"\nsmc step, {len(lg)} samples x {reps} repeats: C median {c_med:.3f} us, p99 {c_p99:.3f} us, max "
          f"{c_max:.1f} us; Python median {statistics.median(py):.1f} us (ratio {statistics.median(py) / c_med:.0f}x); "
          f"target median <= 2 us {'met' if c_med <= 2 else 'MISSED'}")


if __name__ == "__main__":
    main("--quick" in sys.argv)
