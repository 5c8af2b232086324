"""What a calibration may be asked: the parameters it can move, the loss, the recordings, the priors.

Checked before any recording is simulated, by :func:`~pneuforce.analysis.calibrate.calibrate` and by the command
line's ``--fit`` (one home for the rules).
"""

from __future__ import annotations

from ..errors import InputError
from ..errors import suggest as near
from ..model.params import PARAM_NAMES, SPEC_BY_NAME

__all__ = ["CalibrationError", "check_fittable", "check_request", "beyond_capacity"]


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


def beyond_capacity(bench, recordings, margin: float = 1.05) -> list[str]:
    """One line per recording whose force (the closed loop's ``F_set``, or the measured ``F_m``) lies beyond what
    the bench can produce at its stated parameters: the blocked-rod force with one chamber at ``P_s`` and the other
    at ``P_d``, each way, with ``margin`` for the load cell's noise and a stiff rod's dynamics. A fit to such data
    moves the parameters wherever the model best imitates an impossible force (``xi_n`` to 1e-9 was seen), so its
    values are not written as ``fitted`` without ``--force`` (docs/calibration.md R8)."""
    import numpy as np

    from .operating import blocked_force

    push = blocked_force(bench, bench.P_s, bench.P_d)
    pull = blocked_force(bench, bench.P_d, bench.P_s)
    lo, hi = min(push, pull), max(push, pull)
    out = []
    for r in recordings:
        if not hasattr(r, "loop"):  # a measured frequency response: no force samples to hold against the capacity
            continue
        for name, data in (("F_set", r.command if r.loop == "closed" else None), ("F_m", r.channels.get("F_m"))):
            if data is None or not np.any(np.isfinite(data)):
                continue
            f_max, f_min = float(np.nanmax(data)), float(np.nanmin(data))
            if f_max > margin * hi or f_min < margin * lo:
                worst = f_max if f_max / hi >= f_min / lo else f_min
                ratio = worst / (hi if worst > 0 else lo)
                out.append(f"{r.path}: {name} reaches {worst:.4g} N, {ratio:.3g}x what bench {bench.name!r} can "
                           f"produce (its stall forces {lo:.4g} .. {hi:.4g} N at P_s = {bench.P_s:g} Pa); the data are "
                           "not of this bench, or its supply or areas are wrong")
    return out
