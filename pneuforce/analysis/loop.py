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

__all__ = ["sampled_loop", "sampled_margins", "zoh_delayed", "sampled_stability", "loop_delay_split", "STABILITY_TOL",
           "LoopModel", "pi_controller", "delay_model", "secant_loop",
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
        """The same loop with other PI gains (numbers or unit strings), checked by the bench's own field table: a
        gain the bench file would refuse (negative, not finite, beyond its range) is refused here too."""
        b = self.bench.replace(K_p=K_p, K_i=K_i)  # ParameterError naming the gain, its unit and its range
        if b.K_p == 0 and b.K_i == 0:
            raise InputError("K_p = 0 with K_i = 0: the loop has no controller (L = 0: no crossover, no margins)")
        return LoopModel(self.name, b, self.plant, pi_controller(b.K_p, b.K_i), self.delay, self.K_tf,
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


#: a sampled closed loop is stable when every pole it moves lies this far inside the unit circle (a pole within
#: 1e-9 of the circle is marginal: the same rule for the PI, the MPC and the sliding-mode law)
STABILITY_TOL = 1e-9


def loop_delay_split(delay: float, Ts: float) -> tuple[int, float]:
    """``(whole, frac)`` with ``delay = whole Ts + frac``, ``0 <= frac < Ts`` [s] (a fraction within 1e-9 of a
    sample is none: the delay is then whole samples). The sampled runner and the discrete loops split alike."""
    whole = int(np.floor(delay / Ts + 1e-9))
    frac = float(delay - whole * Ts)
    return whole, (frac if frac > 1e-9 * Ts else 0.0)


def zoh_delayed(A, B, C, D, Ts: float, delay: float) -> control.StateSpace:
    """The continuous plant ``x' = A x + B u(t - delay)``, ``y = C x + D u(t - delay)`` behind a zero-order hold at
    ``Ts``, discretised exactly (Astrom and Wittenmark, *Computer-Controlled Systems*, 3rd ed., sec. 2.3): with
    ``delay = whole Ts + frac``, over a sample the input ``u_{k-whole-1}`` acts for ``frac`` and ``u_{k-whole}`` for
    the rest, so ``x_{k+1} = Phi x_k + Gamma_1 u_{k-whole-1} + Gamma_0 u_{k-whole}``, the past inputs kept in a shift
    register of the state. The loop delay every sampled controller sees (docs/controllers.md K10)."""
    import scipy.linalg

    A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C, D))
    n, nu = A.shape[0], B.shape[1]
    whole, frac = loop_delay_split(float(delay), float(Ts))

    def phi_gamma(h):
        M = np.zeros((n + nu, n + nu))
        M[:n, :n], M[:n, n:] = A, B
        E = scipy.linalg.expm(M * h)
        return E[:n, :n], E[:n, n:]

    Phi, G_full = phi_gamma(Ts)
    if frac:
        Phi_a, G0 = phi_gamma(Ts - frac)
        G1 = Phi_a @ phi_gamma(frac)[1]
    else:
        G0, G1 = G_full, None
    terms = [(whole, G0)] + ([(whole + 1, G1)] if G1 is not None else [])  # (inputs ago, its matrix)
    depth = max(j for j, _ in terms)
    if depth == 0:
        return control.ss(Phi, G0, C, D, Ts)
    N = n + depth * nu  # state [x; u_{k-1}; ...; u_{k-depth}]
    Ad, Bd = np.zeros((N, N)), np.zeros((N, nu))
    Ad[:n, :n] = Phi
    for j, G in terms:
        if j == 0:
            Bd[:n] = G
        else:
            Ad[:n, n + (j - 1) * nu:n + j * nu] = G
    Bd[n:n + nu] = np.eye(nu)  # u_{k-1}+ = u_k
    for j in range(1, depth):  # u_{k-j-1}+ = u_{k-j}
        Ad[n + j * nu:n + (j + 1) * nu, n + (j - 1) * nu:n + j * nu] = np.eye(nu)
    Cd, Dd = np.hstack([C, np.zeros((C.shape[0], depth * nu))]), np.zeros((C.shape[0], nu))
    lag = whole + (1 if frac else 0)  # the feedthrough acts with the input that is applied at the sample
    if np.any(D):
        if lag == 0:
            Dd = D
        else:
            Cd[:, n + (lag - 1) * nu:n + lag * nu] += D
    return control.ss(Ad, Bd, Cd, Dd, Ts)


def sampled_stability(L, A_plant=None) -> dict:
    """The one stability test of a sampled loop (PI, MPC, sliding-mode law): the poles of the closed loop
    ``L/(1 + L)``; a mode of the plant (state matrix ``A_plant``) on the unit circle that the loop leaves where it
    is (the chambers' common pressure of a blocked rod: the force does not see it) is not the controller's to move
    and does not count. ``stable`` when every pole it moves is :data:`STABILITY_TOL` inside the circle."""
    poles = np.linalg.eigvals(np.asarray(control.feedback(L, 1).A, float))
    fixed = np.zeros(poles.size, bool)
    if A_plant is not None and poles.size:
        open_poles = np.linalg.eigvals(np.asarray(A_plant, float))
        fixed = np.array([abs(p) >= 1.0 - 1e-6 and np.min(np.abs(open_poles - p)) < 1e-6 for p in poles], bool)
    moved = poles[~fixed]
    rho = float(np.max(np.abs(moved))) if moved.size else 0.0
    return {"max_pole_modulus": rho, "fixed_modes_on_unit_circle": int(fixed.sum()),
            "stable": bool(rho < 1.0 - STABILITY_TOL)}


def sampled_loop(loop: LoopModel, Ts: float, method: str = "zoh") -> control.StateSpace:
    """The loop with the bench's PI sampled at ``Ts`` [s], broken at the valve input (docs/controllers.md K2).

    ``C(z)`` is the discrete PI of :mod:`pneuforce.model.pi` (``zoh``: ``K_p + K_i Ts/(z - 1)``; ``tustin``:
    ``K_p + K_i (Ts/2)(z + 1)/(z - 1)``); the valve and the plant are seen through the D/A converter's zero-order
    hold with the loop delay ``tau_d`` exactly (:func:`zoh_delayed`, the delay the sampled runner applies).
    ``tau_d`` stands for the acquisition, computation and output delays, as in the continuous loop.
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
    P = loop.plant[1, 0]
    Gd = zoh_delayed(P.A, P.B, P.C, P.D, Ts, b.tau_d)
    return control.series(control.tf2ss(C), Gd)


def sampled_margins(loop: LoopModel, Ts: float, method: str = "zoh") -> dict:
    """The margins of :func:`sampled_loop` (on a grid to just below the Nyquist frequency ``pi/Ts``) and whether
    its closed loop is stable (:func:`sampled_stability`: ``max_pole_modulus``, ``stable``)."""
    from .freqresp import loop_margins

    L = sampled_loop(loop, Ts, method)
    w = np.logspace(-2, np.log10(0.999 * math.pi / Ts), 4000)
    m = loop_margins(L, w).to_dict()
    P = loop.plant[1, 0]
    st = sampled_stability(L, zoh_delayed(P.A, P.B, P.C, P.D, Ts, loop.bench.tau_d).A)
    return {**m, "Ts_s": Ts, "method": method, "delay_s": float(loop.bench.tau_d), **st}
