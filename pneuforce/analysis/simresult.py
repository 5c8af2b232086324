"""What a simulation returns, and the evaluation of Functions over its output grid.

:class:`SimulationResult` holds the named signals of one run (states, algebraic variables and inputs at once, the
outputs computed on first use, :class:`_Signals`); :func:`on_columns` evaluates a CasADi Function point by point
over a grid, in chunks through numpy buffers (the one home of that evaluation: the inputs, the feedforward, the
outputs and the scenario's checks of :mod:`pneuforce.analysis.simulate` go through it; it lives in
:mod:`pneuforce.fastcall`, below the layers, so that the model's signals use it too).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..fastcall import MAP_CHUNK, on_columns
from ..jit import jit_options
from ..model.params import Bench
from ..model.plant import Plant
from ..model.signals import Scenario
from ..threads import built_once
from .protocol import Result

__all__ = ["SimulationResult", "on_columns", "MAP_CHUNK", "outputs_on_grid"]


@dataclass
class SimulationResult(Result):
    """Named signals on the output grid (SI).

    Attributes
    ----------
    t : ndarray
        Output times [s].
    signals : dict of ndarray
        States, algebraic variables, inputs and outputs by name.
    bench : Bench
        The bench simulated.
    wall_time : float
        Wall-clock time of the integration [s].
    """

    t: np.ndarray
    signals: Mapping[str, np.ndarray]
    bench: Bench | None = None
    scenario: Scenario | None = None
    wall_time: float = 0.0
    complete: bool = True
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; known: {', '.join(self.signals)}") from None

    def to_frame(self):
        """A pandas DataFrame indexed by time [s], one column per signal."""
        import pandas as pd

        df = pd.DataFrame({k: self.signals[k] for k in self.signals}, index=pd.Index(self.t, name="t_s"))
        df.attrs.update({"bench": getattr(self.bench, "name", ""), "wall_time_s": self.wall_time})
        return df

    def to_recording(self):
        """The result as a recording table (docs/calibration.md R1): ``t [s]``, the input, the measured channels and
        the rod's motion under their recording names and SI units, then every other signal (its SI unit in the
        header where the plant names one). ``attrs["interpolation"]`` says how to rebuild the inputs from these
        samples: a sampled input's own reconstruction, the spline for an analytic one (the nearest to a continuous
        signal, docs/signals.md S2). :func:`pneuforce.analysis.recordings.write_recording` writes it so that
        ``calibrate`` and ``read_recording`` read it back."""
        import pandas as pd

        units = {"F_set": "N", "V_ref": "V", "F_m": "N", "F_e": "N", "P1": "Pa", "P2": "Pa", "x_rod": "m",
                 "v_rod": "m/s", "a_rod": "m/s^2", "V_ff": "V", "F_fr": "N", "Cv": "m^3/(s Pa)"}
        loop = "open" if "F_set" not in self.signals else "closed"
        cmd = "F_set" if loop == "closed" else "V_ref"
        first = [cmd, "F_m", "F_e", "P1", "P2", "x_rod", "v_rod"]
        cols = {"t [s]": self.t}
        for name in first + [n for n in self.signals if n not in first]:
            if name not in self.signals:
                continue
            # in the closed loop the valve command is an output, not the recording's open-loop input V_ref
            label = "V_valve" if name == "V_ref" and cmd == "F_set" else name
            cols[f"{label} [{units[name]}]" if name in units else label] = np.asarray(self.signals[name], float)
        df = pd.DataFrame(cols)
        interp = {"command": "spline", "rod": "spline"}
        if self.scenario is not None:
            for key, part in (("command", self.scenario.command), ("rod", self.scenario.rod)):
                if getattr(part, "n_u", 0):
                    interp[key] = "spline" if part.interpolation == "exact" else part.interpolation
        df.attrs["interpolation"] = interp
        df.attrs["loop"] = loop
        return df

    def summary(self) -> dict[str, float]:
        """Key figures (SI): final force, pressure extremes, simulated and wall time."""
        P = np.concatenate([self["P1"], self["P2"]])
        return {
            "final_force_N": float(self["F_e"][-1]),
            "min_pressure_Pa": float(P.min()),
            "max_pressure_Pa": float(P.max()),
            "sim_time_s": float(self.t[-1] - self.t[0]),
            "wall_time_s": float(self.wall_time),
            "real_time_factor": float((self.t[-1] - self.t[0]) / max(self.wall_time, 1e-12)),
            "n_points": int(self.t.size),
        }

    def plot(self, signals=None, ax=None):
        """Force, pressures and valve signals against time; returns the figure."""
        import matplotlib.pyplot as plt

        if ax is not None:
            fig = ax.figure
            axes = [ax]
            groups = [signals or ["F_e"]]
        else:
            groups = [[s for s in ("F_set", "F_e", "F_m") if s in self.signals], ["P1", "P2"], ["V_ref"]]
            if signals:
                groups = [list(signals)]
            fig, axes = plt.subplots(len(groups), 1, sharex=True, figsize=(8, 2.4 * len(groups)),
                                     squeeze=False)
            axes = list(axes[:, 0])
        units = {"F_set": "N", "F_e": "N", "F_m": "N", "P1": "bar", "P2": "bar", "V_ref": "V"}
        for a, group in zip(axes, groups, strict=False):
            for s in group:
                scale = 1e-5 if units.get(s) == "bar" else 1.0
                a.plot(self.t, self[s] * scale, label=s)
            a.set_ylabel(", ".join(sorted({units.get(s, '') for s in group})))
            a.grid(True, alpha=0.3)
            a.legend(loc="best", fontsize=8)
        axes[-1].set_xlabel("t [s]")
        name = getattr(self.bench, "name", "")
        fig.suptitle(f"pneuforce simulation: {name}" + ("" if self.complete else " (incomplete)"))
        fig.tight_layout()
        return fig


@built_once(maxsize=32)
def _output_function(plant: Plant, compiled: bool = False) -> ca.Function:
    """The plant's outputs ``(x, z, u, p) -> y``; ``compiled``: by the C compiler (a compiled run's outputs over a
    long grid cost less than interpreted; docs/conventions.md U10 keeps the object between processes)."""
    return ca.Function("outputs", [plant.x, plant.z, plant.u, plant.p], [plant.y], jit_options() if compiled else {})


class _Signals(Mapping):
    """States, algebraic variables and inputs at once; the outputs computed on first use.

    Evaluating every output on a long grid costs more than the integration itself, and a caller
    that wants a summary or a few states does not need them.
    """

    def __init__(self, eager: dict, compute_outputs, output_names):
        self._d = dict(eager)
        self._compute = compute_outputs
        self._names = list(eager) + [n for n in output_names if n not in eager]

    def _fill(self):
        if self._compute is not None:
            for k, v in self._compute().items():
                self._d.setdefault(k, v)
            self._compute = None

    def __getitem__(self, key):
        if key not in self._d and key in self._names:
            self._fill()
        return self._d[key]

    def __iter__(self):
        return iter(self._names)

    def __len__(self):
        return len(self._names)


def outputs_on_grid(plant: Plant, xs, zs, t, theta, p, inputs_fun, ff_fun=None, w=None, compiled: bool = False):
    """The named signals on the grid ``t`` from the scaled states ``xs``, ``zs``: states, algebraic variables and
    inputs (``inputs_fun(t, theta, w)``, the feedforward ``ff_fun`` where given) at once, outputs on first use
    (``compiled``: the outputs' Function compiled, for a compiled run)."""
    N = t.size
    w = np.zeros((0, N)) if w is None else w
    U = on_columns(inputs_fun, t.reshape(1, -1), theta.reshape(-1, 1), w)
    X = xs * plant.x_scale[:, None]
    Z = zs * plant.z_scale[:, None] if plant.nz else np.zeros((0, N))
    if ff_fun is not None:  # the feedforward is a function of the states: evaluated on the grid like an output
        U[plant.input_names.index("V_ff")] = on_columns(ff_fun, t.reshape(1, -1), theta.reshape(-1, 1), w, X, Z,
                                                        p.reshape(-1, 1)).ravel()
    # each signal a row of its matrix (a view: the outputs below are computed from the same matrices, which the
    # result keeps for them; copies doubled a long run's memory)
    eager: dict[str, np.ndarray] = {}
    for names, M in ((plant.state_names, X), (plant.alg_names, Z), (plant.input_names, U)):
        for k, name in enumerate(names):
            eager.setdefault(name, M[k])

    def outputs():
        Y = on_columns(_output_function(plant, compiled), X, Z, U, p.reshape(-1, 1))
        return {name: np.array(Y[k], dtype=float) for k, name in enumerate(plant.output_names)}

    return _Signals(eager, outputs, plant.output_names)
