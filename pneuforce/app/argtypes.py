"""Argument checking for the command line: typed, ranged, finite, with one-line messages.

Every converter names the flag, the value, the unit and the allowed range; the parser prints one line
and exits with status 2 (no usage block, no traceback). Output paths are checked before any work
starts: not a folder, a known extension, a parent that exists or can be made, and is writable.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

__all__ = ["OneLineParser", "number", "integer", "output_file", "output_dir", "fractions", "check_output_file",
           "check_output_dir"]


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr and exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def _range_text(lo, hi, lo_open, hi_open, unit) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    u = f" {unit}" if unit else ""
    return f"{left}{lo:g}, {hi:g}{right}{u}"


def number(flag: str, unit: str = "", lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
           hi_open: bool = False):
    """A converter for a finite float in a range."""
    rng = _range_text(lo, hi, lo_open, hi_open, unit)

    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected a number in {rng}") from None
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
        if not ok:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}{' ' + unit if unit else ''}: allowed {rng}")
        return v

    return conv


def integer(flag: str, lo: int, hi: int, unit: str = ""):
    """A converter for a whole number in ``[lo, hi]``."""
    rng = _range_text(lo, hi, False, False, unit)

    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected a whole number in {rng}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: allowed {rng}")
        return v

    return conv


def fractions(flag: str, lo: float = 0.0, hi: float = 1.0):
    """A comma-separated list of numbers in ``(lo, hi]``."""

    def conv(text: str) -> list[float]:
        parts = [p for p in text.split(",") if p.strip()]
        if not parts:
            raise argparse.ArgumentTypeError(f"{flag} = {text!r}: expected comma-separated numbers in ({lo:g}, {hi:g}]")
        out = []
        for p in parts:
            try:
                v = float(p)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{flag} = {text!r}: {p.strip()!r} is not a number") from None
            if not (math.isfinite(v) and lo < v <= hi):
                raise argparse.ArgumentTypeError(f"{flag} = {text!r}: {p.strip()} is outside ({lo:g}, {hi:g}]")
            out.append(v)
        return out

    return conv


def _writable_parent(flag: str, path: Path) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"{flag} = {str(path)!r}: {str(probe)!r} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} = {str(path)!r}: the folder {str(probe)!r} is not writable")


def check_output_file(flag: str, path: str | os.PathLike, extensions: tuple[str, ...]) -> Path:
    """Raise ``ValueError`` unless ``path`` can be written as a file with one of ``extensions``."""
    p = Path(path)
    if p.suffix.lower() not in extensions:
        raise ValueError(f"{flag} = {str(p)!r}: the extension must be one of {', '.join(extensions)}")
    if p.is_dir():
        raise ValueError(f"{flag} = {str(p)!r} is a folder; give a file name ending in {', '.join(extensions)}")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{flag} = {str(p)!r} exists and is not writable")
    _writable_parent(flag, p)
    return p


def check_output_dir(flag: str, path: str | os.PathLike) -> Path:
    """Raise ``ValueError`` unless ``path`` is (or can be made) a writable folder."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{flag} = {str(p)!r} exists and is a file, not a folder")
    if p.exists() and not os.access(p, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} = {str(p)!r}: the folder is not writable")
    _writable_parent(flag, p / "x")
    return p


def output_file(flag: str, extensions: tuple[str, ...]):
    """An argparse converter that checks an output file path up front."""

    def conv(text: str) -> Path:
        try:
            return check_output_file(flag, text, extensions)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return conv


def output_dir(flag: str):
    """An argparse converter that checks an output folder up front."""

    def conv(text: str) -> Path:
        try:
            return check_output_dir(flag, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return conv


