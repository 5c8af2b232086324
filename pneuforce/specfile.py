"""Reading the toolkit's TOML spec files (job specs, MPC scenarios, load-simulation profiles): one way.

Every file kind refuses unknown tables and keys with a close-match suggestion, and names the file and
the table in each message; the readers of each kind (:mod:`pneuforce.batch.sweep`,
:mod:`pneuforce.control.mpc_runner`, :mod:`pneuforce.control.loadsim`) call these.
"""

from __future__ import annotations

import difflib
import tomllib
from pathlib import Path

from .errors import JobSpecError

__all__ = ["suggest", "check_keys", "read_toml"]


def suggest(key, allowed) -> str:
    """``"; did you mean 'x'?"`` for the closest allowed spelling, or ``""``."""
    close = difflib.get_close_matches(str(key), [str(a) for a in allowed], n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def check_keys(table, allowed, where: str, source: str) -> None:
    """``JobSpecError`` unless ``table`` is a table whose keys are all in ``allowed``."""
    if not isinstance(table, dict):
        raise JobSpecError(f"{source}: [{where}] must be a table, got {table!r}")
    for k in table:
        if k not in allowed:
            raise JobSpecError(f"{source}: unknown key {k!r} in [{where}]{suggest(k, allowed)} (allowed: "
                               f"{', '.join(sorted(map(str, allowed)))})")


def read_toml(path, kind: str) -> tuple[Path, dict]:
    """The parsed file, or ``JobSpecError`` saying that it is missing or not TOML."""
    p = Path(path)
    if not p.is_file():
        raise JobSpecError(f"{kind} {str(p)!r} does not exist")
    try:
        return p, tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise JobSpecError(f"{p}: not valid TOML: {exc}") from None
