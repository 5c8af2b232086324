"""Input signals of a simulation: setpoints, valve voltages and rod motion profiles.

Every signal is a CasADi expression of time ``t`` and of a small numeric parameter
vector ``theta``, so that one integrator, built once, serves every amplitude,
frequency or step size of the same kind of signal. ``Signal.evaluate`` gives the
numeric values through the same expression.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import InputError
from ..fastcall import on_columns
from .sampled import DEFAULT_INTERPOLATION, PiecewiseSamples, check_span

__all__ = ["check_events", "EVENT_FIELDS",
    "Signal", "Constant", "Step", "Sine", "Chirp", "Sampled",
    "RodMotion", "RodStill", "RodSine", "RodConstantSpeed", "Scenario", "smoothstep", "evaluate_on", "SampledMixin",
]


def evaluate_on(exprs, params, t, u_columns=None) -> np.ndarray:
    """``exprs(t, theta[, u])`` (CasADi) evaluated at the times ``t`` [s] for the values ``params``: rows x times.

    ``u_columns`` (entries x times): the sampled signals' input blocks at those times (:meth:`Scenario.u_columns`).
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    ts = ca.SX.sym("t")
    th = ca.SX.sym("theta", int(np.size(params)))
    theta = np.asarray(params, float).reshape(-1, 1)
    if u_columns is None or np.shape(u_columns)[0] == 0:
        return on_columns(ca.Function("signal", [ts, th], [exprs(ts, th)]), t.reshape(1, -1), theta)
    us = ca.SX.sym("u", int(np.shape(u_columns)[0]))
    return on_columns(ca.Function("signal", [ts, th, us], [exprs(ts, th, us)]), t.reshape(1, -1), theta,
                      np.asarray(u_columns, float))


