"""Analysis subcommands of the CLI: linearize, margins, sensitivity, fit-margins."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..budget import TIME_BUDGET
from ..errors import InputError
from ..jsonio import dumps
from ..outputs import staged_folder, write_csv
from .argtypes import (
    add_in_place,
    choices,
    command_seconds,
    fractions,
    integer,
    number,
    output_dir,
    output_file,
    refused_flag,
    warn_if_stale,
)
from .figures import save_figure

__all__ = ["register"]


def _out(args, obj, text):
    if args.json:
        print(dumps(obj))
    else:
        print(text)


def _cmd_linearize(args) -> int:
    from ..analysis.check import secant_check
    from ..design.record import bench_of

    bench = bench_of(args.bench)
    chk = secant_check(bench)
    if args.plot:
        from ..analysis.freqresp import bode_overlay
        from .figures import fig2_charging, fig3_discharging

        iso = chk.coefficients["iso_jacobian"]
        names = {"secant_formula": "(a) secant formulas", "secant_jacobian": "(b) secant Jacobian",
                 "iso_jacobian": "(c) ISO 6358 Jacobian"}
        with staged_folder(args.plot, args.overwrite, collect=True) as d:  # the four figures, all or none (U7)
            save_figure(fig2_charging(bench, iso["G_PQ1"]), d / "fig2_charging.png")
            save_figure(fig3_discharging(bench, iso["G_PQ2"]), d / "fig3_discharging.png")
            save_figure(bode_overlay({names[k]: lm.plant[0, 0] for k, lm in chk.loops.items()},
                                     title="V_ref -> F_e at the paper's point"), d / "bode_plant.png")
            save_figure(bode_overlay({names[k]: lm.T for k, lm in chk.loops.items()},
                                     title="closed loop F_set -> F_e"), d / "bode_closed_loop.png")
    _out(args, chk.to_dict(), chk.table())
    return 0


def _cmd_margins(args) -> int:
    from ..analysis.margins import compare_to_paper, loop_figures
    from ..design.record import bench_of

    bench = bench_of(args.bench)
    model = {"secant": "secant", "jacobian": "jacobian"}[args.model]
    figs = loop_figures(bench, model, ms=True)
    cmp = compare_to_paper(figs)
    obj = dict(figs)
    obj.update({"model": args.model, "bench": bench.name, "paper": cmp})
    lines = [f"{bench.name}, {args.model} model, bench PI K_p = {bench.K_p:g}, K_i = {bench.K_i:g} 1/s"]
    for k, row in cmp.items():
        flag = "matches" if row["within"] else "DIFFERS"
        d = f"{row['difference']:+.3g}" + ("" if row["kind"] == "abs" else " (rel)")
        lines.append(f"  {k:<22} {row['toolkit']:>10.4g}   paper {row['paper']:>7.4g}   {d:>14}  {flag}")
    lines.append(f"  {'ms':<22} {figs['ms']:>10.4g}")
    if bench.name != "bertolino2025":
        lines.append("  (the paper's figures belong to the bertolino2025 bench; shown here for reference)")
    _out(args, obj, "\n".join(lines))
    return 0


def _cmd_sensitivity(args) -> int:
    from ..analysis.sensitivity import sensitivities
    from ..design.record import bench_of

    bench = bench_of(args.bench)
    tab = sensitivities(bench)
    if args.json:
        _out(args, tab.to_dict(), "")
        return 0
    lines = [f"normalised sensitivities (p/y) dy/dp of the secant model, {bench.name}, rod at mid-stroke"]
    for y, v in tab.values.items():
        lines.append(f"\n{y} = {v:.6g}")
        for p, r, a in tab.ranked(y, args.top):
            lines.append(f"  {p:<10} {r:>+10.4f}   (dy/dp = {a:.4g})")
    print("\n".join(lines))
    return 0


def _cmd_fit(args) -> int:
    from ..analysis.fit import fit_paper_margins
    from ..model.benchfile import load_bench
    from ..model.pi import tracking_time

    bench = load_bench(args.bench)
    res = fit_paper_margins(bench, include_bandwidth=args.include_bandwidth)
    if args.write:
        from ..analysis.fit import write_fitted

        # the anti-windup tracking time follows the fitted gains (docs/controllers.md K1)
        aw = ({"T_aw": tracking_time(res.values["K_p"], res.values["K_i"])}
              if {"K_p", "K_i"} <= set(res.values) and res.values["K_i"] > 0 else {})
        write_fitted(bench.source, {**res.values, **aw},
                     f"pneuforce fit-margins {args.bench}"
                     + (" --include-bandwidth" if args.include_bandwidth else ""))
    obj = {"values": res.values, "figures": res.figures, "paper": res.comparison, "cost": res.cost,
           "written_to": bench.source if args.write else None}
    lines = ["fitted (write these into the bench file with provenance 'fitted'):"]
    lines += [f"  {k} = {v:.6g}" for k, v in res.values.items()]
    lines.append("against the paper:")
    for k, row in res.comparison.items():
        lines.append(f"  {k:<22} {row['toolkit']:>10.4g}  paper {row['paper']:>7.4g}  "
                     f"{'matches' if row['within'] else 'DIFFERS'}")
    _out(args, obj, "\n".join(lines))
    return 0


def register(sub) -> None:
    lp = sub.add_parser("linearize", help="three-way check of the paper's secant model")
    lp.add_argument("bench")
    lp.add_argument("--json", action="store_true")
    lp.add_argument("--plot", metavar="DIR", type=output_dir("--plot"),
                    help="write Fig. 2, Fig. 3 and Bode overlays as PNG into DIR")
    lp.add_argument("--overwrite", action="store_true",
                    help="replace files in --plot that pneuforce did not write, or that were edited since")
    lp.set_defaults(func=_cmd_linearize)

    mp = sub.add_parser("margins", help="gain/phase margins and bandwidth of the bench's loop")
    mp.add_argument("bench")
    mp.add_argument("--model", choices=["secant", "jacobian"], default="secant")
    mp.add_argument("--json", action="store_true")
    mp.set_defaults(func=_cmd_margins)

    sp = sub.add_parser("sensitivity", help="AD sensitivities of the secant model and margins")
    sp.add_argument("bench")
    sp.add_argument("--top", type=integer("--top", 1, 1000), default=8, help="rows per output (default 8)")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_sensitivity)

    fp = sub.add_parser("fit-margins", help="fit xi_n, sigma_R, K_p, K_i, tau_d to the paper's margins")
    fp.add_argument("bench")
    fp.add_argument("--include-bandwidth", action="store_true", help="also fit the 6.8 Hz bandwidth")
    add_in_place(fp, "the bench file", "write the fitted values into the bench file itself (provenance 'fitted')")
    fp.add_argument("--json", action="store_true")
    fp.set_defaults(func=_cmd_fit)
    register_freqresp(sub)
    register_tune(sub)
    register_sweep(sub)
    register_mpc(sub)
    register_report(sub)


def _cmd_freqresp(args) -> int:
    import numpy as np

    from ..analysis.margins import loop_figures
    from ..analysis.operating import stall_force
    from ..analysis.sinestream import frequency_response, multisine_response, plot_validity_map, validity_map
    from ..design.record import bench_of

    bench = bench_of(args.bench)
    if not args.omega_max > args.omega_min:
        raise InputError(f"--omega-max = {args.omega_max:g} rad/s: must exceed --omega-min = {args.omega_min:g} rad/s")
    if args.map and args.multisine:
        raise InputError("--map and --multisine are two kinds of measurement; give one")
    if args.path == "closed" and not args.map:
        hold = stall_force(bench)
        if args.amplitude >= hold:
            raise InputError(f"--amplitude = {args.amplitude:g} N on the closed path: at or beyond the stall force "
                             f"{hold:.6g} N, the force cannot follow; allowed (0, {hold:.6g}) N")
    if args.path == "open" and args.amplitude > bench.V_max:
        raise InputError(f"--amplitude = {args.amplitude:g} V on the open path: beyond the valve's input range "
                         f"V_max = {bench.V_max:g} V; allowed (0, {bench.V_max:g}] V")
    omegas = np.logspace(np.log10(args.omega_min), np.log10(args.omega_max), args.points)
    if args.map:
        df = validity_map(bench, args.fractions, omegas, path=args.path, workers=args.workers, progress=not args.json)
        if args.plot:
            save_figure(plot_validity_map(df), args.plot)
        if args.out:
            write_csv(df, args.out)
        table = (df.groupby("fraction_of_stall")[["secant_valid", "jacobian_valid"]].mean() * 100).round(1)
        obj = {"bench": bench.name, "path": args.path, "mag_tol_db": 1.0, "phase_tol_deg": 5.0,
               "valid_percent": {str(k): v for k, v in table.to_dict(orient="index").items()},
               "points": df.drop(columns=["error"]).to_dict(orient="records")}
        text = "share of frequencies where each linear model is within 1 dB and 5 deg [%]\n" + table.to_string()
        _out(args, obj, text)
        return 0
    if args.multisine:
        df = multisine_response(bench, amplitude=args.amplitude, path=args.path)
        _out(args, {"points": df.to_dict(orient="records")}, df.to_string())
        return 0
    fr = frequency_response(bench, omegas, args.amplitude, path=args.path, workers=args.workers,
                            progress=not args.json)
    bw = loop_figures(bench, "secant")["bandwidth_hz"] if args.path == "closed" else None
    if args.plot:
        save_figure(fr.plot(), args.plot)
    if args.out:
        write_csv(fr.frame, args.out)
    cols = ["omega_rad_s", "nonlinear_mag_db", "nonlinear_phase_deg", "secant_mag_db", "secant_phase_deg",
            "jacobian_mag_db", "jacobian_phase_deg", "thd"]
    obj = {"bench": bench.name, "path": args.path, "amplitude": args.amplitude, "wall_time_s": fr.wall_time,
           "points": fr.frame[cols + ["settled", "settle_periods", "convergence", "error"]].to_dict(orient="records"),
           "summary": fr.summary(bw)}
    _out(args, obj, fr.frame[cols + ["settled"]].to_string(index=False) + "\n" + str(fr.summary(bw)))
    return 0


def register_freqresp(sub) -> None:
    fp = sub.add_parser("freqresp", help="nonlinear frequency response by sine-stream (Fig. 6), validity map")
    fp.add_argument("bench")
    fp.add_argument("--amplitude", type=number("--amplitude", "N, V or m/s", 0.0, 1e8, lo_open=True),
                    default=1000.0, help="excitation amplitude [N, V or m/s]")
    fp.add_argument("--path", choices=["closed", "open", "disturbance"], default="closed")
    fp.add_argument("--points", type=integer("--points", 2, 2000), default=40,
                    help="log-spaced frequencies (default 40)")
    fp.add_argument("--omega-min", type=number("--omega-min", "rad/s", 0.0, 1e6, lo_open=True), default=0.1,
                    help="[rad/s]")
    fp.add_argument("--omega-max", type=number("--omega-max", "rad/s", 0.0, 1e6, lo_open=True), default=1000.0,
                    help="[rad/s]")
    fp.add_argument("--workers", type=integer("--workers", 1, 256), default=None,
                    help="processes (default: the cores)")
    fp.add_argument("--map", action="store_true", help="validity map over amplitudes")
    fp.add_argument("--fractions", type=fractions("--fractions"), default=[0.01, 0.05, 0.1, 0.2, 0.4, 0.6],
                    help="map amplitudes, fractions of the stall force in (0, 1]")
    fp.add_argument("--multisine", action="store_true", help="Schroeder multisine per decade instead")
    fp.add_argument("--plot", type=output_file("--plot", (".png", ".pdf", ".svg")), help="Fig. 6 (or the map)")
    fp.add_argument("--out", type=output_file("--out", (".csv",)), help="CSV of the table")
    fp.add_argument("--json", action="store_true")
    fp.set_defaults(func=_cmd_freqresp)


def _cmd_tune(args) -> int:
    from ..analysis.loop import loop_model
    from ..control.tuning import tune_pi
    from ..design.record import load_design

    bench = load_design(args.bench).bench  # tuned anew on the design's bench
    if args.controller != "pi":
        from .cli_smc import tune_smc

        return tune_smc(args, bench, _out)
    if args.adaptive:
        raise InputError("--adaptive is the sliding-mode design's (--controller smc_st)")
    if args.uncertainty is not None:  # the PI for every plant of the set (docs/robustness.md RB4)
        return _tune_robust(args, bench)
    if args.probability is not None or args.samples:
        raise InputError("--probability and --samples are the robust design's: give --uncertainty UNC.toml")
    # the targets held on both linear models (the bandwidth maximised on --model's): a design met on one model only
    # is not a design the other fronts would call met (docs/design.md)
    other = "jacobian" if args.model == "secant" else "secant"
    res = tune_pi(loop_model(bench, args.model), gm=args.gm, pm=args.pm, ms=args.ms, crossover=args.crossover,
                  also=(loop_model(bench, other),))
    from ..design.record import pi_design
    from ..design.verify import verify

    d = pi_design(bench, res.K_p, res.K_i, provenance="tuned", requirements={
        "gm": args.gm, "pm": args.pm, "ms": args.ms, "crossover": args.crossover})
    ver = verify(d, nonlinear=not args.no_verify, step=args.step, sine_omega=args.sine_omega)
    obj = res.to_dict()
    obj["models"] = {m: ver.figures[m] for m in ("secant", "jacobian", "sampled")}
    if not args.no_verify:
        nl = dict(ver.figures["nonlinear"])
        step = nl.pop("step_N")
        obj.update(nl)
    obj["verification"] = {"passed": ver.passed, "failures": ver.failures}
    obj.update(d.stamp())
    lines = [f"{bench.name}, {args.model} model: K_p = {res.K_p:.5g} [V/V], K_i = {res.K_i:.5g} [1/s], "
             f"T_aw = {d.controller['T_aw']:.4g} s (derived)",
             f"  GM {res.gain_margin_db:.4g} dB at {res.phase_crossover_rad_s:.4g} rad/s, "
             f"PM {res.phase_margin_deg:.4g} deg at {res.gain_crossover_rad_s:.4g} rad/s, "
             f"bandwidth {res.bandwidth_hz:.3g} Hz, Ms {res.ms:.3g}"]
    f = ver.figures[other]
    lines.append(f"  on the {other} model: GM {f['gain_margin_db']:.4g} dB, PM {f['phase_margin_deg']:.4g} deg, "
                 f"bandwidth {f['bandwidth_hz']:.3g} Hz")
    if not args.no_verify:
        lines.append(f"  nonlinear {step:.4g} N step: overshoot {obj['overshoot_pct']:.3g} %, settling "
                     f"{obj['settling_time_s']:.3g} s, IAE {obj['iae']:.4g} N s; sine {args.sine_omega:g} rad/s: "
                     f"RMS error {obj['sine_rms_error_N']:.4g} N")
    lines += [r for r in ver.lines() if "FAIL" in r]
    _write_design(args, d, ver, obj, lines)
    _out(args, obj, "\n".join(lines))
    return 0


def _write_design(args, d, ver, obj: dict, lines: list) -> None:
    """``tune --out DESIGN.toml``: the design with its verification (docs/design.md)."""
    if getattr(args, "out", None) is None:
        return
    from ..design.record import write_design

    write_design(d.with_verification(ver.to_dict()), args.out)
    obj["design_file"] = str(args.out)
    lines.append(f"  design written to {args.out} (check it with: pneuforce check {args.out})")


def _tune_robust(args, bench) -> int:
    """``tune --uncertainty UNC.toml``: the targets held at every plant of the set's box (docs/robustness.md RB4)."""
    from ..control.robust_tuning import robust_pi
    from ..model.uncertainty import load_uncertainty

    if args.ms is not None or args.crossover is not None:
        raise InputError("--uncertainty designs the PI to --gm and --pm; --ms and --crossover are the nominal design's")
    if args.probability is not None and args.samples == 0:
        args.samples = 400
    unc = load_uncertainty(args.uncertainty, bench)
    d = robust_pi(unc, args.gm, args.pm, samples=args.samples, probability=args.probability)
    s = d.summary()
    from ..design.record import pi_design
    from ..design.verify import verify

    rec = pi_design(bench, d.robust["K_p"], d.robust["K_i"], provenance="robust", requirements={
        "gm": args.gm, "pm": args.pm, "uncertainty": unc.source, "probability": args.probability,
        "samples": args.samples if args.probability is not None else None})
    if getattr(args, "out", None) is not None:  # the design's worst plant by robust --worst-case's own search
        ver = verify(rec, nonlinear=not args.no_verify)
        s["verification"] = {"passed": ver.passed, "failures": ver.failures}
    if args.probability is None:
        lines = [f"{bench.name}: a PI for every plant of {args.uncertainty} ({s['plants']} plants: the box's corners, "
                 f"the nominal{', samples' if args.samples else ''})"]
    else:
        lines = [f"{bench.name}: a PI meeting the targets with probability >= {args.probability:g} over "
                 f"{args.uncertainty} ({args.samples} draws of its distribution)"]
    for name in ("robust", "nominal"):
        r = s[name]
        lines.append(f"  {name:<8} K_p = {r['K_p']:.4g}, K_i = {r['K_i']:.4g}: bandwidth {r['bandwidth_hz']:.3g} Hz; "
                     f"GM {r['gm_nominal_db']:.3g} dB nominal, {r['gm_worst_db']:.3g} dB worst; PM "
                     f"{r['pm_nominal_deg']:.3g} deg nominal, {r['pm_worst_deg']:.3g} deg worst; targets met at "
                     f"{r['share_meeting_targets']:.1%} of the draws (95 % lower bound {r['share_lower_95']:.1%})")
    s.update(rec.stamp())
    if getattr(args, "out", None) is not None:
        lines += [r for r in ver.lines() if "FAIL" in r]
        _write_design(args, rec, ver, s, lines)
    _out(args, s, "\n".join(lines))
    return 0


