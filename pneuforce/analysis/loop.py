"""Linear models of the force loop: the paper's secant model or the exact Jacobian.

Both are assembled the same way, from a two-output plant ``V_ref -> (F_e, V_fb)``,
the PI ``K_p + K_i/s`` on ``V_set - V_fb`` and the loop delay as the same Pade
approximant the nonlinear plant uses:

* loop transfer ``L = C_PI D P_fb`` (break at the valve input),
* closed loop ``T = F_e/F_set`` with ``V_set = K_tf F_set``,
* sensitivity ``S = 1/(1 + L)``,
* disturbance ``F_e/v_rod`` in closed loop, ``G_d S``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np

from ..errors import InputError
from ..model.delay import pade_realization
from ..model.params import Bench, require_bench
from ..model.pi import pi_tf_coefficients
from .linearize import linearize
from .operating import OperatingPoint, paper_point
from .secant import (
    SecantCoefficients,
    coefficients_from_linear,
    secant_coefficients,
    secant_disturbance_tf,
    secant_plant_tf,
)

__all__ = ["sampled_loop", "sampled_margins", "LoopModel", "pi_controller", "delay_model", "secant_loop",
           "jacobian_loop", "loop_model"]

MODELS = ("secant", "jacobian", "secant_jacobian")


def pi_controller(K_p: float, K_i: float) -> control.StateSpace:
    """The PI of :mod:`pneuforce.model.pi`, ``K_p + K_i/s``, as a state space (error [V] -> V_ref [V])."""
    if K_i > 0:
        (b0, b1), _ = pi_tf_coefficients(K_p, K_i)  # (b1 s + b0)/s = b1 + b0/s: one integrator
        return control.ss([[0.0]], [[1.0]], [[b0]], [[b1]], inputs="e", outputs="u", name="PI")
    return control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[K_p]], inputs="e", outputs="u",
                      name="P")


def delay_model(tau_d: float, order: int) -> control.StateSpace:
    """Pade approximant of ``exp(-s tau_d)`` (identity when the order or the delay is 0)."""
    if order == 0 or tau_d == 0:
        return control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], name="delay")
    A, B, C, D = pade_realization(order)
    return control.ss(A / tau_d, B / tau_d, C, D, name="delay")


@dataclass(frozen=True)
class LoopModel:
    """A linear force loop.

    Attributes
    ----------
    name : str
        ``secant`` (the paper's formulas), ``jacobian`` (exact Jacobian of the ISO 6358
        plant) or ``secant_jacobian`` (exact Jacobian of the secant plant).
    plant : control.StateSpace
        ``V_ref -> (F_e, V_fb)``.
    controller, delay : control.StateSpace
    K_tf : float
        Setpoint and feedback gain [V/N].
    disturbance_factory : callable
        Builds the open-loop rod speed -> ``F_e`` transfer function [N s/m] (valve held),
        exposed lazily as ``disturbance``.
    """

    name: str
    bench: Bench
    plant: control.StateSpace
    controller: control.StateSpace
    delay: control.StateSpace
    K_tf: float
    disturbance_factory: Callable[[], control.TransferFunction]
    point: OperatingPoint | None = None
    coefficients: SecantCoefficients | None = None

    @functools.cached_property
    def disturbance(self) -> control.TransferFunction:
        """Open-loop rod speed [m/s] -> F_e [N] (valve held); built on first use."""
        return self.disturbance_factory()

    def with_gains(self, K_p: float, K_i: float) -> LoopModel:
        """The same loop with other PI gains."""
        return LoopModel(self.name, self.bench, self.plant, pi_controller(K_p, K_i), self.delay, self.K_tf,
                         self.disturbance_factory, self.point, self.coefficients)

    @property
    def forward(self) -> control.StateSpace:
        """Controller and delay in series: error [V] -> V_ref [V]."""
        return control.series(self.controller, self.delay)

    @property
    def L(self) -> control.StateSpace:
        """Loop transfer function, broken at the valve input."""
        return control.series(self.forward, self.plant[1, 0])

    @property
    def T(self) -> control.StateSpace:
        """Closed loop F_set [N] -> F_e [N]."""
        fwd = control.series(self.forward, self.plant)  # e -> (F_e, V_fb)
        cl = control.feedback(fwd, np.array([[0.0, 1.0]]), sign=-1)
        return cl[0, 0] * self.K_tf

    @property
    def T_measured(self) -> control.StateSpace:
        """Closed loop F_set [N] -> measured force V_fb/K_tf [N]."""
        fwd = control.series(self.forward, self.plant)
        cl = control.feedback(fwd, np.array([[0.0, 1.0]]), sign=-1)
        return cl[1, 0]

    @property
    def S(self) -> control.StateSpace:
        """Sensitivity 1/(1 + L)."""
        return control.feedback(control.ss([], [], [], [[1.0]]), self.L, sign=-1)

    @property
    def closed_loop_disturbance(self) -> control.TransferFunction:
        """Closed loop rod speed [m/s] -> F_e [N]: ``G_d/(1 + L)``."""
        return self.disturbance * control.ss2tf(self.S)


def secant_loop(bench: Bench) -> LoopModel:
    """The paper's linear model (Fig. 4) with the bench's PI and delay."""
    c = secant_coefficients(bench)
    tfs = secant_plant_tf(bench, c)
    P_F = control.series(control.tf2ss(tfs["valve"]), control.tf2ss(tfs["actuator"]))
    sens = control.tf2ss(tfs["sensor"])
    # F_e -> (F_e, V_fb): pass-through stacked on the sensor
    split = control.ss(sens.A, sens.B, np.vstack([np.zeros((1, sens.nstates)), sens.C]),
                       np.vstack([[[1.0]], sens.D]))
    plant = control.series(P_F, split)
    plant = control.ss(plant.A, plant.B, plant.C, plant.D, inputs="V_ref", outputs=["F_e", "V_fb"],
                       name="secant_plant")
    return LoopModel("secant", bench, plant, pi_controller(bench.K_p, bench.K_i),
                     delay_model(bench.tau_d, bench.effective_pade_order), bench.K_tf,
                     functools.partial(secant_disturbance_tf, bench, c), None, c)


def jacobian_loop(bench: Bench, point: OperatingPoint | None = None, orifice_law: str = "iso6358") -> LoopModel:
    """The exact Jacobian of the open-loop plant at ``point`` (default: the paper's point), closed by the PI."""
    if point is None:
        point = paper_point(bench, loop="open", orifice_law=orifice_law)
    plant = point.plant
    if plant.options.loop != "open":
        raise InputError("jacobian_loop needs an operating point of the open-loop plant")
    lin = linearize(plant, point, inputs=["V_ref", "x_rod", "v_rod", "a_rod"],
                    outputs=["F_e", "V_fb", "G1", "G2"])
    sys = lin.sys
    ps = control.ss(sys.A, sys.B[:, [0]], sys.C[:2], sys.D[:2, [0]], inputs="V_ref", outputs=["F_e", "V_fb"],
                    states=list(sys.state_labels), name=f"jacobian_{plant.options.orifice_law}")

    def disturbance():
        return lin.rod_motion_path("F_e")

    name = "jacobian" if plant.options.orifice_law == "iso6358" else "secant_jacobian"
    coeffs = coefficients_from_linear(lin, point.bench)
    b = point.bench
    return LoopModel(name, b, ps, pi_controller(b.K_p, b.K_i), delay_model(b.tau_d, b.effective_pade_order),
                     b.K_tf, disturbance, point, coeffs)


def loop_model(bench: Bench, model: str = "secant", point: OperatingPoint | None = None) -> LoopModel:
    """``secant`` (formulas), ``jacobian`` (ISO 6358 plant) or ``secant_jacobian`` (secant plant).

    Examples
    --------
    >>> from pneuforce.analysis.freqresp import loop_margins
    >>> from pneuforce.model.benchfile import load_bench
    >>> round(loop_margins(loop_model(load_bench("bertolino2025"), "secant").L).phase_margin_deg, 1)
    87.5
    """
    require_bench(bench, "loop_model")
    if model == "secant":
        return secant_loop(bench)
    if model == "jacobian":
        return jacobian_loop(bench, point, "iso6358")
    if model == "secant_jacobian":
        return jacobian_loop(bench, point, "secant")
    raise InputError(f"model = {model!r}: must be one of {', '.join(MODELS)}")


def sampled_loop(loop: LoopModel, Ts: float, method: str = "zoh") -> control.StateSpace:
    """The loop with the bench's PI sampled at ``Ts`` [s], broken at the valve input (docs/controllers.md K2).

    ``C(z)`` is the discrete PI of :mod:`pneuforce.model.pi` (``zoh``: ``K_p + K_i Ts/(z - 1)``; ``tustin``:
    ``K_p + K_i (Ts/2)(z + 1)/(z - 1)``); the valve, the plant and the loop delay ``tau_d`` are seen through the
    D/A converter's zero-order hold (``c2d``, which adds the half-sample lag). ``tau_d`` stands for the
    acquisition, computation and output delays, as in the continuous loop.
    """
    if not (Ts > 0 and math.isfinite(Ts)):
        raise InputError(f"Ts = {Ts!r} s: must be a finite number > 0")
    b = loop.bench
    if method == "zoh":  # (K_p z + K_i Ts - K_p) / (z - 1)
        C = control.tf([b.K_p, b.K_i * Ts - b.K_p], [1.0, -1.0], Ts)
    elif method == "tustin":  # ((K_p + K_i Ts/2) z + (K_i Ts/2 - K_p)) / (z - 1)
        C = control.tf([b.K_p + b.K_i * Ts / 2, b.K_i * Ts / 2 - b.K_p], [1.0, -1.0], Ts)
    else:
        raise InputError(f"method = {method!r}: 'zoh' or 'tustin'")
    Gd = control.c2d(control.series(loop.delay, loop.plant[1, 0]), Ts, "zoh")
    return control.series(control.tf2ss(C), Gd)


def sampled_margins(loop: LoopModel, Ts: float, method: str = "zoh") -> dict:
    """The margins of :func:`sampled_loop` (on a grid to just below the Nyquist frequency ``pi/Ts``) and whether
    its closed loop is stable (every pole inside the unit circle; ``max_pole_modulus``)."""
    from .freqresp import loop_margins

    L = sampled_loop(loop, Ts, method)
    w = np.logspace(-2, np.log10(0.999 * math.pi / Ts), 4000)
    m = loop_margins(L, w).to_dict()
    poles = np.linalg.eigvals(np.asarray(control.feedback(L, 1).A, float))
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    return {**m, "Ts_s": Ts, "method": method, "max_pole_modulus": rho, "stable": rho < 1.0}
