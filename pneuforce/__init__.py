"""pneuforce: design toolkit for pneumatic force-control servo systems.

The package is layered; data flows one way (bench file -> parameters -> plant -> consumers):

* :mod:`pneuforce.model`: bench parameters (:mod:`~pneuforce.model.params`), units, the ISO 6358
  flow law, the PI law, the loop delay, the CasADi plant (:mod:`~pneuforce.model.plant`, written once
  with every parameter symbolic) and the input signals;
* :mod:`pneuforce.analysis`: IDAS simulation, operating points, exact linearization, the paper's
  secant model and its three-way check, the Fig. 4 loop, margins, sensitivities, the margin fit and
  the nonlinear frequency response (sine-stream);
* :mod:`pneuforce.control`: PI tuning, the linear MPC and its runner against the nonlinear plant, the load
  simulation and the C exports;
* :mod:`pneuforce.design`: the design record (docs/design.md): one file for a bench, its controller, its
  requirements and their verification, and ``check``;
* :mod:`pneuforce.batch`: tuning sweeps on dask.distributed;
* :mod:`pneuforce.app`: the ``pneuforce`` command, the report and the figures.

The names most used are importable from here.
"""

import importlib

#: public name -> the module that defines it; imported on first use (PEP 562), so that ``import pneuforce``
#: and the command line start fast and a bad argument is answered before python-control or CasADi load
_LAZY = {
    "SecantCheck": "analysis.check", "secant_check": "analysis.check",
    "bandwidth": "analysis.freqresp", "loop_margins": "analysis.freqresp", "peak_sensitivity": "analysis.freqresp",
    "LinearModel": "analysis.linearize", "linearize": "analysis.linearize",
    "LoopModel": "analysis.loop", "loop_model": "analysis.loop",
    "compare_to_paper": "analysis.margins", "loop_figures": "analysis.margins",
    "OperatingPoint": "analysis.operating", "paper_point": "analysis.operating", "stall_force": "analysis.operating",
    "trim": "analysis.operating",
    "secant_coefficients": "analysis.secant",
    "SimulationResult": "analysis.simulate", "simulate": "analysis.simulate",
    "OperatingPointError": "errors", "ParameterError": "errors", "PneuforceError": "errors",
    "SimulationError": "errors",
    "iso6358_mass_flow": "model.flow",
    "Bench": "model.params", "list_benches": "model.benchfile", "load_bench": "model.benchfile",
    "DiscretePI": "model.pi",
    "Plant": "model.plant", "PlantOptions": "model.plant", "build_plant": "model.plant", "plant_for": "model.plant",
    **{k: "model.signals" for k in ("Chirp", "Constant", "RodConstantSpeed", "RodSine", "RodStill", "Sampled",
                                     "Scenario", "Sine", "Step")},
    # sampled motions and load-simulation profiles (docs/signals.md)
    **{k: "model.profiles" for k in ("RodSampled", "RodPieces", "RodSineSweep", "scurve_moves", "read_trajectory",
                                     "read_force")},
    # the workflows a notebook runs
    "sensitivities": "analysis.sensitivity",
    "read_recording": "analysis.recordings", "write_recording": "analysis.recordings",
    "make_recording": "analysis.recordings",
    "calibrate": "analysis.calibrate", "CalibrationResult": "analysis.calibrate",
    "frequency_response": "analysis.sinestream",
    "tune_pi": "control.tuning", "verify_nonlinear": "control.tuning", "TuningResult": "control.tuning",
    "load_mpc_spec": "control.mpc_runner", "run_mpc": "control.mpc_runner",
    "load_loadsim_spec": "control.loadsim", "run_loadsim": "control.loadsim",
    "export_pi": "control.export", "export_mpc": "control.export", "export_plant": "control.plant_export",
    # every result type a workflow returns (issue 44)
    "FrequencyResponse": "analysis.sinestream", "LoadSimResult": "control.loadsim", "MPCRun": "control.mpc_runner",
    "RobustResult": "analysis.robust", "RobustDesign": "control.robust_tuning", "SMCDesign": "control.smc",
    "InputError": "errors",
    # the design record (docs/design.md)
    "Design": "design.record", "load_design": "design.record", "write_design": "design.record",
    "pi_design": "design.record", "Verification": "design.verify", "verify": "design.verify",
    "CheckReport": "design.verify", "check_design": "design.verify",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pneuforce' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.3.0"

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
    "RodSampled", "RodPieces", "RodSineSweep", "scurve_moves", "read_trajectory", "read_force",
    "sensitivities", "read_recording", "write_recording", "make_recording", "calibrate", "CalibrationResult",
    "frequency_response", "tune_pi", "verify_nonlinear", "TuningResult", "load_mpc_spec", "run_mpc",
    "load_loadsim_spec", "run_loadsim", "export_pi", "export_mpc", "export_plant",
    "FrequencyResponse", "LoadSimResult", "MPCRun", "RobustResult", "RobustDesign", "SMCDesign", "InputError",
    "Design", "load_design", "write_design", "pi_design", "Verification", "verify", "CheckReport", "check_design",
]
