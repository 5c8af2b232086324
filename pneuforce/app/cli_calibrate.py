"""``pneuforce calibrate`` and ``pneuforce make-data``: a bench from its recordings, and recordings from a bench."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..budget import TIME_BUDGET
from ..errors import InputError, why_not_a_file
from ..jsonio import dumps, write_json
from ..outputs import OutputError, staged_folder, write_csv
from .argtypes import command_unit, integer, number, output_dir, output_file, renamed_flag
from .figures import save_figure

__all__ = ["register"]

CHANNEL_UNITS = {"F_m": "N", "F_e": "N", "P1": "Pa", "P2": "Pa", "mag_db": "-", "phase_deg": "-"}


def _assignments(flag: str, units: dict | None = None):
    """``NAME=VALUE[,NAME=VALUE...]``; a value may carry its unit (``P1=2 mbar``) when ``units`` names the SI one."""

    def conv(text: str) -> dict:
        out = {}
        for part in (p for p in text.split(",") if p.strip()):
            name, eq, value = part.partition("=")
            name, value = name.strip(), value.strip()
            if not eq or not name or not value:
                raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected NAME=VALUE[,NAME=VALUE...]")
            if units is not None and name not in units:
                raise argparse.ArgumentTypeError(f"{flag}: {name!r} is not one of {', '.join(units)}")
            if units is not None:
                from ..units import parse_quantity

                try:
                    v = parse_quantity(value if any(c.isalpha() for c in value) else float(value), units[name])
                except (TypeError, ValueError) as exc:
                    raise argparse.ArgumentTypeError(f"{flag}: {name} = {value!r}: {exc}") from None
                if not v >= 0:
                    raise argparse.ArgumentTypeError(f"{flag}: {name} = {value!r}: must be >= 0 {units[name]}")
                out[name] = v
            else:
                out[name] = value
        return out

    return conv


def _interpolation(flag: str, continuous: bool = False):
    """An argparse type: one reconstruction for the command, or NAME=KIND pairs (docs/signals.md S2)."""
    def conv(text: str) -> dict:
        import argparse

        from ..analysis.recordings import interpolation_spec

        try:
            return interpolation_spec(text, flag, continuous)  # make-data also plays an ideal continuous input
        except ValueError as exc:  # argparse shows an ArgumentTypeError's own message, a ValueError's not
            raise argparse.ArgumentTypeError(str(exc)) from None

    return conv


def _cmd_make_data(args) -> int:
    import math

    from ..analysis.recordings import make_recording, write_recording
    from ..model.benchfile import load_bench
    from ..model.signals import Chirp, Constant, RodSine, Scenario, Sine, Step

    bench = load_bench(args.bench)
    truth = bench.replace(**args.set) if args.set else bench
    amp, w = args.amplitude, 2 * math.pi * args.frequency  # the flags are in Hz (docs/conventions.md U1)
    for flag in ("--amplitude", "--offset"):
        command_unit(flag, getattr(args, flag[2:]), args.loop)
    if args.scenario == "frequency-response":
        return _frequency_response_data(args, truth)
    if args.scenario == "step":
        scen = Scenario(Step(final=args.offset + amp, initial=args.offset, t_step=0.1 * args.duration))
    elif args.scenario == "sine":
        scen = Scenario(Sine(amplitude=amp, omega=w, offset=args.offset))
    elif args.scenario == "chirp":
        scen = Scenario(Chirp(amplitude=amp, omega0=w, omega1=2 * math.pi * args.frequency_end, duration=args.duration,
                              offset=args.offset))
    else:  # rod-sine: the force held, the rod moved
        rod = RodSine(amplitude=args.rod_amplitude, omega=2 * math.pi * args.rod_frequency)
        scen = Scenario(Constant(args.offset), rod)
    df = make_recording(truth, scen, args.duration, rate=args.rate, loop=args.loop, noise=args.noise,
                        quantisation=args.quantise, channels=tuple(args.channels.split(",")), seed=args.seed,
                        jitter=args.jitter, interpolation=args.interpolation)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    made = ", ".join(f"{k} {v}" for k, v in df.attrs["made_with"].items())
    write_recording(df, args.out, df.attrs["interpolation"], loop=args.loop,
                    comment=f"pneuforce make-data {args.bench} --scenario {args.scenario}; truth: "
                    + (", ".join(f"{k}={v}" for k, v in args.set.items()) or "the bench as it is")
                    + f"; noise {args.noise or 'none'}; seed {args.seed}; inputs played as {made}")
    if args.json:
        print(dumps({"out": str(args.out), "samples": len(df), "rate_Hz": args.rate, "columns": list(df.columns),
                     "interpolation": df.attrs["interpolation"], "made_with": df.attrs["made_with"],
                     "truth": dict(args.set), "seed": args.seed}))
        return 0
    print(f"{args.out}: {len(df)} samples at {args.rate:g} Hz, columns {', '.join(df.columns)}; inputs played as "
          f"{made}")
    return 0


def _frequency_response_data(args, truth) -> int:
    import numpy as np
    import pandas as pd

    from ..analysis.calibrate import closed_loop_response

    if args.out.suffix.lower() != ".csv":
        raise InputError(f"--out {args.out}: a frequency response is written as .csv")
    omega = 2 * np.pi * np.logspace(np.log10(args.frequency), np.log10(args.frequency_end), args.points)
    mag, ph = closed_loop_response(truth, omega, args.offset)
    rng = np.random.default_rng(args.seed)
    sd_mag, sd_ph = args.noise.get("mag_db", 0.0), args.noise.get("phase_deg", 0.0)
    df = pd.DataFrame({"omega [rad/s]": omega, "mag_db": mag + rng.normal(0, 1, omega.size) * sd_mag,
                       "phase_deg": ph + rng.normal(0, 1, omega.size) * sd_ph,
                       "mag_std": np.full(omega.size, sd_mag or 0.1), "phase_std": np.full(omega.size, sd_ph or 1.0),
                       "force [N]": np.full(omega.size, args.offset)})
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(df, args.out)
    if args.json:
        print(dumps({"out": str(args.out), "frequencies": int(omega.size), "omega_rad_s": [float(omega[0]),
                     float(omega[-1])], "columns": list(df.columns), "seed": args.seed}))
        return 0
    print(f"{args.out}: {omega.size} frequencies from {omega[0]:g} to {omega[-1]:g} rad/s")
    return 0


def _sidecar(bench_file) -> Path:
    """The uncertainty file written beside a fitted bench file: ``<stem>_uncertainty.toml``, the name the report
    looks for beside a bench."""
    from ..model.benchfile import UNCERTAINTY_SUFFIX

    p = Path(bench_file)
    return p.with_name(f"{p.stem}{UNCERTAINTY_SUFFIX}.toml")


def _write_fitted_bench(args, bench, recs, res, obj) -> None:
    """``--write``: the fitted bench file and, beside it, the fit's covariance as an uncertainty set."""
    from ..analysis.fit import write_fitted
    from ..model.uncertainty import UncertaintyError, write_uncertainty

    out = Path(args.write)  # that it and its sidecar may be written was checked before the fit
    files = "; ".join(f"{Path(r.path).name} (sha256 {r.sha256})" for r in recs)
    forced = "; written with --force although the data lie beyond the bench's capacity" \
        if res.beyond_capacity else ""
    notes = {n: f"pneuforce calibrate on {files}; std error {se:.3g}{forced}"
             for n, se in zip(res.names, res.std_error, strict=True)}
    write_fitted(out, {n: float(v) for n, v in zip(res.names, res.values, strict=True)}, notes,
                 source=bench.source)
    names, std, corr = res.uncertainty()
    obj["written_to"] = args.write  # as typed
    try:  # read back and checked as a whole before it replaces anything (docs/robustness.md RB1)
        write_uncertainty(_sidecar(out), out.name, names, std, corr,
                          note=f"the fitted parameters of {out.name} as pneuforce calibrate found them on {files}: "
                               f"the {res.trusted} covariance (docs/robustness.md RB1)")
    except UncertaintyError as exc:  # a covariance too wide for a set the bench can be sampled from: said, not written
        print(f"pneuforce calibrate: warning: the fit's covariance is not written as an uncertainty set: {exc}",
              file=sys.stderr)
        obj["uncertainty_written_to"], obj["uncertainty_not_written"] = None, str(exc)
        return
    obj["uncertainty_written_to"] = str(_sidecar(args.write))


