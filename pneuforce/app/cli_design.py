"""``pneuforce check DESIGN.toml``: a design's requirements verified again, and its files tested for staleness
(docs/design.md)."""

from __future__ import annotations

from ..jsonio import dumps
from .argtypes import add_in_place

__all__ = ["register"]


def _cmd_check(args) -> int:
    from ..design.record import write_design
    from ..design.verify import check_design

    report = check_design(args.design, nonlinear=not args.no_nonlinear, progress=not args.json)
    if args.write and report.verification is not None:
        write_design(report.design.with_verification(report.verification.to_dict()), report.design.source)
    print(dumps(report.summary()) if args.json else report.text())
    return report.status


def register(sub) -> None:
    cp = sub.add_parser("check", help="verify a design's requirements again on every model (exit 0: all hold, 1: one "
                        "fails or a file it names changed since, 2: a bad file)")
    cp.add_argument("design", help="a design file (DESIGN.toml, docs/design.md), or a bench")
    cp.add_argument("--no-nonlinear", action="store_true",
                    help="leave out the nonlinear plant's step (an overshoot requirement is then not checked)")
    add_in_place(cp, "the design file", "record the new verification in the design file itself")
    cp.add_argument("--json", action="store_true")
    cp.set_defaults(func=_cmd_check)
