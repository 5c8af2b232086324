"""The MPC's settings and the MPC spec's schema, in a module light enough for the command line to import (``pneuforce
spec mpc`` answers without loading cvxpy, python-control or CasADi; issue 45). :mod:`pneuforce.control.mpc` and
:mod:`pneuforce.control.mpc_runner` take them from here."""

from __future__ import annotations

from dataclasses import dataclass

from ..specfile import REQUIRED, Field, SpecKind, Table
from .schema import CONTROLLERS, KNOWN_CONTROLLERS

__all__ = ["MPCSettings", "SPEC", "MAX_STEPS"]


@dataclass(frozen=True)
class MPCSettings:
    """Tuning of the MPC (weights on the scaled quantities: kN, V/V_max)."""

    Ts: float = 1e-3
    N: int = 20
    q_force: float = 1.0       # on (F_e - r)^2, per kN^2
    r_du: float = 0.05         # on (du)^2, per (V/V_max)^2
    du_max: float = 0.5        # |du| per step, V/V_max
    rho: float = 1e4           # on eps^2 (pressure softening, bar^2)
    rho1: float = 1e2          # on eps (exact penalty)
    model: str = "jacobian"    # or "secant"
    point_force: float | None = None  # linearise at the trimmed equilibrium holding this force
    kf_q_x: float = 1e-4       # process noise on the scaled states
    kf_q_d: tuple = (1e-3, 1e-3)  # on the input disturbance (valve offset) and the force disturbance [kN^2]
    kf_r: tuple = (1e-4, 1e-4, 1e-4)    # measurement noise: F_m [kN^2], P1, P2 [bar^2]
    osqp_eps: float = 1e-6
    daqp_primal_tol: float = 1e-9  # DAQP's primal feasibility tolerance (its default)
    osqp_max_iter: int = 400
    rod_preview: bool = False  # the rod speed over the horizon as a known disturbance (the actuator's command)



_D = MPCSettings()
_F = 1e8   # |force| [N] a spec may name (the bench's stall force is ~14 kN)
_T = 3600.0  # times [s]
MAX_STEPS = 200_000  # samples of one run (a 60 s scenario at 0.3 ms); the logs hold ~40 columns per sample

