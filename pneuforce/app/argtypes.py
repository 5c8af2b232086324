"""Argument checking for the command line: typed, ranged, finite, with one-line messages.

Every converter names the flag, the value, the unit and the allowed range; the parser prints one line
and exits with status 2 (no usage block, no traceback). Output paths are checked before any work
starts: not a folder, a known extension, a parent that exists or can be made, and is writable.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from pathlib import Path

from ..errors import InputError
from ..specfile import Field
from ..units import range_text

__all__ = ["OneLineParser", "Quantity", "number", "integer", "output_file", "output_dir", "fractions",
           "check_output_file", "check_output_dir", "command_unit", "renamed_flag", "choices", "command_seconds",
           "warn_if_stale", "refused_flag", "add_in_place"]


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr and exit status 2, and which reads a negative
    number in exponent form (``--ts -1e-3``) as a value, not as an unknown option."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str):  # noqa: D401 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


class Quantity(float):
    """A flag's value in its unit (SI, or Hz for a cycle frequency), remembering the unit it was typed in
    (``typed_unit``; ``None`` for a bare number)."""

    typed_unit: str | None = None


def number(flag: str, unit: str = "", lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
           hi_open: bool = False):
    """A converter for a quantity flag: a bare number in ``unit`` or a unit string (``"2 Hz"``, ``"100 ms"``),
    read through the one units module and checked against its range by the same :class:`~pneuforce.specfile.Field`
    as a spec key (docs/conventions.md U1). ``unit`` may name alternatives (``"N or V"``: the loop decides which;
    ``typed_unit`` says which one a unit string was of)."""
    units = [u for u in re.split(r",\s*|\s+or\s+", unit) if u] or [""]

    def conv(text: str) -> Quantity:
        given = text.strip()
        try:
            float(given)
            bare = True
        except ValueError:
            bare = False
        errors = []
        for u in units:
            try:
                v = Field(flag, unit=u, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open).read(given, flag)
            except InputError as exc:
                errors.append(str(exc))
                continue
            q = Quantity(v)
            q.typed_unit = None if bare else u
            return q
        if len(errors) > 1 and not bare and all("not a unit of" in e or "unknown unit" in e
                                                                for e in errors):
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected a value in {unit} (e.g. "
                                             f"'1 {units[0]}'); allowed {range_text(lo, hi, lo_open, hi_open)}")
        raise argparse.ArgumentTypeError(errors[0])

    return conv


def renamed_flag(new: str):
    """An argparse action for a flag's old name: it sets the new flag's value and warns (a ``FutureWarning``, which
    a command line shows) that the old name goes in the next release (docs/conventions.md U2)."""

    class Renamed(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            import warnings

            warnings.warn(f"{option_string} is now called {new}; the old name goes in the next release",
                          FutureWarning, stacklevel=2)
            setattr(namespace, self.dest, values)

    return Renamed


def refused_flag(new: str, why: str):
    """An argparse action for a flag whose name now means something else in the toolkit's one vocabulary
    (docs/cli.md): refused in one line naming the new spelling (issue 44), never taken silently."""

    class Refused(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            parser.error(f"{option_string}: {why}; give {new}")

    return Refused


def add_in_place(parser, what: str, help: str) -> None:
    """``--in-place`` (update ``what``, e.g. "the bench file", itself; ``args.write``; ``help`` its words), and the
    old ``--write`` of that meaning refused naming it: ``--write PATH`` writes a new file everywhere (docs/cli.md,
    CHANGELOG.md)."""
    parser.add_argument("--in-place", dest="write", action="store_true", help=help)
    parser.add_argument("--write", nargs=0, action=refused_flag("--in-place", "--write takes a new file's path "
                        f"(calibrate); {what} itself is updated with"), help=argparse.SUPPRESS)


def command_unit(flag: str, value, loop: str) -> None:
    """``InputError`` when a command flag typed with a unit does not match the loop: closed loop commands a
    force [N], open loop a valve voltage [V]."""
    want = "N" if loop == "closed" else "V"
    typed = getattr(value, "typed_unit", None)
    if typed is not None and typed != want:
        raise InputError(f"{flag} is in {typed} but the {loop} loop's command is in {want} (--loop {loop})")


def integer(flag: str, lo: int, hi: int, unit: str = ""):
    """A converter for a whole number in ``[lo, hi]``."""
    rng = range_text(lo, hi, False, False, unit)

    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected a whole number in {rng}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: allowed {rng}")
        return v

    return conv


def choices(flag: str, known: tuple):
    """A converter for a comma-separated list of names out of ``known`` (``--controllers pi,smc``); an unknown name
    is refused with the close match and the list of known ones."""
    import difflib

    def conv(text: str) -> tuple:
        names = tuple(n.strip() for n in text.split(",") if n.strip())
        if not names:
            raise argparse.ArgumentTypeError(f"{flag} {text!r}: give one or more of {', '.join(known)}")
        for n in names:
            if n not in known:
                close = difflib.get_close_matches(n, known, 1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise argparse.ArgumentTypeError(f"{flag} {n!r}: not a known name{hint}; known are {', '.join(known)}")
        return names

    return conv


def fractions(flag: str, lo: float = 0.0, hi: float = 1.0, unit: str = ""):
    """A comma-separated list of values in ``(lo, hi]``, each a bare number in ``unit`` or a unit string
    (``"2 mm, 5 mm"``), read by the same :class:`~pneuforce.specfile.Field` as one value (docs/conventions.md U1)."""
    field = Field(flag, unit=unit, lo=lo, hi=hi, lo_open=True)

    def conv(text: str) -> list[float]:
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if not parts:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected comma-separated values in "
                                             f"{field.allowed()}")
        try:
            return [field.read(p, flag) for p in parts]
        except InputError as exc:
            raise argparse.ArgumentTypeError(f"{exc}" + (f" (in {flag} = {text!r})" if len(parts) > 1 else "")) \
                from None

    return conv


def _writable_parent(flag: str, path: Path, shown: Path | None = None) -> None:
    """``InputError`` unless the nearest existing folder above ``path`` is a writable folder; the message shows
    ``shown`` (what the user typed) when given."""
    shown = path if shown is None else shown
    parent = path.parent if str(path.parent) else Path(".")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{flag} = {str(shown)!r}: {str(probe)!r} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{flag} = {str(shown)!r}: the folder {str(probe)!r} is not writable")


def check_output_file(flag: str, path: str | os.PathLike, extensions: tuple[str, ...]) -> Path:
    """Raise ``ValueError`` unless ``path`` can be written as a file with one of ``extensions``."""
    p = Path(path)
    if p.suffix.lower() not in extensions:
        raise InputError(f"{flag} = {str(p)!r}: the extension must be one of {', '.join(extensions)}")
    if p.is_dir():
        raise InputError(f"{flag} = {str(p)!r} is a folder; give a file name ending in {', '.join(extensions)}")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"{flag} = {str(p)!r} exists and is not writable")
    _writable_parent(flag, p)
    return p


def check_output_dir(flag: str, path: str | os.PathLike) -> Path:
    """Raise ``ValueError`` unless ``path`` is (or can be made) a writable folder."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{flag} = {str(p)!r} exists and is a file, not a folder")
    if p.exists() and not os.access(p, os.W_OK | os.X_OK):
        raise InputError(f"{flag} = {str(p)!r}: the folder is not writable")
    _writable_parent(flag, p / "x", shown=p)
    return p


