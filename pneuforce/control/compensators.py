"""Load-simulation compensators: feedforward of the rod motion that the actuator under test imposes.

The bench must hold its force while the electromechanical actuator drives the rod; the rod's motion
changes the chamber volumes and produces a *surplus force*. The remedy of load simulators is feedforward
of the actuator's velocity (and acceleration), from its command or measured. Each compensator here is
derived from the one CasADi plant; none restates its physics:

* :class:`FlowFeedforward` (nonlinear): the valve conductance that makes the pressure force change
  exactly as the force balance requires, at the present pressures and rod motion. It inverts the plant's
  own chamber equations: ``A1 dP1/dt - A2 dP2/dt`` is evaluated through :attr:`Plant.f` with the spool
  state set to a trial conductance; since the orifice flows are linear in the conductance on each side of
  the port switch, two evaluations per side give the inverse, saturation and port switch included;
* :class:`VelocityFeedforward` (linear): ``V_ff = K_v v + K_a a`` with the gains of
  :func:`linear_feedforward_gains`, the first two terms of ``-G_d(s)/P_F(s)`` at low frequency, from the
  exact Jacobian (``G_d``: rod speed to force, the disturbance path the paper leaves out; ``P_F``: valve
  voltage to force).

Both produce ``V_ff``, the plant's feedforward input added to the PI's output before the D/A limit
(:func:`pneuforce.analysis.simulate.simulate` takes them as ``compensator``). Both are zero while the rod
is still. The velocity source: the actuator's command (exact, previewable), or delayed by ``delay`` [s]
(a measured speed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..analysis.capacity import plant_param as _param
from ..analysis.capacity import pressure_force_rate
from ..analysis.fig4 import block_jw
from ..analysis.linearize import linearize
from ..analysis.operating import trim
from ..errors import InputError
from ..model.delay import pade_tf_coefficients
from ..model.params import PARAM_NAMES, Bench
from ..model.plant import Plant, plant_for

__all__ = ["FlowFeedforward", "VelocityFeedforward", "linear_feedforward_gains", "pressure_force_rate",
           "preview_flow_feedforward", "motion_force_rate", "friction_force_rate", "valve_rate_slopes", "rate_inverse",
           "preview_friction"]


#: sinusoids of the measurement noise (a random-phase multisine: smooth, stationary, reproducible by its seed)
NOISE_LINES = 32


def noise_params(std: float, band: float, seed: int) -> np.ndarray:
    """``[std, omega_1..K, phase_1..K]`` of a speed-measurement noise of standard deviation ``std`` [m/s] spread
    over ``(0.02, 1) band`` [Hz]."""
    rng = np.random.default_rng(seed)
    w = 2 * math.pi * band * rng.uniform(0.02, 1.0, NOISE_LINES)
    return np.concatenate([[std], w, rng.uniform(0.0, 2 * math.pi, NOISE_LINES)])


def _noise(t, th):
    K = NOISE_LINES
    return th[0] * math.sqrt(2.0 / K) * sum(ca.cos(th[1 + i] * t + th[1 + K + i]) for i in range(K))


def _motion(inputs: dict, t, delay, noise=None):
    """Rod speed, acceleration and jerk as seen ``delay`` [s] late (0: the actuator's command), the speed with
    the measurement noise of parameters ``noise`` (:func:`noise_params`) when given. A sampled motion's late copy
    (``late_*`` inputs, docs/signals.md S4) is its exact delayed value; an analytic motion's is its expression at
    ``t - delay``."""
    late = delay is not None and "late_v_rod" in inputs
    v, a = (inputs["late_v_rod"], inputs["late_a_rod"]) if late else (inputs["v_rod"], inputs["a_rod"])
    j = ca.jacobian(a, t)
    if delay is not None and not late:
        v, a, j = (ca.substitute(e, t, t - delay) for e in (v, a, j))
    if noise is not None:
        v = v + _noise(t, noise)
    return v, a, j


@dataclass(frozen=True)
class FlowFeedforward:
    """The conductance that supplies the flow the moving piston needs (nonlinear, from the plant's equations).

    The required rate of the pressure force is what keeps the load-cell force on its setpoint while the
    rod moves: ``dF_set/dt + M j + gamma a + (dF_fr/dv) a`` (Eq. 6 differentiated; ``j`` the jerk). The
    terms are options: ``friction`` (the rate of the seal friction, which jumps at each velocity reversal),
    ``inertia``, ``setpoint_rate`` (emulated stiffness and damping make the setpoint move with the rod;
    only that part of the setpoint's rate, so the compensator is zero while the rod is still).
    ``delay`` [s] uses a late velocity (a measured one) instead of the command, ``noise`` [m/s] adds a
    measurement noise of that standard deviation to its speed (a random-phase multisine over
    ``noise_band`` [Hz], reproducible by ``seed``; the acceleration stays the command's); ``model``, another bench,
    puts a mismatched model into the compensator (friction or dead volume off by some percent).

    Preview of the actuator's command (``lead`` [s], ``friction_v_brk`` [m/s]): at a reversal the friction
    asks for a jump of about ``2 F_brk`` that the valve can deliver only at its slew rate, over
    ``T_rev = 2 F_brk/slew`` (:func:`pneuforce.control.loadsim.valve_limits`). The preview asks for the
    friction's change ``lead`` early and spreads it over a wider speed band (the compensator's friction
    model with a breakaway speed ``friction_v_brk``), so that the valve ramps through the reversal instead
    of saturating after it. :func:`preview_flow_feedforward` sets both from the valve's limits.
    """

    friction: bool = True
    inertia: bool = True
    setpoint_rate: bool = True
    delay: float = 0.0
    model: Bench | None = None
    lead: float = 0.0
    friction_v_brk: float | None = None
    noise: float = 0.0
    noise_band: float = 200.0
    seed: int = 0

    @property
    def key(self) -> tuple:
        return ("flow", self.friction, self.inertia, self.setpoint_rate, self.delay > 0, self.model is not None,
                self.lead > 0, self.friction_v_brk is not None, self.noise > 0)

    def params(self) -> np.ndarray:
        d = [self.delay] if self.delay > 0 else []
        m = [float(getattr(self.model, k)) for k in PARAM_NAMES] if self.model is not None else []
        base = np.array(d + m + ([self.lead] if self.lead > 0 else [])
                        + ([self.friction_v_brk] if self.friction_v_brk is not None else []))
        return np.concatenate([base, noise_params(self.noise, self.noise_band, self.seed)]) if self.noise > 0 else base

    def v_ff(self, plant: Plant, x, z, inputs: dict, t, theta):
        """The feedforward voltage; with ``model`` its equations take that bench's values (a mismatched model)."""
        n_d = 1 if self.delay > 0 else 0
        k = n_d + (plant.p.numel() if self.model is not None else 0)
        lead = theta[k] if self.lead > 0 else None
        k += 1 if self.lead > 0 else 0
        v_brk = theta[k] if self.friction_v_brk is not None else None
        k += 1 if self.friction_v_brk is not None else 0
        noise = theta[k:k + 1 + 2 * NOISE_LINES] if self.noise > 0 else None
        expr = self._v_ff(plant, x, z, inputs, t, theta[0] if n_d else None, lead, v_brk, noise)
        if self.model is not None:
            expr = ca.substitute(expr, plant.p, theta[n_d:n_d + plant.p.numel()])
        return expr

    def _v_ff(self, plant: Plant, x, z, inputs: dict, t, delay, lead=None, v_brk=None, noise=None):
        v, a, jerk = _motion(inputs, t, delay, noise)
        named = {plant.input_names[0]: inputs["command"], "x_rod": inputs["x_rod"], "v_rod": v, "a_rod": a}
        u = plant.input_vector(**named)
        need = 0.0
        if self.setpoint_rate:  # the part of the setpoint's rate that the motion causes (emulated spring, damper)
            rate = ca.jacobian(inputs["command"], t) - ca.jacobian(inputs.get("command_still", inputs["command"]), t)
            need = need + (ca.substitute(rate, t, t - delay) if delay is not None else rate)
        friction = None
        if self.friction:
            friction = {}
            if v_brk is not None:  # the compensator's friction model, its step spread over a wider speed band
                friction["v_brk"] = v_brk
            if lead is not None:  # preview: the friction jump of a reversal asked for `lead` early
                friction["lead"] = (t, lead)
        need = need + motion_force_rate(plant, x, z, u, a, jerk, inertia=self.inertia, friction=friction)
        C_max = _param(plant, "C_max")

        # The chamber equations are affine in the rod speed, with a coefficient that does not depend on the
        # valve (minus the pneumatic stiffness): the side slopes are the same for the moving and the still rod,
        # and the still rod's rate follows from the moving one's; three evaluations of the plant serve both.
        vs = ca.SX.sym("v")
        u_s = plant.input_vector(**{**named, "v_rod": vs})
        r0_s = pressure_force_rate(plant, x, z, u_s, 0.0)
        r0 = ca.substitute(r0_s, vs, v)
        r0_still = r0 - ca.substitute(ca.jacobian(r0_s, vs), vs, v) * v
        pos, neg = valve_rate_slopes(plant, x, z, u, r0)
        # only what the motion asks for: zero when still
        C_ff = rate_inverse(need - r0, pos, neg, C_max) - rate_inverse(-r0_still, pos, neg, C_max)
        return C_ff / (C_max / _param(plant, "V_max"))


def motion_force_rate(plant: Plant, x, z, u, a, jerk, *, inertia: bool = True, friction: dict | None = None):
    """The rate of pressure force [N/s] that the rod's motion takes from the load cell: ``M j + gamma a`` plus the
    seal friction's rate (:func:`friction_force_rate`; Eq. 6 differentiated).

    ``friction``: None leaves the friction out; a dict holds :func:`friction_force_rate`'s options. The flow
    feedforward and the sliding-mode law both add this to the force rate they ask of the valve (docs/controllers.md
    K5, K7)."""
    need = _param(plant, "gamma") * a
    if inertia:
        need = need + _param(plant, "M") * jerk
    if friction is not None:
        need = need + friction_force_rate(plant, x, z, u, a, **friction)
    return need


def friction_force_rate(plant: Plant, x, z, u, a, v_brk=None, lead=None):
    """``(dF_fr/dv) a`` [N/s], the seal friction's rate from the plant's own friction output at the inputs ``u``.

    ``v_brk`` (a symbol or value) replaces the bench's breakaway speed in this copy of the law (a step spread over a
    wider speed band); ``lead = (t, dt)`` asks for the term ``dt`` early (preview of the actuator's command)."""
    us = ca.SX.sym("us", plant.nu)
    F_fr = plant.f(x, z, us, plant.p)[2][plant.output_names.index("F_fr")]
    term = ca.substitute(ca.jacobian(F_fr, us[plant.input_names.index("v_rod")]), us, u) * a
    if v_brk is not None:
        term = ca.substitute(term, plant.p[plant.param_names.index("v_brk")], v_brk)
    if lead is not None:
        t, dt = lead
        term = ca.substitute(term, t, t + dt)
    return term


def preview_friction(bench: Bench, reversal_time: float) -> tuple[float, float]:
    """``(lead [s], v_brk [m/s])`` of a friction term with preview for a bench whose valve needs ``reversal_time``
    [s] to deliver a reversal's friction jump: ``reversal_time/4`` and ``5 v_brk``, chosen on the shipped 20 mm / 1 Hz
    and 4 mm / 5 Hz sines (BENCHMARKS.md, load simulation), not derived; a lead of the whole reversal time, or a band
    much wider, asks for the force change too early and loses again. The preview flow feedforward and the
    sliding-mode law with preview both take it."""
    return reversal_time / 4.0, 5.0 * bench.v_brk


def valve_rate_slopes(plant: Plant, x, z, u, r0):
    """``(pos, neg)``: the pressure force rate per unit conductance [N/s per m^3/(s Pa)] on each side of the port
    switch, at the state ``x, z`` and inputs ``u``, ``r0`` being the rate at a closed valve. The orifice flows are
    linear in the conductance on each side, so one evaluation of the plant per side gives the slope exactly."""
    C_max = _param(plant, "C_max")
    return ((pressure_force_rate(plant, x, z, u, C_max) - r0) / C_max,
            (r0 - pressure_force_rate(plant, x, z, u, -C_max)) / C_max)


def rate_inverse(gap, pos, neg, C_max):
    """The conductance [m^3/(s Pa)] that adds ``gap`` [N/s] to the closed valve's pressure force rate, on the side
    of the port switch that ``gap``'s sign calls for, limited to ``+-C_max``: the inverse of the chamber equations
    that the flow feedforward and the sliding-mode law share (docs/controllers.md K5, K7)."""
    return ca.fmin(ca.fmax(ca.if_else(gap >= 0, gap / pos, gap / neg), -C_max), C_max)


@dataclass(frozen=True)
class VelocityFeedforward:
    """``V_ff = K_v v + K_a a`` [V] (linear), with ``v``, ``a`` the rod's speed and acceleration ``delay`` late
    (and ``v`` with a measurement noise of standard deviation ``noise`` [m/s], see :class:`FlowFeedforward`)."""

    K_v: float
    K_a: float = 0.0
    delay: float = 0.0
    noise: float = 0.0
    noise_band: float = 200.0
    seed: int = 0

    @property
    def key(self) -> tuple:
        return ("velocity", self.delay > 0, self.noise > 0)

    def params(self) -> np.ndarray:
        base = np.array([self.K_v, self.K_a] + ([self.delay] if self.delay > 0 else []))
        return np.concatenate([base, noise_params(self.noise, self.noise_band, self.seed)]) if self.noise > 0 else base

    def v_ff(self, plant: Plant, x, z, inputs: dict, t, theta):
        k = 3 if self.delay > 0 else 2
        noise = theta[k:k + 1 + 2 * NOISE_LINES] if self.noise > 0 else None
        v, a, _ = _motion(inputs, t, theta[2] if self.delay > 0 else None, noise)
        return theta[0] * v + theta[1] * a


def linear_feedforward_gains(bench: Bench, force: float = 0.0, x_rod: float = 0.0,
                             omega0: float = 2 * math.pi) -> tuple:
    """``(K_v, K_a)`` [V s/m, V s^2/m] such that ``K_v + K_a s = -G_d(s)/P_F(s)`` at ``s = j omega0``.

    ``G_d`` is the exact Jacobian's rod-motion path to the load-cell force at a blocked-rod trim (speed,
    plus position over ``s`` and acceleration times ``s``), ``P_F`` its valve-voltage path. The feedforward
    ``V_ff = K_v v + K_a a`` then cancels the linear model's disturbance path exactly at the design
    frequency ``omega0`` [rad/s] (default 1 Hz; the profile's own frequency for a sine), and approximately
    around it: for a leak-free valve both paths are integrators at low frequency and their ratio is nearly
    flat, for a leaky one it is not. At a leak-free valve's ``C = 0`` the Jacobian's flow gains are the
    mean of the two sides of the port switch.

    The gains are designed on the bench without seal friction: at a still rod the smooth friction law's
    slope is that of its Coulomb step (``F_C/v_Coul``, tens of kN per m/s), which no linear
    feedforward can follow; the friction stays a disturbance for the PI (or for :class:`FlowFeedforward`).
    """
    bench = bench.replace(F_C=0.0, F_brk=0.0, f_v=0.0)
    plant = plant_for(bench, loop="open")
    op = trim(bench, force, x_rod, loop="open", plant=plant)
    lin = linearize(plant, op, inputs=["V_ref", "x_rod", "v_rod", "a_rod"], outputs=["F_e"])
    s = 1j * omega0
    Gd = lin.rod_motion_path("F_e", s)
    # the feedforward joins the PI's output, so it passes the loop delay as well (the same Pade approximant)
    dr, di = block_jw(pade_tf_coefficients(bench.tau_d, bench.effective_pade_order), omega0)
    R = -Gd / (complex(lin.transfer_function("F_e", "V_ref")(s)) * complex(dr, di))
    if not (math.isfinite(R.real) and math.isfinite(R.imag)):
        raise InputError(f"the feedforward gains are not finite at force = {force!r} N, x_rod = {x_rod!r} m")
    return float(R.real), float(R.imag / omega0)


def preview_flow_feedforward(bench: Bench, reversal_time: float) -> FlowFeedforward:
    """The flow feedforward with preview of the actuator's command, for a bench whose valve needs
    ``reversal_time`` [s] to deliver a reversal's friction jump (the lead and band of :func:`preview_friction`)."""
    has_friction = bench.F_C > 0 or bench.F_brk > 0 or bench.f_v > 0
    lead, v_brk = preview_friction(bench, reversal_time)
    return FlowFeedforward(friction=has_friction, lead=lead, friction_v_brk=v_brk)
