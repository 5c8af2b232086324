"""Sampled signals: samples, the rule that rebuilds the signal between them, and how they reach the integrator.

A sampled signal (a recorded setpoint, a measured trajectory, the output of the S-curve generator) is a
piecewise polynomial in the local time ``tau = t - t_j`` of the sample interval ``[t_j, t_j+1)`` that holds
``t``. Its coefficients are not parameters of the DAE and not constants baked into it: they are the
integrator's piecewise inputs (CasADi's ``u``), one column per output interval, so the DAE has the same size
whether the signal has ten samples or a million, and one integrator build serves every recording of one shape
(docs/signals.md S1). The integrator's grid holds every sample time, so each of its intervals lies inside one
sample interval and the polynomial is exact there: a held step is a step, a linear ramp a ramp.

Reconstructions (docs/signals.md S2):

* ``zoh``: each sample held until the next (a digital controller's setpoint, the paper's bench at a fixed rate);
* ``linear``: straight lines between samples (breakpoints of a profile);
* ``spline``: the interpolating cubic spline with not-a-knot ends (scipy's ``CubicSpline``; C2, so the integrator
  meets no kink at a sample; a measured physical motion). It equals CasADi's ``bspline`` interpolant, which
  recordings used before, to rounding.

Before the first sample and after the last the signal holds the end value (a caller that must not extrapolate,
a rod motion for one, refuses a span the samples do not cover: :func:`check_span`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import InputError
from ..fastcall import on_columns
from ..threads import built_once

__all__ = ["EXACT", "INTERPOLATIONS", "DEFAULT_INTERPOLATION", "check_interpolation", "PiecewiseSamples", "check_span",
           "integration_grid", "SampledSpanError"]

#: each reconstruction and the degree of its polynomial pieces
INTERPOLATIONS = {"zoh": 0, "linear": 1, "spline": 3}
#: not a reconstruction but a signal given as its own polynomial pieces (the S-curve generator's): degree 3
EXACT = "exact"

#: the default per kind of signal, with the reason in docs/signals.md S2
DEFAULT_INTERPOLATION = {
    "setpoint": "zoh",        # a recorded F_set or V_ref: a digital controller holds it between samples
    "breakpoints": "linear",  # a profile given by points (an MPC spec's sampled setpoint, a force file)
    "motion": "spline",       # a measured rod trajectory: a physical motion, smooth between its samples
    "generated": "linear",    # an S-curve's exact samples of position, speed and acceleration
}


class SampledSpanError(InputError):
    """A sampled signal does not cover the span asked of it."""


def check_interpolation(kind, where: str = "interpolation") -> str:
    """``kind`` if it names a reconstruction, else a ValueError naming ``where`` and the choices."""
    if not isinstance(kind, str) or kind not in INTERPOLATIONS:
        raise InputError(f"{where} = {kind!r}: one of {', '.join(INTERPOLATIONS)}")
    return str(kind)


class PiecewiseSamples:
    """Channels sampled at common times, rebuilt by one reconstruction, as per-interval polynomial coefficients.

    ``coef[c, k, j]`` is the coefficient of ``tau^k`` of channel ``c`` on the interval ``j`` (``j = 0`` the hold
    before the first sample, ``1..n-1`` the sample intervals, ``n`` the hold after the last).
    """

    def __init__(self, t, values, interpolation: str, pieces=None):
        if interpolation == EXACT:
            self._init_pieces(t, pieces)
            return
        t = np.asarray(t, dtype=float)
        v = np.atleast_2d(np.asarray(values, dtype=float))
        if t.ndim != 1 or t.size < 2 or v.shape[1] != t.size:
            raise InputError(f"sampled signal: {t.size} times and values of shape {v.shape}; a sampled signal "
                             "needs one time per sample and at least two samples")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            k = int(np.argmax(~(np.diff(t) > 0))) if t.size > 1 else 0
            raise InputError(f"sampled signal: the times must be finite and strictly increasing (sample {k}: "
                             f"t = {t[k]!r} s, then {t[min(k + 1, t.size - 1)]!r} s)")
        if not np.all(np.isfinite(v)):
            c, k = np.argwhere(~np.isfinite(v))[0]
            raise InputError(f"sampled signal: channel {c} is not finite at t = {t[k]:.6g} s")
        self.t, self.values = t, v
        self.interpolation = check_interpolation(interpolation)
        self.degree = INTERPOLATIONS[self.interpolation]
        self.coef = self._coefficients()
        self._limits()

    def _init_pieces(self, t, pieces):
        """Knots ``t`` (n) and ``pieces[c][k][j]``: channel ``c``'s coefficient of ``tau^k`` on ``[t_j, t_j+1)``
        (n - 1 pieces, k = 0..3); held at the end values of the last piece beyond it."""
        t = np.asarray(t, float)
        c = np.asarray(pieces, float)
        if t.ndim != 1 or t.size < 2 or c.ndim != 3 or c.shape[1] != 4 or c.shape[2] != t.size - 1:
            raise InputError(f"exact pieces: {t.size} knots and coefficients of shape {c.shape}; expected "
                             f"(channels, 4, {t.size - 1})")
        if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(c)):
            raise InputError("exact pieces: the knots must increase strictly and the coefficients be finite")
        self.t, self.interpolation, self.degree = t, EXACT, 3
        h = np.diff(t)[-1]
        end = c[:, 0, -1] + h * (c[:, 1, -1] + h * (c[:, 2, -1] + h * c[:, 3, -1]))
        self.values = np.concatenate([c[:, 0, :], end[:, None]], axis=1)
        coef = np.zeros((c.shape[0], 4, t.size + 1))
        coef[:, 0, 0] = c[:, 0, 0]
        coef[:, :, 1:t.size] = c
        coef[:, 0, t.size] = end
        self.coef = coef
        self._limits()

    def _limits(self):
        #: where the integrator must stop: at every sample (a change of the input column)
        self.stops = self.t
        #: the longest step the integrator may take over this signal (docs/signals.md S1): half the shortest sample
        #: interval for a spline, whose shape between the samples (it rings after a held step, and is zero at every
        #: sample where the data are) an error test that evaluates only at the samples would never see; no limit
        #: for the others, whose pieces are exact between the stops
        self.max_step = 0.5 * float(np.min(np.diff(self.t))) if self.interpolation == "spline" else math.inf

    @property
    def n_channels(self) -> int:
        return self.values.shape[0]

    @property
    def width(self) -> int:
        """Entries of the integrator input per column: the piece's start time, then its coefficients channel by
        channel."""
        return 1 + self.n_channels * (self.degree + 1)

    @property
    def span(self) -> tuple[float, float]:
        return float(self.t[0]), float(self.t[-1])

    def _coefficients(self) -> np.ndarray:
        n, d, v = self.t.size, self.degree, self.values
        coef = np.zeros((self.n_channels, d + 1, n + 1))
        coef[:, 0, 0] = v[:, 0]
        coef[:, 0, n] = v[:, -1]
        if d == 0:
            coef[:, 0, 1:n] = v[:, :-1]
        elif d == 1:
            coef[:, 0, 1:n] = v[:, :-1]
            coef[:, 1, 1:n] = np.diff(v, axis=1) / np.diff(self.t)
        else:
            from scipy.interpolate import CubicSpline

            # two samples: not-a-knot has no interior knot; scipy then fits the line through them
            cs = CubicSpline(self.t, v, axis=1, bc_type="not-a-knot")
            # scipy: c[m, j, ch] multiplies tau^(3 - m)
            c = np.asarray(cs.c)
            for k in range(4):
                coef[:, k, 1:n] = c[3 - k].T
        return coef

    def interval(self, times, right: bool = True) -> np.ndarray:
        """The interval index (0: before the first sample, n: after the last) of each time; ``right``: a time on
        a sample belongs to the interval it starts (the value a held sample takes there)."""
        return np.searchsorted(self.t, np.asarray(times, float), side="right" if right else "left")

    def columns(self, times, right: bool = True) -> np.ndarray:
        """The integrator-input column at each time: ``width`` rows, the start time of the piece that holds it,
        then channel by channel the piece's coefficients (lowest power first)."""
        j = self.interval(times, right)
        start = np.concatenate([[self.t[0]], self.t])[j]  # interval 0 (the hold before) starts at the first sample
        return np.vstack([start[None, :]] + [self.coef[c][:, j] for c in range(self.n_channels)])

    def expressions(self, t, w) -> list:
        """Each channel as a CasADi expression of time ``t`` and of this signal's input column ``w``."""
        return piece_expressions(t, w, self.degree, self.n_channels)

    def evaluate(self, times) -> np.ndarray:
        """The channels at ``times`` [s] (channels x times), through the same CasADi expressions."""
        times = np.atleast_1d(np.asarray(times, float))
        return on_columns(_channel_function(self.degree, self.n_channels), times.reshape(1, -1), self.columns(times))


