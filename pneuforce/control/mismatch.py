"""Every controller of a sampled run on plants the controllers do not model (docs/controllers.md K9).

The mismatch set of the sliding-mode comparisons: the dead volume and the seal friction +-50 % (the friction's
three values scaled together, so that the breakaway stays above the Coulomb level), the valve's sonic conductance
+-20 %, the air's temperature +-20 K, one at a time at each end, and the corner where the sliding-mode design
found the largest force-rate error. The controllers keep the nominal bench as their model (the MPC's linear model,
the feedforward's, the sliding-mode law's inverse); only the nonlinear plant changes. With a moving rod whose speed
the controllers are given, the speed is measured 1 ms late with noise.
"""

from __future__ import annotations

import numpy as np

from ..model.params import Bench
from .mpc_runner import MPCScenario, run_mpc
from .smc_design import MISMATCH, mismatch_ends

__all__ = ["mismatch_cases", "mismatch_study"]


def mismatch_cases(bench: Bench, worst: dict | None = None) -> list[tuple[str, Bench]]:
    """``[(label, plant bench)]``: the nominal bench, each group of the mismatch set
    (:data:`~pneuforce.control.smc_design.MISMATCH`) at its two ends, and ``worst`` (a dict of bench values, e.g. the
    design's worst corner) when given."""
    out = [("nominal", bench)]
    for label, (names, spread) in MISMATCH.items():
        for sign, end in ((-1, "-"), (1, "+")):
            tag = f"{label} {end}{spread:g} K" if names == ("T",) else f"{label} {end}{100 * spread:g} %"
            out.append((tag, bench.replace(**mismatch_ends(bench, label, sign))))
    if worst:
        ok = {k: v for k, v in worst.items() if not (k == "F_C" and v > worst.get("F_brk", bench.F_brk))}
        out.append(("design's worst corner", bench.replace(**ok)))
    return out


def mismatch_study(sc: MPCScenario, controllers, *, worst: dict | None = None, speed_delay: float = 1e-3,
                   speed_noise: float = 1e-3, progress: bool = False, cases: list | None = None):
    """Run ``controllers`` on every case of :func:`mismatch_cases` (or of ``cases``, the same form, the first one the
    nominal plant); ``(table, summary)``: one row per case and
    controller (RMS and max error [N]), and per controller its nominal RMS, worst RMS and their ratio. The
    sliding-mode laws are designed once, on the nominal bench, and kept."""
    import pandas as pd

    from .mpc_runner import mpc_model
    from .smc_design import designs_for_run

    _, settings = mpc_model(sc)
    designs = designs_for_run(sc.bench, settings, controllers, {})
    options = ({"rod_delay": int(round(speed_delay / settings.Ts)), "rod_noise": speed_noise}
               if settings.rod_preview else {})
    rows = []
    for label, plant in cases or mismatch_cases(sc.bench, worst):
        run = run_mpc(sc, controllers=controllers, check_deadline=False, smc_designs=designs, smc_options=options,
                      plant_bench=plant)
        for name, m in run.summary()["controllers"].items():
            rows.append({"case": label, "controller": name, "rms_error_N": m["rms_error_N"],
                         "max_error_N": m["max_error_N"]})
        if progress:
            print(f"mismatch {label}: " + ", ".join(f"{r['controller']} {r['rms_error_N']:.1f} N"
                                                   for r in rows if r["case"] == label))
    df = pd.DataFrame(rows)
    summary = {}
    for name, g in df.groupby("controller", sort=False):
        nom = float(g["rms_error_N"].iloc[0])
        i = int(np.argmax(g["rms_error_N"].to_numpy()))
        worst_rms = float(g["rms_error_N"].iloc[i])
        summary[name] = {"nominal_rms_N": nom, "worst_rms_N": worst_rms, "worst_case": str(g["case"].iloc[i]),
                         "worst_over_nominal": worst_rms / nom if nom > 0 else float("inf")}
    return df, summary
