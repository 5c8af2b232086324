"""``pneuforce export``: the bench's controller (or plant) as C99 code for a real-time target."""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from ..jsonio import dumps
from .argtypes import number, output_dir, refused_flag, warn_if_stale

__all__ = ["register"]


def _cmd_export(args) -> int:
    import dataclasses

    from ..design.record import is_design_file, load_design

    design = load_design(args.bench)
    warn_if_stale(design, "export")
    if is_design_file(args.bench) and not args.plant:
        return _export_design(args, design)
    bench = design.bench
    if args.plant:
        from ..control.plant_export import export_plant

        if args.spec is not None or args.ts is not None or args.method is not None or args.controller is not None:
            raise InputError("--plant exports the plant: --controller, --spec, --ts and --method are the controllers'")
        args.rate = 1e5 if args.rate is None else args.rate
        args.force = 0.0 if args.force is None else args.force
        args.loop, args.scheme = args.loop or "open", args.scheme or "be"
        files = export_plant(bench, args.out, args.rate, args.loop, args.scheme, force=args.force,
                             overwrite=args.overwrite)
        obj = {"bench": bench.name, "plant": args.loop, "scheme": args.scheme, "rate_Hz": args.rate,
               "force_N": args.force, "files": [str(p) for p in files.values()]}
        print(dumps(obj) if args.json else f"{bench.name}: the {args.loop}-loop plant ({args.scheme}, {args.rate:g} Hz)"
              f" in {args.out}: " + ", ".join(files) + "; build with make")
        return 0
    given = [f for f, v in (("--rate", args.rate), ("--loop", args.loop), ("--scheme", args.scheme),
                            ("--operating-force", args.force)) if v is not None]
    if given:
        raise InputError(f"{', '.join(given)}: the plant export's flags; give --plant (the controller's export takes "
                         "none of them)")
    if args.controller in ("smc", "smc_st"):
        obj, text = _export_smc(args, bench)
    elif args.controller == "mpc":
        from ..control.export import export_mpc
        from ..control.mpc_runner import load_mpc_spec

        if args.spec is None:
            raise InputError("--controller mpc needs --spec (an MPC job spec, e.g. synthesis/mpc_sine.toml)")
        if args.ts is not None or args.method is not None:
            raise InputError("--ts and --method are the PI's; the MPC's sample time is the spec's [mpc] Ts")
        sc = load_mpc_spec(args.spec)
        sc = dataclasses.replace(sc, bench=bench)  # the spec's tuning on the named bench
        from ..control.mpc_margins import mpc_loop_check
        from ..control.mpc_runner import mpc_model

        margins, warnings = mpc_loop_check(*mpc_model(sc))  # refuses an MPC that is unstable away from its limits
        for w in warnings:
            print(f"pneuforce export: warning: {w}", file=sys.stderr)
        files = export_mpc(sc, args.out, overwrite=args.overwrite)
        obj = {"bench": bench.name, "controller": "mpc", "spec": str(args.spec), "Ts_s": sc.settings.Ts,
               "N": sc.settings.N, "unconstrained_margins": {k: margins[k] for k in (
                   "gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s", "max_pole_modulus")},
               "warnings": warnings, "files": [str(p) for p in files.values()]}
        text = (f"{bench.name}: the MPC of {sc.name} (Ts = {sc.settings.Ts:g} s, N = {sc.settings.N}) in "
                f"{args.out}: " + ", ".join(files) + "; build with make")
    else:
        from ..control.export import export_pi

        if args.spec is not None:
            raise InputError("--spec is the MPC's; the PI's numbers are the bench file's")
        from ..control.tuning import sampled_pi_check

        ts = 1e-3 if args.ts is None else args.ts
        method = args.method or "zoh"
        margins, warnings = sampled_pi_check(bench, ts, method)  # refuses a PI unstable at this rate
        for w in warnings:
            print(f"pneuforce export: warning: {w}", file=sys.stderr)
        files = export_pi(bench, args.out, ts, method, overwrite=args.overwrite, stamp=design.stamp())
        obj = {"bench": bench.name, "controller": "pi", "Ts_s": ts, "method": method, **design.stamp(),
               "sampled_margins": {k: margins[k] for k in ("gain_margin_db", "phase_margin_deg",
                                                           "gain_crossover_rad_s", "max_pole_modulus")},
               "warnings": warnings, "files": [str(p) for p in files.values()]}
        text = (f"{bench.name}: the PI ({method}, Ts = {ts:g} s) in {args.out}: " + ", ".join(files)
                + "; build with make")
    print(dumps(obj) if args.json else text)
    return 0


