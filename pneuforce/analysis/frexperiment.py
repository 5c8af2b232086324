"""A measured closed-loop frequency response as a calibration experiment (docs/calibration.md R1).

The model of the experiment is the exact-Jacobian linearisation of the closed loop at the equilibrium holding the
response's force, ``F_m/F_set`` at the measured frequencies (:func:`closed_loop_response`); its Jacobian in the
fitted parameters comes from central differences of that closed form, not from sensitivities of a simulation.
"""

from __future__ import annotations

import numpy as np

from ..model.params import Bench
from ..model.plant import plant_for
from .recordings import FrequencyResponseData

__all__ = ["FRExperiment", "closed_loop_response"]


def closed_loop_response(bench: Bench, omega, force: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``F_m/F_set`` of the exact-Jacobian closed loop at the equilibrium holding ``force`` [N]: magnitude [dB]
    and unwrapped phase [deg] at ``omega`` [rad/s]."""
    from .freqresp import freq_eval
    from .linearize import linearize
    from .operating import trim

    plant = plant_for(bench, loop="closed")
    op = trim(bench, force, loop="closed", plant=plant)
    H = freq_eval(linearize(plant, op, inputs=["F_set"], outputs=["F_m"]).sys, omega)
    return 20 * np.log10(np.abs(H)), np.degrees(np.unwrap(np.angle(H)))


class FRExperiment:
    """A measured closed-loop frequency response: the exact-Jacobian linearisation at the equilibrium holding the
    response's force, ``F_m/F_set`` at the measured frequencies. Its Jacobian in the parameters is taken by
    central differences of that closed form (step 1e-6 of each parameter, relative: truncation ~1e-12, the
    linearisation's rounding ~1e-10), not by sensitivities of a simulation."""

    def __init__(self, bench: Bench, rec: FrequencyResponseData, names, scale):
        self.rec, self.bench, self.names, self.scale = rec, bench, list(names), np.asarray(scale, float)
        self.extra_names, self.extra_init, self.extra_scale, self.extra_bounds = [], [], [], []
        self.m = 2 * rec.omega.size
        self.channel_rows = {"mag_db": (0, rec.omega.size, np.arange(rec.omega.size), None),
                             "phase_deg": (rec.omega.size, self.m, np.arange(rec.omega.size), None)}

    def model(self, theta) -> dict:
        b = self.bench.replace(**{k: float(v) for k, v in zip(self.names, np.asarray(theta) * self.scale,
                                                               strict=True)})
        mag, phase = closed_loop_response(b, self.rec.omega, self.rec.force)
        # the branch of the data: the difference wrapped into (-180, 180]
        phase = self.rec.phase_deg + (phase - self.rec.phase_deg + 180.0) % 360.0 - 180.0
        return {"mag_db": mag, "phase_deg": phase}

    def residuals(self, theta):
        m = self.model(theta)
        r = self.rec
        return np.concatenate([(m["mag_db"] - r.mag_db) / r.mag_std, (m["phase_deg"] - r.phase_deg) / r.phase_std])

    def jacobian(self, theta):
        theta = np.asarray(theta, float)
        r0 = self.residuals(theta)
        J = np.zeros((r0.size, theta.size))
        for j in range(theta.size):
            h = 1e-6 * max(abs(theta[j]), 1.0)
            e = np.zeros(theta.size)
            e[j] = h
            J[:, j] = (self.residuals(theta + e) - self.residuals(theta - e)) / (2 * h)
        return r0, J