def register_tune(sub) -> None:
    tp = sub.add_parser("tune", help="PI design to margin and bandwidth targets, checked on the nonlinear plant; "
                        "or a sliding-mode law from the bench's bounds")
    tp.add_argument("bench")
    tp.add_argument("--controller", choices=["pi", "smc", "smc_st"], default="pi",
                    help="the PI (default) or a sliding-mode law (docs/controllers.md K7-K8)")
    tp.add_argument("--uncertainty", metavar="UNC.toml", default=None,
                    help="an uncertainty set: the PI is designed to hold --gm and --pm at every plant of its box "
                    "(docs/robustness.md RB4); with --controller smc/smc_st, the box the switching gain must cover "
                    "(default: the mismatch set of docs/controllers.md K8)")
    tp.add_argument("--ts", type=number("--ts", "s", 1e-5, 0.1), default=1e-3,
                    help="with --controller smc/smc_st: the sample period (default 1 ms)")
    tp.add_argument("--adaptive", action="store_true", help="with --controller smc_st: the adaptive-gain form")
    from ..control.schema import TARGET_FIELDS

    def target(name):  # the flag reads like the sweep spec's [targets] key: one Field
        f = TARGET_FIELDS[name]
        return number(f"--{name}", f.unit, f.lo, f.hi, lo_open=f.lo_open, hi_open=f.hi_open)

    tp.add_argument("--gm", type=target("gm"), default=10.0, help="gain margin >= [dB] (default 10)")
    tp.add_argument("--pm", type=target("pm"), default=60.0, help="phase margin >= [deg] (default 60)")
    tp.add_argument("--ms", type=target("ms"), default=None,
                    help="peak sensitivity <= (optional; Ms >= 1 for every loop)")
    tp.add_argument("--robust", nargs="?", action=refused_flag("--uncertainty UNC.toml", "the uncertainty set is "
                    "--uncertainty, as on robust"), help=argparse.SUPPRESS)
    tp.add_argument("--samples", type=integer("--samples", 0, 10000), default=0,
                    help="with --uncertainty: Monte Carlo samples added to the box's corners (with --probability: the "
                    "draws the share is counted on; default 400)")
    tp.add_argument("--robust-samples", nargs="?", action=refused_flag("--samples N", "the draws are --samples, as on "
                    "robust"), help=argparse.SUPPRESS)
    tp.add_argument("--probability", type=number("--probability", "", 0.5, 1.0, hi_open=True), default=None,
                    help="with --uncertainty: hold the targets with this probability over the set's distribution "
                    "instead of at every corner (a share of --samples draws; docs/robustness.md RB4)")
    tp.add_argument("--crossover", type=target("crossover"), default=None,
                    help="gain crossover [rad/s, an angular frequency; or '5 Hz'] instead of max bandwidth")
    tp.add_argument("--model", choices=["secant", "jacobian"], default="secant")
    tp.add_argument("--step", type=number("--step", "N", -1e8, 1e8), default=None,
                    help="nonlinear check step and sine amplitude [N] (default: 1000 N on the paper's bench, the "
                         "same fraction of the stall force on others)")
    tp.add_argument("--sine-omega", type=number("--sine-omega", "rad/s", 0.0, 1e5, lo_open=True), default=10.0,
                    help="nonlinear check sine [rad/s]")
    tp.add_argument("--no-verify", action="store_true", help="skip the nonlinear check")
    tp.add_argument("--out", type=output_file("--out", (".toml",)), default=None,
                    help="write the design (DESIGN.toml: bench, controller, requirements, verification; "
                    "docs/design.md)")
    tp.add_argument("--json", action="store_true")
    tp.set_defaults(func=_cmd_tune)


