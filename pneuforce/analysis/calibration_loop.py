"""One full calibration loop on synthetic data (docs/calibration.md): a truth made from a bench, recordings
made from it with sensor noise, the fit, and the margins and closed-loop response before and after; what the
report and notebook 06 show."""

from __future__ import annotations

import numpy as np

from ..model.params import Bench
from ..model.signals import Scenario
from .calibrate import calibrate, closed_loop_response

__all__ = ["calibration_loop", "plot_calibration_loop"]


def calibration_loop(bench: Bench, truth_factors: dict | None = None, *, duration: float = 1.0,
                     noise: dict | None = None, seed: int = 0, omega=None, jit: bool | None = None) -> dict:
    """One full calibration loop on synthetic data (docs/calibration.md): a truth made from ``bench`` by
    ``truth_factors`` (name -> factor), a setpoint step and a chirp recorded from it with sensor noise,
    the fit started from ``bench``; the margins and the closed loop's frequency response ``F_m/F_set``
    (:func:`closed_loop_response`, what a measured response is compared with) of the start, the fit and the
    truth. ``jit`` is :func:`~pneuforce.analysis.calibrate.calibrate`'s (unset: compiled where gcc is).
    """
    import tempfile
    from pathlib import Path

    from ..model.signals import Chirp, Step
    from .margins import loop_figures
    from .recordings import make_recording, read_recording, write_recording

    factors = truth_factors or {"xi_n": 1.25, "C_max": 1.1}
    truth = bench.replace(**{k: float(getattr(bench, k)) * f for k, f in factors.items()})
    noise = noise if noise is not None else {"F_m": 2.0, "P1": 300.0, "P2": 300.0}
    scens = {"step": Scenario(Step(final=2000.0, t_step=0.1)),
             "chirp": Scenario(Chirp(amplitude=500.0, omega0=5.0, omega1=100.0, duration=duration))}
    with tempfile.TemporaryDirectory() as tmp:
        recs = []
        for k, (name, sc) in enumerate(scens.items()):
            f = Path(tmp) / f"{name}.csv"
            write_recording(make_recording(truth, sc, duration, noise=noise, seed=seed + k, interpolation="spline"), f)
            recs.append(read_recording(f))
    res = calibrate(bench, recs, list(factors), suggest=False, jit=jit)
    w = np.logspace(0, 3, 200) if omega is None else np.asarray(omega, float)
    benches = {"start": bench, "fitted": res.bench, "truth": truth}
    margins, response = {}, {}
    for key, b in benches.items():
        margins[key] = loop_figures(b, "jacobian")
        mag, phase = closed_loop_response(b, w)
        response[key] = {"mag_db": mag, "phase_deg": phase}
    return {"result": res, "truth": truth, "margins": margins, "omega": w, "response": response}


def plot_calibration_loop(loop: dict):
    """The closed loop's magnitude and phase for the start, the fit and the truth."""
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    w = loop["omega"]
    for key, style in (("start", ":"), ("truth", "-"), ("fitted", "--")):
        r = loop["response"][key]
        a.semilogx(w, r["mag_db"], style, label=key)
        b.semilogx(w, r["phase_deg"], style, label=key)
    a.set_ylabel("|F_m/F_set| [dB]")
    b.set_ylabel("phase [deg]")
    b.set_xlabel("omega [rad/s]")
    a.legend(fontsize=8)
    a.set_title("closed loop F_m/F_set before and after calibration (exact Jacobian)", fontsize=9)
    fig.tight_layout()
    return fig
