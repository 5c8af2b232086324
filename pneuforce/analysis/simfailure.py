"""Where a failed simulation stopped: the last output time IDAS reaches, the state there and the partial result.

The failure path of :func:`pneuforce.analysis.simulate.simulate`, kept apart from the run itself: the
bisection that finds how far IDAS got, the partial result and the error that names the time and the state.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from ..model.sampled import integration_grid
from .simresult import SimulationResult, outputs_on_grid

__all__ = ["locate_failure", "idas_reason", "raise_failed"]

_TAGS = ("IDA_TOO_MUCH_WORK", "IDA_CONV_FAIL", "IDA_ERR_FAIL", "IDA_REP_RES_ERR", "IDA_RES_FAIL",
         "IDA_LSETUP_FAIL", "IDA_LSOLVE_FAIL", "IDA_CONSTR_FAIL", "IDA_TOO_MUCH_ACC", "non-finite")


def idas_reason(exc: BaseException) -> str:
    """IDAS's return flag named in ``exc`` (or the message's last line)."""
    text = str(exc)
    for tag in _TAGS:
        if tag in text:
            return tag
    return text.splitlines()[-1] if text else type(exc).__name__


def locate_failure(plant, scenario, theta, t, x_init, z_init, p, tols, bench, exc, inputs_fun, wall, build, ff,
                   before=None):
    """Find the last output time IDAS reaches and raise SimulationError with the partial result.

    IDAS is restarted from ``t[0]`` (``x_init``, ``z_init``) over prefixes of the output grid ``t`` (bisection,
    about log2(N) runs): the same steps are taken as in the failed run, so the prefix that succeeds is exactly what
    the failed run had computed. ``build(grid)``: the failed run's integrator over another grid (a prefix of its
    own); ``ff``: the run's feedforward Function (or None) for the outputs. ``before``: for a run integrated in
    pieces (docs/signals.md S3), ``(t_before, xs, zs)``, the output times before ``t[0]`` and the scaled states and
    algebraic variables the pieces that succeeded gave there; the partial result then starts at the run's start.
    """
    pf = np.concatenate([p, theta])
    x0s = x_init / plant.x_scale
    z0s = z_init / plant.z_scale if plant.nz else []
    tg, on_grid = integration_grid(t, scenario.knots())
    ug = scenario.integrator_u(tg) if scenario.n_u else None

    def run(k):  # integrate over t[0..k]; None on failure
        n = int(on_grid[k]) + 1
        try:
            integ = build(tg[:n])
            r = integ(x0=x0s, z0=z0s, p=pf, **({"u": ug[:, :n]} if scenario.n_u else {}))
        except RuntimeError:
            return None
        sel = np.searchsorted(tg[:n], t[: k + 1])
        xs = np.asarray(r["xf"])[:, sel]
        if not np.all(np.isfinite(xs)):
            return None
        return xs, (np.asarray(r["zf"])[:, sel] if plant.nz else np.zeros((0, xs.shape[1])))

    lo, hi, best = 0, t.size - 1, None  # t[lo] reachable, t[hi] not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        out = run(mid)
        if out is None:
            hi = mid
        else:
            lo, best = mid, out
    if best is None:
        xs, zs = x0s.reshape(-1, 1), np.asarray(z0s, float).reshape(-1, 1) if plant.nz else np.zeros((0, 1))
    else:
        xs, zs = best
    tp = t[: lo + 1]
    if before is not None:
        tb, xb, zb = before
        tp, xs, zs = np.concatenate([tb, tp]), np.hstack([xb, xs]), np.hstack([zb, zs])
    raise_failed(plant, scenario, theta, p, bench, tp, xs, zs, inputs_fun, ff, wall, float(t[lo + 1]), exc, "IDAS")


def raise_failed(plant, scenario, theta, p, bench, tp, xs, zs, inputs_fun, ff, wall, t_next, exc, who):
    """Raise SimulationError for a run that reached the output times ``tp`` (the scaled states ``xs`` and algebraic
    variables ``zs`` there) and failed before ``t_next``:
    the partial result, the last state reached and the integrator's reason (``who``: which integrator)."""
    if not tp.size:  # nothing reached: the partial result is empty
        raise SimulationError(f"{who} failed before t = {t_next:.6g} s ({idas_reason(exc)})", t_fail=float("nan"),
                              state={}, partial=None) from exc
    sig = outputs_on_grid(plant, xs, zs, tp, theta, p, inputs_fun, ff, scenario.u_columns(tp))
    partial = SimulationResult(tp, sig, bench, scenario, wall, complete=False)
    state = {name: float(sig[name][-1]) for name in plant.state_names}
    shown = ", ".join(f"{k} = {v:.6g}" for k, v in state.items())
    raise SimulationError(
        f"{who} failed between t = {tp[-1]:.6g} s and t = {t_next:.6g} s ({idas_reason(exc)}); "
        f"last state reached: {shown}",
        t_fail=float(tp[-1]), state=state, partial=partial,
    ) from exc