def output_file(flag: str, extensions: tuple[str, ...], as_typed: bool = False):
    """An argparse converter that checks an output file path up front; returns a Path, or with ``as_typed`` the
    text as the user typed it (for a command that echoes the path back: ``./fit.toml`` stays ``./fit.toml``)."""

    def conv(text: str) -> Path | str:
        try:
            path = check_output_file(flag, text, extensions)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return text if as_typed else path

    return conv


def output_dir(flag: str):
    """An argparse converter that checks an output folder up front."""

    def conv(text: str) -> Path:
        try:
            return check_output_dir(flag, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return conv




def command_seconds() -> float:
    """The seconds since this process started (the command's own wall time, its imports included): what a user
    waits for one command, beside the build and run times of its parts (docs/conventions.md U11). psutil reads the
    start time the operating system recorded (it comes with dask.distributed)."""
    import time

    import psutil

    return float(time.time() - psutil.Process().create_time())


def warn_if_stale(design, command: str) -> None:
    """One line on the standard error for each file a design names that changed since it was written: the run goes
    on with the file as it is now, and ``pneuforce check`` says the design is stale (docs/design.md DS5)."""
    import sys

    for f in design.stale_files():
        print(f"pneuforce {command}: warning: {f['file']} changed since the design {design.source} was written: the "
              "run uses it as it is now; pneuforce check says the design is stale", file=sys.stderr)
