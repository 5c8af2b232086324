"""Frequency response of the nonlinear plant by sine-stream simulation (the method of ``frestimate``).

Per frequency: a one-period ramp-in, then whole periods simulated chunk by chunk until the
fundamental of successive periods stops changing (a steady-state check, not a fixed guess),
then measured periods; the estimate is the fundamental of the output over that of the input
(DFT at the excitation frequency), with the harmonic distortion and a convergence figure.

The simulation runs in normalised time ``tau = omega t``: every frequency then shares one
output grid (``samples`` points per period) and one IDAS integrator, built once per process,
with ``omega`` a parameter. The machinery takes any :class:`FRSystem`: the pneumatic plant on
one of its paths (closed loop ``F_set -> F_e``, open loop ``V_ref -> F_e``, disturbance rod speed
``-> F_e``) or, for the tests, a linear system or a static nonlinearity.
"""

from __future__ import annotations

import functools
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .operating import paper_point, trim
from .params import Bench
from .plant import plant_for

__all__ = ["FRSystem", "PlantPath", "LinearPath", "StaticPath", "SineStreamOptions", "FRPoint", "sine_stream_point",
           "estimate_fundamentals", "FrequencyResponse", "frequency_response", "validity_map", "plot_validity_map",
           "schroeder_phases", "multisine_point", "multisine_response"]


