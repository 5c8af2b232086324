"""``pneuforce export``: the bench's controller as C99 code for a real-time target."""

from __future__ import annotations

from .argtypes import number, output_dir
from .jsonio import dumps

__all__ = ["register"]


def _cmd_export(args) -> int:
    from ..control.export import export_pi
    from ..model.params import load_bench

    bench = load_bench(args.bench)
    files = export_pi(bench, args.out, args.ts, args.method)
    obj = {"bench": bench.name, "controller": args.controller, "Ts_s": args.ts, "method": args.method,
           "files": [str(p) for p in files.values()]}
    print(dumps(obj) if args.json else f"{bench.name}: the PI ({args.method}, Ts = {args.ts:g} s) in {args.out}: "
          + ", ".join(files) + "; build with make")
    return 0


def register(sub) -> None:
    ep = sub.add_parser("export", help="the bench's controller as a self-contained C99 library")
    ep.add_argument("bench")
    ep.add_argument("--controller", choices=["pi"], default="pi", help="the controller to export (pi)")
    ep.add_argument("--out", required=True, type=output_dir("--out"), help="output folder")
    ep.add_argument("--ts", type=number("--ts", "s", 0.0, 0.1, lo_open=True), default=1e-3,
                    help="sample time [s] (default 1e-3)")
    ep.add_argument("--method", choices=["zoh", "tustin"], default="zoh", help="discretisation (docs K2)")
    ep.add_argument("--json", action="store_true")
    ep.set_defaults(func=_cmd_export)