def _cmd_sweep(args) -> int:
    from ..batch.sweep import load_job, plot_sweep, run_sweep

    job = load_job(args.job)
    df = run_sweep(args.job, args.out, scheduler=args.scheduler, workers=args.workers, progress=not args.json,
                   chunk_size=args.chunk_size, budget=None if args.force else args.budget)
    ok = int((df["status"] == "ok").sum())
    if args.plot:
        save_figure(plot_sweep(df, title=job.name), args.plot)
    # the failures' reasons, most frequent first: a user should not have to open the Parquet to learn them
    reasons = df.loc[df["status"] != "ok", "error"].value_counts().head(3)
    obj = {"job": job.name, "out": str(args.out), "cases": len(df), "ok": ok, "failed": len(df) - ok,
           "failure_reasons": {str(k): int(v) for k, v in reasons.items()},
           "results": str(Path(args.out) / "results.parquet")}
    for reason, count in reasons.items():
        print(f"pneuforce sweep: {count} case{'s' if count > 1 else ''} failed: {reason}", file=sys.stderr)
    _out(args, obj, f"{job.name}: {len(df)} cases, {ok} ok, {len(df) - ok} failed -> {obj['results']}")
    return 1 if len(df) and not ok else 0  # every case failed: the run failed


def register_sweep(sub) -> None:
    sp = sub.add_parser("sweep", help="batch tuning sweep from a job spec, on dask.distributed, resumable")
    sp.add_argument("job", help="job spec (TOML), e.g. synthesis/pi_supply_pressure.toml")
    sp.add_argument("--out", required=True, type=output_dir("--out"),
                    help="output folder (a Parquet dataset; resumed if it exists)")
    sp.add_argument("--scheduler", default=None, help="address of a running dask scheduler (tcp://HOST:PORT)")
    sp.add_argument("--workers", type=integer("--workers", 1, 256), default=2,
                    help="LocalCluster worker processes (default 2)")
    sp.add_argument("--chunk-size", type=integer("--chunk-size", 1, 100000), default=None,
                    help="cases per task and per Parquet part")
    sp.add_argument("--plot", type=output_file("--plot", (".png", ".pdf", ".svg")),
                    help="the gains and figures against the first swept input")
    sp.add_argument("--budget", type=number("--budget", "s", 0.0, 1e7, lo_open=True), default=TIME_BUDGET,
                    help=f"the time the sweep may be estimated to take, e.g. '3 h' (default {TIME_BUDGET / 3600:g} h; "
                    "estimated from two cases timed first)")
    sp.add_argument("--force", action="store_true", help="run whatever the time estimate")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_sweep)