#: the schema of an MPC spec (docs/specs.md; ``pneuforce spec mpc``)
SPEC = SpecKind("mpc", "MPC spec", "A closed-loop MPC run against the nonlinear plant, compared like for like with "
                "the bench's PI (``pneuforce mpc SPEC``).",
                (Field("name", "string", doc="the run's name (default: the file's stem)"),
                 Field("description", "string", doc="free text")),
                (Table("mpc", (
                    Field("bench", "string", default="bertolino2025", doc="bench name or path"),
                    Field("model", "choice", choices=("jacobian", "secant"), default=_D.model,
                          doc="the linear model the MPC predicts with"),
                    Field("Ts", unit="s", lo=1e-5, hi=0.1, default=_D.Ts, doc="sample period"),
                    Field("N", "integer", unit="samples", lo=1, hi=200, default=_D.N, doc="horizon"),
                    Field("q_force", unit="-", lo=0.0, hi=1e6, lo_open=True, default=_D.q_force,
                          doc="weight on the force error, per kN^2"),
                    Field("r_du", unit="-", lo=0.0, hi=1e6, default=_D.r_du,
                          doc="weight on the command's increment, per (V/V_max)^2"),
                    Field("du_max", unit="-", lo=0.0, hi=2.0, lo_open=True, default=_D.du_max,
                          doc="largest command increment per sample, V/V_max"),
                    Field("rho", unit="-", lo=0.0, hi=1e9, default=_D.rho, doc="weight on the pressure "
                          "softening squared, per bar^2"),
                    Field("rho1", unit="-", lo=0.0, hi=1e9, default=_D.rho1, doc="exact penalty on the softening"),
                    Field("point_force", unit="N", lo=-_F, hi=_F, doc="linearise at the trimmed equilibrium "
                          "holding this force (unset: at the blocked-rod point)"),
                    Field("kf_q_x", unit="-", lo=0.0, hi=1e6, lo_open=True, default=_D.kf_q_x,
                          doc="Kalman process noise on the scaled states"),
                    Field("kf_q_d", "numbers", unit="-", lo=0.0, hi=1e6, lo_open=True, length=(2, 2),
                          default=_D.kf_q_d, doc="process noise on the input and force disturbances [kN^2]"),
                    Field("kf_r", "numbers", unit="-", lo=0.0, hi=1e6, lo_open=True, length=(3, 3),
                          default=_D.kf_r, doc="measurement noise of F_m [kN^2], P1, P2 [bar^2]"),
                    Field("osqp_eps", unit="-", lo=0.0, hi=1e-2, lo_open=True, default=_D.osqp_eps,
                          doc="OSQP's tolerance (the cross-check solver)"),
                    Field("daqp_primal_tol", unit="-", lo=0.0, hi=1e-3, lo_open=True, default=_D.daqp_primal_tol,
                          doc="DAQP's primal feasibility tolerance"),
                    Field("osqp_max_iter", "integer", unit="iterations", lo=1, hi=10**7, default=_D.osqp_max_iter,
                          doc="OSQP's iteration limit"),
                    Field("rod_preview", "bool", default=_D.rod_preview,
                          doc="the rod speed over the horizon as a known disturbance")),
                    "The controller's settings (MPCSettings).", required=True),
                 Table("scenario", (
                     Field("duration", unit="s", lo=0.0, hi=_T, lo_open=True, default=REQUIRED, doc="simulated time"),
                     Field("noise", "numbers", unit="N, Pa, Pa", lo=0.0, hi=1e7, length=(3, 3), default=(0.0, 0.0, 0.0),
                           doc="standard deviations of the noise on F_m, P1, P2"),
                     Field("seed", "integer", lo=0, hi=2**32 - 1, default=0, doc="seed of the noise"),
                     Field("inject_failures", "integers", lo=0, hi=MAX_STEPS, default=(),
                           doc="sample indices whose solve is declared failed (to exercise the fallback)"),
                     Field("controllers", "choices", choices=KNOWN_CONTROLLERS, length=(1, None), default=CONTROLLERS,
                           doc="the controllers to run in the same loop (smc, smc_st: the sliding-mode laws)")),
                     "The run: its length, noise and failures.", required=True, subtables=("setpoint", "rod")),
                 Table("scenario.setpoint", (), "The force setpoint F_set.", kinds={
                     "constant": (Field("value", unit="N", lo=-_F, hi=_F, doc="the force"),),
                     "step": (Field("final", unit="N", lo=-_F, hi=_F, doc="force after the step"),
                              Field("initial", unit="N", lo=-_F, hi=_F, doc="force before the step"),
                              Field("t_step", unit="s", lo=0.0, hi=_T, doc="time of the step"),
                              Field("t_rise", unit="s", lo=0.0, hi=_T, doc="rise time (a smooth ramp)")),
                     "sine": (Field("amplitude", unit="N", lo=-_F, hi=_F, doc="amplitude"),
                              Field("omega", unit="rad/s", lo=0.0, hi=1e6, lo_open=True, doc="angular frequency"),
                              Field("offset", unit="N", lo=-_F, hi=_F, doc="mean force"),
                              Field("t_start", unit="s", lo=0.0, hi=_T, doc="start time"),
                              Field("ramp", unit="s", lo=0.0, hi=_T, doc="fade-in time of the amplitude")),
                     "chirp": (Field("amplitude", unit="N", lo=-_F, hi=_F, doc="amplitude"),
                               Field("omega0", unit="rad/s", lo=0.0, hi=1e6, lo_open=True, doc="start frequency"),
                               Field("omega1", unit="rad/s", lo=0.0, hi=1e6, lo_open=True,
                                     doc="end frequency, reached at the end of the sweep"),
                               Field("duration", unit="s", lo=0.0, hi=_T, lo_open=True, doc="the sweep's length"),
                               Field("offset", unit="N", lo=-_F, hi=_F, doc="mean force")),
                     "sampled": (Field("t", "numbers", unit="s", lo=0.0, hi=_T, length=(2, None), default=REQUIRED,
                                       doc="sample times, increasing"),
                                 Field("values", "numbers", unit="N", lo=-_F, hi=_F, length=(2, None),
                                       default=REQUIRED, doc="the force at each time"),
                                 Field("interpolation", "choice", choices=("zoh", "linear", "spline"),
                                       doc="reconstruction between samples (docs/signals.md S2; default linear)"))},
                       default_kind="constant", required=True),
                 Table("scenario.rod", (), "The rod's motion (the actuator under test).", kinds={
                     "still": (Field("x", unit="m", lo=-10.0, hi=10.0, doc="position"),),
                     "constant_speed": (Field("speed", unit="m/s", lo=-10.0, hi=10.0, doc="speed"),
                                        Field("x_start", unit="m", lo=-10.0, hi=10.0, doc="start position"),
                                        Field("t_start", unit="s", lo=0.0, hi=_T, doc="start time"),
                                        Field("t_rise", unit="s", lo=0.0, hi=_T, doc="ramp-up time of the speed")),
                     "rod_sine": (Field("amplitude", unit="m", lo=0.0, hi=10.0, doc="amplitude"),
                                  Field("omega", unit="rad/s", lo=0.0, hi=1e6, lo_open=True, doc="angular frequency"),
                                  Field("offset", unit="m", lo=-10.0, hi=10.0, doc="mean position"))},
                       default_kind="still"),
                 Table("overrides", (), "Bench values for this run (the bench file's keys and units).", free=True)))
