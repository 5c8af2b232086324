"""The pneumatic plant as a system the sine-stream measures, on each of its paths, and two test systems.

:class:`PlantPath` is the plant of :mod:`pneuforce.model.plant` driven on the closed loop
(``F_set -> F_e``), the open loop (``V_ref -> F_e``) or the disturbance path (rod speed ``-> F_e``)
about a blocked-rod equilibrium; :class:`LinearPath` and :class:`StaticPath` put a state-space system
and a static nonlinearity through the same estimator, for its tests.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import InputError
from ...model.params import Bench
from ...model.plant import plant_for
from ..operating import paper_point, trim

__all__ = ["PATHS", "PlantPath", "LinearPath", "StaticPath"]

PATHS = ("closed", "open", "disturbance")


class PlantPath:
    """The pneumatic plant on one path.

    ``closed``: excitation added to ``F_set`` [N]; ``open``: added to ``V_ref`` [V];
    ``disturbance``: rod speed ``v = e`` [m/s] (position ``x = (A/omega)(1 - cos omega t)``)
    with ``F_set`` held. Output ``F_e`` [N]. The operating point is a blocked-rod equilibrium
    at the offset (by default the force of the paper's point, with the chambers at its
    pressures ``P10``, ``P20``).
    """

    def __init__(self, bench: Bench, path: str = "closed", offset: float | None = None):
        if path not in PATHS:
            raise InputError(f"path = {path!r}: must be closed, open or disturbance")
        self.bench, self.path = bench, path
        loop = "open" if path == "open" else "closed"
        self.plant = plant_for(bench, loop=loop)
        pp = paper_point(bench)
        F0 = float(pp.outputs["F_e"]) if offset is None or path == "open" else float(offset)
        P_sum = bench.P_10 + bench.P_20 if bench.C_leak == 0 else None
        self.op = trim(bench, F0, loop=loop, P_sum=P_sum, plant=self.plant)
        self.offset = float(self.op.inputs[self.plant.input_names[0]]) if path != "disturbance" else 0.0
        pl = self.plant
        self.nx, self.nz, self.x_scale, self.z_scale = pl.nx, pl.nz, pl.x_scale, pl.z_scale
        # the operating inputs are parameters too, so that one integrator serves every operating point
        self._u0 = ca.SX.sym("u0", pl.nu)
        self.x, self.z, self.p = pl.x, pl.z, ca.vertcat(pl.p, self._u0)
        self.key = ("plant", pl.options, path)

    def exprs(self, e, omega, amplitude):
        pl = self.plant
        u0 = self._u0
        cmd = pl.input_names[0]  # F_set (closed loop) or V_ref (open loop)
        if self.path == "disturbance":
            u = pl.input_vector(**{cmd: u0[0]}, x_rod=u0[1] + e[1], v_rod=e[0], a_rod=e[2])
        else:
            u = pl.input_vector(**{cmd: u0[0] + e[0]}, x_rod=u0[1])
        ode, alg, y = pl.f(pl.x, pl.z, u, pl.p)
        return ode, alg, y[pl.output_names.index("F_e")]

    def param_values(self) -> np.ndarray:
        return np.concatenate([self.plant.param_vector(self.bench), self.op.u])

    def initial(self):
        return self.op.x.copy(), self.op.z.copy()


class LinearPath:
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


class StaticPath:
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
