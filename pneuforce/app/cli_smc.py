"""``pneuforce tune BENCH --controller smc|smc_st``: the sliding-mode law designed from the bench's bounds
(docs/controllers.md K8), checked in the sampled loop against the nonlinear plant."""

from __future__ import annotations

from ..errors import InputError


def tune_smc(args, bench, out) -> int:
    """Design the law, run it on a sine in the MPC runner's loop (unless ``--no-verify``), print or write JSON."""
    import dataclasses

    from ..control.mpc import MPCSettings
    from ..control.mpc_runner import MPCScenario, run_mpc
    from ..control.smc_design import design_smc, mismatch_box
    from ..model.signals import RodStill, Sine

    if args.ms is not None or args.crossover is not None or args.probability is not None or args.samples:
        raise InputError(f"--controller {args.controller} designs to --gm and --pm over --uncertainty's box; --ms, "
                         "--crossover, --probability and --samples are the PI's")
    if args.uncertainty is not None:
        from ..model.uncertainty import load_uncertainty

        unc = load_uncertainty(args.uncertainty, bench)
        box, source = unc.box(), str(args.uncertainty)
    else:
        box, source = mismatch_box(bench), "the default mismatch set (docs/controllers.md K8)"
    d = design_smc(bench, args.ts, variant=args.controller, box=box, gm=args.gm, pm=args.pm,
                   adaptive=args.adaptive)
    why = d.derivation
    mg = why["margins"]
    obj = {"controller": args.controller, "bench": bench.name, "uncertainty": source, "design": d.to_dict()}
    lines = [f"{bench.name}: {args.controller} at Ts = {args.ts * 1e3:g} ms over {source}",
             f"  lam = {d.lam:.4g} 1/s, k = {d.k:.4g} N/s, phi = {d.phi:.4g} N (loop gain inside the layer "
             f"{d.omega_s:.4g} 1/s)" + (f", alpha = {d.alpha:.4g}, beta/alpha = {d.beta_ratio:.4g} 1/s"
                                        if d.variant == "smc_st" else ""),
             f"  inside the layer: GM {mg['gain_margin_db']:.3g} dB, PM {mg['phase_margin_deg']:.3g} deg at "
             f"{mg['gain_crossover_rad_s']:.4g} rad/s, Ms {mg['ms']:.3g}",
             f"  force-rate error bound {why['bound']['delta_max_N_s']:.4g} N/s over {why['bound']['points']} points, "
             f"worst at {', '.join(f'{k} = {v:.4g}' for k, v in why['bound']['worst'].items())}"]
    if not args.no_verify:
        amp = args.step if args.step is not None else 1000.0
        sc = MPCScenario("tune_smc", bench, MPCSettings(Ts=args.ts), Sine(amp, args.sine_omega, ramp=0.05),
                         RodStill(), 1.0, controllers=(args.controller,))
        run = run_mpc(dataclasses.replace(sc), smc_designs={args.controller: d})
        s = run.summary()
        m, c = s["controllers"][args.controller], s["sliding_mode"][args.controller]
        obj["nonlinear"] = {"sine_amplitude_N": amp, "sine_omega_rad_s": args.sine_omega, **m, **c}
        lines.append(f"  nonlinear {amp:.4g} N sine at {args.sine_omega:g} rad/s: RMS error {m['rms_error_N']:.4g} N, "
                     f"inside the layer {100 * c['inside_layer_fraction']:.0f} % of the time, command power above "
                     f"{c['hf_hz']:g} Hz {100 * c['hf_power_fraction']:.2g} %")
    if getattr(args, "out", None) is not None:
        from ..design.record import smc_design_record, write_design
        from ..design.verify import verify

        rec = smc_design_record(bench, d, provenance="tuned", requirements={"gm": args.gm, "pm": args.pm})
        ver = verify(rec)
        write_design(rec.with_verification(ver.to_dict()), args.out)
        obj.update(rec.stamp())
        obj["verification"] = {"passed": ver.passed, "failures": ver.failures}
        obj["design_file"] = str(args.out)
        lines += [r for r in ver.lines() if "FAIL" in r]
        lines.append(f"  design written to {args.out} (check it with: pneuforce check {args.out})")
    out(args, obj, "\n".join(lines))
    return 0