def _export_design(args, d) -> int:
    """``export DESIGN.toml``: the design's controller with its own parameters and sample time -- nothing designed
    again, nothing taken from flags (docs/design.md)."""
    from ..design.record import PI_KINDS, SMC_KINDS

    plant = [f for f, v in (("--rate", args.rate), ("--loop", args.loop), ("--scheme", args.scheme),
                            ("--operating-force", args.force)) if v is not None]
    if plant:
        raise InputError(f"{', '.join(plant)}: the plant export's flags; give --plant (a design's controller export "
                         "takes none of them)")
    given = [f for f, v in (("--controller", args.controller), ("--ts", args.ts), ("--method", args.method),
                            ("--spec", args.spec)) if v is not None]
    if given:
        raise InputError(f"{args.bench} is a design: its controller ({d.kind}), sample time and discretisation are "
                         f"the design's; leave out {', '.join(given)} (or export the bench instead)")
    if d.kind in PI_KINDS:
        from ..control.export import export_pi
        from ..control.tuning import sampled_pi_check

        b = d.controlled_bench()
        method = d.controller["method"]
        margins, warnings = sampled_pi_check(b, d.Ts, method)  # refuses a PI unstable at this rate
        for w in warnings:
            print(f"pneuforce export: warning: {w}", file=sys.stderr)
        files = export_pi(b, args.out, d.Ts, method, overwrite=args.overwrite, stamp=d.stamp())
        obj = {"bench": b.name, "controller": d.kind, "Ts_s": d.Ts, "method": method, **d.stamp(),
               "K_p": b.K_p, "K_i": b.K_i, "T_aw": b.T_aw,
               "sampled_margins": {k: margins[k] for k in ("gain_margin_db", "phase_margin_deg",
                                                           "gain_crossover_rad_s", "max_pole_modulus")},
               "warnings": warnings, "files": [str(p) for p in files.values()]}
        text = f"{d.source}: the PI ({method}, Ts = {d.Ts:g} s) of design {d.hash[:12]} in {args.out}: "
    elif d.kind in SMC_KINDS:
        from ..control.export_smc import export_smc

        files = export_smc(d.smc_design(), d.bench, args.out, overwrite=args.overwrite, stamp=d.stamp())
        obj = {"bench": d.bench.name, "controller": d.kind, "Ts_s": d.Ts, **d.stamp(),
               "design": d.smc_design().to_dict(), "files": [str(p) for p in files.values()]}
        text = f"{d.source}: the {d.kind} law (Ts = {d.Ts:g} s) of design {d.hash[:12]} in {args.out}: "
    else:  # an MPC design: its settings, linearised at its point_force (0 N unset), as export --spec would
        from ..control.export import export_mpc
        from ..control.mpc_margins import mpc_loop_check
        from ..control.mpc_runner import MPCScenario, mpc_model
        from ..model.signals import Constant, RodStill

        s = d.mpc_settings()
        F0 = 0.0 if s.point_force is None else float(s.point_force)
        sc = MPCScenario(d.name or "design", d.bench, s, Constant(F0), RodStill(), 10 * s.Ts)
        margins, warnings = mpc_loop_check(*mpc_model(sc))  # refuses an MPC that is unstable away from its limits
        for w in warnings:
            print(f"pneuforce export: warning: {w}", file=sys.stderr)
        files = export_mpc(sc, args.out, overwrite=args.overwrite, stamp=d.stamp())
        obj = {"bench": d.bench.name, "controller": "mpc", "Ts_s": s.Ts, "N": s.N, **d.stamp(),
               "unconstrained_margins": {k: margins[k] for k in ("gain_margin_db", "phase_margin_deg",
                                                                 "gain_crossover_rad_s", "max_pole_modulus")},
               "warnings": warnings, "files": [str(p) for p in files.values()]}
        text = f"{d.source}: the MPC (Ts = {s.Ts:g} s, N = {s.N}) of design {d.hash[:12]} in {args.out}: "
    print(dumps(obj) if args.json else text + ", ".join(files) + "; build with make")
    return 0


