"""``pneuforce spec KIND``: the schema of every file kind a user writes (docs/specs.md is this output)."""

from __future__ import annotations

__all__ = ["register", "spec_kinds", "bench_markdown", "specs_markdown", "spec_json"]


def spec_kinds() -> dict:
    """Every spec kind's schema by name: ``job`` (sweeps), ``mpc``, ``loadsim``, ``design``."""
    from ..batch.schema import SPEC as JOB  # the schemas' light homes: no tuner, plant or solver imported
    from ..control.loadsim_schema import SPEC as LOADSIM
    from ..control.mpc_schema import SPEC as MPC
    from ..design.record import DESIGN_SPEC

    return {s.name: s for s in (JOB, MPC, LOADSIM, DESIGN_SPEC)}


def bench_markdown() -> str:
    """The bench file's parameters (the bench reader's own table) as a Markdown section."""
    from ..model.params import CATALOGUE_SPECS, CHOICE_KEYS, PARAM_SPECS

    lines = ["## `bench`: bench file", "",
             "A bench's parameters (``models/*.toml``): each a bare number in its unit or a unit string, or a "
             "table ``{ value, provenance, note }``.", "",
             "| key | unit | allowed | meaning |", "|---|---|---|---|"]
    for s in PARAM_SPECS:
        lines.append(f"| `{s.name}` | {s.unit} | {'a whole number in ' if s.integer else ''}{s.range_text()} | "
                     f"{s.description} |")
    for name, choices in CHOICE_KEYS.items():
        lines.append(f"| `{name}` | - | one of {', '.join(repr(c) for c in choices)} | a model choice |")
    for name, (s, _) in CATALOGUE_SPECS.items():
        lines.append(f"| `{name}` | {s.unit} | {s.range_text()} | {s.description} (a catalogue figure) |")
    return "\n".join(lines) + "\n"


def specs_markdown() -> str:
    """docs/specs.md as the schemas print it (a test holds the file to this)."""
    from ..specfile import schema_markdown

    head = ("# Spec files: every key, its unit, range and default\n\n"
            "Generated from the schemas the readers use (`pneuforce spec KIND`); a test holds this file to them. "
            "A bare number is read in the unit of its row; any value may be a unit string instead "
            "(docs/conventions.md U1).\n\n")
    return head + "\n".join(schema_markdown(s) for s in spec_kinds().values()) + "\n" + bench_markdown()


def spec_json(kind: str) -> dict:
    """A kind's schema as data (``pneuforce spec KIND --json``): each table's fields with type, unit, what is
    allowed, default and meaning; the bench's parameters with unit and range."""
    from ..specfile import REQUIRED

    def field(f):
        d = f.default
        default = "required" if d is REQUIRED else (list(d) if isinstance(d, tuple) else d)
        return {"name": f.name, "type": f.type, "unit": f.unit or "-", "allowed": f.allowed(), "default": default,
                "doc": f.doc}

    if kind == "bench":
        from ..model.params import PARAM_SPECS

        return {"kind": "bench", "parameters": [{"name": p.name, "unit": p.unit, "allowed": p.range_text(),
                                                 "doc": p.description} for p in PARAM_SPECS]}
    sk = spec_kinds()[kind]
    return {"kind": sk.name, "title": sk.title, "doc": sk.doc, "top": [field(f) for f in sk.top],
            "tables": [{"name": t.name, "doc": t.doc, "required": t.required, "free": t.free,
                        "fields": [field(f) for f in t.fields],
                        "kinds": {k: [field(f) for f in fs] for k, fs in t.kinds.items()}} for t in sk.tables]}


def _cmd_spec(args) -> int:
    from ..specfile import schema_markdown

    if args.json:
        from ..jsonio import dumps

        kinds = [*spec_kinds(), "bench"] if args.kind == "all" else [args.kind]
        out = {k: spec_json(k) for k in kinds}
        print(dumps(out if args.kind == "all" else out[args.kind]))
        return 0
    if args.kind == "all":
        print(specs_markdown(), end="")
    elif args.kind == "bench":
        print(bench_markdown(), end="")
    else:
        print(schema_markdown(spec_kinds()[args.kind]), end="")
    return 0


def register(sub) -> None:
    sp = sub.add_parser("spec", help="the schema of a spec file kind: every key, its unit, range and default")
    sp.add_argument("kind", choices=["job", "mpc", "loadsim", "design", "bench", "all"])
    sp.add_argument("--json", action="store_true", help="the schema as data instead of Markdown")
    sp.set_defaults(func=_cmd_spec)
