"""``pneuforce export``: the bench's controller (or plant) as C99 code for a real-time target."""

from __future__ import annotations

from .argtypes import number, output_dir
from .jsonio import dumps

__all__ = ["register"]


def _cmd_export(args) -> int:
    import dataclasses

    from ..model.params import load_bench

    bench = load_bench(args.bench)
    if args.controller == "mpc":
        from ..control.export import export_mpc
        from ..control.mpc_runner import load_mpc_spec

        if args.spec is None:
            raise ValueError("--controller mpc needs --spec (an MPC job spec, e.g. synthesis/mpc_sine.toml)")
        if args.ts is not None or args.method is not None:
            raise ValueError("--ts and --method are the PI's; the MPC's sample time is the spec's [mpc] Ts")
        sc = load_mpc_spec(args.spec)
        sc = dataclasses.replace(sc, bench=bench)  # the spec's tuning on the named bench
        files = export_mpc(sc, args.out)
        obj = {"bench": bench.name, "controller": "mpc", "spec": str(args.spec), "Ts_s": sc.settings.Ts,
               "N": sc.settings.N, "files": [str(p) for p in files.values()]}
        text = (f"{bench.name}: the MPC of {sc.name} (Ts = {sc.settings.Ts:g} s, N = {sc.settings.N}) in "
                f"{args.out}: " + ", ".join(files) + "; build with make")
    else:
        from ..control.export import export_pi

        if args.spec is not None:
            raise ValueError("--spec is the MPC's; the PI's numbers are the bench file's")
        ts = 1e-3 if args.ts is None else args.ts
        method = args.method or "zoh"
        files = export_pi(bench, args.out, ts, method)
        obj = {"bench": bench.name, "controller": "pi", "Ts_s": ts, "method": method,
               "files": [str(p) for p in files.values()]}
        text = (f"{bench.name}: the PI ({method}, Ts = {ts:g} s) in {args.out}: " + ", ".join(files)
                + "; build with make")
    print(dumps(obj) if args.json else text)
    return 0


def register(sub) -> None:
    ep = sub.add_parser("export", help="the bench's controller as a self-contained C99 library")
    ep.add_argument("bench")
    ep.add_argument("--controller", choices=["pi", "mpc"], default="pi", help="the controller to export (pi, mpc)")
    ep.add_argument("--spec", type=str, default=None, help="with --controller mpc: the MPC job spec (TOML)")
    ep.add_argument("--out", required=True, type=output_dir("--out"), help="output folder")
    ep.add_argument("--ts", type=number("--ts", "s", 0.0, 0.1, lo_open=True), default=None,
                    help="the PI's sample time [s] (default 1e-3)")
    ep.add_argument("--method", choices=["zoh", "tustin"], default=None, help="the PI's discretisation (docs K2)")
    ep.add_argument("--json", action="store_true")
    ep.set_defaults(func=_cmd_export)