def _smoothstep(s):
    s = ca.fmin(ca.fmax(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


class FRSystem:
    """What the estimator needs from a system (see :class:`PlantPath`).

    Attributes: ``nx, nz, x_scale, z_scale``; ``x, z, p`` symbols; method
    ``exprs(e, omega, offset)`` giving ``(ode, alg, y)`` in physical time for the scalar
    excitation ``e`` (CasADi), ``param_values()``, ``initial()`` -> ``(x0, z0)`` [SI].
    """

    key: tuple = ()


@dataclass(frozen=True)
class SineStreamOptions:
    """Settings of the estimator.

    samples : points per period; ramp_periods : fade-in; chunk_periods : periods per chunk;
    settle_tol : relative change of the per-period fundamental that counts as steady;
    measure_periods : periods averaged for the estimate; max_periods : give up after these;
    rtol, atol : IDAS tolerances (atol on the scaled states).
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
    backend: str = "idas"  # or "radau"/"bdf": scipy solve_ivp on the same right-hand side (benchmarks)


class PlantPath(FRSystem):
    """The pneumatic plant on one path.

    ``closed``: excitation added to ``F_set`` [N]; ``open``: added to ``V_ref`` [V];
    ``disturbance``: rod speed ``v = e`` [m/s] (position ``x = (A/omega)(1 - cos omega t)``)
    with ``F_set`` held. Output ``F_e`` [N]. The operating point is a blocked-rod equilibrium
    at the offset (by default the force of the paper's point, with the chambers at its
    pressures ``P10``, ``P20``).
    """

    def __init__(self, bench: Bench, path: str = "closed", offset: float | None = None):
        if path not in ("closed", "open", "disturbance"):
            raise ValueError(f"path = {path!r}: must be closed, open or disturbance")
        self.bench, self.path = bench, path
        loop = "open" if path == "open" else "closed"
        self.plant = plant_for(bench, loop=loop)
        pp = paper_point(bench)
        F0 = float(pp.outputs["F_e"]) if offset is None or path == "open" else float(offset)
        P_sum = bench.P_10 + bench.P_20 if bench.C_leak == 0 else None
        self.op = trim(bench, F0, loop=loop, P_sum=P_sum, plant=self.plant)
        self.offset = float(self.op.u[0]) if path != "disturbance" else 0.0
        pl = self.plant
        self.nx, self.nz, self.x_scale, self.z_scale = pl.nx, pl.nz, pl.x_scale, pl.z_scale
        # the operating inputs are parameters too, so that one integrator serves every operating point
        self._u0 = ca.SX.sym("u0", pl.nu)
        self.x, self.z, self.p = pl.x, pl.z, ca.vertcat(pl.p, self._u0)
        self.key = ("plant", pl.options, path)

    def exprs(self, e, omega, amplitude):
        pl = self.plant
        u0 = self._u0
        if self.path == "disturbance":
            u = ca.vertcat(u0[0], u0[1] + e[1], e[0], e[2])
        else:
            u = ca.vertcat(u0[0] + e[0], u0[1], 0.0, 0.0)
        ode, alg, y = pl.f(pl.x, pl.z, u, pl.p)
        return ode, alg, y[pl.output_names.index("F_e")]

    def param_values(self) -> np.ndarray:
        return np.concatenate([self.plant.param_vector(self.bench), self.op.u])

    def initial(self):
        return self.op.x.copy(), self.op.z.copy()


class LinearPath(FRSystem):
    """A state-space system ``(A, B, C, D)`` through the same machinery (for verification)."""

    def __init__(self, A, B, C, D, x_scale=None):
        self.A, self.B, self.C, self.D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
        self.nx, self.nz = self.A.shape[0], 0
        self.x_scale = np.ones(self.nx) if x_scale is None else np.asarray(x_scale, float)
        self.z_scale = np.zeros(0)
        self.x = ca.SX.sym("x", self.nx)
        self.z = ca.SX(0, 1)
        self.p = ca.SX.sym("p", 0)
        self.offset = 0.0
        self.key = ("linear", self.A.tobytes(), self.B.tobytes(), self.C.tobytes(), self.D.tobytes())

    def exprs(self, e, omega, amplitude):
        ode = ca.mtimes(ca.DM(self.A), self.x) + ca.DM(self.B[:, 0]) * e[0]
        y = ca.mtimes(ca.DM(self.C[:1]), self.x) + self.D[0, 0] * e[0]
        return ode, ca.SX(0, 1), y

    def param_values(self):
        return np.zeros(0)

    def initial(self):
        return np.zeros(self.nx), np.zeros(0)


class StaticPath(FRSystem):
    """A static nonlinearity ``y = g(e)`` (a CasADi-callable), with one inert state."""

    def __init__(self, g, name: str):
        self.g = g
        self.nx, self.nz = 1, 0
        self.x_scale, self.z_scale = np.ones(1), np.zeros(0)
        self.x, self.z, self.p = ca.SX.sym("x", 1), ca.SX(0, 1), ca.SX.sym("p", 0)
        self.offset = 0.0
        self.key = ("static", name)

    def exprs(self, e, omega, amplitude):
        return -self.x, ca.SX(0, 1), self.g(e[0])

    def param_values(self):
        return np.zeros(0)

    def initial(self):
        return np.zeros(1), np.zeros(0)


_SYSTEMS: dict = {}


def _register(system: FRSystem) -> None:
    """Systems of one key share an integrator: everything that differs between them is a parameter."""
    _SYSTEMS.setdefault(system.key, system)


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


def _grid_integrator(name, xs, zs, tau, pf, ode, alg, outputs, samples, chunk_periods, rtol, atol, max_steps):
    """IDAS over ``chunk_periods`` periods of normalised time, ``samples`` outputs per period."""
    dae = {"x": xs, "z": zs, "p": pf, "t": tau, "ode": ode, "alg": alg}
    n = samples * chunk_periods
    grid = np.linspace(0.0, 2 * math.pi * chunk_periods, n + 1)
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_steps, "show_eval_warnings": False}
    integ = ca.integrator(name, "idas", dae, 0.0, list(grid), opts)
    yfun = ca.Function(name + "_y", [xs, zs, pf, tau], outputs).map(n + 1, "serial")
    return integ, yfun, grid


@functools.lru_cache(maxsize=16)
def _chunk_dae(key):
    """The system driven by the sine-stream excitation, in normalised time ``tau = omega t``.

    Returns ``(xs, zs, tau, pf, ode, alg, y, s)``: scaled states and algebraic variables, the
    parameters ``[system p, omega, amplitude, env_on, ramp]``, ``d(xs)/d(tau)``, the algebraic
    residual, the output and the excitation.
    """
    system = _SYSTEMS[key]
    tau = ca.SX.sym("tau")
    omega, amp, env_on = ca.SX.sym("omega"), ca.SX.sym("amp"), ca.SX.sym("env_on")
    ramp = ca.SX.sym("ramp")  # ramp length in periods
    env = env_on + (1.0 - env_on) * _smoothstep(tau / (2 * math.pi * ca.fmax(ramp, 1e-9)))
    s = amp * env * ca.sin(tau)
    # rod motion consistent with a speed excitation v = s: x = (A/omega)(1 - cos tau), a = omega A cos tau
    e = ca.vertcat(s, amp / omega * env * (1.0 - ca.cos(tau)), amp * omega * env * ca.cos(tau))
    xs, zs, pf, ode, alg, y = _driven(system, e, omega, amp, (env_on, ramp))
    return xs, zs, tau, pf, ode, alg, y, s


@functools.lru_cache(maxsize=16)
def _chunk_integrator(key, samples: int, chunk_periods: int, rtol: float, atol: float):
    """IDAS over ``chunk_periods`` periods in normalised time, output every period/samples."""
    xs, zs, tau, pf, ode, alg, y, s = _chunk_dae(key)
    return _grid_integrator("fr", xs, zs, tau, pf, ode, alg, [y, s], samples, chunk_periods, rtol, atol, 500000)


@functools.lru_cache(maxsize=16)
def _chunk_scipy(key, samples: int, chunk_periods: int, rtol: float, atol: float, method: str):
    """The same chunk through scipy's solve_ivp: the DAE's affine algebraic part eliminated exactly."""
    from scipy.integrate import solve_ivp

    _, _, grid = _chunk_integrator(key, samples, chunk_periods, rtol, atol)
    from .simulate import eliminate_affine_z

    xs, zs, tau, pf, ode, alg, _, _ = _chunk_dae(key)
    ode, zsol = eliminate_affine_z(ode, alg, zs)
    zfun = ca.Function("zsol", [xs, pf, tau], [zsol]) if zsol is not None else None
    rhs = ca.Function("rhs", [tau, xs, pf], [ode])
    jac = ca.Function("rhs_jac", [tau, xs, pf], [ca.jacobian(ode, xs)])

    def run(xs0, p):
        sol = solve_ivp(lambda t, x: rhs(t, x, p).full().ravel(), (grid[0], grid[-1]), xs0, method=method.capitalize()
                        if method == "radau" else method.upper(), t_eval=grid, rtol=rtol, atol=atol,
                        jac=lambda t, x: jac(t, x, p).full())
        if not sol.success:
            raise RuntimeError(sol.message)
        X = sol.y
        Z = (np.hstack([zfun(X[:, i], p, grid[i]).full() for i in range(grid.size)]) if zfun is not None
             else np.zeros((0, grid.size)))
        return X, Z

    return run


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
    _register(system)
    o = options
    integ, yfun, grid = _chunk_integrator(system.key, o.samples, o.chunk_periods, o.rtol, o.atol)
    if o.backend != "idas":
        scipy_run = _chunk_scipy(system.key, o.samples, o.chunk_periods, o.rtol, o.atol, o.backend)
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
            if o.backend == "idas":
                r = integ(x0=xs0, z0=zs0, p=pf)
                X = r["xf"].full()
                Z = r["zf"].full() if system.nz else np.zeros((0, X.shape[1]))
            else:
                X, Z = scipy_run(xs0, pf)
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


@functools.lru_cache(maxsize=8)
def _plant_path(bench: Bench, path: str, offset):
    return PlantPath(bench, path, offset)


def _plant_worker(args):
    bench, path, offset, omega, amplitude, options = args
    return sine_stream_point(_plant_path(bench, path, offset), omega, amplitude, options)


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


def _linear_responses(bench: Bench, path: str, omegas) -> dict[str, np.ndarray]:
    """The secant and Jacobian models on the same path, at the paper's point."""
    from .freqresp import freq_eval
    from .loop import loop_model

    out = {}
    for name in ("secant", "jacobian"):
        lm = loop_model(bench, name)
        if path == "closed":
            out[name] = freq_eval(lm.T, omegas)
        elif path == "open":
            out[name] = freq_eval(lm.plant[0, 0], omegas)
        else:
            Gd = lm.closed_loop_disturbance
            out[name] = np.array([complex(Gd(1j * w)) for w in omegas])
    return out


@dataclass
class FrequencyResponse:
    """A nonlinear frequency response with the linear models alongside.

    ``frame`` has one row per frequency: ``omega_rad_s``, ``nonlinear_mag_db``,
    ``nonlinear_phase_deg``, ``secant_mag_db``, ``secant_phase_deg``, ``jacobian_mag_db``,
    ``jacobian_phase_deg``, ``thd``, ``settle_periods``, ``convergence``, ``settled``, ``error``.
    """

    bench: str
    path: str
    amplitude: float
    points: list
    frame: object
    wall_time: float
    workers: int

    def summary(self, bandwidth_hz: float | None = None) -> dict:
        """Largest |magnitude| [dB] and |phase| [deg] differences, within the bandwidth and overall."""
        df = self.frame
        ok = df["error"] == ""
        out = {}
        for model in ("secant", "jacobian"):
            dm = (df["nonlinear_mag_db"] - df[f"{model}_mag_db"]).abs()[ok]
            dp = _wrap_deg(df["nonlinear_phase_deg"] - df[f"{model}_phase_deg"]).abs()[ok]
            row = {"max_mag_diff_db": float(dm.max()), "max_phase_diff_deg": float(dp.max())}
            if bandwidth_hz:
                inb = df["omega_rad_s"][ok] <= 2 * math.pi * bandwidth_hz
                row["max_mag_diff_db_in_band"] = float(dm[inb].max())
                row["max_phase_diff_deg_in_band"] = float(dp[inb].max())
            out[model] = row
        out["bandwidth_hz"] = bandwidth_hz
        out["failed_points"] = int((~ok).sum())
        out["unsettled_points"] = int((~df["settled"]).sum())
        return out

    def plot(self, ax=None):
        """Fig. 6: Bode magnitude and phase, nonlinear estimate against the linear models."""
        import matplotlib.pyplot as plt

        df = self.frame
        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7.5, 6))
        for model, style in (("secant", "--"), ("jacobian", ":")):
            a1.semilogx(df["omega_rad_s"], df[f"{model}_mag_db"], style, label=f"linear, {model}")
            a2.semilogx(df["omega_rad_s"], df[f"{model}_phase_deg"], style, label=f"linear, {model}")
        a1.semilogx(df["omega_rad_s"], df["nonlinear_mag_db"], "o", ms=3.5, label="nonlinear (sine-stream)")
        a2.semilogx(df["omega_rad_s"], df["nonlinear_phase_deg"], "o", ms=3.5, label="nonlinear (sine-stream)")
        a1.set_ylabel("magnitude [dB]")
        a2.set_ylabel("phase [deg]")
        a2.set_xlabel("omega [rad/s]")
        for a in (a1, a2):
            a.grid(True, which="both", alpha=0.3)
        a1.legend(fontsize=8)
        fig.suptitle(f"{self.bench}: {self.path} loop, {self.amplitude:g} amplitude")
        fig.tight_layout()
        return fig