def _cmd_mpc(args) -> int:
    from ..control.mpc_runner import load_mpc_spec, run_mpc

    sc = load_mpc_spec(args.spec)
    design, laws = None, {}
    if args.design is not None:  # the design's bench and controller, nothing designed again (docs/design.md)
        from ..design.apply import mpc_with_design
        from ..design.record import load_design

        design = load_design(args.design)
        warn_if_stale(design, "mpc")
        sc, laws = mpc_with_design(sc, design)
    run = run_mpc(sc, progress=not args.json, controllers=args.controllers, smc_designs=laws or None)
    for w in run.summary()["warnings"]:
        print(f"pneuforce mpc: warning: {w}", file=sys.stderr)
    if args.out:
        from ..analysis.recordings import write_recording

        with staged_folder(args.out, args.overwrite, collect=True) as out:  # this run's files, all or none (U7)
            for name, lg in run.to_recordings().items():  # the recording format (docs/conventions.md U5)
                write_recording(lg, out / f"{name}_log.parquet")
            save_figure(run.plot(), out / f"{sc.name}.png")
    s = run.summary()
    cmp = s["comparisons"]
    text = "\n".join([
        f"{sc.name}: {s['steps']} steps of {s['Ts_s'] * 1e3:g} ms, horizon {s['N']}, {s['model']} model",
        *[f"  {label.replace('_', ' ')} ({c['preview_samples']} samples): RMS error MPC "
          f"{c['mpc']['rms_error_N']:.4g} N, "
          f"{'PI + feedforward' if label == 'preview' else 'PI'} {c['pi']['rms_error_N']:.4g} N; max: MPC "
          f"{c['mpc']['max_error_N']:.4g} N, PI {c['pi']['max_error_N']:.4g} N" for label, c in cmp.items()],
        *([f"  controller time per step: median {s['step_time_median_s'] * 1e6:.0f} us, p99 "
           f"{s['step_time_p99_s'] * 1e6:.0f} us, max {s['step_time_max_s'] * 1e6:.0f} us; deadline misses "
           f"{s['deadline_misses']}; solver failures {s['solver_failures']}; fallbacks {s['fallbacks']}"]
          if "step_time_median_s" in s else []),
        *[f"  {name} ({d['variant']}, no preview): RMS error {s['controllers'][name]['rms_error_N']:.4g} N, max "
          f"{s['controllers'][name]['max_error_N']:.4g} N; layer {d['phi_N']:.4g} N, loop gain "
          f"{d['omega_s_rad_s']:.4g} 1/s, inside the layer {100 * d['inside_layer_fraction']:.0f} % of the time; "
          f"command power above {d['hf_hz']:g} Hz {100 * d['hf_power_fraction']:.3g} %"
          for name, d in s.get("sliding_mode", {}).items()],
        *[f"  {name}: RMS error {m['rms_error_N']:.4g} N, max {m['max_error_N']:.4g} N"
          for name, m in s["controllers"].items() if name not in _compared(s)],
    ])
    if design is not None:
        s.update(design.stamp())
    if args.save_design is not None:  # the run's MPC as a design record (docs/design.md), verified
        from ..control.mpc_runner import mpc_model
        from ..design.record import mpc_design_record, write_design
        from ..design.verify import verify

        rec = design if design is not None and design.kind == "mpc" else mpc_design_record(
            sc.bench, mpc_model(sc)[1], name=sc.name)
        write_design(rec.with_verification(verify(rec).to_dict()), args.save_design)
        s["design_file"] = str(args.save_design)
        text += (f"\nthe MPC's design written to {args.save_design} (export it with: pneuforce export "
                 f"{args.save_design})")
    s["command_wall_s"] = command_seconds()  # the whole command (docs/conventions.md U11)
    _out(args, s, text)
    return 0


