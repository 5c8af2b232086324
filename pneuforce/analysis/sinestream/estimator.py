"""The sine-stream estimator (the method of ``frestimate``) and the multisine, for any system.

Per frequency: a one-period ramp-in, then whole periods simulated chunk by chunk until the
fundamental of successive periods stops changing (a steady-state check, not a fixed guess),
then measured periods; the estimate is the fundamental of the output over that of the input
(DFT at the excitation frequency), with the harmonic distortion and a convergence figure.

The simulation runs in normalised time ``tau = omega t``: every frequency then shares one
output grid (``samples`` points per period) and one integrator, built once per system
structure (its ``key``), with ``omega`` a parameter. The estimator measures anything that
satisfies :class:`FRSystem`: the pneumatic plant on one of its paths
(:mod:`pneuforce.analysis.sinestream.paths`), or, for the tests, a linear system or a static
nonlinearity.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

from ...errors import InputError
from ...jit import build_integrator, jit_available
from ..simulate import eliminate_affine_z

__all__ = ["FRSystem", "SineStreamOptions", "FRPoint", "sine_stream_point", "sine_stream_dae", "sine_stream_integrator",
           "estimate_fundamentals", "schroeder_phases", "multisine_point"]


@runtime_checkable
class FRSystem(Protocol):
    """What the estimator needs from a system it measures.

    ``key`` identifies the structure: systems with equal keys share an integrator, so everything
    that differs between them must be in ``param_values()``. ``x, z, p`` are CasADi symbols of the
    states, algebraic variables and parameters, ``x_scale, z_scale`` the scales the integrator works
    in. ``exprs(e, omega, amplitude)`` gives ``(ode, alg, y)`` in physical time for the excitation
    vector ``e = (s, x, a)`` (CasADi: the signal, its integral over ``omega`` and its derivative, for
    paths driven by a speed); ``initial()`` returns ``(x0, z0)`` [SI]; ``offset`` is the output's
    operating value.
    """

    key: Hashable
    nx: int
    nz: int
    x_scale: np.ndarray
    z_scale: np.ndarray
    x: ca.SX
    z: ca.SX
    p: ca.SX
    offset: float

    def exprs(self, e, omega, amplitude) -> tuple: ...

    def param_values(self) -> np.ndarray: ...

    def initial(self) -> tuple[np.ndarray, np.ndarray]: ...


def _smoothstep(s):
    s = ca.fmin(ca.fmax(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True)
class SineStreamOptions:
    """Settings of the estimator.

    samples : points per period; ramp_periods : fade-in; chunk_periods : periods per chunk;
    settle_tol : relative change of the per-period fundamental that counts as steady;
    measure_periods : periods averaged for the estimate; max_periods : give up after these;
    rtol, atol : the integrator's tolerances (atol on the scaled states); jit : compile the driven DAE with the system C
    compiler where there is one (the same estimates to the integration's tolerance, the operations in another
    order; 1.3-1.4x faster on the plant's large amplitudes, for about 0.35 s of gcc per structure and process:
    BENCHMARKS.md, "The report's parts").
    """

    samples: int = 64
    ramp_periods: int = 1
    chunk_periods: int = 4
    settle_tol: float = 5e-4
    measure_periods: int = 4
    max_periods: int = 60
    harmonics: int = 10
    rtol: float = 1e-7
    atol: float = 1e-8
    jit: bool = True


class _StructureCache:
    """Integrators and expressions built once per system structure (``system.key``) and settings.

    An explicit, bounded cache: the system is passed in and used only when its structure is not yet
    built, so nothing is registered globally.
    """

    def __init__(self, maxsize: int = 32):
        self._d: OrderedDict = OrderedDict()
        self.maxsize = maxsize

    def get(self, key: tuple, build: Callable[[], object]):
        if key in self._d:
            self._d.move_to_end(key)
            return self._d[key]
        value = build()
        self._d[key] = value
        if len(self._d) > self.maxsize:
            self._d.popitem(last=False)
        return value


_CACHE = _StructureCache()


def _driven(system: FRSystem, e, omega, amp, extra):
    """``system`` driven by the excitation ``e`` (CasADi, of normalised time), in scaled variables.

    Returns ``(xs, zs, pf, ode, alg, y)`` with ``pf = [system p, omega, amp, *extra]`` and ``ode``
    the derivative with respect to normalised time ``tau = omega t``.
    """
    xs = ca.SX.sym("xs", system.nx)
    zs = ca.SX.sym("zs", system.nz)
    x = xs * ca.DM(system.x_scale)
    z = zs * ca.DM(system.z_scale) if system.nz else zs
    ode, alg, y = system.exprs(e, omega, amp)
    sub = (ca.vertcat(system.x, system.z), ca.vertcat(x, z))
    ode, alg, y = (ca.substitute(v, *sub) for v in (ode, alg, y))
    pf = ca.vertcat(system.p, omega, amp, *extra)
    return xs, zs, pf, ode / omega / ca.DM(system.x_scale), alg, y


#: integrate the driven system as an ODE on CVODES where its algebraic variables enter their equations affinely
#: (solved for by one exact Newton step), on IDAS otherwise: the same estimates within the tolerances (the validity
#: map's 144 points: at most 0.0022 dB and 0.056 deg apart, no flag changed), 13 % faster (BENCHMARKS.md "The
#: report's parts")
ODE_WHERE_AFFINE = True


def _grid_integrator(name, xs, zs, tau, pf, ode, alg, outputs, samples, chunk_periods, rtol, atol, max_steps,
                     jit: bool = False):
    """``(integrator, outputs, grid)``: the driven system over ``chunk_periods`` periods of normalised time,
    ``samples`` outputs per period (its equations compiled when ``jit`` and a C compiler is there). The integrator
    is a Function ``(x0, z0, p) -> (xf, zf)`` on the grid either way: CVODES on the ODE with the algebraic variables
    eliminated (:data:`ODE_WHERE_AFFINE`, their values on the grid from the states), or IDAS on the DAE."""
    n = samples * chunk_periods
    grid = np.linspace(0.0, 2 * math.pi * chunk_periods, n + 1)
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_steps, "show_eval_warnings": False}
    yfun = ca.Function(name + "_y", [xs, zs, pf, tau], outputs).map(n + 1, "serial")
    explicit = _explicit(ode, alg, zs) if ODE_WHERE_AFFINE else None
    if explicit is None:
        dae = {"x": xs, "z": zs, "p": pf, "t": tau, "ode": ode, "alg": alg}
        return build_integrator(name, "idas", dae, 0.0, list(grid), opts, jit), yfun, grid
    ode_x, z_of_x = explicit
    cv = build_integrator(name, "cvodes", {"x": xs, "p": pf, "t": tau, "ode": ode_x}, 0.0, list(grid), opts, jit)
    x0, z0, p = ca.MX.sym("x0", xs.numel()), ca.MX.sym("z0", zs.numel()), ca.MX.sym("p", pf.numel())
    xf = cv(x0=x0, p=p)["xf"]
    zf = ca.Function(name + "_z", [xs, pf, tau], [z_of_x]).map(n + 1, "serial")(xf, ca.repmat(p, 1, n + 1),
                                                                                 ca.DM(grid).T)
    return ca.Function(name + "_ode", [x0, z0, p], [xf, zf], ["x0", "z0", "p"], ["xf", "zf"]), yfun, grid


def _explicit(ode, alg, zs):
    """``(ode(x), z(x))`` with the algebraic variables solved for (:func:`~pneuforce.analysis.simulate.
    eliminate_affine_z`), or None where there are none (the DAE is an ODE already) or they do not enter affinely."""
    if zs.numel() == 0:
        return None
    try:
        ode_x, z_x = eliminate_affine_z(ode, alg, zs)
    except InputError:
        return None
    return ode_x, z_x


def sine_stream_dae(system: FRSystem) -> dict:
    """The system driven by the sine-stream excitation, in normalised time ``tau = omega t`` (built once).

    Returns a dict with the scaled states ``xs``, algebraic variables ``zs``, ``tau``, the parameters
    ``p = [system p, omega, amplitude, env_on, ramp]``, ``ode = d(xs)/d(tau)``, ``alg``, the output
    ``y`` and the excitation ``s``.
    """
    return _CACHE.get(("dae", system.key), lambda: _build_chunk_dae(system))


def _build_chunk_dae(system: FRSystem) -> dict:
    tau = ca.SX.sym("tau")
    omega, amp, env_on = ca.SX.sym("omega"), ca.SX.sym("amp"), ca.SX.sym("env_on")
    ramp = ca.SX.sym("ramp")  # ramp length in periods
    env = env_on + (1.0 - env_on) * _smoothstep(tau / (2 * math.pi * ca.fmax(ramp, 1e-9)))
    s = amp * env * ca.sin(tau)
    # rod motion consistent with a speed excitation v = s: x = (A/omega)(1 - cos tau), a = omega A cos tau
    e = ca.vertcat(s, amp / omega * env * (1.0 - ca.cos(tau)), amp * omega * env * ca.cos(tau))
    xs, zs, pf, ode, alg, y = _driven(system, e, omega, amp, (env_on, ramp))
    return {"xs": xs, "zs": zs, "tau": tau, "p": pf, "ode": ode, "alg": alg, "y": y, "s": s}


def sine_stream_integrator(system: FRSystem, samples: int, chunk_periods: int, rtol: float, atol: float,
                           jit: bool = False):
    """``(integrator, outputs, grid)``: the integrator over ``chunk_periods`` periods in normalised time, output every
    period/samples, built once per structure (call it before forking workers so they inherit it); ``jit``: its DAE
    compiled (:class:`SineStreamOptions`)."""
    jit = bool(jit) and jit_available()

    def build():
        d = sine_stream_dae(system)
        return _grid_integrator("fr", d["xs"], d["zs"], d["tau"], d["p"], d["ode"], d["alg"], [d["y"], d["s"]],
                                samples, chunk_periods, rtol, atol, 500000, jit)

    return _CACHE.get(("chunk", system.key, samples, chunk_periods, rtol, atol, jit), build)


def fundamental(t, y, omega: float) -> complex:
    """The complex amplitude ``c`` of the ``omega`` [rad/s] component of ``y`` sampled at ``t`` over whole periods
    (uniform samples, the endpoint excluded): ``y ~ Re(c e^{j omega t})``, ``c = 2 mean(y e^{-j omega t})``. The one
    home of the single-frequency DFT (the tuner's sine check, the load simulation's disturbance path)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    return complex(2.0 * np.mean(y * np.exp(-1j * omega * t)))