def _wrap_deg(d):
    return (d + 180.0) % 360.0 - 180.0


def frequency_response(bench: Bench, omegas=None, amplitude: float = 1000.0, *, path: str = "closed",
                       offset: float | None = None, options: SineStreamOptions = SineStreamOptions(),
                       workers: int | None = None, progress: bool = True) -> FrequencyResponse:
    """Sine-stream frequency response of the nonlinear plant, with the linear models alongside.

    Parameters
    ----------
    bench : Bench
    omegas : array, optional
        Frequencies [rad/s]; default 40 log-spaced over 0.1-1000 rad/s.
    amplitude : float
        Excitation amplitude: [N] for ``closed``, [V] for ``open``, [m/s] for ``disturbance``.
    path : {"closed", "open", "disturbance"}
    offset : float, optional
        Operating force [N] (default: the force of the paper's point).
    workers : int, optional
        Processes (default: the cores); 1 runs serially in this process.
    progress : bool
        Show a progress bar.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    w = np.logspace(-1, 3, 40) if omegas is None else np.asarray(omegas, float)
    workers = default_workers() if workers is None else int(workers)
    tic = time.perf_counter()
    tasks = [(bench, path, offset, float(om), float(amplitude), options) for om in w]
    bar = tqdm(total=len(tasks), desc=f"sine-stream {path} {amplitude:g}", disable=not progress, unit="freq")
    points = []
    if workers <= 1:
        for t in tasks:
            points.append(_plant_worker(t))
            bar.update(1)
    else:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        if ctx is not None:  # build the plant path and its integrator once; forked workers inherit them
            system = _plant_path(bench, path, offset)
            _register(system)
            _chunk_integrator(system.key, options.samples, options.chunk_periods, options.rtol, options.atol)
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
            for pt in ex.map(_plant_worker, tasks, chunksize=1):
                points.append(pt)
                bar.update(1)
    bar.close()
    lin = _linear_responses(bench, path, w)
    rows = []
    for pt, k in zip(points, range(len(w)), strict=True):
        row = {"omega_rad_s": pt.omega, "nonlinear_mag_db": pt.mag_db if not pt.error else math.nan,
               "nonlinear_phase_deg": pt.phase_deg if not pt.error else math.nan}
        for model, H in lin.items():
            row[f"{model}_mag_db"] = 20 * math.log10(abs(H[k]))
            row[f"{model}_phase_deg"] = math.degrees(math.atan2(H[k].imag, H[k].real))
        row.update({"thd": pt.thd, "settle_periods": pt.settle_periods, "convergence": pt.convergence,
                    "settled": pt.settled, "error": pt.error, "wall_time_s": pt.wall_time})
        rows.append(row)
    df = pd.DataFrame(rows)
    # unwrap the phases together along frequency so the columns can be compared
    for c in ("nonlinear_phase_deg", "secant_phase_deg", "jacobian_phase_deg"):
        v = df[c].to_numpy(dtype=float, copy=True)
        m = np.isfinite(v)
        v[m] = np.degrees(np.unwrap(np.radians(v[m])))
        df[c] = v
    return FrequencyResponse(bench.name, path, amplitude, points, df, time.perf_counter() - tic, workers)


# ------------------------------------------------------------------------------------------ validity map
def validity_map(bench: Bench, fractions=(0.01, 0.05, 0.1, 0.2, 0.4, 0.6), omegas=None, *, path: str = "closed",
                 mag_tol_db: float = 1.0, phase_tol_deg: float = 5.0, workers: int | None = None,
                 progress: bool = True, options: SineStreamOptions = SineStreamOptions()):
    """The sine-stream at several amplitudes (fractions of the stall force) against both linear models.

    Returns a DataFrame, one row per (amplitude, frequency), with the magnitude and phase
    differences of each linear model from the nonlinear estimate and whether they are within
    ``mag_tol_db`` and ``phase_tol_deg``.
    """
    import pandas as pd

    frames = []
    for f in fractions:
        amp = f * bench.stall_force
        fr = frequency_response(bench, omegas, amp, path=path, workers=workers, progress=progress, options=options)
        df = fr.frame.copy()
        df.insert(0, "amplitude_N", amp)
        df.insert(1, "fraction_of_stall", f)
        for model in ("secant", "jacobian"):
            dm = (df["nonlinear_mag_db"] - df[f"{model}_mag_db"]).abs()
            dp = _wrap_deg(df["nonlinear_phase_deg"] - df[f"{model}_phase_deg"]).abs()
            df[f"{model}_dmag_db"] = dm
            df[f"{model}_dphase_deg"] = dp
            df[f"{model}_valid"] = (dm <= mag_tol_db) & (dp <= phase_tol_deg) & (df["error"] == "")
        frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    out.attrs.update({"bench": bench.name, "mag_tol_db": mag_tol_db, "phase_tol_deg": phase_tol_deg})
    return out


def plot_validity_map(df):
    """Heat map of the normalised error ``max(|dmag|/tol_mag, |dphase|/tol_phase)`` per model; 1 = the limit."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    tm, tp = df.attrs.get("mag_tol_db", 1.0), df.attrs.get("phase_tol_deg", 5.0)
    fracs = np.sort(df["fraction_of_stall"].unique())
    oms = np.sort(df["omega_rad_s"].unique())
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, model in zip(axes, ("secant", "jacobian"), strict=True):
        E = np.full((fracs.size, oms.size), np.nan)
        for i, f in enumerate(fracs):
            sub = df[df["fraction_of_stall"] == f].sort_values("omega_rad_s")
            E[i] = np.maximum(sub[f"{model}_dmag_db"] / tm, sub[f"{model}_dphase_deg"] / tp)
        E = np.clip(np.nan_to_num(E, nan=100.0), 1e-3, 100.0)
        pc = ax.pcolormesh(oms, fracs * 100, E, norm=LogNorm(1e-2, 1e2), cmap="RdYlGn_r", shading="nearest")
        ax.contour(oms, fracs * 100, E, levels=[1.0], colors="k", linewidths=1.2)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("omega [rad/s]")
        ax.set_title(f"{model} model: error / tolerance")
    axes[0].set_ylabel("amplitude [% of stall force]")
    fig.colorbar(pc, ax=axes, label=f"max(|dmag|/{tm:g} dB, |dphase|/{tp:g} deg)")
    return fig


