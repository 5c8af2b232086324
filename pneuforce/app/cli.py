"""The ``pneuforce`` command line.

Every subcommand reads a bench by name or path. Bad arguments and bad bench files
exit with status 2 and one message naming the field, value, unit and allowed range;
no traceback.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import os
import sys
import threading
from pathlib import Path

import numpy as np

from ..errors import InputError, PneuforceError, Terminated
from ..jsonio import dumps
from . import cli_analysis, cli_calibrate, cli_design, cli_export, cli_loadsim, cli_robust, cli_spec, cli_studio
from .argtypes import OneLineParser, command_unit, number, output_file
from .figures import save_figure

__all__ = ["main", "build_parser", "scenario_from_args"]


def _print_json(obj) -> None:
    print(dumps(obj))


# ----------------------------------------------------------------------------- bench
def _cmd_bench_list(args) -> int:
    from ..model.benchfile import list_benches, load_bench

    rows = [{"name": name, "title": (b := load_bench(name)).title, "source": b.source} for name in list_benches()]
    if args.json:
        _print_json({"benches": rows})
        return 0
    for r in rows:
        print(f"{r['name']}\t{r['title']}")
    return 0


def _cmd_bench_show(args) -> int:
    from ..model.benchfile import load_bench

    b = load_bench(args.bench)
    desc = b.describe()
    if args.json:
        _print_json({"bench": b.name, "source": b.source, "title": b.title, "parameters": desc})
        return 0
    print(f"{b.name}: {b.title}\n  ({b.source})")
    for k, d in desc.items():  # numbers, and the choices (anti_windup, chamber) as their names
        v = f"{d['value']:<14.6g}" if isinstance(d["value"], int | float) else f"{d['value']!s:<14}"
        print(f"  {k:<11} {v} {d['unit']:<11} {d['provenance']:<8} {d['note']}")
    return 0


# ----------------------------------------------------------------------------- simulate
def scenario_from_args(args, bench):
    """The :class:`~pneuforce.model.signals.Scenario` that ``pneuforce simulate``'s parsed flags ask for."""
    from ..model.signals import Chirp, Constant, RodConstantSpeed, RodSine, RodStill, Scenario, Sine, Step

    amp, off = args.amplitude, args.offset
    w, w_end = 2 * np.pi * args.frequency, 2 * np.pi * args.frequency_end  # the flags are in Hz (C1)
    if args.scenario == "step":
        cmd = Step(final=off + amp, initial=off, t_step=STEP_TIME if args.t_step is None else args.t_step)
    elif args.scenario == "sine":
        cmd = Sine(amplitude=amp, omega=w, offset=off)
    elif args.scenario == "chirp":
        cmd = Chirp(amplitude=amp, omega0=w, omega1=w_end, duration=args.duration, offset=off)
    else:
        cmd = Constant(off)
    if args.rod_speed:
        rod = RodConstantSpeed(speed=args.rod_speed, x_start=args.rod_position)
    elif args.rod_amplitude:
        rod = RodSine(amplitude=args.rod_amplitude, omega=2 * np.pi * args.rod_frequency, offset=args.rod_position)
    else:
        rod = RodStill(args.rod_position)
    return Scenario(cmd, rod)


