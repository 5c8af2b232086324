"""``pneuforce loadsim``: the surplus force of each controller on a load-simulation profile."""

from __future__ import annotations

from ..budget import TIME_BUDGET
from ..jsonio import dumps
from ..outputs import staged_folder, write_csv
from .argtypes import command_seconds, fractions, integer, number, output_dir, warn_if_stale
from .figures import save_figure

__all__ = ["register"]


def _spec_and_design(args, spec):
    """The profile with ``--design``'s bench and controller (nothing designed again, docs/design.md), and the
    design (None without the flag)."""
    if args.design is None:
        return spec, None
    from ..design.apply import loadsim_with_design
    from ..design.record import load_design

    design = load_design(args.design)
    warn_if_stale(design, "loadsim")
    return loadsim_with_design(spec, design), design


def _cmd_loadsim(args) -> int:
    import numpy as np

    from ..control.loadsim import (
        attenuation_map,
        disturbance_response,
        load_loadsim_spec,
        plot_attenuation_map,
        plot_disturbance_response,
        run_loadsim,
    )

    spec, design = _spec_and_design(args, load_loadsim_spec(args.spec))
    if args.disturbance:
        F0 = float(spec.force.evaluate([0.0])[0])
        df = disturbance_response(spec.bench, np.logspace(0, 2.5, args.points), speed=args.speed, force=F0,
                                  progress=not args.json)
        if args.out is not None:
            with staged_folder(args.out, args.overwrite, collect=True) as d:  # the table and its figure (U7)
                write_csv(df, d / "disturbance_response.csv")
                save_figure(plot_disturbance_response(df), d / "disturbance_response.png")
        print(dumps({"bench": spec.bench.name, "force_N": F0, "speed_m_per_s": args.speed,
                     "points": df.to_dict(orient="records")}) if args.json else df.round(3).to_string(index=False))
        return 0
    if args.map:
        F0 = float(spec.force.evaluate([0.0])[0])
        df = attenuation_map(spec.bench, args.amplitudes, args.frequencies, force=F0, progress=not args.json)
        if args.out is not None:
            with staged_folder(args.out, args.overwrite, collect=True) as d:  # the table and its figure (U7)
                write_csv(df, d / "attenuation_map.csv")
                save_figure(plot_attenuation_map(df), d / "attenuation_map.png")
        print(dumps({"bench": spec.bench.name, "force_N": F0, "points": df.to_dict(orient="records")}) if args.json
              else df.to_string(index=False))
        return 0
    res = run_loadsim(spec, progress=not args.json, budget=None if args.force else args.budget)
    import sys

    for w in res.summary()["warnings"]:
        print(f"pneuforce loadsim: warning: {w}", file=sys.stderr)
    if args.out is not None:
        from ..analysis.recordings import write_recording

        with staged_folder(args.out, args.overwrite, collect=True) as d:  # this run's files, all or none (U7)
            for name, df in res.to_recordings().items():  # the recording format (docs/conventions.md U5)
                write_recording(df, d / f"{spec.name}_{name.replace('+', '_')}.parquet")
            save_figure(res.plot(), d / f"{spec.name}.png")
    s = res.summary()
    if design is not None:
        s.update(design.stamp())
    s["command_wall_s"] = command_seconds()  # the whole command, from the process's start (docs/conventions.md U11)
    if args.json:
        print(dumps(s))
        return 0
    source = s["velocity"]
    if s["delay_s"] or s["noise_m_per_s"]:
        source += f" ({s['delay_s'] * 1e3:g} ms late, {s['noise_m_per_s'] * 1e3:g} mm/s noise)"
    lines = [f"{s['profile']} on {s['bench']}: {s['duration_s']:g} s, metrics after {s['settle_s']:g} s, velocity "
             f"{source}"]
    lines.append(f"  {'controller':<19} {'RMS [N]':>9} {'peak [N]':>9} {'atten. [dB]':>11} {'max |V| [V]':>11} "
                 f"{'saturated':>9}")
    for c in s["controllers"]:
        att = "" if c["attenuation_db"] is None else f"{c['attenuation_db']:.1f}"
        lines.append(f"  {c['name']:<19} {c['surplus_rms_N']:>9.4g} {c['surplus_peak_N']:>9.4g} {att:>11} "
                     f"{c['max_valve_command_V']:>11.3g} {c['saturated_fraction'] * 100:>8.2g}%")
    b = s["bounds"]
    lines.append(f"  valve: slew {b['slew_up_N_per_s'] / 1e3:.3g}/{b['slew_down_N_per_s'] / 1e3:.3g} kN/s up/down, "
                 f"speed capacity {b['speed_capacity_m_per_s']:.3g} m/s; a friction reversal "
                 f"({b['friction_jump_N']:.4g} N) takes at least {b['friction_reversal_time_s'] * 1e3:.3g} ms")
    if b.get("no_preview_attenuation_db") is not None:
        lines.append(f"  no-preview bound: {b['no_preview_surplus_rms_N']:.4g} N RMS, "
                     f"{b['no_preview_attenuation_db']:.1f} dB ({b['no_preview_with_valve_lag_attenuation_db']:.1f} "
                     f"dB with the spool's {b['valve_lag_s'] * 1e3:.2g} ms lag; docs/controllers.md K5)")
    print("\n".join(lines))
    return 0