# ------------------------------------------------------------------------------------------ multisine
def schroeder_phases(K: int) -> np.ndarray:
    """Schroeder's phases for K equal lines: a low crest factor."""
    k = np.arange(1, K + 1)
    return -np.pi * k * (k - 1) / K


@functools.lru_cache(maxsize=16)
def _multisine_integrator(key, harmonics: tuple, samples: int, chunk_periods: int, rtol: float, atol: float):
    """IDAS over one period of a Schroeder multisine (lines ``harmonics * omega0``), in ``tau = omega0 t``."""
    system = _SYSTEMS[key]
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
    _register(system)
    harmonics = tuple(int(h) for h in harmonics)
    samples = max(64, 16 * max(harmonics))
    integ, yfun, grid = _multisine_integrator(system.key, harmonics, samples, 1, rtol, atol)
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


def multisine_response(bench: Bench, decades=((0.1, 1.0), (1.0, 10.0), (10.0, 100.0), (100.0, 1000.0)),
                       lines_per_decade: int = 10, amplitude: float = 1000.0, *, path: str = "closed",
                       offset: float | None = None):
    """One multisine per decade (lines at ``k omega0``, ``k = 1..lines_per_decade``).

    Returns a DataFrame like :func:`frequency_response`'s, without the linear columns.
    """
    import pandas as pd

    system = _plant_path(bench, path, offset)
    rows = []
    for lo, _hi in decades:
        oms, H, settled = multisine_point(system, lo, range(1, lines_per_decade + 1), amplitude)
        for w, h in zip(oms, H, strict=True):
            rows.append({"omega_rad_s": float(w), "nonlinear_mag_db": 20 * math.log10(abs(h)),
                         "nonlinear_phase_deg": math.degrees(math.atan2(h.imag, h.real)), "settled": settled})
    return pd.DataFrame(rows).drop_duplicates("omega_rad_s").reset_index(drop=True)
