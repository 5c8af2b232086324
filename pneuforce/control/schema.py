"""The names and ranges the command line checks its flags against before any computation: the design targets'
fields and the sampled runner's controllers. Their one home, in a module light enough for the parser to import
(the command line answers ``--help`` or a bad flag before python-control or CasADi load); the modules that use
them (:mod:`~pneuforce.control.tuning`, :mod:`~pneuforce.control.mpc_runner`, the sweep) take them from here."""

from __future__ import annotations

from ..specfile import Field

__all__ = ["TARGET_FIELDS", "CONTROLLERS", "COMPARISONS", "KNOWN_CONTROLLERS"]

#: the design targets: their units and ranges (the schema of a sweep's [targets], and tune_pi's checks); a PM is
#: below 180 deg and Ms above 1 by definition
TARGET_FIELDS = {
    "gm": Field("gm", unit="dB", lo=0.0, hi=60.0, lo_open=True, default=10.0, doc="least gain margin"),
    "pm": Field("pm", unit="deg", lo=0.0, hi=180.0, lo_open=True, hi_open=True, default=60.0,
                doc="least phase margin"),
    "ms": Field("ms", unit="-", lo=1.0, hi=100.0, lo_open=True, doc="largest sensitivity peak (unset: none)"),
    "crossover": Field("crossover", unit="rad/s", lo=0.0, hi=1e6, lo_open=True,
                       doc="the gain crossover to place (an angular frequency; unset: the widest bandwidth)"),
}

#: the MPC runner's controllers of a run by default, and the like-for-like pairs (MPC, PI) with their preview
CONTROLLERS = ("mpc", "mpc_no_preview", "pi", "pi_ff")
COMPARISONS = {"no_preview": ("mpc_no_preview", "pi"), "preview": ("mpc", "pi_ff")}
#: every controller a run can take: the default ones and the sliding-mode laws (no preview, docs/controllers.md K7)
KNOWN_CONTROLLERS = CONTROLLERS + ("smc", "smc_st")