def piece_expressions(t, w, degree: int, n_channels: int) -> list:
    """The channels of one input column ``w`` (the piece's start time, then each channel's ``degree + 1``
    coefficients, lowest power first) as CasADi expressions of ``t``: the piece's polynomial in ``tau = t - w[0]``,
    in Horner form. The one place a sampled signal becomes an expression (docs/signals.md S1)."""
    tau = t - w[0]
    out, k = [], 1
    for _ in range(n_channels):
        c = [w[k + i] for i in range(degree + 1)]
        e = c[-1]
        for ci in reversed(c[:-1]):
            e = ci + tau * e
        out.append(e + 0.0 * tau)
        k += degree + 1
    return out


@built_once(maxsize=16)
def _channel_function(degree: int, n_channels: int) -> ca.Function:
    """``(t, w) -> channels`` of a piecewise signal of this degree and channel count (built once per shape)."""
    ts, w = ca.SX.sym("t"), ca.SX.sym("w", 1 + n_channels * (degree + 1))
    return ca.Function("sampled", [ts, w], [ca.vertcat(*piece_expressions(ts, w, degree, n_channels))])


def check_span(t0: float, t1: float, span: tuple[float, float], what: str) -> None:
    """Refuse a sampled signal whose samples begin after ``t0`` or end before ``t1`` [s], naming both spans."""
    tol = 1e-9 * max(1.0, abs(t1))
    if span[0] > t0 + tol or span[1] < t1 - tol:
        raise SampledSpanError(f"{what} covers [{span[0]:.6g}, {span[1]:.6g}] s; the run asks for [{t0:.6g}, "
                               f"{t1:.6g}] s: give samples over the whole span, or shorten the run to end by "
                               f"{span[1]:.6g} s")


