"""What a run may allocate, checked before any work: one home for the toolkit's size limits (issue 26).

A run is refused when a product of its inputs -- samples = duration x rate, cases = the grid's lengths multiplied,
rows of a file -- goes beyond a documented limit, with one line that names the product, its factors and a change
that fits (:func:`check_count`). The limits are sized for a machine of a few GB: one million output samples of a
simulation or a recording (about 40 signals of 8 bytes: 0.3 GB), one hundred thousand cases of a sweep.
"""

from __future__ import annotations

from .errors import InputError

__all__ = ["BudgetError", "check_count", "MAX_SAMPLES", "MAX_CASES"]

#: output samples of one simulation, recording or trajectory at most
MAX_SAMPLES = 1_000_000
#: cases of one sweep at most
MAX_CASES = 100_000


class BudgetError(InputError):
    """A run whose size (samples, cases, rows) is beyond the toolkit's limit; the message names the factors."""


def check_count(what: str, count: float, limit: float, factors: str, hint: str = "") -> None:
    """``BudgetError`` when ``count`` (what, e.g. "samples") exceeds ``limit``: ``factors`` says how the count
    comes about (``"--duration 600 s x --rate 1e5 Hz"``), ``hint`` a change that fits."""
    if count > limit:
        raise BudgetError(f"{count:,.0f} {what} ({factors}) is beyond the {limit:,.0f} a run holds"
                          + (f"; {hint}" if hint else ""))
