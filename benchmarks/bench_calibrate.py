"""Benchmark: calibration (issue 14) -- the toolkit's estimator against scipy least_squares with finite
differences over simulate() on the same problem.

Problem: 5 parameters (xi_n, x_m, C_max, F_C, sigma_R) of the paper's bench, moved from the truth by 10-50 %,
on 3 recordings of 2 s at 1 kHz with F_m, P1, P2 and sensor noise (2 N, 300 Pa): a setpoint step, a setpoint
chirp 5-100 rad/s and a rod sine (20 mm, 1 Hz, force held at 2 kN; the only one that sees friction).
The peer: the same weighted residuals computed by ``simulate()`` (the same recorded inputs, rtol 1e-8, the three
recordings on two processes, as the toolkit runs them on two threads) with scipy's ``least_squares`` (trf,
2-point finite differences), from the same start, twice: with scipy's default difference step (sqrt of
machine epsilon, which the adaptive integration's noise swamps) and with a step of 1e-4 (about the square root
of the integration's tolerance, the textbook choice; the peer at its best).

Reported: the whole wall time of each; the time each takes to reach the same cost, the higher of the two final
costs (what both reach); and the time to the noise floor, taken as a cost within 1e-6 (relative) of the lowest
final cost of the three -- here about 0.01, a ten-thousandth of the cost's own standard deviation sqrt(m/2) for
m residuals, so any fit past it is as good as any other. Every clock starts at the call, set-up included
(for the toolkit: compiling the plant, once per process). The toolkit's fit is also timed with CasADi's
interpreter (``jit=False``), as where no C compiler is found.

Run: python benchmarks/bench_calibrate.py
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import machine
from scipy.optimize import least_squares

import pneuforce as pf
from pneuforce.analysis.calibrate import calibrate
from pneuforce.analysis.recordings import make_recording, read_recording, write_recording

NAMES = ["xi_n", "x_m", "C_max", "F_C", "sigma_R"]
_PEER: dict = {}  # the peer's recordings, weights and start, inherited by its forked worker processes


def _peer_one(i: int, values: dict, sig: dict) -> list:
    """The peer's weighted residuals of recording ``i`` by ``simulate()`` (rtol 1e-8, as the toolkit)."""
    r = _PEER["recs"][i]
    t = r.t - r.t[0]
    sim = pf.simulate(_PEER["start"].replace(**values), r.scenario(), float(t[-1]), t=t, rtol=1e-8, atol=1e-9,
                      max_num_steps=10**6)
    return [(np.asarray(sim[ch]) - r.channels[ch]) / sig[ch] for ch in ("F_m", "P1", "P2")]


