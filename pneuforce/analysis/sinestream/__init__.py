"""Frequency response of the nonlinear plant by sine-stream simulation, and where the linear models hold.

* :mod:`.estimator`: the estimator (sine-stream and multisine) for any :class:`~.estimator.FRSystem`;
* :mod:`.paths`: the plant on its closed, open and disturbance paths, and two test systems;
* :mod:`.response`: Fig. 6, the validity map over amplitudes, the multisine per decade.
"""

from .estimator import (
    FRPoint,
    FRSystem,
    SineStreamOptions,
    estimate_fundamentals,
    fundamental,
    multisine_point,
    schroeder_phases,
    sine_stream_dae,
    sine_stream_integrator,
    sine_stream_point,
)
from .paths import PATHS, LinearPath, PlantPath, StaticPath
from .response import (
    FrequencyResponse,
    default_workers,
    frequency_response,
    multisine_response,
    plot_validity_map,
    validity_map,
)

__all__ = [
    "FRSystem", "SineStreamOptions", "FRPoint", "sine_stream_point", "sine_stream_dae", "sine_stream_integrator",
    "estimate_fundamentals", "fundamental", "schroeder_phases", "multisine_point",
    "PATHS", "PlantPath", "LinearPath", "StaticPath",
    "FrequencyResponse", "frequency_response", "validity_map", "plot_validity_map", "multisine_response",
    "default_workers",
]
