"""Exception types of pneuforce.

Each subclasses a builtin so that callers may catch either the specific type or
the builtin one (the python-control convention).
"""

from __future__ import annotations

import difflib

__all__ = ["PneuforceError", "Terminated", "InputError", "ParameterError", "SimulationError", "OperatingPointError",
           "JobSpecError", "suggest", "renamed", "why_not_a_file"]


class PneuforceError(Exception):
    """Base class of every error raised on purpose by pneuforce."""


def suggest(key, allowed, n: int = 1) -> str:
    """``"; did you mean 'x'?"`` for the closest allowed spellings of ``key`` (difflib ratio >= 0.6), or ``""``.

    The one close-match suggester of the toolkit's messages (spec keys, kinds, choices, units).
    """
    close = difflib.get_close_matches(str(key), [str(a) for a in allowed], n=n, cutoff=0.6)
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""


def renamed(old: str, new: str, old_value, new_value, where: str, stacklevel: int = 3):
    """The value of an argument given under its new name ``new`` or, for one release, its old name ``old``
    (with a ``DeprecationWarning``; docs/conventions.md U2). Both given: ``InputError``."""
    import warnings

    if old_value is None:
        return new_value
    if new_value is not None:
        raise InputError(f"{where}: give {new} (or its old name {old}), not both")
    warnings.warn(f"{where}: {old} is now called {new}; the old name goes in the next release", DeprecationWarning,
                  stacklevel=stacklevel)
    return old_value


class InputError(PneuforceError, ValueError):
    """A value given to a function or a command is malformed, of the wrong kind or out of its range.

    The command line shows it as one line and exits with status 2; any other exception is a bug and is
    shown with its traceback (docs/conventions.md U4).
    """


class ParameterError(PneuforceError, ValueError):
    """A bench file or parameter value is missing, unknown, mistyped or out of range.

    The message names the file (when there is one), the key, the value, the unit and
    the allowed range.
    """

    def __init__(self, message: str, *, key: str | None = None, source: str | None = None):
        self.key = key
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__(prefix + message)


class SimulationError(PneuforceError, RuntimeError):
    """The integrator failed.

    Attributes
    ----------
    t_fail : float
        Last time [s] the integration reached successfully.
    state : dict
        The state at ``t_fail`` in SI units, keyed by state name.
    partial : SimulationResult or None
        Everything computed up to ``t_fail``.
    """

    def __init__(self, message: str, *, t_fail: float, state: dict, partial=None):
        self.t_fail = t_fail
        self.state = state
        self.partial = partial
        super().__init__(message)


class OperatingPointError(PneuforceError, ValueError):
    """No operating point exists for the request (or the solver could not find one)."""


class JobSpecError(PneuforceError, ValueError):
    """A job spec in ``synthesis/`` is malformed."""


class Terminated(KeyboardInterrupt):
    """SIGTERM received by the command line: raised where the process stands, so that every write in progress
    is abandoned as an interrupt's is (the temporary files removed, the old outputs left whole; docs U7)."""

    def __init__(self, signum: int = 15):
        super().__init__(f"stopped by signal {signum}")
        self.signum = signum


def why_not_a_file(path) -> str | None:
    """Why ``path`` cannot be read as an input file ("does not exist", "is a folder", "is not a regular file
    (a device or a pipe)"), or None when it can: the one wording of every reader's refusal."""
    import os
    import stat

    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "does not exist"
    except NotADirectoryError:
        return "does not exist (a part of its path is a file)"
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    if not stat.S_ISREG(mode):
        return "is not a regular file (a device or a pipe)"
    return None