def estimate_fundamentals(y: np.ndarray, samples: int, harmonics: int = 10):
    """Per-period DFT coefficients of ``y`` at harmonics ``0..harmonics`` (rows: periods).

    ``y`` holds whole periods of ``samples`` points each (the endpoint excluded); the
    coefficient ``c_k`` is such that ``y ~ c_0 + sum_k Re(c_k e^{j k tau})``.
    """
    P = y.size // samples
    Y = np.fft.rfft(y[: P * samples].reshape(P, samples), axis=1) / samples
    Y[:, 1:] *= 2.0
    return Y[:, : harmonics + 1]


@dataclass
class FRPoint:
    """One frequency of a sine-stream estimate."""

    omega: float
    amplitude: float
    H: complex
    thd: float
    settle_periods: int
    convergence: float
    settled: bool
    wall_time: float
    error: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def mag_db(self) -> float:
        return 20 * math.log10(abs(self.H)) if self.H != 0 else -math.inf

    @property
    def phase_deg(self) -> float:
        return math.degrees(math.atan2(self.H.imag, self.H.real))


def sine_stream_point(system: FRSystem, omega: float, amplitude: float,
                      options: SineStreamOptions = SineStreamOptions()) -> FRPoint:
    """Estimate the response of ``system`` at ``omega`` [rad/s] for ``amplitude``."""
    o = options
    integ, yfun, grid = sine_stream_integrator(system, o.samples, o.chunk_periods, o.rtol, o.atol, o.jit)
    tic = time.perf_counter()
    x0, z0 = system.initial()
    xs0 = x0 / system.x_scale
    zs0 = z0 / system.z_scale if system.nz else np.zeros(0)
    pv = system.param_values()
    H_prev, settled_at, outputs, inputs = None, None, [], []
    periods_done = 0
    env_on = 0.0
    history = []
    try:
        while periods_done < o.max_periods:
            pf = np.concatenate([pv, [omega, amplitude, env_on, o.ramp_periods]])
            r = integ(x0=xs0, z0=zs0, p=pf)
            X = r["xf"].full()
            Z = r["zf"].full() if system.nz else np.zeros((0, X.shape[1]))
            Y, S = (m.full().ravel() for m in yfun(X, Z, pf, grid.reshape(1, -1)))
            xs0, zs0 = X[:, -1], (Z[:, -1] if system.nz else np.zeros(0))
            if not np.all(np.isfinite(Y)):
                raise RuntimeError("non-finite output")
            yc, sc = Y[:-1], S[:-1]
            first = o.ramp_periods if env_on == 0.0 else 0
            env_on = 1.0
            Yk = estimate_fundamentals(yc, o.samples, 1)[:, 1]
            Sk = estimate_fundamentals(sc, o.samples, 1)[:, 1]
            for k in range(first, o.chunk_periods):
                Hk = Yk[k] / Sk[k]
                history.append(Hk)
                if settled_at is not None:
                    outputs.append(yc[k * o.samples:(k + 1) * o.samples])
                    inputs.append(sc[k * o.samples:(k + 1) * o.samples])
                elif H_prev is not None and abs(Hk - H_prev) <= o.settle_tol * abs(Hk) and len(history) >= 3 \
                        and abs(history[-2] - history[-3]) <= o.settle_tol * abs(Hk):
                    settled_at = periods_done + k + 1
                H_prev = Hk
            periods_done += o.chunk_periods
            if settled_at is not None and len(outputs) >= o.measure_periods:
                break
    except RuntimeError as exc:
        return FRPoint(omega, amplitude, complex("nan"), math.nan, periods_done, math.nan, False,
                       time.perf_counter() - tic, error=str(exc).splitlines()[-1])
    if not outputs:  # never settled: measure the last chunk anyway and flag it
        outputs = [yc[k * o.samples:(k + 1) * o.samples] for k in range(o.chunk_periods)]
        inputs = [sc[k * o.samples:(k + 1) * o.samples] for k in range(o.chunk_periods)]
    ym, sm = np.concatenate(outputs), np.concatenate(inputs)
    Yc = estimate_fundamentals(ym, o.samples, o.harmonics).mean(axis=0)
    Sc = estimate_fundamentals(sm, o.samples, 1).mean(axis=0)
    H = complex(Yc[1] / Sc[1])
    thd = float(np.sqrt(np.sum(np.abs(Yc[2:]) ** 2)) / abs(Yc[1])) if abs(Yc[1]) > 0 else math.nan
    half = len(outputs) // 2 or 1
    Ha = estimate_fundamentals(np.concatenate(outputs[:half]), o.samples, 1).mean(axis=0)[1] / Sc[1]
    Hb = estimate_fundamentals(np.concatenate(outputs[half:]), o.samples, 1).mean(axis=0)[1] / Sc[1] \
        if len(outputs) > 1 else Ha
    conv = float(abs(Ha - Hb) / abs(H)) if abs(H) > 0 else math.nan
    return FRPoint(omega, amplitude, H, thd, settled_at or periods_done, conv, settled_at is not None,
                   time.perf_counter() - tic, extra={"mean_output": float(np.real(Yc[0]))})