def _cmd_calibrate(args) -> int:
    import numpy as np

    from ..analysis.calibrate import calibrate
    from ..analysis.recordings import read_any
    from ..model.benchfile import load_bench

    bench = load_bench(args.bench)
    if args.write is not None and Path(args.write).resolve() == Path(bench.source).resolve():
        raise InputError(f"--write {args.write}: that is the bench file itself; name a new file")
    _budget_first(args, bench)  # the fit's time estimated from the files' sizes before they are read whole
    recs = [read_any(p, args.interpolation) for p in args.data]
    held = [read_any(p, args.interpolation) for p in args.validate]
    for r in recs + held:
        for note in r.notes:
            print(f"pneuforce calibrate: {r.name}: {note}", file=sys.stderr)
    priors = {}
    for name, spread in args.prior.items():
        text = spread.strip()
        base = abs(float(getattr(bench, name))) if hasattr(bench, name) else 0.0
        try:
            priors[name] = float(text[:-1]) / 100.0 * base if text.endswith("%") else float(text)
        except ValueError:
            raise InputError(f"--prior {name}={spread}: a spread in SI or a percentage of the bench value") from None
    if args.write is not None and not args.overwrite:  # before the fit: it would be refused after it anyway
        for f in (Path(args.write), _sidecar(args.write)):
            if f.exists():
                raise OutputError(f"--write {args.write}: {f} exists; give --overwrite to replace it")
    if args.write is not None and not args.force:  # before the fit: it would be refused after it anyway
        from ..analysis.fitcheck import beyond_capacity

        over = beyond_capacity(bench, recs)
        if over:
            raise InputError(f"--write {args.write}: not written, {over[0]}; a fit to such data is not a "
                             "measurement of this bench (give --force to write it all the same)")
    res = calibrate(bench, recs, args.fit, priors=priors, loss=args.loss, validation=held,
                    progress=not args.json, budget=args.budget)
    obj = res.summary()
    for note in res.notes:
        print(f"pneuforce calibrate: warning: {note}", file=sys.stderr)
    if args.write is not None:
        _write_fitted_bench(args, bench, recs, res, obj)
    if args.out is not None:
        with staged_folder(args.out, args.overwrite, collect=True) as d:  # the figure and the JSON, both or none
            save_figure(res.plot(), d / "calibration_fit.png")
            write_json(d / "calibration.json", obj)
    if args.json:
        print(dumps(obj))
        return 0
    print(f"{bench.name}: {len(recs)} recordings, cost {res.cost_initial:.6g} -> {res.cost_final:.6g} "
          f"in {res.iterations} evaluations, {res.wall_time_s:.1f} s")
    for n, v, se, (lo, hi), v0 in zip(res.names, res.values, res.std_error, res.ci95, res.initial, strict=True):
        flag = "" if res.identifiable[n] else "   NOT IDENTIFIABLE from these data"
        print(f"  {n:<10} {v:<14.7g} +- {se:<10.3g} (95 %: {lo:.6g} .. {hi:.6g}; was {v0:.6g}){flag}")
    for w in res.weak_directions:
        print(f"  weak direction: {w['meaning']} (relative std {w['relative_std']:.3g})"
              + (f"; {w['suggestion']}" if "suggestion" in w else ""))
    for name, sc in res.validation.items():
        print(f"  validation {name}: " + ", ".join(f"{ch} fit {v['fit_percent']:.2f} %" for ch, v in sc.items()))
    for rec_name, chs in res.lack_of_fit.items():
        for ch, v in chs.items():
            if v["flagged"]:
                print(f"  LACK OF FIT {rec_name} {ch}: residual RMS {v['rms_over_noise']:.3g}x the noise, Ljung-Box "
                      f"Q({v['lags']}) = {v['ljung_box_Q']:.4g} (p = {v['p_value']:.2g}): the intervals above are too "
                      "narrow; check the model and the inputs' reconstruction (--interpolation, docs/signals.md S2)")
    if not res.adequate:
        for n, v, se, (lo, hi) in zip(res.names, res.values, res.std_error_robust, res.ci95_robust, strict=True):
            print(f"  robust     {n:<10} {v:<14.7g} +- {se:<10.3g} (95 %: {lo:.6g} .. {hi:.6g}; Newey-West, R7)")
    if np.any(~np.isfinite(res.std_error)):
        print("  (an infinite standard error: the data do not inform that parameter at all)")
    if args.write is not None:
        print(f"  written: {args.write}, and its {res.trusted} covariance as the uncertainty set "
              f"{_sidecar(args.write)} (pneuforce robust {args.write} --uncertainty {_sidecar(args.write)})")
    return 0


