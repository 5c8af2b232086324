"""What a run may allocate, checked before any work: one home for the toolkit's size limits (issue 26).

A run is refused when a product of its inputs -- samples = duration x rate, cases = the grid's lengths multiplied,
rows of a file -- goes beyond a documented limit, with one line that names the product, its factors and a change
that fits (:func:`check_count`). The limits are sized for a machine of a few GB: one million output samples of a
simulation or a recording (about 40 signals of 8 bytes: 0.3 GB), one hundred thousand cases of a sweep.

Beside the fixed counts, two budgets of the machine the run is on: memory, an estimate of what the run will hold
(its arrays: points x signals x 8 bytes x the copies made on the way) against a fraction of the memory the
system has available now (:func:`check_memory`), and time, an estimate from a timed pilot (one case of a sweep)
against a budget the caller may raise (:func:`check_time`, the ``--budget`` flag, ``--force`` for none).
"""

from __future__ import annotations

import math
import os

from .errors import InputError

__all__ = ["BudgetError", "check_count", "check_memory", "check_time", "available_memory", "format_bytes",
           "format_duration", "MAX_SAMPLES", "MAX_CASES", "MAX_SPEC_BYTES", "MEMORY_FRACTION", "TIME_BUDGET"]

#: output samples of one simulation, recording or trajectory at most
MAX_SAMPLES = 1_000_000
#: cases of one sweep at most
MAX_CASES = 100_000
#: bytes of one spec file (TOML) at most: the standard library's reader parses about 4 MB/s here, so a spec is read
#: in about 2 s at most (a 32 MiB spec of 2,000,000 samples took 8.5 s and 636 MB); long signals go in data files
MAX_SPEC_BYTES = 8_000_000
#: the share of the memory available at the start that one run may plan to hold
MEMORY_FRACTION = 0.5
#: the time a run may be estimated to take without ``--budget`` [s]
TIME_BUDGET = 3600.0


class BudgetError(InputError):
    """A run whose size (samples, cases, rows) is beyond the toolkit's limit; the message names the factors."""


def check_count(what: str, count: float, limit: float, factors: str, hint: str = "") -> None:
    """``BudgetError`` when ``count`` (what, e.g. "samples") exceeds ``limit``: ``factors`` says how the count
    comes about (``"--duration 600 s x --rate 1e5 Hz"``), ``hint`` a change that fits."""
    if count > limit:
        raise BudgetError(f"{count:,.0f} {what} ({factors}) is beyond the {limit:,.0f} a run holds"
                          + (f"; {hint}" if hint else ""))


def available_memory() -> int | None:
    """Bytes of memory the system can give without swapping (Linux ``MemAvailable``), or None where unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def format_bytes(n: float) -> str:
    """``1.5 GB``-style (powers of 1000, as ``/usr/bin/time`` and the docs quote them)."""
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def format_duration(s: float) -> str:
    """``3.2 h``, ``14 min``, ``12 s``."""
    if s >= 86400:
        return f"{s / 86400:.3g} d"
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    if s >= 60:
        return f"{s / 60:.3g} min"
    return f"{s:.3g} s"


def check_memory(what: str, nbytes: float, factors: str, hint: str = "", available: int | None = None) -> None:
    """``BudgetError`` when ``nbytes`` (the run's estimate) exceeds :data:`MEMORY_FRACTION` of the memory
    available now (``available`` to state it, e.g. in a test); unknown availability passes."""
    avail = available_memory() if available is None else available
    if avail is None or not math.isfinite(nbytes):
        return
    if nbytes > MEMORY_FRACTION * avail:
        raise BudgetError(f"{what} would hold about {format_bytes(nbytes)} ({factors}), beyond "
                          f"{MEMORY_FRACTION:.0%} of the {format_bytes(avail)} this machine has free"
                          + (f"; {hint}" if hint else ""))


def check_time(what: str, seconds: float, budget: float | None, factors: str, hint: str = "",
               force_flag: str | None = "--force") -> None:
    """``BudgetError`` when the estimate ``seconds`` exceeds ``budget`` [s] (None: no limit); the message names
    the ``--budget`` that fits and ``force_flag`` where the command has one that lifts the limit."""
    if budget is not None and seconds > budget:
        force = f" (or {force_flag})" if force_flag else ""
        raise BudgetError(f"{what} would take about {format_duration(seconds)} ({factors}), beyond the budget of "
                          f"{format_duration(budget)}; give --budget {_ceil_duration(seconds)}{force} to run it"
                          + (f", or {hint}" if hint else ""))


def _ceil_duration(s: float) -> str:
    for unit, size in (("h", 3600), ("min", 60)):
        if s >= size:
            return f'"{math.ceil(s / size * 1.2)} {unit}"'
    return f'"{math.ceil(s * 1.2)} s"'
