"""pneuforce: design toolkit for pneumatic force-control servo systems.

The nonlinear plant is written once, as CasADi expressions with symbolic parameters
(:mod:`pneuforce.plant`); simulation (:mod:`pneuforce.simulate`), operating points
(:mod:`pneuforce.operating`), exact linearization (:mod:`pneuforce.linearize`) and the
check of the paper's secant model (:mod:`pneuforce.secant`) all consume it.
"""

from .errors import OperatingPointError, ParameterError, PneuforceError, SimulationError
from .flow import iso6358_mass_flow
from .operating import OperatingPoint, paper_point, trim
from .params import Bench, list_benches, load_bench
from .plant import Plant, PlantOptions, build_plant, plant_for
from .signals import (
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
from .simulate import SimulationResult, simulate

__version__ = "0.1.0"

__all__ = [
    "Bench", "load_bench", "list_benches",
    "Plant", "PlantOptions", "build_plant", "plant_for",
    "iso6358_mass_flow",
    "OperatingPoint", "paper_point", "trim",
    "Scenario", "Constant", "Step", "Sine", "Chirp", "Sampled", "RodStill", "RodSine", "RodConstantSpeed",
    "SimulationResult", "simulate",
    "PneuforceError", "ParameterError", "SimulationError", "OperatingPointError",
]