def _budget_first(args, bench) -> None:
    """The fit's time estimated on the first rows of each recording (:mod:`pneuforce.analysis.fitbudget`), printed
    and held to ``--budget`` before the recordings are read whole (docs/conventions.md U8)."""
    if args.budget is None or any(Path(p).suffix.lower() not in (".csv", ".parquet") for p in args.data):
        return  # a frequency-response file, or no budget: the fit's own first evaluation is the pilot
    from ..analysis.fitbudget import estimate_fit
    from ..budget import check_time, format_duration

    for p in args.data:
        why = why_not_a_file(Path(p))
        if why:
            raise InputError(f"recording {p!r} {why}")
    est = estimate_fit(bench, args.data, args.fit, interpolation=args.interpolation)
    if est is None:
        return
    print(f"pneuforce calibrate: {est['rows']:,} samples: the fit estimated at about "
          f"{format_duration(est['estimate_s'])} (one evaluation of the first {est['pilot_rows']:,} took "
          f"{est['evaluation_s']:.3g} s, at most 51 evaluations)", file=sys.stderr)
    check_time("the calibration", est["estimate_s"], args.budget, f"one evaluation of the first {est['pilot_rows']:,} "
               f"of {est['rows']:,} samples took {est['evaluation_s']:.3g} s, scaled to them, at most 51 evaluations",
               "fewer or shorter recordings", force_flag=None)


