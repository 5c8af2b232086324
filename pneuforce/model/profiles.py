"""Test profiles of a load simulation: the actuator's motion and the force to apply, as signals.

Motions (:class:`~pneuforce.model.signals.RodMotion`): a sine sweep, jerk-limited S-curve point-to-point
moves (:func:`scurve_moves`), and a measured trajectory from CSV or Parquet (:func:`read_trajectory`),
whose speed and acceleration, when the file does not give them, come from a Savitzky-Golay smoothing
differentiator (scipy's ``savgol_filter``: a local cubic least-squares fit, differentiated; it trades
noise for a delay-free estimate, unlike a filtered difference). Forces: constant, from a file
(:func:`read_force`), or emulating a stiffness or a spring-damper attached to the rod
(:class:`RodCoupledForce`, ``F = F_0 - k x - c v``: what aircraft actuator benches emulate).

Every profile is a CasADi expression of time with its values as parameters, like every other signal.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..budget import MAX_SAMPLES
from ..errors import InputError, why_not_a_file
from .sampled import DEFAULT_INTERPOLATION, EXACT
from .signals import RodMotion, Sampled, SampledMixin, Signal

__all__ = ["RodSineSweep", "RodSampled", "RodPieces", "RodCoupledForce", "scurve_moves", "read_trajectory",
           "read_force", "ProfileError"]


class ProfileError(InputError):
    """A profile file or description is unusable; the message names the file and the field."""


@dataclass(frozen=True)
class RodSineSweep(RodMotion):
    """``x = offset + amplitude env(t) sin(phi(t))``, the frequency rising linearly from ``f0`` to ``f1`` [Hz]
    over ``duration`` [s] (held after), faded in over ``ramp`` [s]; speed and acceleration by differentiation."""

    amplitude: float = 0.01
    f0: float = 0.5
    f1: float = 10.0
    duration: float = 10.0
    offset: float = 0.0
    ramp: float = 0.2
    param_names = ("amplitude", "f0", "f1", "duration", "offset", "ramp")

    def exprs(self, t, theta):
        A, f0, f1, T, off, ramp = (theta[k] for k in range(6))
        # the chirp up to and including T (left-continuous there), the held frequency after: the acceleration steps
        # by A 2 pi (f1 - f0)/T cos(phi) at T, and a period ending at T -- a run as long as its sweep -- must see the
        # chirp's own derivatives at its end (fmin's derivative at t = T is the mean of both sides: the last sample
        # period then met a jump at its last stage, which neither Radau nor IDAS could step onto; issue 43)
        tc = ca.if_else(t <= T, t, T)
        phase = 2 * math.pi * (f0 * tc + 0.5 * (f1 - f0) / T * tc**2) + 2 * math.pi * f1 * (t - tc)
        # a C2 fade-in (6 s^5 - 15 s^4 + 10 s^3): the acceleration stays continuous, so the algebraic force
        # of Eq. (6) has no jump for the integrator to stop at
        s = ca.fmin(ca.fmax(t / ca.fmax(ramp, 1e-9), 0.0), 1.0)
        x = off + A * s**3 * (10.0 - 15.0 * s + 6.0 * s**2) * ca.sin(phase)
        v = ca.jacobian(x, t)
        return x, v, ca.jacobian(v, t)


class _SampledMotion(SampledMixin, RodMotion):
    """What a sampled rod motion is to the plant: its position, speed and acceleration from the integrator's
    piecewise input (docs/signals.md S1), never from parameters."""

    def sampled_exprs(self, t, w):
        return tuple(self.samples.expressions(t, w))

    def exprs(self, t, theta):
        raise TypeError("a sampled motion is an expression of the integrator's input too: use Scenario.input_exprs")

    def evaluate(self, t) -> np.ndarray:
        return self.samples.evaluate(t)

    def shifted(self, dt: float):
        """The same motion ``dt`` [s] later (its samples' times moved, the same values and reconstruction): what a
        sensor ``dt`` late reports, exactly (docs/signals.md S4)."""
        return dataclasses.replace(self, t=tuple((np.asarray(self.t, float) + float(dt)).tolist()))


@dataclass(frozen=True)
class RodSampled(_SampledMotion):
    """A sampled motion: position, speed and acceleration at times ``t``, each rebuilt between the samples by
    ``interpolation`` (docs/signals.md S2: ``linear`` by default, as the S-curve generator's exact samples want;
    ``spline`` for a measured trajectory); the integrator's piecewise input, not parameters (S1)."""

    t: tuple = ()
    x: tuple = ()
    v: tuple = ()
    a: tuple = ()
    interpolation: str = DEFAULT_INTERPOLATION["generated"]

    def __post_init__(self):
        arrs = [np.asarray(getattr(self, k), float) for k in ("t", "x", "v", "a")]
        if arrs[0].ndim != 1 or arrs[0].size < 2 or any(a.shape != arrs[0].shape for a in arrs):
            sizes = ", ".join(f"{k} {a.size}" for k, a in zip(("t", "x", "v", "a"), arrs, strict=True))
            raise ProfileError(f"a sampled motion needs t, x, v, a of one length >= 2 (got {sizes})")
        if np.any(np.diff(arrs[0]) <= 0) or not all(np.all(np.isfinite(a)) for a in arrs):
            raise ProfileError("a sampled motion needs strictly increasing times and finite values")
        for k, a in zip(("t", "x", "v", "a"), arrs, strict=True):
            object.__setattr__(self, k, tuple(a.tolist()))
        try:
            self.samples  # noqa: B018 - the interpolation checked now
        except ValueError as exc:
            raise ProfileError(f"sampled motion: {exc}") from None

    def _channels(self):
        return [self.x, self.v, self.a]


@dataclass(frozen=True)
class RodPieces(_SampledMotion):
    """A motion given as its own polynomial pieces between knots ``t`` (the S-curve generator's: a constant jerk on
    each piece, so position, speed and acceleration are exact cubics, quadratics and lines): ``pieces[c][k][j]``
    the coefficient of ``tau^k`` of channel ``c`` (x, v, a) on piece ``j``. The integrator sees the knots only,
    not a sample every millisecond (docs/signals.md S1)."""

    t: tuple = ()
    pieces: tuple = ()
    interpolation: str = EXACT

    def __post_init__(self):
        try:
            self.samples  # noqa: B018
        except ValueError as exc:
            raise ProfileError(f"S-curve: {exc}") from None

    def _make_samples(self):
        from .sampled import PiecewiseSamples

        return PiecewiseSamples(self.t, None, EXACT, pieces=self.pieces)

    @property
    def ends_at(self) -> float:
        """When the last move ends [s]: the end of the last piece that moves (a dwell after it is not a move)."""
        v = np.asarray(self.pieces[1], float)  # speed coefficients (powers of tau) x pieces
        moving = np.flatnonzero(np.any(np.abs(v) > 1e-15, axis=0))
        return float(self.t[moving[-1] + 1]) if moving.size else float(self.t[0])

    @property
    def holds_at_rest(self) -> bool:
        """Whether the motion ends at rest, so that holding its end after the last knot is the motion itself."""
        end = self.samples.values[:, -1]
        return bool(abs(end[1]) < 1e-12 and abs(end[2]) < 1e-9)


@dataclass(frozen=True)
class RodCoupledForce(Signal):
    """A force that emulates a spring-damper on the rod: ``F_0 - k x - c v`` [N] (``c = 0``: a stiffness)."""

    F_0: float = 0.0
    k: float = 0.0
    c: float = 0.0
    param_names = ("F_0", "k", "c")

    def expr(self, t, theta):  # the rod still at x = 0
        return theta[0] + 0.0 * t

    def coupled_expr(self, t, theta, x, v, a):
        return theta[0] - theta[1] * x - theta[2] * v


def _scurve(distance: float, v_max: float, a_max: float, j_max: float):
    """Durations ``(Tj, Ta, Tv)`` of a rest-to-rest jerk-limited move and the peak speed it reaches.

    Jerk ``+-j_max`` for ``Tj``, acceleration ``a_max`` held for ``Ta - 2 Tj``, cruise for ``Tv`` (the
    double-S of Biagiotti and Melchiorri, *Trajectory Planning for Automatic Machines and Robots*, 2008,
    sec. 3.4, zero boundary speed and acceleration); the peak speed is lowered by bisection when the
    distance is too short to reach ``v_max``.
    """
    def times(v):
        if v * j_max >= a_max**2:
            Tj = a_max / j_max
            Ta = Tj + v / a_max
        else:
            Tj = math.sqrt(v / j_max)
            Ta = 2 * Tj
        return Tj, Ta, distance / v - Ta

    Tj, Ta, Tv = times(v_max)
    v = v_max
    if Tv < 0:
        lo, hi = 0.0, v_max
        for _ in range(80):
            v = 0.5 * (lo + hi)
            lo, hi = (v, hi) if times(v)[2] >= 0 else (lo, v)
        v = lo
        Tj, Ta, Tv = times(v)
        Tv = max(Tv, 0.0)
    return Tj, Ta, Tv, v


def scurve_moves(points, v_max: float, a_max: float, j_max: float, dwell: float = 0.2, dt: float = 1e-3):
    """Point-to-point moves through ``points`` [m] with speed, acceleration and jerk limits, ``dwell`` [s]
    at each point; returns a :class:`RodPieces` (the jerk integrated exactly, one polynomial piece per segment;
    ``dt`` is no longer used)."""
    pts = [float(p) for p in points]
    for name, val in (("v_max", v_max), ("a_max", a_max), ("j_max", j_max), ("dt", dt)):
        if not (math.isfinite(val) and val > 0):
            raise ProfileError(f"S-curve {name} = {val!r}: must be a finite number > 0")
    if len(pts) < 2:
        raise ProfileError("an S-curve needs at least two points")
    if not (math.isfinite(dwell) and dwell >= 0):
        raise ProfileError(f"S-curve dwell = {dwell!r} s: must be a finite number >= 0")
    segs = [(0.0, dwell)]  # (jerk, duration)
    for p0, p1 in zip(pts[:-1], pts[1:], strict=True):
        d = abs(p1 - p0)
        if d == 0:
            segs.append((0.0, dwell))
            continue
        Tj, Ta, Tv, _ = _scurve(d, v_max, a_max, j_max)
        s = math.copysign(1.0, p1 - p0)
        segs += [(s * j_max, Tj), (0.0, Ta - 2 * Tj), (-s * j_max, Tj), (0.0, Tv), (-s * j_max, Tj),
                 (0.0, Ta - 2 * Tj), (s * j_max, Tj), (0.0, dwell)]
    # integrate the piecewise-constant jerk exactly: each segment is one exact cubic piece
    segs = [(j, T) for j, T in segs if T > 0]
    knots_t, state = [0.0], [(pts[0], 0.0, 0.0)]
    for j, T in segs:
        x, v, a = state[-1]
        state.append((x + v * T + a * T**2 / 2 + j * T**3 / 6, v + a * T + j * T**2 / 2, a + j * T))
        knots_t.append(knots_t[-1] + T)
    jj = np.array([j for j, _ in segs])
    x0, v0, a0 = (np.array([st[i] for st in state[:-1]]) for i in range(3))
    z = np.zeros_like(jj)
    pieces = np.array([[x0, v0, a0 / 2, jj / 6], [v0, a0, jj / 2, z], [a0, jj, z, z]])
    return RodPieces(tuple(knots_t), tuple(map(lambda c: tuple(map(tuple, c)), pieces)))


def _read_table(path, kind: str):
    import pandas as pd

    from ..units import header_columns

    p = Path(path)
    why = why_not_a_file(p)
    if why:
        raise ProfileError(f"{kind} file {str(p)!r} {why}")
    try:
        df = pd.read_parquet(p) if p.suffix.lower() == ".parquet" else pd.read_csv(p, comment="#")  # R1 headers
        cols = header_columns(df.columns)
    except Exception as exc:  # pandas raises many kinds for a malformed file; the message says which
        raise ProfileError(f"{p}: cannot read the {kind} table: {exc}") from None
    if len(df) > MAX_SAMPLES:
        raise ProfileError(f"{p}: {len(df):,} rows of a {kind} file are beyond the {MAX_SAMPLES:,} a run holds; "
                           "decimate it (the motion needs no more than a few samples per ms)")
    return p, df, cols


def _column(p, df, cols, name: str, si: str) -> np.ndarray:
    from ..units import column_to_si

    col, unit = cols[name]
    try:
        return column_to_si(df[col].to_numpy(dtype=float), unit, si)
    except ValueError as exc:
        raise ProfileError(f"{p}: column {col!r}: {exc}") from None


def _time(p, df, cols) -> np.ndarray:
    if "t" not in cols:
        raise ProfileError(f"{p}: no time column 't' (columns: {', '.join(map(str, df.columns))})")
    t = _column(p, df, cols, "t", "s")
    if t.size < 5:
        raise ProfileError(f"{p}: {t.size} samples; a profile needs at least 5")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        k = int(np.argmax(~(np.diff(t) > 0))) if np.any(np.diff(t) <= 0) else 0
        raise ProfileError(f"{p}: the time column must be finite and strictly increasing (row {k + 1}: "
                           f"t = {t[k]!r} then {t[min(k + 1, t.size - 1)]!r} s)")
    return t - t[0]


def read_trajectory(path, dt: float | None = None, window: float = 0.02,
                    interpolation: str = DEFAULT_INTERPOLATION["motion"]) -> RodSampled:
    """A measured rod trajectory: columns ``t``, ``x_rod``, optional ``v_rod``, ``a_rod``, units in the header
    (``x_rod [mm]``) or SI. Resampled uniformly at ``dt`` [s] (default: the median sample step); the speed and
    acceleration, when absent, by a Savitzky-Golay differentiator (cubic, ``window`` [s] wide), and the position then
    from the same fit; rebuilt between samples by ``interpolation`` (docs/signals.md S2)."""
    from scipy.signal import savgol_filter

    p, df, cols = _read_table(path, "trajectory")
    t = _time(p, df, cols)
    if "x_rod" not in cols:
        raise ProfileError(f"{p}: no column 'x_rod' (columns: {', '.join(map(str, df.columns))})")
    x = _column(p, df, cols, "x_rod", "m")
    if not np.all(np.isfinite(x)):
        raise ProfileError(f"{p}: x_rod has {int((~np.isfinite(x)).sum())} missing or non-finite values")
    # the median step to 12 digits (0.001, not 0.000999999999998), the grid as multiples of it: sample times that
    # fall on an output grid of the same step instead of drifting off it by rounding
    step = float(f"{np.median(np.diff(t)):.12g}") if dt is None else float(dt)
    tu = np.arange(int(np.floor(t[-1] / step + 0.5)) + 1) * step
    xu = np.interp(tu, t, x)
    n = max(5, int(round(window / step)) | 1)
    if n > tu.size:
        raise ProfileError(f"{p}: {tu.size} samples are fewer than the {n} of the differentiator's window")
    v = (np.interp(tu, t, _column(p, df, cols, "v_rod", "m/s")) if "v_rod" in cols
         else savgol_filter(xu, n, 3, deriv=1, delta=step))
    a = (np.interp(tu, t, _column(p, df, cols, "a_rod", "m/s^2")) if "a_rod" in cols
         else savgol_filter(xu, n, 3, deriv=2, delta=step))
    if "v_rod" not in cols:
        # the position from the same local cubic fit as its derivatives: one motion, not a smooth speed beside a
        # position that keeps the sensor's noise (which the chambers' volumes would otherwise follow sample by
        # sample, docs/signals.md S2)
        xu = savgol_filter(xu, n, 3, deriv=0)
    return RodSampled(tu, xu, v, a, interpolation)  # arrays: made tuples of floats once, by RodSampled


def read_force(path, interpolation: str = DEFAULT_INTERPOLATION["setpoint"]) -> Sampled:
    """A force setpoint from a file: columns ``t`` and ``F_set`` (units in the header, SI by default), held between
    samples by default as a digital controller plays it (``interpolation``, docs/signals.md S2)."""
    p, df, cols = _read_table(path, "force")
    t = _time(p, df, cols)
    if "F_set" not in cols:
        raise ProfileError(f"{p}: no column 'F_set' (columns: {', '.join(map(str, df.columns))})")
    F = _column(p, df, cols, "F_set", "N")
    if not np.all(np.isfinite(F)):
        raise ProfileError(f"{p}: F_set has missing or non-finite values")
    return Sampled(t=t, values=F, interpolation=interpolation)
