"""Sliding-mode force control: the law, written once as a CasADi Function, and its sampled controller.

The sliding variable is the force error with its integral, ``s = e + lam * integral(e)``, ``e = F_ref - F_m``.
Asking the load-cell force to change at the rate

    dF_des/dt = dF_ref/dt + lam e + u_sw(s)

makes ``ds/dt = -u_sw(s) + Delta``, with ``Delta`` what the model gets wrong. The rate is turned into a valve
command by the plant's own chamber equations (:func:`~pneuforce.control.compensators.rate_inverse`, the inverse
the flow feedforward uses): the conductance that gives the pressure force the rate ``dF_des/dt`` plus what the rod's
motion takes (:func:`~pneuforce.control.compensators.motion_force_rate`: inertia, damping, the seal friction's
rate) at the measured pressures and the rod's position and speed -- the equivalent control. Nothing of the physics
is restated here (docs/controllers.md K7).

Switching terms ``u_sw`` (docs/controllers.md K7 gives the sources):

* ``smc`` (boundary layer): ``k sat(s / phi)``; inside the layer ``|s| < phi`` the law is linear, a PI on the
  force error with the force dynamics cancelled, of loop gain ``k/phi`` [1/s];
* ``smc_st`` (super-twisting with the layer's linear term): ``(k/phi) s + alpha sqrt(|s|) sat(s/phi) + w``,
  ``dw/dt = beta sat(s/phi)``; with ``adapt_rate > 0`` the gain ``alpha`` grows while ``|s| > mu`` and shrinks
  inside, within ``[alpha_min, alpha_max]``, and ``beta = beta_ratio * alpha`` (the adaptive-gain form of
  Shtessel, Taleb and Plestan, Automatica 2012).

The reference's rate is the backward difference of the samples seen so far (no preview). The integrals stop while
the valve is at its limit in the direction ``s`` asks for (conditional integration). The state is the caller's
(``[I, w, alpha, r_prev]``), so the same Function is the Python controller and the exported C
(:mod:`pneuforce.control.export`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from ..analysis.capacity import plant_param, pressure_force_rate
from ..errors import InputError
from ..fastcall import FastFunction
from ..model.params import Bench
from ..model.plant import Plant, plant_for
from ..threads import built_once
from .compensators import friction_force_rate, motion_force_rate, rate_inverse, valve_rate_slopes

__all__ = ["SMCDesign", "GAIN_NAMES", "STATE_NAMES", "ROD_NAMES", "smc_law", "SlidingModeController", "VARIANTS"]

#: the controller names of the two laws
VARIANTS = {"smc": "boundary layer", "smc_st": "super-twisting"}
#: the law's gains, in the order of the Function's ``g`` input
GAIN_NAMES = ("Ts", "lam", "k", "phi", "st", "alpha_min", "alpha_max", "beta_ratio", "mu", "adapt_rate",
              "friction", "v_brk_ff")
#: the rod's entries the law takes: the motion now, and the speed and acceleration its friction term is asked for
#: (the same, or the actuator's command ``lead`` ahead: preview)
ROD_NAMES = ("x_rod", "v_rod", "a_rod", "jerk", "v_fr", "a_fr")
#: the law's state, in the order of its ``q`` input and output
STATE_NAMES = ("I", "w", "alpha", "r_prev")


@dataclass(frozen=True)
class SMCDesign:
    """A sliding-mode law's gains (SI: N, s) and how they were found (``derivation``, free form).

    ``lam`` [1/s]: the integral's corner in ``s``; ``k`` [N/s]: the switching gain; ``phi`` [N]: the boundary
    layer; ``variant``: ``smc`` or ``smc_st``; ``alpha`` [N^0.5/s] the super-twisting gain (its lower bound when
    adaptive), ``alpha_max``, ``beta_ratio`` [1/s] (``beta = beta_ratio alpha``), ``mu`` [N] the adaptation's
    band, ``adapt_rate`` [N^0.5/s^2] (0: a fixed gain); ``friction``: the friction's rate in the equivalent
    control; ``lead`` [samples] its preview of the actuator's command (0: none) and ``v_brk_ff`` [m/s] the breakaway
    speed of its friction model (0: the bench's; a wider band with preview, docs/controllers.md K7); ``Ts`` [s] the
    sample period the law runs at."""

    Ts: float
    lam: float
    k: float
    phi: float
    variant: str = "smc"
    alpha: float = 0.0
    alpha_max: float = 0.0
    beta_ratio: float = 0.0
    mu: float = 0.0
    adapt_rate: float = 0.0
    friction: bool = True
    lead: int = 0
    v_brk_ff: float = 0.0
    derivation: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise InputError(f"variant = {self.variant!r}: known are {', '.join(VARIANTS)}")
        for name, lo in (("Ts", 0.0), ("lam", 0.0), ("k", 0.0), ("phi", 0.0)):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > lo):
                raise InputError(f"{name} = {v!r}: must be a finite number > {lo:g}")
        for name in ("alpha", "alpha_max", "beta_ratio", "mu", "adapt_rate", "v_brk_ff", "lead"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"{name} = {v!r}: must be a finite number >= 0")

    @property
    def omega_s(self) -> float:
        """The loop gain inside the layer, ``k/phi`` [1/s]."""
        return self.k / self.phi

    def gains(self) -> np.ndarray:
        """The law's ``g`` input (:data:`GAIN_NAMES`)."""
        st = self.variant == "smc_st"
        a = self.alpha if st else 0.0
        return np.array([self.Ts, self.lam, self.k, self.phi, float(st), a,
                         max(self.alpha_max, a) if st else 0.0, self.beta_ratio if st else 0.0, self.mu,
                         self.adapt_rate if st else 0.0, float(self.friction), self.v_brk_ff])

    def initial_state(self, F_ref0: float) -> np.ndarray:
        """``[I, w, alpha, r_prev]`` at the start: no integral, the fixed (or lowest) gain, the first reference."""
        return np.array([0.0, 0.0, self.alpha if self.variant == "smc_st" else 0.0, float(F_ref0)])

    def to_dict(self) -> dict:
        return asdict(self)


def _sat(v):
    return ca.fmin(ca.fmax(v, -1.0), 1.0)


@built_once(maxsize=8)
def smc_law(plant: Plant) -> ca.Function:
    """The sliding-mode law of ``plant`` (an open-loop plant): ``(y, rod, r, q, g, x_fix, p) -> (V, q_next, s,
    rate, C)``.

    ``y = (F_m, P1, P2)`` measured [N, Pa, Pa]; ``rod`` the motion (:data:`ROD_NAMES`) [SI]; ``r`` the reference now
    [N]; ``q`` the state (:data:`STATE_NAMES`); ``g`` the gains (:data:`GAIN_NAMES`); ``x_fix`` the model's state
    vector whose unmeasured entries (spool, sensor rate, wall temperatures, lines) the law takes as given (a trim's);
    ``p`` the bench's parameters. ``V`` [V] within ``+-V_max``, ``s`` [N], ``rate`` the asked force rate [N/s],
    ``C`` the asked conductance [m^3/(s Pa)]."""
    if plant.options.loop != "open":
        raise InputError("the sliding-mode law drives the valve: it needs the open-loop plant (loop = 'open')")
    y, rod = ca.SX.sym("y", 3), ca.SX.sym("rod", len(ROD_NAMES))
    r, q, g = ca.SX.sym("r"), ca.SX.sym("q", len(STATE_NAMES)), ca.SX.sym("g", len(GAIN_NAMES))
    x_fix = ca.SX.sym("x_fix", plant.nx)
    G = dict(zip(GAIN_NAMES, ca.vertsplit(g), strict=True))
    I, w, alpha, r_prev = ca.vertsplit(q)
    names = plant.state_names
    rows = [x_fix[i] for i in range(plant.nx)]
    for i, key in enumerate(("F_m", "P1", "P2")):
        rows[names.index(key)] = y[i]
    x = ca.vertcat(*rows)
    z = ca.vertcat(y[0], *[0.0] * (plant.nz - 1)) if plant.nz else ca.SX(0, 1)  # F_e taken as measured
    u = plant.input_vector(x_rod=rod[0], v_rod=rod[1], a_rod=rod[2])

    e = r - y[0]
    s = e + G["lam"] * I
    sat_s = _sat(s / G["phi"])
    bl = G["k"] * sat_s
    st = G["k"] / G["phi"] * s + alpha * ca.sqrt(ca.fabs(s)) * sat_s + w
    u_sw = ca.if_else(G["st"] > 0.5, st, bl)
    rate = (r - r_prev) / G["Ts"] + G["lam"] * e + u_sw
    u_fr = plant.input_vector(x_rod=rod[0], v_rod=rod[4], a_rod=rod[5])
    v_brk = ca.if_else(G["v_brk_ff"] > 0, G["v_brk_ff"], plant_param(plant, "v_brk"))
    fr = friction_force_rate(plant, x, z, u_fr, rod[5], v_brk=v_brk)
    need = rate + motion_force_rate(plant, x, z, u, rod[2], rod[3]) + ca.if_else(G["friction"] > 0.5, fr, 0.0)
    r0 = pressure_force_rate(plant, x, z, u, 0.0)
    pos, neg = valve_rate_slopes(plant, x, z, u, r0)
    C_max, V_max = plant_param(plant, "C_max"), plant_param(plant, "V_max")
    C = rate_inverse(need - r0, pos, neg, C_max)
    V = C / (C_max / V_max)
    at_limit = (ca.fabs(C) >= C_max * (1 - 1e-9)) * (C * s > 0)
    I_next = ca.if_else(at_limit, I, I + G["Ts"] * e)
    w_next = ca.if_else(at_limit, w, w + G["Ts"] * G["beta_ratio"] * alpha * sat_s)
    step = G["Ts"] * G["adapt_rate"] * ca.sign(ca.fabs(s) - G["mu"])
    a_next = ca.fmin(ca.fmax(alpha + step, G["alpha_min"]), G["alpha_max"])
    q_next = ca.vertcat(I_next, ca.if_else(G["st"] > 0.5, w_next, 0.0), ca.if_else(G["st"] > 0.5, a_next, 0.0), r)
    return ca.Function("smc_law", [y, rod, r, q, g, x_fix, plant.p], [V, q_next, s, rate, C],
                       ["y", "rod", "r", "q", "g", "x_fix", "p"], ["V", "q_next", "s", "rate", "C"])


class SlidingModeController:
    """The sliding-mode law in the MPC runner's sampled loop (``step(k, y_meas, F_ref) -> (V, info)``).

    ``rod``: the rod's motion on the sample grid (``x_rod``, ``v_rod``, ``a_rod`` arrays, the actuator's command),
    or None for a controller that does not know it (the motion then acts as a disturbance); ``rod_delay``
    [samples] and ``rod_noise`` [m/s]: the speed as a sensor would give it, late and noisy (seeded by ``seed``).
    ``x_fix``: the model's state for what is not measured (the trim's); ``model``: the bench whose values the law
    uses (default ``bench``; another one puts a mismatched model into the controller)."""

    def __init__(self, design: SMCDesign, bench: Bench, x_fix, *, rod: dict | None = None, rod_delay: int = 0,
                 rod_noise: float = 0.0, seed: int = 0, model: Bench | None = None):
        self.d, self.b = design, bench
        plant = plant_for(model or bench, loop="open")
        if len(x_fix) != plant.nx:
            raise InputError(f"x_fix has {len(x_fix)} entries; the plant has {plant.nx} states")
        self._f = FastFunction(smc_law(plant))
        self._g, self._p = design.gains(), plant.param_vector(model or bench)
        self._x = np.asarray(x_fix, float)
        self.rod, self.delay = rod, int(rod_delay)
        self._noise = (np.random.default_rng(seed).normal(0.0, rod_noise, len(rod["v_rod"]))
                       if rod is not None and rod_noise > 0 else None)
        self.q = None

    def rod_at(self, k: int) -> np.ndarray:
        """The rod's entries (:data:`ROD_NAMES`) as the controller sees them at sample ``k`` (zeros without a rod):
        the motion ``rod_delay`` late (and the speed noisy), and for the friction term the actuator's command
        ``lead`` samples ahead when the design previews it."""
        if self.rod is None:
            return np.zeros(len(ROD_NAMES))
        j = max(k - self.delay, 0)
        x, v, a = (float(self.rod[n][j]) for n in ("x_rod", "v_rod", "a_rod"))
        if self._noise is not None:
            v += float(self._noise[k])
        a_prev = float(self.rod["a_rod"][max(j - 1, 0)])
        if self.d.lead:
            i = min(k + self.d.lead, len(self.rod["v_rod"]) - 1)
            v_fr, a_fr = float(self.rod["v_rod"][i]), float(self.rod["a_rod"][i])
        else:
            v_fr, a_fr = v, a
        return np.array([x, v, a, (a - a_prev) / self.d.Ts, v_fr, a_fr])

    def step(self, k, y_meas, F_ref):
        tic = time.perf_counter()
        if self.q is None:
            self.q = self.d.initial_state(float(F_ref[k]))
        V, q_next, s, rate, C = self._f(y_meas, self.rod_at(k), float(F_ref[k]), self.q, self._g, self._x, self._p)
        self.q = q_next.ravel()
        V = float(V[0, 0])
        return V, {"controller_time_s": time.perf_counter() - tic, "solver_status": "optimal",
                   "deadline_miss": False, "fallback": "", "d_valve": 0.0, "d_force_N": 0.0,
                   "extra": {"s_N": float(s[0, 0]), "rate_N_s": float(rate[0, 0]), "C_ask": float(C[0, 0])}}
