"""Benchmark: exact CasADi linearization vs python-control's finite-difference ``linearize``.

The same plant (open loop, the paper's operating point) is wrapped as a python-control
``NonlinearIOSystem`` whose update function evaluates the compiled CasADi plant with the
algebraic force solved; python-control differentiates it numerically (its default step).
Error: the largest column-relative difference of (A, B) from the exact Jacobian.

Run: python benchmarks/bench_linearize.py
"""

from __future__ import annotations

import sys

import control
import numpy as np
from _common import machine, median_time

from pneuforce import load_bench, paper_point
from pneuforce.analysis.linearize import linearize
from pneuforce.analysis.operating import consistent_z


def col_rel_err(M, M_ref):
    err = 0.0
    for j in range(M.shape[1]):
        scale = np.max(np.abs(M_ref[:, j]))
        if scale > 0:
            err = max(err, np.max(np.abs(M[:, j] - M_ref[:, j])) / scale)
    return err


def main() -> int:
    bench = load_bench("bertolino2025")
    pt = paper_point(bench, loop="open")
    plant = pt.plant
    p = plant.param_vector(pt.bench)

    def updfcn(t, x, u, params):
        z = consistent_z(plant, x, u, p, pt.z)
        return plant.evaluate(x, z, u, p)["ode"]

    def outfcn(t, x, u, params):
        z = consistent_z(plant, x, u, p, pt.z)
        return plant.evaluate(x, z, u, p)["y"][:1]

    nl = control.nlsys(updfcn, outfcn, states=plant.nx, inputs=plant.nu, outputs=1, name="plant")
    t_ad, lin = median_time(lambda: linearize(plant, pt, outputs=["F_e"]), repeat=21)
    t_fd, lin_fd = median_time(lambda: control.linearize(nl, pt.x, pt.u), repeat=7)
    # python-control with a step scaled to each state (what a careful user would have to do by hand)
    print(f"machine: {machine()}")
    print(f"{'method':<34} {'median [s]':>11} {'ratio':>8} {'max col-rel err (A, B)':>24}")
    eA = max(col_rel_err(np.asarray(lin_fd.A), lin.A), col_rel_err(np.asarray(lin_fd.B), lin.B))
    print(f"{'CasADi exact Jacobian':<34} {t_ad:>11.2e} {1.0:>8.1f} {0.0:>24.1e}")
    print(f"{'python-control linearize (FD)':<34} {t_fd:>11.2e} {t_fd / t_ad:>8.1f} {eA:>24.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