def _export_smc(args, bench) -> tuple[dict, str]:
    """``export --controller smc|smc_st``: the law designed from the bench's bounds (as ``tune --controller`` designs
    it, at ``--ts``) as C99 (docs/controllers.md K6-K8)."""
    from ..control.export_smc import export_smc
    from ..control.smc_design import design_smc

    if args.spec is not None or args.method is not None:
        raise InputError(f"--spec and --method are the MPC's and the PI's; --controller {args.controller} is designed "
                         "from the bench at --ts")
    ts = 1e-3 if args.ts is None else args.ts
    d = design_smc(bench, ts, variant=args.controller)
    mg = d.derivation["margins"]
    files = export_smc(d, bench, args.out, overwrite=args.overwrite)
    obj = {"bench": bench.name, "controller": args.controller, "Ts_s": ts, "design": d.to_dict(),
           "files": [str(p) for p in files.values()]}
    text = (f"{bench.name}: the {args.controller} law (Ts = {ts:g} s; lam {d.lam:.4g} 1/s, k {d.k:.4g} N/s, phi "
            f"{d.phi:.4g} N; inside the layer GM {mg['gain_margin_db']:.3g} dB, PM {mg['phase_margin_deg']:.3g} deg) "
            f"in {args.out}: " + ", ".join(files) + "; build with make")
    return obj, text


def register(sub) -> None:
    ep = sub.add_parser("export", help="the bench's controller as a self-contained C99 library")
    ep.add_argument("bench", help="a bench (its own gains), or a design file (DESIGN.toml: its controller, "
                    "parameters and sample time, docs/design.md)")
    ep.add_argument("--controller", choices=["pi", "mpc", "smc", "smc_st"], default=None,
                    help="the controller to export (pi, the default; mpc; or a sliding-mode law, designed as tune "
                    "--controller designs it)")
    ep.add_argument("--spec", type=str, default=None, help="with --controller mpc: the MPC job spec (TOML)")
    ep.add_argument("--out", required=True, type=output_dir("--out"), help="output folder")
    ep.add_argument("--ts", type=number("--ts", "s", 0.0, 0.1, lo_open=True), default=None,
                    help="the PI's or the sliding-mode law's sample time [s] (default 1e-3)")
    ep.add_argument("--method", choices=["zoh", "tustin"], default=None, help="the PI's discretisation (docs K2)")
    ep.add_argument("--plant", action="store_true", help="export the nonlinear plant as a fixed-step C step (HIL)")
    ep.add_argument("--rate", type=number("--rate", "Hz", 1e3, 1e7), default=None,
                    help="with --plant: the step rate [Hz] (default 100000, the paper's)")
    ep.add_argument("--loop", choices=["open", "closed"], default=None,
                    help="with --plant: open (input V_ref, for HIL; the default) or closed (the bench with its PI)")
    ep.add_argument("--scheme", choices=["be", "radau2"], default=None,
                    help="with --plant: backward Euler (the paper's ode1be; the default) or 2-stage Radau IIA")
    ep.add_argument("--force", nargs="?", action=refused_flag("--operating-force N", "--force means 'do it anyway' "
                    "(loadsim, sweep, calibrate); the plant's initial equilibrium force is --operating-force"),
                    help=argparse.SUPPRESS)
    ep.add_argument("--operating-force", dest="force", type=number("--operating-force", "N", -1e7, 1e7), default=None,
                    help="with --plant: the initial equilibrium's force [N] (default 0)")
    ep.add_argument("--overwrite", action="store_true",
                    help="replace files in --out that pneuforce did not write, or that were edited since")
    ep.add_argument("--json", action="store_true")
    ep.set_defaults(func=_cmd_export)
