"""The ``pneuforce`` command line.

Every subcommand reads a bench by name or path. Bad arguments and bad bench files
exit with status 2 and one message naming the field, value, unit and allowed range;
no traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import PneuforceError
from . import cli_analysis
from .jsonio import dumps

__all__ = ["main", "build_parser"]


def _print_json(obj) -> None:
    print(dumps(obj))


def _positive(name):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: expected a number") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be a finite number > 0")
        return v

    return conv


def _finite(name):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: expected a number") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be finite")
        return v

    return conv


# ----------------------------------------------------------------------------- bench
def _cmd_bench_list(args) -> int:
    from ..model.params import list_benches, load_bench

    for name in list_benches():
        b = load_bench(name)
        print(f"{name}\t{b.title}")
    return 0


def _cmd_bench_show(args) -> int:
    from ..model.params import load_bench

    b = load_bench(args.bench)
    desc = b.describe()
    if args.json:
        _print_json({"bench": b.name, "source": b.source, "title": b.title, "parameters": desc})
        return 0
    print(f"{b.name}: {b.title}\n  ({b.source})")
    for k, d in desc.items():
        print(f"  {k:<11} {d['value']:<14.6g} {d['unit']:<11} {d['provenance']:<8} {d['note']}")
    return 0


# ----------------------------------------------------------------------------- simulate
def _scenario_from_args(args, bench):
    from ..model.signals import Chirp, Constant, RodConstantSpeed, RodSine, RodStill, Scenario, Sine, Step

    amp, off = args.amplitude, args.offset
    if args.scenario == "step":
        cmd = Step(final=off + amp, initial=off, t_step=args.t_step)
    elif args.scenario == "sine":
        cmd = Sine(amplitude=amp, omega=args.frequency, offset=off)
    elif args.scenario == "chirp":
        cmd = Chirp(amplitude=amp, omega0=args.frequency, omega1=args.frequency_end, duration=args.duration,
                    offset=off)
    else:
        cmd = Constant(off)
    if args.rod_speed:
        rod = RodConstantSpeed(speed=args.rod_speed, x_start=args.rod_position)
    elif args.rod_amplitude:
        rod = RodSine(amplitude=args.rod_amplitude, omega=args.rod_frequency, offset=args.rod_position)
    else:
        rod = RodStill(args.rod_position)
    return Scenario(cmd, rod)


def _cmd_simulate(args) -> int:
    from ..analysis.simulate import simulate
    from ..model.params import load_bench

    bench = load_bench(args.bench)
    scen = _scenario_from_args(args, bench)
    res = simulate(bench, scen, args.duration, dt=args.dt, loop=args.loop)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        df = res.to_frame()
        if out.suffix == ".parquet":
            df.to_parquet(out)
        else:
            df.to_csv(out)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        p = Path(args.plot)
        p.parent.mkdir(parents=True, exist_ok=True)
        res.plot().savefig(p, dpi=110)
    summary = res.summary()
    if args.json:
        _print_json(summary)
    else:
        for k, v in summary.items():
            print(f"{k:<18} {v:.6g}")
    return 0


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    ap = argparse.ArgumentParser(prog="pneuforce", description="Pneumatic force-control servo design toolkit")
    sub = ap.add_subparsers(dest="command", required=True)

    bp = sub.add_parser("bench", help="list or show bench parameter sets")
    bsub = bp.add_subparsers(dest="bench_command", required=True)
    bl = bsub.add_parser("list", help="list the shipped benches")
    bl.set_defaults(func=_cmd_bench_list)
    bs = bsub.add_parser("show", help="every parameter in SI with its provenance")
    bs.add_argument("bench")
    bs.add_argument("--json", action="store_true")
    bs.set_defaults(func=_cmd_bench_show)

    sp = sub.add_parser("simulate", help="simulate the nonlinear plant (IDAS)")
    sp.add_argument("bench")
    sp.add_argument("--loop", choices=["closed", "open"], default="closed",
                    help="closed: command is F_set [N]; open: command is V_ref [V]")
    sp.add_argument("--scenario", choices=["step", "sine", "chirp", "constant"], default="step")
    sp.add_argument("--amplitude", type=_finite("amplitude"), default=1000.0,
                    help="step size or sine amplitude [N closed loop, V open loop] (default 1000)")
    sp.add_argument("--offset", type=_finite("offset"), default=0.0, help="command offset [N or V]")
    sp.add_argument("--frequency", type=_positive("frequency"), default=10.0, help="sine/chirp start [rad/s]")
    sp.add_argument("--frequency-end", type=_positive("frequency-end"), default=300.0, help="chirp end [rad/s]")
    sp.add_argument("--t-step", type=_finite("t-step"), default=0.01, help="step time [s]")
    sp.add_argument("--duration", type=_positive("duration"), default=1.0, help="simulated time [s]")
    sp.add_argument("--dt", type=_positive("dt"), default=None, help="output step [s]")
    sp.add_argument("--rod-position", type=_finite("rod-position"), default=0.0, help="rod position [m]")
    sp.add_argument("--rod-speed", type=_finite("rod-speed"), default=0.0, help="constant rod speed [m/s]")
    sp.add_argument("--rod-amplitude", type=_finite("rod-amplitude"), default=0.0, help="rod sine amplitude [m]")
    sp.add_argument("--rod-frequency", type=_positive("rod-frequency"), default=1.0, help="rod sine [rad/s]")
    sp.add_argument("--out", help="write all signals to CSV (or .parquet)")
    sp.add_argument("--plot", help="write a PNG plot")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    sp.set_defaults(func=_cmd_simulate)

    cli_analysis.register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``pneuforce``; returns the exit status (2 for a bad argument or bench file)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (PneuforceError, ValueError) as exc:
        print(f"pneuforce {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        again = "; run the same command again to resume" if args.command == "sweep" else ""
        print(f"pneuforce {args.command}: interrupted{again}", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
