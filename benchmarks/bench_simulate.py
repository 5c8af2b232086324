"""Benchmark: 1 s of closed-loop sine response, IDAS (CasADi) vs scipy solve_ivp Radau and BDF.

All integrators see the same CasADi right-hand side and exact Jacobian (the rigid plant's
algebraic force eliminated exactly, :func:`pneuforce.analysis.simulate.explicit_ode`), the same
scaled states and the same tolerances. Accuracy: max error of the scaled states against
a tight IDAS reference (rtol = atol = 1e-11).

Run: python benchmarks/bench_simulate.py
"""

from __future__ import annotations

import sys

import numpy as np
from _common import machine, median_time
from scipy.integrate import solve_ivp

from pneuforce import Scenario, Sine, load_bench, plant_for, simulate, trim
from pneuforce.analysis.operating import consistent_z
from pneuforce.analysis.simulate import explicit_ode, simulator

RTOL, ATOL = 1e-6, 1e-7


def run_case(bench, plant, omega: float) -> list[tuple[str, float, float]]:
    scen = Scenario(Sine(amplitude=1000.0, omega=omega))
    t = np.linspace(0.0, 1.0, 1001)
    ref = simulate(bench, scen, 1.0, t=t, rtol=1e-11, atol=1e-11)
    xref = np.array([ref[k] for k in plant.state_names]) / plant.x_scale[:, None]
    # the integrator call alone (what solve_ivp is compared with) ...
    integ = simulator(plant, scen, tuple(t.tolist()), RTOL, ATOL)
    pf = np.concatenate([plant.param_vector(bench), scen.params()])
    x0 = trim(bench, 0.0).x / plant.x_scale
    z0 = consistent_z(plant, x0 * plant.x_scale, plant.input_vector(), plant.param_vector(bench)) / 1e3
    t_idas, r = median_time(lambda: integ(x0=x0, z0=z0, p=pf), repeat=15)
    x_idas = r["xf"].full()
    # ... and the whole simulate() call (trim, integration; outputs evaluated on first use), and with
    # every output signal evaluated on the grid (to_frame)
    t_sim, _ = median_time(lambda: simulate(bench, scen, 1.0, t=t, rtol=RTOL, atol=ATOL), repeat=15)
    t_all, _ = median_time(lambda: simulate(bench, scen, 1.0, t=t, rtol=RTOL, atol=ATOL).to_frame(), repeat=15)
    rows = [("IDAS", t_idas, np.max(np.abs(x_idas - xref))), ("simulate", t_sim, float("nan")),
            ("+outputs", t_all, float("nan"))]
    rhs, jac = explicit_ode(plant, scen)

    def f(tt, x):
        return np.asarray(rhs(tt, x, pf)).ravel()

    def J(tt, x):
        return np.asarray(jac(tt, x, pf))

    for method in ("Radau", "BDF"):
        tm, sol = median_time(
            lambda m=method: solve_ivp(f, (0.0, 1.0), x0, method=m, t_eval=t, rtol=RTOL, atol=ATOL, jac=J), repeat=3)
        rows.append((method, tm, np.max(np.abs(sol.y - xref)) if sol.success else float("nan")))
    return rows


def cache_by_structure(bench) -> None:
    """A repeated 1 s sine and a new amplitude each call: the integrator is built once for both.

    The new amplitudes differ by 0.01 N, so that the integration does the same work (a larger sine takes
    more steps) and the comparison isolates what the cache saves.
    """
    t = np.linspace(0.0, 1.0, 1001)
    simulate(bench, Scenario(Sine(amplitude=1000.0, omega=10.0)), 1.0, t=t)  # build once
    t_rep, _ = median_time(lambda: simulate(bench, Scenario(Sine(amplitude=1000.0, omega=10.0)), 1.0, t=t),
                           repeat=15)
    amps = iter(1000.0 + 0.01 * np.arange(1, 40))
    t_new, _ = median_time(lambda: simulate(bench, Scenario(Sine(amplitude=float(next(amps)), omega=10.0)), 1.0,
                                            t=t), repeat=15)
    print(f"{'simulate(), repeated 1000 N sine':<40} {t_rep * 1e3:>8.2f} ms")
    print(f"{'simulate(), a new amplitude each call':<40} {t_new * 1e3:>8.2f} ms   ratio {t_new / t_rep:.2f}")


def main() -> int:
    bench = load_bench("bertolino2025")
    plant = plant_for(bench)
    print(f"machine: {machine()}")
    print(f"tolerances: rtol = {RTOL:g}, atol = {ATOL:g} (scaled states); 1 s, output every 1 ms")
    print("IDAS = the CasADi integrator call; simulate = simulate() (trim, IDAS, states); +outputs = and every")
    print("output signal on the grid as a DataFrame")
    print(f"{'case':<16} {'method':<9} {'wall [s]':>10} {'RTF':>8} {'vs IDAS':>9} {'max err':>10}")
    for omega in (10.0, 100.0):
        rows = run_case(bench, plant, omega)
        t_idas = rows[0][1]
        for name, tm, err in rows:
            print(f"sine {omega:>5g} rad/s {name:<9} {tm:>10.4f} {1.0 / tm:>8.0f} {tm / t_idas:>8.1f}x {err:>10.2e}")
    cache_by_structure(bench)
    return 0


if __name__ == "__main__":
    sys.exit(main())