def schroeder_phases(K: int) -> np.ndarray:
    """Schroeder's phases for K equal lines: a low crest factor."""
    k = np.arange(1, K + 1)
    return -np.pi * k * (k - 1) / K


def _multisine_integrator(system: FRSystem, harmonics: tuple, samples: int, chunk_periods: int, rtol: float,
                          atol: float):
    """The integrator over one period of a Schroeder multisine (lines ``harmonics * omega0``), in ``tau = omega0 t``."""
    return _CACHE.get(("multisine", system.key, harmonics, samples, chunk_periods, rtol, atol),
                      lambda: _build_multisine(system, harmonics, samples, chunk_periods, rtol, atol))


def _build_multisine(system, harmonics, samples, chunk_periods, rtol, atol):
    tau = ca.SX.sym("tau")
    omega0, scale, env_on = ca.SX.sym("omega0"), ca.SX.sym("scale"), ca.SX.sym("env_on")
    K = len(harmonics)
    phases = schroeder_phases(K)
    env = env_on + (1.0 - env_on) * _smoothstep(tau / (2 * math.pi))
    s = scale * env * sum(ca.cos(h * tau + ph) for h, ph in zip(harmonics, phases, strict=True))
    xs, zs, pf, ode, alg, y = _driven(system, ca.vertcat(s, 0.0, 0.0), omega0, scale, (env_on,))
    return _grid_integrator("ms", xs, zs, tau, pf, ode, alg, [y, s], samples, chunk_periods, rtol, atol, 1000000)


