"""Benchmark: the plant with connecting lines (issue 16, docs/assumptions.md A11) -- IDAS against scipy.

1 s (and 10 s for simulate() compiled, wall time per simulated second) of the closed loop's response to a 1000 N
setpoint sine at 10 rad/s (the case of bench_simulate.py), output every 1 ms, for the valve on the cylinder and
for 1 m lines of 10 segments (and 0.5 m). Every integrator sees the
same CasADi right-hand side and exact Jacobian and rtol = 1e-6, atol = 1e-7 on the scaled states; the error is
the largest difference of the scaled states from IDAS at 1e-10.

Run: python benchmarks/bench_lines.py
"""

from __future__ import annotations

import numpy as np
from _common import machine, median_time
from scipy.integrate import solve_ivp

from pneuforce import Scenario, Sine, load_bench, plant_for, simulate, trim
from pneuforce.analysis.simulate import explicit_ode, simulator

RTOL, ATOL = 1e-6, 1e-7


def run_plant(label: str, bench, scen, t) -> None:
    plant = plant_for(bench)
    op = trim(bench, 0.0, plant=plant)
    x0, z0 = op.x / plant.x_scale, op.z / plant.z_scale
    p = np.concatenate([plant.param_vector(bench), scen.params()])
    ref = simulate(bench, scen, 1.0, t=t, rtol=1e-10, atol=1e-10, max_num_steps=10**6)
    xref = np.array([ref[k] for k in plant.state_names]) / plant.x_scale[:, None]
    rows = []
    for jit in (False, True):
        integ = simulator(plant, scen, tuple(t.tolist()), RTOL, ATOL, jit=jit)
        tm, r = median_time(lambda i=integ: i(x0=x0, z0=z0, p=p), repeat=7)
        rows.append((f"IDAS{' (jit)' if jit else ''}", tm, f"{integ.stats()['nsteps']}",
                     np.max(np.abs(r["xf"].full() - xref))))
        tm, _ = median_time(lambda j=jit: simulate(bench, scen, 1.0, t=t, jit=j), repeat=7)
        rows.append((f"simulate(){' jit' if jit else ''}", tm, "", float("nan")))
    t10 = np.linspace(0.0, 10.0, 10001)  # a longer run: simulate()'s fixed costs (trim, checks) spread out
    simulate(bench, scen, 10.0, t=t10, jit=True)
    tm, _ = median_time(lambda: simulate(bench, scen, 10.0, t=t10, jit=True), repeat=3)
    rows.append(("simulate() jit 10s", tm / 10.0, "", float("nan")))
    rhs, jac = explicit_ode(plant, scen)

    def run_bdf():
        return solve_ivp(lambda tt, x: np.asarray(rhs(tt, x, p)).ravel(), (0.0, 1.0), x0, method="BDF", t_eval=t,
                         rtol=RTOL, atol=ATOL, jac=lambda tt, x: np.asarray(jac(tt, x, p)))

    tm, sol = median_time(run_bdf, repeat=1, warmup=0)
    rows.append(("scipy BDF", tm, f"{sol.nfev} f", np.max(np.abs(sol.y - xref)) if sol.success else float("nan")))
    t_idas = rows[0][1]
    for name, tm, steps, err in rows:
        print(f"{label:<22} {name:<16} {tm:>8.4f} {1.0 / tm:>12.1f} {tm / t_idas:>7.1f}x {steps:>8} {err:>9.2g}")


def main() -> None:
    print(machine())
    base = load_bench("bertolino2025")
    scen = Scenario(Sine(amplitude=1000.0, omega=10.0))
    t = np.linspace(0.0, 1.0, 1001)
    print(f"{'plant':<22} {'method':<16} {'wall s':>8} {'x real time':>12} {'vs IDAS':>8} {'steps':>8} {'error':>9}")
    for label, bench in (("valve on the cylinder", base), ("1 m lines, 10 seg.", base.replace(L_line=1.0)),
                         ("0.5 m lines, 10 seg.", base.replace(L_line=0.5))):
        run_plant(label, bench, scen, t)


if __name__ == "__main__":
    main()