def register(sub) -> None:
    from ..model.params import PARAM_NAMES

    def fit_list(text: str) -> list[str]:
        names = [p.strip() for p in text.split(",") if p.strip()]
        from ..analysis.calibrate import check_fittable
        from ..specfile import suggest

        for n in names:
            if n not in PARAM_NAMES:
                raise argparse.ArgumentTypeError(f"--fit: {n!r} is not a bench parameter{suggest(n, PARAM_NAMES)}")
            try:
                check_fittable(n)
            except ValueError as exc:
                raise argparse.ArgumentTypeError(f"--fit: {exc}") from None
        if not names:
            raise argparse.ArgumentTypeError("--fit: name at least one parameter")
        return names

    cp = sub.add_parser("calibrate", help="fit bench parameters to recordings (CSV/Parquet), with error bars")
    cp.add_argument("bench")
    cp.add_argument("data", nargs="+", help="recordings, one experiment each (docs/calibration.md)")
    cp.add_argument("--fit", required=True, type=fit_list, help="parameters to fit, e.g. xi_n,C_max,F_C")
    cp.add_argument("--validate", nargs="*", default=[], help="recordings left out of the fit and scored")
    cp.add_argument("--budget", type=number("--budget", "s", 0.0, 1e7, lo_open=True), default=TIME_BUDGET,
                    help=f"the time the fit may be estimated to take, e.g. '3 h' (default {TIME_BUDGET / 3600:g} h; "
                    "from its first evaluation)")
    cp.add_argument("--prior", type=_assignments("--prior"), default={},
                    help="Gaussian priors at the bench value: NAME=SPREAD (SI) or NAME=10%%")
    cp.add_argument("--loss", choices=["linear", "soft_l1", "huber", "cauchy"], default="linear",
                    help="least squares (linear) or a robust loss")
    cp.add_argument("--write", type=output_file("--write", (".toml",), as_typed=True),
                    help="a new bench file with the fitted values, and beside it <stem>_uncertainty.toml: their "
                    "covariance as an uncertainty set for pneuforce robust (docs/robustness.md RB1)")
    cp.add_argument("--force", action="store_true",
                    help="let --write store a fit to recordings beyond the bench's capacity (noted in the file)")
    cp.add_argument("--overwrite", action="store_true",
                    help="let --write replace an existing file, and --out files pneuforce did not write")
    cp.add_argument("--out", type=output_dir("--out"), help="folder for calibration_fit.png and calibration.json")
    cp.add_argument("--json", action="store_true")
    cp.add_argument("--interpolation", type=_interpolation("--interpolation"), default=None,
                    help="how the recorded inputs are rebuilt between samples: zoh, linear or spline for the "
                         "command, or F_set=zoh,x_rod=spline (default: what each file states, else zoh for the "
                         "command and spline for the rod; docs/signals.md S2)")
    cp.set_defaults(func=_cmd_calibrate)

    _register_make_data(sub)


