"""``pneuforce robust``: the loop's margins over the bench's uncertainty (docs/robustness.md)."""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from ..jsonio import dumps
from ..outputs import staged_folder
from .argtypes import integer, number, output_dir, refused_flag, warn_if_stale
from .figures import save_figure

__all__ = ["register", "HANDFUL"]

#: nonlinear confirmations run here up to this many, on a Dask cluster beyond (or with --scheduler)
HANDFUL = 4


def _cmd_robust(args) -> int:
    from ..analysis.robust import TARGETS, confirm_nonlinear, monte_carlo
    from ..analysis.worstcase import worst_case
    from ..design.record import load_design, pi_design_only
    from ..model.uncertainty import load_uncertainty

    design = pi_design_only(load_design(args.bench), "robust")  # a bench, or a PI design (docs/design.md)
    warn_if_stale(design, "robust")
    path = args.uncertainty or design.requirements.get("uncertainty")
    if path is None:
        raise InputError(f"robust {args.bench}: give --uncertainty UNC.toml (the design names no uncertainty set)")
    unc = load_uncertainty(path, design.controlled_bench())
    if args.force is not None:
        unc.force = args.force
    targets = dict(TARGETS, **({"gain_margin_db": args.gm} if args.gm is not None else {}),
                   **({"phase_margin_deg": args.pm} if args.pm is not None else {}),
                   **({"bandwidth_hz": args.bandwidth} if args.bandwidth is not None else {}))
    res = monte_carlo(unc, args.samples, seed=args.seed, targets=targets,
                      progress=not args.json)
    if args.worst_case:
        res.worst = {w: worst_case(unc, w) for w in ("gain_margin_db", "phase_margin_deg")}
    if args.nonlinear:
        mapper = None
        if args.nonlinear > HANDFUL or args.scheduler:  # more than a handful: on the Dask cluster
            from functools import partial

            from ..batch.cluster import map_on_dask

            mapper = partial(map_on_dask, scheduler=args.scheduler, workers=args.workers, progress=not args.json,
                             desc="robust: nonlinear")
        confirm_nonlinear(res, args.nonlinear, workers=1, mapper=mapper)
    s = res.summary()
    s.update(design.stamp())  # the design the margins are of (a bench: its own gains, provenance paper or bench)
    if s["failed"]:
        print(f"pneuforce robust: warning: {s['failed']} of {s['samples']} samples have no loop; first reasons: "
              + "; ".join(s["failure_reasons"]), file=sys.stderr)
    if args.out is not None:
        from ..jsonio import write_json

        with staged_folder(args.out, args.overwrite, collect=True) as d:
            res.frame.to_parquet(d / "robust_samples.parquet", index=False)
            write_json(d / "robust.json", s)
            save_figure(res.plot(), d / "robust.png")
    if args.json:
        print(dumps(s))
        return 0
    lines = [f"{unc.bench.name}: {s['samples']} samples of {unc.source} at {unc.force:g} N ({s['failed']} failed)",
             f"{'':<24}{'nominal':>10}{'p0':>10}{'p5':>10}{'p50':>10}{'p95':>10}"]
    for c, p in s["percentiles"].items():
        lines.append(f"{c:<24}{s['nominal'][c]:>10.4g}" + "".join(f"{p[q]:>10.4g}" for q in ("p0", "p5", "p50", "p95")))
    lines += [f"P({k}) = {v:.4f}" for k, v in s["probability"].items()]
    for w, r in (s["worst_case"] or {}).items():
        lines.append(f"worst {w}: {r['value']:.4g} at " + ", ".join(
            f"{k}={v:.4g} ({r['where'][k]})" if k in r["where"] else f"{k}={v} (choice)" for k, v in r["at"].items()))
    for r in s["nonlinear"] or []:
        if "error" in r:
            lines.append(f"nonlinear, {r['which']}: failed: {r['error']}")
            continue
        lines.append(f"nonlinear, {r['which']} (GM {r['gain_margin_db']:.3g} dB): |T| at "
                     + ", ".join(f"{w:.4g} rad/s {a:.3g} dB (linear {b:.3g})" for w, a, b in
                                 zip(r["omega_rad_s"], r["nonlinear_mag_db"], r["linear_mag_db"], strict=True)))
    print("\n".join(lines))
    return 0


def register(sub) -> None:
    rp = sub.add_parser("robust", help="margins over the bench's uncertainty: Monte Carlo and worst case")
    rp.add_argument("bench")
    rp.add_argument("--uncertainty", default=None, help="(default: a design's own set) uncertainty file, e.g. "
                    "models/bertolino2025_uncertainty.toml (docs/robustness.md RB1)")
    rp.add_argument("--samples", type=integer("--samples", 1, 1_000_000), default=1000)
    rp.add_argument("--seed", type=integer("--seed", 0, 2**31 - 1), default=0)
    rp.add_argument("--workers", type=integer("--workers", 1, 256), default=2,
                    help="the local Dask cluster's worker processes for --nonlinear (default 2)")
    rp.add_argument("--force", nargs="?", action=refused_flag("--operating-force N", "--force means 'do it anyway' "
                    "(loadsim, sweep, calibrate); the force the loops are linearised at is --operating-force"),
                    help=argparse.SUPPRESS)
    rp.add_argument("--operating-force", dest="force", type=number("--operating-force", "N", -1e6, 1e6), default=None,
                    help="the operating force the loops are linearised at (default: the file's)")
    rp.add_argument("--gm", type=number("--gm", "dB", 0.0, 60.0, lo_open=True), default=None,
                    help="gain-margin target (default 10 dB)")
    rp.add_argument("--pm", type=number("--pm", "deg", 0.0, 180.0, lo_open=True, hi_open=True), default=None,
                    help="phase-margin target (default 60 deg)")
    rp.add_argument("--bandwidth", type=number("--bandwidth", "Hz", 0.0, 1e4, lo_open=True), default=None,
                    help="bandwidth target (none by default)")
    rp.add_argument("--worst-case", action="store_true", help="also the smallest margins over the box")
    rp.add_argument("--nonlinear", type=integer("--nonlinear", 0, 10), default=0, metavar="K",
                    help="confirm K of the loops on the nonlinear plant (the worst corner, then samples at the "
                    f"gain margin's percentiles); more than {HANDFUL} run on a Dask cluster of --workers processes")
    rp.add_argument("--scheduler", default=None, metavar="ADDR",
                    help="with --nonlinear: a running Dask scheduler's address (default: a local cluster)")
    rp.add_argument("--out", type=output_dir("--out"), help="folder for the samples (Parquet), JSON and figure")
    rp.add_argument("--overwrite", action="store_true",
                    help="replace files in --out that pneuforce did not write, or that were edited since")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=_cmd_robust)
