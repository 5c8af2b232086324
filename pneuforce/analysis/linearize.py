"""Exact Jacobian linearization of the plant (CasADi AD), with the algebraic variable eliminated.

At a point ``(x0, z0, u0)`` the DAE ``dx/dt = f(x, z, u)``, ``0 = g(x, z, u)``,
``y = h(x, z, u)`` linearizes to

``A = f_x - f_z g_z^-1 g_x``, ``B = f_u - f_z g_z^-1 g_u``,
``C = h_x - h_z g_z^-1 g_x``, ``D = h_u - h_z g_z^-1 g_u``,

all from CasADi's exact derivatives of the very expressions IDAS integrates. The drift
``f(x0, z0, u0)`` is returned alongside: it is zero only at an equilibrium (the paper's
point of Section IV is not one).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from ..errors import InputError
from ..fastcall import FastFunction
from ..model.plant import Plant
from ..threads import built_once
from .operating import OperatingPoint

__all__ = ["LinearModel", "linearize", "jacobian_functions"]


@dataclass(frozen=True)
class LinearModel:
    """A linearization: the python-control system plus what it was taken about.

    Attributes
    ----------
    sys : control.StateSpace
        Named states, inputs and outputs (SI).
    drift : ndarray
        ``dx/dt`` at the point [SI] (zero at an equilibrium).
    point : OperatingPoint
    """

    sys: control.StateSpace
    drift: np.ndarray
    point: OperatingPoint

    @property
    def A(self) -> np.ndarray:
        return np.asarray(self.sys.A)

    @property
    def B(self) -> np.ndarray:
        return np.asarray(self.sys.B)

    @property
    def C(self) -> np.ndarray:
        return np.asarray(self.sys.C)

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.sys.D)

    def transfer_function(self, output: str, input: str) -> control.TransferFunction:
        """The SISO transfer function from one named input to one named output."""
        sys = self.sys
        outs, ins = list(sys.output_labels), list(sys.input_labels)
        if output not in outs or input not in ins:
            raise KeyError(f"no path {input!r} -> {output!r}; inputs {', '.join(ins)}, outputs {', '.join(outs)}")
        i, j = outs.index(output), ins.index(input)
        return control.ss2tf(control.ss(sys.A, sys.B[:, [j]], sys.C[[i], :], sys.D[[i]][:, [j]]))

    def rod_motion_path(self, output: str = "F_e", s=None):
        """The rod's motion as one input, its speed: ``G_v + G_x/s + G_a s`` (the position ``v/s`` and the
        acceleration ``s v`` folded into the speed's path). The one home of this path: the transfer function
        (``s`` unset), or its complex value at a complex ``s`` (each path evaluated there, then combined)."""
        G = {k: self.transfer_function(output, k) for k in ("v_rod", "x_rod", "a_rod")}
        if s is None:
            s = control.tf("s")
        else:
            G = {k: complex(g(s)) for k, g in G.items()}
        return G["v_rod"] + G["x_rod"] / s + G["a_rod"] * s


@built_once(maxsize=128)
def jacobian_functions(plant: Plant, inputs: tuple[str, ...] | None = None,
                       outputs: tuple[str, ...] | None = None) -> ca.Function:
    """``(x, z, u, p) -> (A, B, C, D, drift)`` with ``z`` eliminated exactly (SI).

    ``inputs``/``outputs`` select the columns of ``B, D`` and the rows of ``C, D``
    (outputs may also name states); default: all. Built once per selection.
    """
    x, z, u, p = plant.x, plant.z, plant.u, plant.p
    in_names = plant.input_names if inputs is None else inputs
    out_names = plant.output_names if outputs is None else outputs
    for nm in in_names:
        if nm not in plant.input_names:
            raise KeyError(f"no input {nm!r}; inputs are {', '.join(plant.input_names)}")
    rows = []
    for nm in out_names:
        if nm in plant.output_names:
            rows.append(plant.y[plant.output_names.index(nm)])
        elif nm in plant.state_names:
            rows.append(x[plant.state_names.index(nm)])
        else:
            raise KeyError(f"no output {nm!r}; outputs are {', '.join(plant.output_names)} and the states")
    h = ca.vertcat(*rows)
    us = ca.vertcat(*[u[plant.input_names.index(nm)] for nm in in_names])
    f, g = plant.ode, plant.alg
    fx, fu = ca.jacobian(f, x), ca.jacobian(f, us)
    hx, hu = ca.jacobian(h, x), ca.jacobian(h, us)
    if plant.nz:
        fz, gz, gx, gu = ca.jacobian(f, z), ca.jacobian(g, z), ca.jacobian(g, x), ca.jacobian(g, us)
        hz = ca.jacobian(h, z)
        # dz = -gz^-1 (gx dx + gu du)
        Zx = -ca.solve(gz, gx)
        Zu = -ca.solve(gz, gu)
        A = fx + ca.mtimes(fz, Zx)
        B = fu + ca.mtimes(fz, Zu)
        C = hx + ca.mtimes(hz, Zx)
        D = hu + ca.mtimes(hz, Zu)
    else:
        A, B, C, D = fx, fu, hx, hu
    return ca.Function("lin", [x, z, u, p], [A, B, C, D, f], ["x", "z", "u", "p"], ["A", "B", "C", "D", "drift"])


@built_once(maxsize=128)
def _fast_jacobian(plant: Plant, inputs: tuple[str, ...], outputs: tuple[str, ...], thread: int) -> FastFunction:
    # one buffer set per thread: FastFunction is not thread-safe
    return FastFunction(jacobian_functions(plant, inputs, outputs))


def linearize(
    plant: Plant,
    point: OperatingPoint,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    name: str | None = None,
) -> LinearModel:
    """Linearize ``plant`` about ``point`` with CasADi's exact Jacobians.

    Parameters
    ----------
    plant : Plant
        The plant structure (must be the point's own).
    point : OperatingPoint
    inputs : list of str, optional
        Input names to keep (default: all of ``plant.input_names``).
    outputs : list of str, optional
        Output names to keep, from ``plant.output_names`` or ``plant.state_names``
        (default: all outputs).

    Returns
    -------
    LinearModel
        ``.sys`` is a :class:`control.StateSpace` with named signals; ``.drift`` the
        state derivative at the point.

    Examples
    --------
    >>> from pneuforce import load_bench, paper_point
    >>> pt = paper_point(load_bench("bertolino2025"))
    >>> lin = linearize(pt.plant, pt, inputs=["V_ref"], outputs=["F_e"])
    >>> lin.sys.ninputs, lin.sys.noutputs
    (1, 1)
    """
    if point.plant is not plant:
        raise InputError("the operating point belongs to another plant structure")
    for name, v in (("x", point.x), ("z", point.z), ("u", point.u)):
        if not np.all(np.isfinite(v)):
            raise InputError(f"the operating point has a non-finite {name}: {v.tolist()}")
    x_rod = point.inputs["x_rod"]
    point.bench.check_stroke(x_rod)  # the operating point
    in_names = tuple(inputs) if inputs is not None else plant.input_names
    out_names = tuple(outputs) if outputs is not None else plant.output_names
    fun = _fast_jacobian(plant, in_names, out_names, threading.get_ident())
    A, B, C, D, drift = fun(point.x, point.z, point.u, plant.param_vector(point.bench))
    sys = control.ss(A, B, C, D, states=list(plant.state_names), inputs=list(in_names), outputs=list(out_names),
                     name=name or f"lin_{plant.options.orifice_law}_{plant.options.loop}")
    return LinearModel(sys, drift.ravel(), point)
