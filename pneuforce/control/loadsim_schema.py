"""The load-simulation spec's schema and its controllers' names, in a module light enough for the command line to
import (``pneuforce spec loadsim`` answers without loading the plant; issue 45). :mod:`pneuforce.control.loadsim`
takes them from here."""

from __future__ import annotations

from ..analysis import INTEGRATORS
from ..model.sampled import DEFAULT_INTERPOLATION
from ..specfile import REQUIRED, Field, SpecKind, Table

__all__ = ["CONTROLLERS", "KNOWN_CONTROLLERS", "SAMPLED", "JIT_AUTO_DURATION", "SPEC"]

CONTROLLERS = ("pi", "pi+ff_linear", "pi+ff_flow", "pi+ff_flow_preview", "mpc")
#: every controller a profile can name: the default ones and the sliding-mode laws (docs/controllers.md K7)
KNOWN_CONTROLLERS = CONTROLLERS + ("smc", "smc_st", "smc_preview")
#: the controllers that run in the MPC runner's sampled loop at 1 ms instead of the bench's continuous PI loop
SAMPLED = ("mpc", "smc", "smc_st", "smc_preview")
#: profiles at least this long [s] are compiled by default (``jit`` unset): the 0.5 s compile pays off
JIT_AUTO_DURATION = 5.0
_F = 1e8   # |force| [N]
_X = 10.0  # |position| [m] (the stroke is checked on its own)
_T = 3600.0
_INTERP = ("zoh", "linear", "spline")

#: the schema of a load-simulation spec (docs/specs.md; ``pneuforce spec loadsim``)
SPEC = SpecKind("loadsim", "load-simulation spec", "Hold a force while the actuator under test moves the rod; "
                "measure the surplus force per controller (``pneuforce loadsim SPEC``).",
                (Field("name", "string", doc="the profile's name (default: the file's stem)"),
                 Field("description", "string", default="", doc="free text")),
                (Table("loadsim", (
                    Field("bench", "string", default="bertolino2025", doc="bench name or path"),
                    Field("duration", unit="s", lo=0.0, hi=_T, lo_open=True, default=REQUIRED, doc="simulated time"),
                    Field("dt", unit="s", lo=0.0, hi=1.0, lo_open=True, default=1e-4, doc="output step"),
                    Field("settle", unit="s", lo=0.0, hi=_T, doc="metrics after this time (default: min(1 s, "
                          "duration / 3))"),
                    Field("controllers", "choices", choices=KNOWN_CONTROLLERS, length=(1, None), default=CONTROLLERS,
                          doc="the controllers to run"),
                    Field("velocity", "choice", choices=("command", "measured"), default="command",
                          doc="the rod speed the feedforwards see: the actuator's command or a measured one"),
                    Field("delay", unit="s", lo=0.0, hi=0.1, doc="delay of a measured speed (default 1 ms)"),
                    Field("noise", unit="m/s", lo=0.0, hi=1.0, default=0.0,
                          doc="standard deviation of the noise on a measured speed"),
                    Field("jit", "bool", doc=f"compile the DAE (unset: when duration >= {JIT_AUTO_DURATION:g} s)"),
                    Field("integrator", "choice", choices=INTEGRATORS, default="idas",
                          doc="the continuous controllers' integrator: IDAS, or Radau IIA interval by interval "
                              "(for a sampled motion with a stop every sample, docs/signals.md S6)")),
                    "The run.", required=True),
                 Table("motion", (), "The rod's motion, imposed by the actuator under test.", kinds={
                     "sine": (Field("amplitude", unit="m", lo=0.0, hi=_X, default=0.0, doc="amplitude"),
                              Field("frequency", unit="Hz", lo=0.0, hi=1e4, lo_open=True, default=1.0,
                                    doc="frequency"),
                              Field("offset", unit="m", lo=-_X, hi=_X, default=0.0, doc="mean position")),
                     "sweep": (Field("amplitude", unit="m", lo=0.0, hi=_X, default=REQUIRED, doc="amplitude"),
                               Field("f0", unit="Hz", lo=0.0, hi=1e4, lo_open=True, default=REQUIRED,
                                     doc="start frequency"),
                               Field("f1", unit="Hz", lo=0.0, hi=1e4, lo_open=True, default=REQUIRED,
                                     doc="end frequency (reached at the end of the duration)"),
                               Field("offset", unit="m", lo=-_X, hi=_X, default=0.0, doc="mean position"),
                               Field("ramp", unit="s", lo=0.0, hi=_T, default=0.2, doc="fade-in of the amplitude")),
                     "scurve": (Field("points", "numbers", unit="m", lo=-_X, hi=_X, length=(2, None), default=REQUIRED,
                                      doc="positions to move between, in order"),
                                Field("v_max", unit="m/s", lo=0.0, hi=10.0, lo_open=True, default=REQUIRED,
                                      doc="speed limit"),
                                Field("a_max", unit="m/s^2", lo=0.0, hi=1e4, lo_open=True, default=REQUIRED,
                                      doc="acceleration limit"),
                                Field("j_max", unit="m/s^3", lo=0.0, hi=1e7, lo_open=True, default=REQUIRED,
                                      doc="jerk limit"),
                                Field("dwell", unit="s", lo=0.0, hi=_T, default=0.2, doc="rest at each point")),
                     "file": (Field("path", "path", default=REQUIRED, doc="trajectory file: t, x_rod[, v_rod, a_rod]"),
                              Field("dt", unit="s", lo=0.0, hi=1.0, lo_open=True, doc="resample to this step"),
                              Field("window", unit="s", lo=1e-3, hi=1.0, default=0.02,
                                    doc="the differentiator's window (speed and acceleration from x_rod)"),
                              Field("interpolation", "choice", choices=_INTERP, default=DEFAULT_INTERPOLATION["motion"],
                                    doc="reconstruction between samples (docs/signals.md S2)"))},
                       required=True),
                 Table("force", (), "The force to hold.", kinds={
                     "constant": (Field("value", unit="N", lo=-_F, hi=_F, default=0.0, doc="the force"),),
                     "file": (Field("path", "path", default=REQUIRED, doc="force file: t, F_set"),
                              Field("interpolation", "choice", choices=_INTERP,
                                    default=DEFAULT_INTERPOLATION["setpoint"],
                                    doc="reconstruction between samples (docs/signals.md S2)")),
                     "stiffness": (Field("F_0", unit="N", lo=-_F, hi=_F, default=0.0, doc="force at x_rod = 0"),
                                   Field("k", unit="N/m", lo=0.0, hi=1e12, default=0.0, doc="emulated stiffness")),
                     "spring_damper": (Field("F_0", unit="N", lo=-_F, hi=_F, default=0.0, doc="force at x_rod = 0"),
                                       Field("k", unit="N/m", lo=0.0, hi=1e12, default=0.0, doc="emulated stiffness"),
                                       Field("c", unit="N s/m", lo=0.0, hi=1e12, default=0.0,
                                             doc="emulated damping"))},
                       required=True),
                 Table("overrides", (), "Bench values for this profile (the bench file's keys and units).",
                       free=True)))