#: stops closer than this [s] are one stop of the integration grid
KNOT_MERGE = 1e-9


def integration_grid(t_out: np.ndarray, knots) -> tuple[np.ndarray, np.ndarray]:
    """The integrator's grid: the output times and every stop of the sampled signals (``knots``: their samples,
    :attr:`PiecewiseSamples.stops`) strictly inside them. A knot within 1e-6 of an output interval's length from
    an output time is that time (the rounding of a resampled grid, never a sample of its own), and knots within
    :data:`KNOT_MERGE` of each other are one. Returns the grid
    and the output indices."""
    t_out = np.asarray(t_out, float)
    if knots is None or len(knots) == 0:
        return t_out, np.arange(t_out.size)
    kn = np.unique(np.asarray(knots, float))
    kn = kn[(kn > t_out[0]) & (kn < t_out[-1])]
    # stops of two signals that coincide to rounding (a late copy shifted by whole samples, docs/signals.md S4) are
    # one stop, not an interval of 1e-16 s for IDAS to step across
    kn = kn[np.concatenate([[True], np.diff(kn) > KNOT_MERGE])] if kn.size else kn
    if kn.size:
        step = np.diff(t_out)
        near = np.searchsorted(t_out, kn)
        lo = np.abs(kn - t_out[np.clip(near - 1, 0, t_out.size - 1)])
        hi = np.abs(kn - t_out[np.clip(near, 0, t_out.size - 1)])
        tol = 1e-6 * step[np.clip(near - 1, 0, step.size - 1)]  # float drift of a resampled grid, not a sample
        kn = kn[(np.minimum(lo, hi) > tol)]
    if not kn.size:
        return t_out, np.arange(t_out.size)
    grid = np.union1d(t_out, kn)
    return grid, np.searchsorted(grid, t_out)
