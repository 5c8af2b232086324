"""Exception types of pneuforce.

Each subclasses a builtin so that callers may catch either the specific type or
the builtin one (the python-control convention).
"""

from __future__ import annotations

__all__ = ["PneuforceError", "ParameterError", "SimulationError", "OperatingPointError", "JobSpecError"]


class PneuforceError(Exception):
    """Base class of every error raised on purpose by pneuforce."""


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