def main() -> None:
    print(machine())
    b = pf.load_bench("bertolino2025")
    truth = b.replace(xi_n=0.4, x_m=0.008, C_max=1.0e-7, F_C=150.0, sigma_R=9000.0)
    start = b.replace(xi_n=0.3179, x_m=0.01, C_max=9e-8, F_C=300.0, sigma_R=10000.0)
    scens = [pf.Scenario(pf.Step(final=2000.0, t_step=0.1)),
             pf.Scenario(pf.Chirp(amplitude=500.0, omega0=5.0, omega1=100.0, duration=2.0)),
             pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=0.02, omega=2 * math.pi))]
    noise = {"F_m": 2.0, "P1": 300.0, "P2": 300.0}
    with tempfile.TemporaryDirectory() as tmp:
        recs = []
        for i, sc in enumerate(scens):
            f = Path(tmp) / f"e{i}.csv"
            write_recording(make_recording(truth, sc, 2.0, rate=1000.0, noise=noise, seed=i, interpolation="spline"), f)
            recs.append(read_recording(f))
    # the peer's two worker processes, forked now: with the recordings, and without the plant and the integrators
    # that the toolkit's fits below build in this process (forked after them, the workers inherited those, and the
    # peer's clock left out what the toolkit's includes)
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    _PEER.update(recs=recs, start=start)
    pool = ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("fork"))
    assert list(pool.map(abs, [-1, -2])) == [1, 2]  # both workers started (a fork pool starts all at its first task)
    import scipy.optimize as so

    plain = so.least_squares
    ours_trace = []

    def traced(fun, x0, **kw):  # the toolkit's own optimiser call, its cost recorded against the clock
        def f(x):
            r = fun(x)
            ours_trace.append((time.perf_counter() - t0, 0.5 * float(r @ r)))
            return r
        return plain(f, x0, **kw)

    so.least_squares = traced
    t0 = time.perf_counter()
    try:
        res = calibrate(start, recs, NAMES, suggest=False)
    finally:
        so.least_squares = plain
    ours = time.perf_counter() - t0
    t1 = time.perf_counter()  # the same fit with CasADi's interpreter (no C compiler, or jit=False)
    res_i = calibrate(start, recs, NAMES, suggest=False, jit=False)
    interpreted = time.perf_counter() - t1
    sig = res.sigma
    peer_trace = []

    # the peer's three recordings on the two processes forked above (simulate() shares CasADi Functions between
    # calls, which CasADi does not let two threads evaluate at once)

    def residuals(theta):
        values = dict(zip(NAMES, (theta * scale).tolist(), strict=True))
        rr = np.concatenate([x for rows in pool.map(_peer_one, range(len(recs)), [values] * len(recs),
                                                    [sig] * len(recs)) for x in rows])
        peer_trace[-1].append((time.perf_counter() - t0, 0.5 * float(rr @ rr)))
        return rr

    scale = np.array([getattr(start, n) for n in NAMES])
    peers = []
    for label, step in (("scipy FD simulate, default step", None), ("scipy FD simulate, step 1e-4", 1e-4)):
        peer_trace.append([])
        t0 = time.perf_counter()
        sol = least_squares(residuals, np.ones(len(NAMES)), method="trf", jac="2-point", x_scale="jac",
                            max_nfev=100, diff_step=step)
        peers.append((label, time.perf_counter() - t0, sol, peer_trace[-1]))
    pool.shutdown()
    floor = min([res.cost_final] + [p[2].cost for p in peers]) * (1 + 1e-6)

    def reached(trace, level=floor):
        return next((t for t, c in trace if c <= level), math.inf)

    t_ours = reached(ours_trace)
    print(f"noise floor: cost <= {floor:.8g}")
    print(f"{'':<34} {'wall s':>8} {'to floor s':>11} {'final cost':>14} {'evaluations':>12}")
    print(f"{'pneuforce calibrate (exact sens.)':<34} {ours:>8.1f} {t_ours:>11.2f} {res.cost_final:>14.8g} "
          f"{res.iterations:>12d}")
    print(f"{'  the same, interpreted (jit=False)':<34} {interpreted:>8.1f} {'':>11} {res_i.cost_final:>14.8g} "
          f"{res_i.iterations:>12d}")
    for label, wall, sol, trace in peers:
        print(f"{label:<34} {wall:>8.1f} {reached(trace):>11.2f} {sol.cost:>14.8g} {sol.nfev:>12d}")
    for label, wall, sol, trace in peers:
        tp = reached(trace)
        same = max(res.cost_final, sol.cost) * (1 + 1e-6)  # the cost both reach
        print(f"against {label}: whole run {wall / ours:.2f}x; to the same cost ({same:.8g}) "
              f"{reached(trace, same) / reached(ours_trace, same):.2f}x; to the floor "
              + (f"{tp / t_ours:.2f}x" if math.isfinite(tp) else "never reached"))
    # the error bars each Jacobian gives at its optimum: Gauss-Newton covariance s^2 (J^T J)^-1
    best = peers[1][2]
    s2 = 2 * best.cost / (best.fun.size - len(NAMES))
    se_peer = np.sqrt(np.diag(s2 * np.linalg.inv(best.jac.T @ best.jac))) * scale
    print(f"{'parameter':<10} {'truth':>12} {'fitted':>12} {'std error':>11} {'peer (1e-4)':>12} {'its s.e.':>10} "
          f"{'s.e. ratio':>10}")
    for i, n in enumerate(NAMES):
        print(f"{n:<10} {getattr(truth, n):>12.6g} {res.values[i]:>12.6g} {res.std_error[i]:>11.3g} "
              f"{best.x[i] * scale[i]:>12.6g} {se_peer[i]:>10.3g} {se_peer[i] / res.std_error[i]:>10.3f}")


if __name__ == "__main__":
    main()
