"""pneuforce: design toolkit for pneumatic force-control servo systems.

The package is layered; data flows one way (bench file -> parameters -> plant -> consumers):

* :mod:`pneuforce.model`: bench parameters (:mod:`~pneuforce.model.params`), units, the ISO 6358
  flow law, the PI law, the loop delay, the CasADi plant (:mod:`~pneuforce.model.plant`, written once
  with every parameter symbolic) and the input signals;
* :mod:`pneuforce.analysis`: IDAS simulation, operating points, exact linearization, the paper's
  secant model and its three-way check, the Fig. 4 loop, margins, sensitivities, the margin fit and
  the nonlinear frequency response (sine-stream);
* :mod:`pneuforce.control`: PI tuning, the linear MPC and its runner against the nonlinear plant;
* :mod:`pneuforce.batch`: tuning sweeps on dask.distributed;
* :mod:`pneuforce.app`: the ``pneuforce`` command, the report and the figures.

The names most used are importable from here.
"""

from .analysis.check import SecantCheck, secant_check
from .analysis.freqresp import bandwidth, loop_margins, peak_sensitivity
from .analysis.linearize import LinearModel, linearize
from .analysis.loop import LoopModel, loop_model
from .analysis.margins import compare_to_paper, loop_figures
from .analysis.operating import OperatingPoint, paper_point, stall_force, trim
from .analysis.secant import secant_coefficients
from .analysis.simulate import SimulationResult, simulate
from .errors import OperatingPointError, ParameterError, PneuforceError, SimulationError
from .model.flow import iso6358_mass_flow
from .model.params import Bench, list_benches, load_bench
from .model.pi import DiscretePI
from .model.plant import Plant, PlantOptions, build_plant, plant_for
from .model.signals import (
    Chirp,
    Constant,
    RodConstantSpeed,
    RodSine,
    RodStill,
    Sampled,
    Scenario,
    Sine,
    Step,
)

__version__ = "0.2.0"

__all__ = [
    "Bench", "load_bench", "list_benches",
    "Plant", "PlantOptions", "build_plant", "plant_for",
    "iso6358_mass_flow", "DiscretePI",
    "OperatingPoint", "paper_point", "trim", "stall_force",
    "Scenario", "Constant", "Step", "Sine", "Chirp", "Sampled", "RodStill", "RodSine", "RodConstantSpeed",
    "SimulationResult", "simulate",
    "LinearModel", "linearize", "LoopModel", "loop_model", "secant_coefficients", "SecantCheck", "secant_check",
    "loop_margins", "bandwidth", "peak_sensitivity", "loop_figures", "compare_to_paper",
    "PneuforceError", "ParameterError", "SimulationError", "OperatingPointError",
]
