"""What a calibration may be asked: the parameters it can move, the loss, the recordings, the priors.

Checked before any recording is simulated, by :func:`~pneuforce.analysis.calibrate.calibrate` and by the command
line's ``--fit`` (one home for the rules).
"""

from __future__ import annotations

from ..errors import InputError
from ..errors import suggest as near
from ..model.params import PARAM_NAMES, SPEC_BY_NAME

__all__ = ["CalibrationError", "check_fittable", "check_request"]


class CalibrationError(InputError):
    """A calibration that cannot be set up (unknown parameter, no usable channel, ...)."""


def check_fittable(name: str) -> None:
    """``CalibrationError`` unless ``name`` is a continuous bench parameter (one the fit can move)."""
    if name not in SPEC_BY_NAME:
        raise CalibrationError(f"cannot fit {name!r}: not a bench parameter{near(name, PARAM_NAMES)}")
    spec = SPEC_BY_NAME[name]
    if spec.integer:
        raise CalibrationError(f"cannot fit {name!r}: a whole number ({spec.description}, allowed {spec.lo:g} to "
                               f"{spec.hi:g}) sets the model's structure and has no derivative; fix it in the bench "
                               "file and fit a continuous parameter")


def check_request(names: list, loss: str, recordings: list, priors: dict) -> None:
    """``CalibrationError`` for a request that cannot be fitted: the names, the loss, the data, the priors."""
    if not names:
        raise CalibrationError("nothing to fit: name at least one parameter")
    for n in names:
        check_fittable(n)
    if len(set(names)) != len(names):
        raise CalibrationError(f"a parameter is named twice in {names}")
    if loss not in ("linear", "soft_l1", "huber", "cauchy", "arctan"):
        raise CalibrationError(f"loss = {loss!r}: linear, soft_l1, huber, cauchy or arctan")
    if not recordings:
        raise CalibrationError("no recording to fit")
    seen: dict = {}
    for r in recordings:  # the same data twice would count as two experiments and shrink the errors by sqrt 2
        sha = getattr(r, "sha256", "")
        if sha and sha in seen:
            raise CalibrationError(f"{r.path} and {seen[sha]} hold the same data (sha256 {sha[:12]}...): give each "
                                   "recording once")
        if sha:
            seen[sha] = r.path
    for k, v in priors.items():
        if k not in names:
            raise CalibrationError(f"a prior on {k!r}, which is not fitted")
        if not v > 0:
            raise CalibrationError(f"the prior spread of {k} must be positive, not {v!r}")