def _cmd_simulate(args) -> int:
    from ..analysis.simulate import simulate
    from ..design.record import bench_of

    bench = bench_of(args.bench)
    args.t_step_given = args.t_step is not None
    args.t_step = STEP_TIME if args.t_step is None else args.t_step
    # checks that need the values together, before any work
    if args.dt is not None and args.dt >= args.duration:
        raise InputError(f"--dt = {args.dt:g} s: must be shorter than --duration = {args.duration:g} s")
    for flag in ("--amplitude", "--offset"):
        command_unit(flag, getattr(args, flag[2:]), args.loop)
    dt = args.dt or args.duration / 2000.0
    nyquist = 0.5 / dt
    for flag, w in (("--frequency", args.frequency), ("--frequency-end", args.frequency_end),
                    ("--rod-frequency", args.rod_frequency)):
        used = (flag != "--frequency-end" or args.scenario == "chirp") and (
            flag != "--frequency" or args.scenario in ("sine", "chirp")) and (
            flag != "--rod-frequency" or args.rod_amplitude)
        if used and w >= nyquist:
            raise InputError(f"{flag} = {w:g} Hz is at or above the output grid's Nyquist frequency 1/(2 dt) = "
                             f"{nyquist:.4g} Hz (dt = {dt:g} s); use a smaller --dt")
    if args.scenario == "step" and not 0.0 <= args.t_step < args.duration:
        given = "" if args.t_step_given else " (the default)"
        raise InputError(f"--t-step = {args.t_step:g} s{given}: must lie in [0, {args.duration:g}) s (the --duration);"
                         " give a --t-step inside the run, or a longer --duration")
    if args.rod_speed and args.rod_amplitude:
        raise InputError("--rod-speed and --rod-amplitude are two rod motions; give one")
    scen = scenario_from_args(args, bench)
    res = simulate(bench, scen, args.duration, dt=args.dt, loop=args.loop, integrator=args.integrator)
    for w in res.meta.get("warnings", []):
        print(f"pneuforce simulate: warning: {w}", file=sys.stderr)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        from ..analysis.recordings import write_recording

        df = res.to_recording()  # the recording format: calibrate and read_recording take it back (R1)
        write_recording(df, out, df.attrs["interpolation"], df.attrs["loop"],
                        comment=f"pneuforce simulate {args.bench} --loop {args.loop} --scenario {args.scenario}")
    if args.plot:
        save_figure(res.plot(), args.plot)
    summary = res.summary()
    if args.json:
        print(dumps({**summary, "warnings": res.meta.get("warnings", [])}))
    else:
        for k, v in summary.items():
            print(f"{k:<18} {v:.6g}")
    return 0


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    ap = OneLineParser(prog="pneuforce", description="Pneumatic force-control servo design toolkit")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    bp = sub.add_parser("bench", help="list or show bench parameter sets")
    bsub = bp.add_subparsers(dest="bench_command", required=True)
    bl = bsub.add_parser("list", help="list the shipped benches")
    bl.add_argument("--json", action="store_true")
    bl.set_defaults(func=_cmd_bench_list)
    bs = bsub.add_parser("show", help="every parameter in SI with its provenance")
    bs.add_argument("bench")
    bs.add_argument("--json", action="store_true")
    bs.set_defaults(func=_cmd_bench_show)

    sp = sub.add_parser("simulate", help="simulate the nonlinear plant (IDAS, or Radau IIA)")
    sp.add_argument("bench")
    sp.add_argument("--loop", choices=["closed", "open"], default="closed",
                    help="closed: command is F_set [N]; open: command is V_ref [V]")
    sp.add_argument("--scenario", choices=["step", "sine", "chirp", "constant"], default="step")
    sp.add_argument("--amplitude", type=number("--amplitude", "N or V", -1e8, 1e8), default=1000.0,
                    help="step size or sine amplitude [N closed loop, V open loop; or '1 kN'] (default 1000)")
    sp.add_argument("--offset", type=number("--offset", "N or V", -1e8, 1e8), default=0.0,
                    help="command offset [N or V]")
    sp.add_argument("--frequency", type=number("--frequency", "Hz", 0.0, 1e5, lo_open=True), default="10 rad/s",
                    help="sine/chirp start [Hz, or with a unit: '10 rad/s'] (default 10 rad/s)")
    sp.add_argument("--frequency-end", type=number("--frequency-end", "Hz", 0.0, 1e5, lo_open=True),
                    default="300 rad/s", help="chirp end [Hz] (default 300 rad/s)")
    sp.add_argument("--t-step", type=number("--t-step", "s", 0.0, 3600.0), default=None,
                    help=f"step time (default {STEP_TIME:g} s)")
    sp.add_argument("--duration", type=number("--duration", "s", 0.0, 3600.0, lo_open=True), default=1.0,
                    help="simulated time [s]")
    sp.add_argument("--dt", type=number("--dt", "s", 1e-7, 10.0), default=None, help="output step [s]")
    sp.add_argument("--rod-position", type=number("--rod-position", "m", -10.0, 10.0), default=0.0,
                    help="rod position [m]")
    sp.add_argument("--rod-speed", type=number("--rod-speed", "m/s", -10.0, 10.0), default=0.0,
                    help="constant rod speed [m/s]")
    sp.add_argument("--rod-amplitude", type=number("--rod-amplitude", "m", 0.0, 10.0), default=0.0,
                    help="rod sine amplitude [m]")
    sp.add_argument("--rod-frequency", type=number("--rod-frequency", "Hz", 0.0, 1e4, lo_open=True),
                    default="1 rad/s", help="rod sine frequency [Hz] (default 1 rad/s)")
    sp.add_argument("--integrator", choices=["idas", "radau"], default="idas",
                    help="IDAS (default), or Radau IIA interval by interval (docs/signals.md S6)")
    sp.add_argument("--out", type=output_file("--out", (".csv", ".parquet")),
                    help="write all signals to CSV (or .parquet)")
    sp.add_argument("--plot", type=output_file("--plot", (".png", ".pdf", ".svg")), help="write a plot")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    sp.set_defaults(func=_cmd_simulate)

    cli_analysis.register(sub)
    cli_loadsim.register(sub)
    cli_export.register(sub)
    cli_calibrate.register(sub)
    cli_spec.register(sub)
    cli_robust.register(sub)
    cli_studio.register(sub)
    cli_design.register(sub)
    return ap


