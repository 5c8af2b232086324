"""How hard a controller works the valve: the chattering figures of a sampled command (docs/controllers.md K9).

* ``hf_power_fraction``: the command's power above ``f_hf`` (100 Hz) as a fraction of its power above DC, from the
  periodogram of the mean-removed command (``scipy.signal.periodogram``, a Hann window: a boundary-layer law on a
  sine puts nearly all its power at the sine's frequency, a chattering one spreads it to the sampling rate);
* ``spool_travel_per_s``: the spool's path per second in full strokes (``sum |dCv| / C_max / duration``), from the
  plant's own spool state when the log has it;
* ``command_tv_V_per_s``: the command's total variation per second, ``sum |dV| / duration`` [V/s].
"""

from __future__ import annotations

import numpy as np

__all__ = ["chattering", "HF_HZ"]

#: the frequency above which a valve command's power counts as chattering [Hz]
HF_HZ = 100.0


def chattering(t, V, bench, Cv=None, f_hf: float = HF_HZ) -> dict:
    """The figures of the module's docstring for a command ``V`` [V] sampled at the times ``t`` [s] (uniform);
    ``Cv`` the spool's conductance state [m^3/(s Pa)] on the same times, if known."""
    from scipy.signal import periodogram

    t, V = np.asarray(t, float), np.asarray(V, float)
    if t.size < 4:
        return {"hf_power_fraction": float("nan"), "spool_travel_per_s": float("nan"),
                "command_tv_V_per_s": float("nan")}
    dt = float(np.median(np.diff(t)))
    duration = float(t[-1] - t[0] + dt)
    f, P = periodogram(V - V.mean(), fs=1.0 / dt, window="hann", detrend=False)
    total = float(P[1:].sum())
    frac = float(P[f > f_hf].sum() / total) if total > 0 else 0.0
    travel = float(np.sum(np.abs(np.diff(np.asarray(Cv, float)))) / bench.C_max / duration) if Cv is not None \
        else float("nan")
    return {"hf_power_fraction": frac, "hf_hz": f_hf, "spool_travel_per_s": travel,
            "command_tv_V_per_s": float(np.sum(np.abs(np.diff(V))) / duration)}