def _compared(s: dict) -> set:
    """The controllers a summary's lines already name (its comparisons and sliding-mode laws)."""
    named = {c[side]["controller"] for c in s["comparisons"].values() for side in ("mpc", "pi")}
    return named | set(s.get("sliding_mode", {}))


def register_mpc(sub) -> None:
    from ..control.schema import KNOWN_CONTROLLERS

    mp = sub.add_parser("mpc", help="run the linear MPC in closed loop against the nonlinear plant")
    mp.add_argument("spec", help="scenario spec, e.g. synthesis/mpc_sine.toml")
    mp.add_argument("--out", type=output_dir("--out"), help="folder for the Parquet logs and the plot")
    mp.add_argument("--overwrite", action="store_true",
                    help="replace files in --out that pneuforce did not write, or that were edited since")
    mp.add_argument("--controllers", type=choices("--controllers", KNOWN_CONTROLLERS), default=None,
                    help="comma-separated controllers to run, instead of the spec's: "
                    f"{', '.join(KNOWN_CONTROLLERS)}")
    mp.add_argument("--save-design", type=output_file("--save-design", (".toml",)), default=None,
                    help="write the run's MPC (its settings, linearised where the run was) as a design file with its "
                    "verification (docs/design.md)")
    mp.add_argument("--design", metavar="DESIGN.toml", default=None,
                    help="run the scenario with a design's bench and controller (an MPC design's settings, a "
                    "sliding-mode law as recorded, a PI's gains; docs/design.md)")
    mp.add_argument("--json", action="store_true")
    mp.set_defaults(func=_cmd_mpc)