def register(sub) -> None:
    lp = sub.add_parser("loadsim", help="load simulation: the surplus force of each controller on a moving rod")
    lp.add_argument("spec", help="profile spec, e.g. synthesis/loadsim_sine_20mm_1Hz.toml")
    lp.add_argument("--out", type=output_dir("--out"), help="folder for the Parquet logs and the plot")
    lp.add_argument("--budget", type=number("--budget", "s", 0.0, 1e7, lo_open=True), default=TIME_BUDGET,
                    help=f"the time the run may be estimated to take, e.g. '3 h' (default {TIME_BUDGET / 3600:g} h; "
                    "from a pilot over 2 %% of a motion longer than 10 s)")
    lp.add_argument("--force", action="store_true", help="run whatever the time estimate")
    lp.add_argument("--overwrite", action="store_true",
                    help="replace files in --out that pneuforce did not write, or that were edited since")
    lp.add_argument("--map", action="store_true",
                    help="attenuation map over rod amplitude x frequency (sines) at the profile's bench and force")
    lp.add_argument("--amplitudes", type=fractions("--amplitudes", 0.0, 0.5, "m"), default=[0.002, 0.005, 0.01, 0.02],
                    help="map amplitudes [m, or with units: '2 mm, 5 mm'], comma-separated (default 2, 5, 10, 20 mm)")
    lp.add_argument("--frequencies", type=fractions("--frequencies", 0.0, 100.0, "Hz"),
                    default=[0.5, 1.0, 2.0, 5.0, 10.0],
                    help="map frequencies [Hz], comma-separated (default 0.5,1,2,5,10)")
    lp.add_argument("--disturbance", action="store_true",
                    help="the disturbance path (rod speed -> surplus force) per controller against the linear models")
    lp.add_argument("--speed", type=number("--speed", "m/s", 0.0, 1.0, lo_open=True), default=0.005,
                    help="peak rod speed of the --disturbance sines [m/s] (default 0.005)")
    lp.add_argument("--points", type=integer("--points", 2, 60), default=12,
                    help="frequencies of --disturbance over 1-316 rad/s (default 12)")
    lp.add_argument("--design", metavar="DESIGN.toml", default=None,
                    help="run the profile with a design's bench and controller (a PI's gains and T_aw, a sliding-mode "
                    "law as recorded; docs/design.md)")
    lp.add_argument("--json", action="store_true")
    lp.set_defaults(func=_cmd_loadsim)
