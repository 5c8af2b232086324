"""``pneuforce studio [BENCH] [--port P] [--no-browser]``: the design page on this machine (docs/studio.md)."""

from __future__ import annotations

from .argtypes import integer

__all__ = ["register"]


def _cmd_studio(args) -> int:
    from .studio import serve

    serve(args.bench, port=args.port, show=not args.no_browser, announce_json=args.json)
    return 0


def register(sub) -> None:
    sp = sub.add_parser("studio", help="the interactive design page: tune the loop and see the nonlinear bench answer")
    sp.add_argument("bench", nargs="?", default="bertolino2025")
    sp.add_argument("--port", type=integer("--port", 1024, 65535), default=5006,
                    help="port on 127.0.0.1 (default 5006)")
    sp.add_argument("--no-browser", action="store_true", help="serve without opening a browser")
    sp.add_argument("--json", action="store_true", help="say the page's address as one JSON line when it listens")
    sp.set_defaults(func=_cmd_studio)