def smoothstep(t, t0, tr):
    """A C1 ramp from 0 at ``t0`` to 1 at ``t0 + tr`` (``3 s^2 - 2 s^3``), as a CasADi expression."""
    s = ca.fmin(ca.fmax((t - t0) / tr, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


class Signal:
    """Base class: a scalar signal ``expr(t, theta)``."""

    #: names of the entries of ``theta``
    param_names: tuple[str, ...] = ()
    #: entries of the integrator's piecewise input (0: an analytic signal; see :class:`Sampled`)
    n_u: int = 0

    def params(self) -> np.ndarray:
        return np.array([float(getattr(self, k)) for k in self.param_names])

    def structure_key(self) -> tuple:
        """What decides the shape of the expression (not the parameter values)."""
        return (type(self).__name__,)

    def expr(self, t, theta):  # pragma: no cover - abstract
        raise NotImplementedError

    def initial_value(self) -> float:
        return float(self.evaluate(np.array([0.0]))[0])

    def evaluate(self, t) -> np.ndarray:
        """Numeric values at the times ``t`` [s]."""
        return evaluate_on(lambda ts, th: self.expr(ts, th), self.params(), t).ravel()


@dataclass(frozen=True)
class Constant(Signal):
    """A constant value."""

    value: float = 0.0
    param_names = ("value",)

    def expr(self, t, theta):
        return theta[0] + 0.0 * t


@dataclass(frozen=True)
class Step(Signal):
    """A step from ``initial`` to ``final`` at ``t_step`` [s], rising smoothly over ``t_rise`` [s].

    The rise is a C1 smoothstep (an ideal step is a discontinuity IDAS would have to
    find by step-size failure); ``t_rise`` defaults to 1 ms.
    """

    final: float = 1.0
    initial: float = 0.0
    t_step: float = 0.0
    t_rise: float = 1e-3
    param_names = ("initial", "final", "t_step", "t_rise")

    def __post_init__(self):
        if not self.t_rise > 0:
            raise InputError(f"t_rise = {self.t_rise!r} s: must be > 0")

    def expr(self, t, theta):
        return theta[0] + (theta[1] - theta[0]) * smoothstep(t, theta[2], theta[3])


@dataclass(frozen=True)
class Sine(Signal):
    """``offset + amplitude sin(omega (t - t_start))`` for ``t >= t_start`` [omega in rad/s].

    ``ramp`` [s] fades the amplitude in smoothly (0: none).
    """

    amplitude: float = 1.0
    omega: float = 1.0
    offset: float = 0.0
    t_start: float = 0.0
    ramp: float = 0.0
    param_names = ("amplitude", "omega", "offset", "t_start", "ramp")

    def expr(self, t, theta):
        amp, w, off, t0, ramp = (theta[k] for k in range(5))
        env = ca.if_else(ramp > 0, smoothstep(t, t0, ca.fmax(ramp, 1e-12)), ca.if_else(t >= t0, 1.0, 0.0))
        return off + amp * env * ca.sin(w * (t - t0))


@dataclass(frozen=True)
class Chirp(Signal):
    """Linear chirp from ``omega0`` to ``omega1`` [rad/s] over ``duration`` [s]."""

    amplitude: float = 1.0
    omega0: float = 1.0
    omega1: float = 100.0
    duration: float = 1.0
    offset: float = 0.0
    param_names = ("amplitude", "omega0", "omega1", "duration", "offset")

    def expr(self, t, theta):
        amp, w0, w1, T, off = (theta[k] for k in range(5))
        tc = ca.fmin(t, T)
        phase = w0 * tc + 0.5 * (w1 - w0) / T * tc**2
        return off + amp * ca.sin(phase)


class SampledMixin:
    """What a sampled signal adds: its samples as a :class:`~pneuforce.model.sampled.PiecewiseSamples`, handed to
    the integrator per interval (docs/signals.md S1); no parameters, and a structure that holds the
    reconstruction and the number of channels, never the sample times or values."""

    param_names: tuple = ()

    def params(self) -> np.ndarray:
        return np.zeros(0)

    def _make_samples(self) -> PiecewiseSamples:
        return PiecewiseSamples(self.t, self._channels(), self.interpolation)

    @property
    def samples(self) -> PiecewiseSamples:
        cached = self.__dict__.get("_samples")
        if cached is None:  # built once (a frozen dataclass: set past its guard)
            cached = self._make_samples()
            object.__setattr__(self, "_samples", cached)
        return cached

    @property
    def n_u(self) -> int:
        return self.samples.width

    def structure_key(self) -> tuple:
        return (type(self).__name__, self.interpolation, self.samples.n_channels)

    @property
    def span(self) -> tuple[float, float]:
        return self.samples.span

    def check_covers(self, t0: float, t1: float, what: str, hold_end: bool | None = None) -> None:
        """Refuse samples that begin after ``t0`` or end before ``t1`` [s] (docs/signals.md S2), naming both spans.
        ``hold_end``: the end may be held (default: only for a motion that ends at rest, which holding leaves
        itself; a held sampled motion would freeze its position while its speed stays)."""
        if hold_end is None:
            hold_end = getattr(self, "holds_at_rest", False)
        check_span(t0, min(t1, self.span[1]) if hold_end else t1, self.span, what)


@dataclass(frozen=True)
class Sampled(SampledMixin, Signal):
    """Samples ``values`` at times ``t`` [s], rebuilt between them by ``interpolation`` (``zoh``, ``linear``, the
    default for a profile given by breakpoints, or ``spline``; docs/signals.md S2); held at the ends."""

    t: tuple = ()
    values: tuple = ()
    interpolation: str = DEFAULT_INTERPOLATION["breakpoints"]

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if t.ndim != 1 or t.size < 2 or v.shape != t.shape:
            raise InputError("Sampled needs 1-D t and values of the same length >= 2")
        if np.any(np.diff(t) <= 0):
            raise InputError("Sampled t must be strictly increasing")
        if not np.all(np.isfinite(v)):
            raise InputError("Sampled values must be finite")
        object.__setattr__(self, "t", tuple(t.tolist()))
        object.__setattr__(self, "values", tuple(v.tolist()))
        self.samples  # noqa: B018 - checks the interpolation now, not at the first simulation

    def _channels(self):
        return [self.values]

    def sampled_expr(self, t, w):
        return self.samples.expressions(t, w)[0]

    def expr(self, t, theta):
        raise TypeError("a sampled signal is an expression of the integrator's input too: use Scenario.input_exprs")

    def evaluate(self, t) -> np.ndarray:
        return self.samples.evaluate(t)[0]


#: the fields that place an event in time, per kind of signal: it must happen inside the run
EVENT_FIELDS = ("t_step", "t_start")


def check_events(signal, duration: float, where: str) -> None:
    """``InputError`` when an event of ``signal`` (a step's time, a sine's start; :data:`EVENT_FIELDS`) lies at or
    after the end of the run, where it could not act -- the check ``simulate --t-step`` makes, for every front
    that reads a signal from a spec; a motion made of pieces (an S-curve) must also end within the run."""
    for name in EVENT_FIELDS:
        t = getattr(signal, name, None)
        if t is not None and t > 0 and not t < duration:
            raise InputError(f"[{where}] {name} = {t:g} s: the event lies outside the run of {duration:g} s; give a "
                             f"{name} in [0, {duration:g}) s or a longer duration")
    end = getattr(signal, "ends_at", None)
    if end is not None and end > duration * (1 + 1e-12):
        raise InputError(f"[{where}] the moves end at {end:g} s, after the run's {duration:g} s: they would be cut "
                         f"short; give a duration of {end:.6g} s or more, or fewer moves")


class RodMotion:
    """Base class of imposed rod motions: ``exprs(t, theta) -> (x, v, a)``."""

    param_names: tuple[str, ...] = ()
    n_u: int = 0

    def params(self) -> np.ndarray:
        return np.array([float(getattr(self, k)) for k in self.param_names])

    def structure_key(self) -> tuple:
        return (type(self).__name__,)

    def exprs(self, t, theta):  # pragma: no cover - abstract
        raise NotImplementedError

    def evaluate(self, t) -> np.ndarray:
        """Position [m], speed [m/s] and acceleration [m/s^2] at the times ``t`` [s], rows in that order."""
        return evaluate_on(lambda ts, th: ca.vertcat(*self.exprs(ts, th)), self.params(), t)


@dataclass(frozen=True)
class RodStill(RodMotion):
    """Rod held at ``x`` [m] (the default: the electromechanical actuator at rest)."""

    x: float = 0.0
    param_names = ("x",)

    def exprs(self, t, theta):
        return theta[0] + 0.0 * t, 0.0 * t, 0.0 * t


@dataclass(frozen=True)
class RodSine(RodMotion):
    """``x = offset + amplitude sin(omega t)`` [m, rad/s], with consistent speed and acceleration."""

    amplitude: float = 0.01
    omega: float = 1.0
    offset: float = 0.0
    param_names = ("amplitude", "omega", "offset")

    def exprs(self, t, theta):
        a, w, off = theta[0], theta[1], theta[2]
        return off + a * ca.sin(w * t), a * w * ca.cos(w * t), -a * w**2 * ca.sin(w * t)


@dataclass(frozen=True)
class RodConstantSpeed(RodMotion):
    """Rod moving at ``speed`` [m/s] from ``x_start`` [m] after ``t_start`` [s] (smooth start over 10 ms)."""

    speed: float = 0.01
    x_start: float = 0.0
    t_start: float = 0.0
    t_rise: float = 0.01
    param_names = ("speed", "x_start", "t_start", "t_rise")

    def exprs(self, t, theta):
        v0, x0, t0, tr = (theta[k] for k in range(4))
        s = ca.fmin(ca.fmax((t - t0) / tr, 0.0), 1.0)
        h = s * s * (3.0 - 2.0 * s)          # speed profile 0 -> 1
        dh = 6.0 * s * (1.0 - s) / tr        # its time derivative
        ih = ca.if_else(s < 1.0, tr * (s**3 - 0.5 * s**4), tr * 0.5 + (t - t0 - tr))  # its integral
        return x0 + v0 * ih, v0 * h, v0 * dh


@dataclass(frozen=True)
class Scenario:
    """What drives a simulation: the loop input (``F_set`` or ``V_ref``) and the rod motion."""

    command: Signal = field(default_factory=Constant)
    rod: RodMotion = field(default_factory=RodStill)
    #: a sampled rod motion as a late sensor reports it: its copy shifted by the sensor's delay, which a feedforward
    #: on a measured speed reads (docs/signals.md S4; :func:`~pneuforce.analysis.simulate.simulate` sets it for a
    #: compensator with a delay); None for an analytic motion, whose late value is the expression at ``t - delay``
    late: RodMotion | None = None

    def __post_init__(self):
        for name, value, kind, example in (("command", self.command, Signal, "Constant(1000.0), Step(final=1000.0)"),
                                           ("rod", self.rod, RodMotion, "RodStill(), RodSine(0.01, 6.28)")):
            if not isinstance(value, kind):
                raise InputError(f"Scenario({name}={value!r}): a {type(value).__name__}, not a {kind.__name__}; "
                                 f"e.g. Scenario({name}={example.split(', ')[0]}) ({example})")
        if self.late is not None and not isinstance(self.late, RodMotion):
            raise InputError(f"Scenario(late={self.late!r}): a {type(self.late).__name__}, not a RodMotion")

    def params(self) -> np.ndarray:
        return np.concatenate([self.command.params(), self.rod.params()])

    def structure_key(self) -> tuple:
        late = self.late.structure_key() if self.late is not None else None
        return (self.command.structure_key(), len(self.command.param_names), self.rod.structure_key(), late)

    @property
    def n_u(self) -> int:
        """Entries of the integrator's piecewise input: the sampled signals' blocks, the command's first, then the
        rod's, then its late copy's."""
        return int(sum(s.n_u for s in self.sampled_parts()))

    def sampled_parts(self) -> list:
        return [s for s in (self.command, self.rod, self.late) if s is not None and s.n_u]

    def with_late_rod(self, delay: float) -> Scenario:
        """This scenario with the late copy of its sampled rod motion (``delay`` [s]); itself for an analytic
        motion, no delay, or a copy already there."""
        if delay <= 0 or not self.rod.n_u or self.late is not None:
            return self
        return dataclasses.replace(self, late=self.rod.shifted(delay))

    def knots(self) -> np.ndarray | None:
        """Where the integrator must stop for the sampled signals (their samples, docs/signals.md S1; None
        when all signals are analytic); stops that coincide to rounding are merged by
        :func:`~pneuforce.model.sampled.integration_grid`."""
        parts = self.sampled_parts()
        return np.unique(np.concatenate([s.samples.stops for s in parts])) if parts else None

    def max_step(self) -> float:
        """The longest integrator step the sampled signals allow (0: no limit), docs/signals.md S1."""
        steps = [s.samples.max_step for s in self.sampled_parts()]
        m = min(steps, default=float("inf"))
        return 0.0 if m == float("inf") else float(m)

    def u_columns(self, t, right: bool = True) -> np.ndarray:
        """The sampled signals' input blocks at the times ``t`` (entries x times; no rows when none is sampled)."""
        t = np.atleast_1d(np.asarray(t, float))
        parts = self.sampled_parts()
        if not parts:
            return np.zeros((0, t.size))
        return np.vstack([s.samples.columns(t, right) for s in parts])

    def integrator_u(self, grid) -> np.ndarray:
        """The integrator's ``u`` over the output ``grid``: column ``k`` holds over ``(grid[k-1], grid[k]]``, so it is
        the column of the piece that holds that interval, looked up at its middle (a sample within rounding of a
        grid point, which :func:`~pneuforce.model.sampled.integration_grid` merges into it, then still starts the
        right piece); column 0 (no length) repeats column 1. The grid must hold every sample time."""
        grid = np.asarray(grid, float)
        cols = self.u_columns(0.5 * (grid[:-1] + grid[1:]))
        return np.hstack([cols[:, :1], cols]) if cols.shape[0] else np.zeros((0, grid.size))

    def evaluate(self, t) -> dict:
        """The command and the rod motion at the times ``t`` [s], as numpy arrays by name."""
        M = evaluate_on(self.exprs, self.params(), t, self.u_columns(t) if self.n_u else None)
        return dict(zip(("command", "x_rod", "v_rod", "a_rod"), M, strict=True))

    def exprs(self, t, theta, u=None):
        """``(command, x_rod, v_rod, a_rod)`` as one CasADi column."""
        d = self.input_exprs(t, theta, u)
        return ca.vertcat(d["command"], d["x_rod"], d["v_rod"], d["a_rod"])

    def input_exprs(self, t, theta, u=None) -> dict:
        """The loop command and the rod motion by name, as CasADi expressions of ``t``, ``theta`` and, for sampled
        signals, the integrator's piecewise input ``u`` (:attr:`n_u` entries, the command's block first).

        A command that depends on the rod motion (force emulation, :class:`RodCoupledForce`) sees it here.
        """
        nc = len(self.command.param_names)
        n_uc = self.command.n_u
        if self.n_u and (u is None or u.numel() != self.n_u):
            raise InputError(f"the scenario's sampled signals need an input u of {self.n_u} entries")
        if self.rod.n_u:
            xr, vr, ar = self.rod.sampled_exprs(t, u[n_uc:n_uc + self.rod.n_u])
        else:
            xr, vr, ar = self.rod.exprs(t, theta[nc:])
        late = {}
        if self.late is not None and self.late.n_u:
            lx, lv, la = self.late.sampled_exprs(t, u[n_uc + self.rod.n_u:])
            late = {"late_x_rod": lx, "late_v_rod": lv, "late_a_rod": la}
        still = self.command.sampled_expr(t, u[:n_uc]) if n_uc else self.command.expr(t, theta[:nc])
        if hasattr(self.command, "coupled_expr"):
            cmd = self.command.coupled_expr(t, theta[:nc], xr, vr, ar)
        else:
            cmd = still
        # command_still: the command were the rod held still (it differs for a force coupled to the motion)
        return {"command": cmd, "command_still": still, "x_rod": xr, "v_rod": vr, "a_rod": ar, **late}