#: the step scenario's default step time [s]
STEP_TIME = 0.01


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``pneuforce``; returns the exit status.

    The toolkit's own errors (a bad argument, spec, bench or recording; a failed simulation; a file it may not
    write) are one line and exit status 2; an operating-system error (a file that cannot be read, a full disk) is
    one line and exit status 1; anything else is a bug in pneuforce and is shown with its traceback, a line
    saying so, and exit status 1 (docs/conventions.md U4).
    """
    os.environ.setdefault("MPLBACKEND", "Agg")  # the command line writes figures, it never shows them
    parser = build_parser()
    args = parser.parse_args(argv)
    with _sigterm_as_interrupt():
        return _run(args)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises :class:`~pneuforce.errors.Terminated` (a KeyboardInterrupt) in the main thread while a
    command runs, so a stopped command cleans up as Ctrl-C does: the outputs it was writing are left as they were
    (docs/conventions.md U7). Elsewhere (a thread, an embedding program's own handler) nothing is changed."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise Terminated(signum)

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(args) -> int:
    try:
        return int(args.func(args) or 0)
    except PneuforceError as exc:
        print(f"pneuforce {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`pneuforce bench list | head -1`): quietly, as a Unix tool does
        _drop_stdout()
        return 141  # 128 + SIGPIPE, the status the shell reports for a tool the closed pipe stopped
    except OSError as exc:  # the machine's answer (a file that cannot be read, a full disk), not a bug
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"pneuforce {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        again = "; run the same command again to resume" if args.command == "sweep" else ""
        how = "stopped (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"pneuforce {args.command}: {how}; outputs being written were left as they were{again}",
              file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    except Exception:  # not one of the toolkit's errors: a bug, shown whole
        import traceback

        traceback.print_exc()
        print(f"pneuforce {args.command}: internal error: the traceback above is a bug in pneuforce, not a "
              "mistake in the command; please report it with the command line", file=sys.stderr)
        return 1


def _drop_stdout() -> None:
    """Point the standard output at the null device, so that nothing more (the interpreter's own flush at exit
    included) is written into a pipe whose reader has gone."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real stream to redirect (a test's captured output)
        pass


def console() -> None:
    """The ``pneuforce`` program: :func:`main`, then the process ends without the interpreter's teardown.

    Python's exit clears every module one by one (about 1,700 once the plant, scipy, python-control and matplotlib
    are loaded) and collects their objects: 0.3-0.5 s after a command whose work is done and written (measured on
    ``pneuforce report``, BENCHMARKS.md "The report's parts side by side"). The exit handlers are still run and the
    standard streams flushed; only the teardown is skipped, and only when no thread is left that a normal exit
    would join (daemon threads, such as tqdm's monitor, it does not)."""
    code = main()
    if any(t is not threading.main_thread() and not t.daemon for t in threading.enumerate()):
        sys.exit(code)  # a thread a normal exit would wait for (a daemon, such as tqdm's monitor, it would not)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can reach it
            pass
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