def _register_make_data(sub) -> None:
    mp = sub.add_parser("make-data", help="a synthetic recording from a (perturbed) bench, with sensor noise")
    mp.add_argument("bench")
    mp.add_argument("--scenario", choices=["step", "sine", "chirp", "rod-sine", "frequency-response"],
                    default="step", help="frequency-response: F_m/F_set of the closed loop at --points "
                    "frequencies from --frequency to --frequency-end, about --offset")
    mp.add_argument("--points", type=integer("--points", 3, 1000), default=20)
    mp.add_argument("--loop", choices=["closed", "open"], default="closed")
    mp.add_argument("--amplitude", type=number("--amplitude", "N or V", -1e7, 1e7), default=1000.0,
                    help="step size or sine amplitude [N closed loop, V open loop]")
    mp.add_argument("--offset", type=number("--offset", "N or V", -1e7, 1e7), default=0.0)
    mp.add_argument("--frequency", type=number("--frequency", "Hz", 0.0, 2e4, lo_open=True), default="20 rad/s",
                    help="sine frequency or chirp start [Hz, or with a unit] (default 20 rad/s)")
    mp.add_argument("--frequency-end", type=number("--frequency-end", "Hz", 0.0, 2e4, lo_open=True),
                    default="100 rad/s", help="chirp end [Hz] (default 100 rad/s)")
    mp.add_argument("--rod-amplitude", type=number("--rod-amplitude", "m", 0.0, 1.0), default=0.02)
    mp.add_argument("--rod-frequency", type=number("--rod-frequency", "Hz", 0.0, 100.0, lo_open=True), default=1.0,
                    help="rod sine frequency [Hz]")
    mp.add_argument("--rod-hz", dest="rod_frequency", action=renamed_flag("--rod-frequency"),
                    type=number("--rod-hz", "Hz", 0.0, 100.0, lo_open=True), help=argparse.SUPPRESS)
    mp.add_argument("--duration", type=number("--duration", "s", 0.0, 600.0, lo_open=True), default=2.0)
    mp.add_argument("--rate", type=number("--rate", "Hz", 10.0, 1e5), default=1000.0, help="sample rate [Hz]")
    mp.add_argument("--channels", default="F_m,P1,P2", help="measured channels (F_m, F_e, P1, P2)")
    mp.add_argument("--noise", type=_assignments("--noise", CHANNEL_UNITS), default={},
                    help="sensor noise std per channel, e.g. F_m=2,P1=500 (SI) or P1=5 mbar")
    mp.add_argument("--quantise", type=_assignments("--quantise", CHANNEL_UNITS), default={},
                    help="A/D step per channel, e.g. F_m=0.5")
    mp.add_argument("--set", type=_assignments("--set"), default={},
                    help="the truth: bench values changed, e.g. xi_n=0.4,F_C=150 (units allowed)")
    mp.add_argument("--jitter", type=number("--jitter", "sample periods", 0.0, 0.45), default=0.0,
                    help="sampling instants moved by up to this fraction of a period")
    mp.add_argument("--seed", type=integer("--seed", 0, 2**31 - 1), default=0)
    mp.add_argument("--interpolation", type=_interpolation("--interpolation", continuous=True), default=None,
                    help="how the bench plays its inputs between samples: zoh (a digital setpoint, the default for "
                         "the command), linear, spline (the default for the rod) or continuous (the ideal signal); "
                         "or F_set=zoh,x_rod=continuous. Written into the file (docs/signals.md S2)")
    mp.add_argument("--out", required=True, type=output_file("--out", (".csv", ".parquet")))
    mp.add_argument("--json", action="store_true", help="print what was written as JSON")
    mp.set_defaults(func=_cmd_make_data)