def multisine_point(system: FRSystem, omega0: float, harmonics, amplitude: float, *, settle_tol: float = 1e-3,
                    measure_periods: int = 3, max_periods: int = 40, rtol: float = 1e-7, atol: float = 1e-8):
    """Responses at ``harmonics * omega0`` from one Schroeder-phased multisine of peak ``amplitude``.

    Returns ``(omegas, H, settled)``.
    """
    harmonics = tuple(int(h) for h in harmonics)
    samples = max(64, 16 * max(harmonics))
    integ, yfun, grid = _multisine_integrator(system, harmonics, samples, 1, rtol, atol)
    # per-line amplitude such that the multisine's peak is `amplitude`
    tt = np.linspace(0, 2 * np.pi, 8 * samples, endpoint=False)
    ph = schroeder_phases(len(harmonics))
    shape = sum(np.cos(h * tt + p) for h, p in zip(harmonics, ph, strict=True))
    scale = amplitude / np.max(np.abs(shape))
    x0, z0 = system.initial()
    xs0 = x0 / system.x_scale
    zs0 = z0 / system.z_scale if system.nz else np.zeros(0)
    pv = system.param_values()
    idx = np.array(harmonics)
    prev, settled, meas_y, meas_s = None, False, [], []
    for k in range(max_periods):
        pf = np.concatenate([pv, [omega0, scale, 0.0 if k == 0 else 1.0]])
        r = integ(x0=xs0, z0=zs0, p=pf)
        X = r["xf"].full()
        Z = r["zf"].full() if system.nz else np.zeros((0, X.shape[1]))
        Y, S = (m.full().ravel() for m in yfun(X, Z, pf, grid.reshape(1, -1)))
        xs0, zs0 = X[:, -1], (Z[:, -1] if system.nz else np.zeros(0))
        if k == 0:
            continue
        Yk = np.fft.rfft(Y[:-1])[idx]
        Sk = np.fft.rfft(S[:-1])[idx]
        Hk = Yk / Sk
        if settled:
            meas_y.append(Yk)
            meas_s.append(Sk)
            if len(meas_y) >= measure_periods:
                break
        # steady when every line has stopped changing, relative to its size but with a floor at 1 % of
        # the largest line (lines 40 dB down carry the integrator's noise)
        elif prev is not None and np.all(np.abs(Hk - prev) <= settle_tol * np.maximum(np.abs(Hk),
                                                                                   0.01 * np.abs(Hk).max())):
            settled = True
        prev = Hk
    if not meas_y:
        meas_y, meas_s = [Yk], [Sk]
    H = np.mean(meas_y, axis=0) / np.mean(meas_s, axis=0)
    return idx * omega0, H, settled
