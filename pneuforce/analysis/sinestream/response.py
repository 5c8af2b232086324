"""Frequency responses of the bench's nonlinear plant: Fig. 6, the validity map, the multisine.

:func:`frequency_response` runs the sine-stream of :mod:`~pneuforce.analysis.sinestream.estimator`
on a :class:`~pneuforce.analysis.sinestream.paths.PlantPath` over a frequency grid (serially or in
forked processes that inherit the built integrator), with the secant and Jacobian loop models
alongside; :func:`validity_map` repeats it over amplitudes; :func:`multisine_response` measures one
Schroeder multisine per decade.
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...model.params import Bench
from ...threads import built_once
from ..freqresp import freq_eval
from ..loop import loop_model
from ..operating import stall_force
from ..protocol import Result
from .estimator import SineStreamOptions, multisine_point, sine_stream_integrator, sine_stream_point
from .paths import PlantPath

__all__ = ["FrequencyResponse", "frequency_response", "validity_map", "plot_validity_map", "multisine_response",
           "default_workers", "VALIDITY_OPTIONS"]


@built_once(maxsize=8)
def _plant_path(bench: Bench, path: str, offset):
    return PlantPath(bench, path, offset)


def _plant_worker(args):
    bench, path, offset, omega, amplitude, options = args
    return sine_stream_point(_plant_path(bench, path, offset), omega, amplitude, options)


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


def _linear_responses(bench: Bench, path: str, omegas) -> dict[str, np.ndarray]:
    """The secant and Jacobian models on the same path, at the paper's point."""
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
class FrequencyResponse(Result):
    """A nonlinear frequency response with the linear models alongside.

    ``frame`` has one row per frequency: ``omega_rad_s``, ``nonlinear_mag_db``,
    ``nonlinear_phase_deg``, ``secant_mag_db``, ``secant_phase_deg``, ``jacobian_mag_db``,
    ``jacobian_phase_deg``, ``thd``, ``settle_periods``, ``convergence``, ``settled``, ``error``.
    """

    bench: Bench
    path: str
    amplitude: float
    points: list
    frame: object
    wall_time: float
    workers: int

    def to_frame(self):
        """The table: one row per frequency (the columns above)."""
        return self.frame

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
        fig.suptitle(f"{self.bench.name}: {self.path} loop, {self.amplitude:g} amplitude")
        fig.tight_layout()
        return fig


def _wrap_deg(d):
    return (d + 180.0) % 360.0 - 180.0


def _omegas(omegas) -> np.ndarray:
    """The frequencies [rad/s] asked for: a non-empty list of finite numbers > 0 (or unit strings such as "2 Hz"),
    ``InputError`` naming the first that is not."""
    from ...specfile import quantity

    vals = [omegas] if isinstance(omegas, int | float | str) else list(np.ravel(np.asarray(omegas, dtype=object)))
    if not vals:
        raise InputError("omegas = []: give one frequency or more, each > 0 rad/s")
    return np.array([quantity("omegas", v, "rad/s", 0.0, 1e6, lo_open=True) for v in vals], float)


def frequency_response(bench: Bench, omegas=None, amplitude: float = 1000.0, *, path: str = "closed",
                       offset: float | None = None, options: SineStreamOptions | None = None,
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

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> fr = frequency_response(load_bench("bertolino2025"), [10.0, 100.0], workers=1, progress=False)
    >>> len(fr.to_frame()), fr.summary()["failed_points"]
    (2, 0)
    """
    import pandas as pd
    from tqdm.auto import tqdm

    w = np.logspace(-1, 3, 40) if omegas is None else _omegas(omegas)
    options = options or SineStreamOptions()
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
            sine_stream_integrator(system, options.samples, options.chunk_periods, options.rtol, options.atol,
                                   options.jit)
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
    return FrequencyResponse(bench, path, amplitude, points, df, time.perf_counter() - tic, workers)


# ------------------------------------------------------------------------------------------ validity map
#: the validity map's sine-streams: the map sorts each point against tolerances of the order of 1 dB and 5 deg, so
#: it integrates at rtol 1e-6 (atol 1e-7 on the scaled states) where Fig. 6 takes 1e-7: over the report's map (six
#: amplitudes, 24 frequencies) the estimates moved by 0.0022 dB and 0.056 deg at most, for two thirds of the time
#: (tests/test_sinestream.py holds the agreement)
VALIDITY_OPTIONS = SineStreamOptions(rtol=1e-6, atol=1e-7)


def validity_map(bench: Bench, fractions=(0.01, 0.05, 0.1, 0.2, 0.4, 0.6), omegas=None, *, path: str = "closed",
                 mag_tol_db: float = 1.0, phase_tol_deg: float = 5.0, workers: int | None = None,
                 progress: bool = True, options: SineStreamOptions | None = None):
    """The sine-stream at several amplitudes (fractions of the stall force) against both linear models.

    Returns a DataFrame, one row per (amplitude, frequency), with the magnitude and phase
    differences of each linear model from the nonlinear estimate and whether they are within
    ``mag_tol_db`` and ``phase_tol_deg``. ``options``: the estimator's settings (default
    :data:`VALIDITY_OPTIONS`).
    """
    import pandas as pd

    options = VALIDITY_OPTIONS if options is None else options
    frames = []
    for f in fractions:
        amp = f * stall_force(bench)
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
