"""docs/cli.md, generated from the command line's own parser: every command, every flag, its help (a test holds
the file to the parser, so the reference cannot drift from the program)."""

from __future__ import annotations

import argparse

__all__ = ["cli_markdown", "commands"]


def commands(parser: argparse.ArgumentParser | None = None) -> dict:
    """``{"bench list": subparser, "simulate": subparser, ...}``: every leaf command of the parser, in its order."""
    from .cli import build_parser

    parser = parser or build_parser()
    out: dict = {}

    def walk(prefix: str, p: argparse.ArgumentParser) -> None:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out[prefix.strip()] = p
            return
        for name, sp in subs[0].choices.items():
            walk(f"{prefix} {name}", sp)

    walk("", parser)
    return out


def _help_of(parser: argparse.ArgumentParser, leaf: str) -> str:
    """The one-line help the parent parser gave the command (argparse keeps it on the choice's action)."""
    from .cli import build_parser

    p = build_parser()
    words = leaf.split()
    for i, w in enumerate(words):
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        if i == len(words) - 1:
            return next((c.help for c in sub._choices_actions if c.dest == w), "") or ""
        p = sub.choices[w]
    return ""


#: the words of the arguments every command shares, where a command's parser gives none of its own
_DEFAULT_HELP = {"json": "the result as JSON on the standard output (the same figures as the text)",
                 "bench": "a shipped bench's name or a bench file; a design file where the command runs a design's "
                          "bench (docs/design.md)"}


def cli_markdown() -> str:
    """The command line's reference as Markdown: per command, its help, its usage and a table of its arguments."""
    lines = ["# The command line: every command and flag", "",
             "Generated from the parser (`pneuforce.app.cli_docs.cli_markdown`); a test holds this file to it. A "
             "bare number in a flag means the unit its row names (docs/conventions.md U1); every command takes "
             "`--json`.", ""]
    for name, p in commands().items():
        lines += [f"## `pneuforce {name}`", "", _help_of(p, name), "", "```", " ".join(p.format_usage().split()),
                  "```", "", "| argument | meaning |", "|---|---|"]
        for a in p._actions:
            if isinstance(a, argparse._HelpAction) or a.help == argparse.SUPPRESS:  # an old spelling, refused
                continue
            flag = ", ".join(a.option_strings) if a.option_strings else a.dest
            choices = f" (one of: {', '.join(map(str, a.choices))})" if a.choices else ""
            text = (a.help or _DEFAULT_HELP.get(a.dest, "")).replace("|", "\\|").replace("%%", "%")
            lines.append(f"| `{flag}` | {text}{choices} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