def _cmd_report(args) -> int:
    from ..design.record import is_design_file, load_design, pi_design_only
    from .report import build_report

    design = pi_design_only(load_design(args.bench), "report")  # a bench, or a PI design (docs/design.md)
    bench = design.controlled_bench()
    R = build_report(bench, args.out, quick=args.quick, progress=not args.json, workers=args.workers,
                     overwrite=args.overwrite, jobs=args.jobs,
                     design=design.stamp() if is_design_file(args.bench) else None)
    obj = {"out": str(args.out), "report": str(Path(args.out) / "report.md"), "wall_time_s": R["wall_time_s"],
           "figures": R["figures"]}
    _out(args, obj, f"report written to {Path(args.out) / 'report.md'} and report.html in {R['wall_time_s']:.0f} s")
    return 0


def register_report(sub) -> None:
    rp = sub.add_parser("report", help="the paper reproduced end to end: figures, tables, report.md/.html")
    rp.add_argument("bench", nargs="?", default="bertolino2025", help="a bench, or a design file (its bench with its "
                    "controller, named in the report)")
    rp.add_argument("--out", default="out/report", type=output_dir("--out"),
                    help="output folder (default out/report)")
    rp.add_argument("--quick", action="store_true", help="smoke version (fewer points, short MPC runs)")
    rp.add_argument("--workers", type=integer("--workers", 1, 256), default=None,
                    help="processes for each sine-stream (default: 1 when the parts run side by side, else cores)")
    rp.add_argument("--jobs", type=integer("--jobs", 1, 256), default=None,
                    help="report parts run side by side (default: cores; 1: in order; docs/conventions.md U9)")
    rp.add_argument("--overwrite", action="store_true",
                    help="replace files in --out that pneuforce did not write, or that were edited since")
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=_cmd_report)
