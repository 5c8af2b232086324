"""A design's requirements verified on every model, and ``check``'s test of a design file (docs/design.md).

:func:`verify` evaluates each requirement of a :class:`~pneuforce.design.record.Design` where the toolkit can:

* ``secant`` and ``jacobian``: the PI's margins, Ms and bandwidth on the linear loops, every crossing refined by
  root finding (:func:`~pneuforce.control.tuning.confirmed_margins`, what ``tune`` and ``margins`` report);
* ``sampled``: the controller at its ``Ts`` with the loop delay -- the PI's sampled loop
  (:func:`~pneuforce.analysis.loop.sampled_margins`), the sliding-mode law's loop inside its layer
  (:func:`~pneuforce.control.smc_design.smc_margins`), the MPC away from its limits
  (:func:`~pneuforce.control.mpc_margins.mpc_margins`) -- and its stability (every closed-loop pole inside the unit
  circle), required of every design;
* ``nonlinear``: the step on the nonlinear plant (:func:`~pneuforce.control.tuning.verify_nonlinear`), and the
  surplus force on a load-simulation profile (:func:`~pneuforce.control.loadsim.run_loadsim`);
* ``worst plant``: the margins at the worst plant of the uncertainty set
  (:func:`~pneuforce.analysis.worstcase.worst_case`, what ``robust --worst-case`` reports), or the share of its
  draws meeting them (:func:`~pneuforce.analysis.robust.monte_carlo`).

Each figure is that one call's, so ``check``, ``tune --out`` and the studio report the same numbers.
:func:`check_design` adds what a file can get wrong over time: the bench file or the uncertainty set edited since
the design was written (``stale``).
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError
from .record import PI_KINDS, SMC_KINDS, Design, load_design, toolkit_version

__all__ = ["Verification", "verify", "check_design", "CheckReport", "REQUIREMENT_ROWS"]

#: requirement -> (figure key, sense, unit, words)
REQUIREMENT_ROWS = {
    "gm": ("gain_margin_db", ">=", "dB", "gain margin"),
    "pm": ("phase_margin_deg", ">=", "deg", "phase margin"),
    "ms": ("ms", "<=", "-", "peak sensitivity"),
    "bandwidth": ("bandwidth_hz", ">=", "Hz", "-3 dB bandwidth"),
    "overshoot": ("overshoot_pct", "<=", "%", "step overshoot"),
    "surplus_rms": ("surplus_rms_N", "<=", "N", "RMS surplus force"),
    "surplus_peak": ("surplus_peak_N", "<=", "N", "peak surplus force"),
}


@dataclass
class Verification:
    """What :func:`verify` found: a row per requirement and model (``requirement, model, value, limit, unit, sense,
    passed``) and every figure computed per model (``figures``)."""

    design: Design
    rows: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)
    date: str = ""

    @property
    def passed(self) -> bool:
        return all(r["passed"] for r in self.rows)

    @property
    def failures(self) -> list:
        return [r for r in self.rows if not r["passed"]]

    def add(self, requirement: str, model: str, value: float, limit: float) -> None:
        key, sense, unit, _ = REQUIREMENT_ROWS.get(requirement, (requirement, ">=", "-", requirement))
        ok = bool(math.isfinite(value) or value == math.inf and sense == ">=") and (
            value >= limit if sense == ">=" else value <= limit)
        self.rows.append({"requirement": requirement, "model": model, "value": float(value), "limit": float(limit),
                          "unit": unit, "sense": sense, "passed": bool(ok)})

    def to_dict(self) -> dict:
        """The ``[verification]`` table of the design file: the rows, the figures, pass or fail, the version, the
        date and the design's hash."""
        return {"passed": self.passed, "design_hash": self.design.hash, "toolkit": toolkit_version(),
                "date": self.date, "rows": self.rows, "figures": self.figures}

    def summary(self) -> dict:
        return {**self.design.stamp(), **self.to_dict()}

    def lines(self) -> list[str]:
        """One line per row, the failures marked."""
        out = []
        for r in self.rows:
            words = REQUIREMENT_ROWS.get(r["requirement"], (None, None, None, r["requirement"]))[3]
            mark = "ok  " if r["passed"] else "FAIL"
            out.append(f"  {mark} {words} on the {r['model']} model: {r['value']:.4g} {r['unit']} "
                       f"(required {r['sense']} {r['limit']:g} {r['unit']})")
        return out


def _requirements(d: Design, names) -> dict:
    return {k: d.requirements[k] for k in names if d.requirements.get(k) is not None}


def verify(d: Design, *, nonlinear: bool = True, progress: bool = False, step: float | None = None,
           sine_omega: float = 10.0) -> Verification:
    """Every requirement of ``d`` on every model it applies to (module docstring); ``nonlinear=False`` leaves out
    the nonlinear plant's step (its figures and an ``overshoot`` requirement) but not a required load simulation.
    ``step`` [N] the nonlinear step and sine amplitude (default: 1000 N on the paper's bench, the same share of
    the stall force on others), ``sine_omega`` [rad/s] the sine's frequency.

    Returns
    -------
    Verification
        A row per requirement and model, and every figure computed.
    """
    v = Verification(d, date=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"))
    if d.kind in PI_KINDS:
        _verify_pi(d, v, nonlinear, step, sine_omega)
    elif d.kind in SMC_KINDS:
        _verify_sampled(d, v, "smc")
    else:
        _verify_sampled(d, v, "mpc")
    if d.requirements.get("uncertainty"):
        _verify_uncertain(d, v, progress)
    if d.requirements.get("loadsim"):
        _verify_loadsim(d, v)
    return v


def _verify_pi(d: Design, v: Verification, nonlinear: bool, step: float | None, sine_omega: float) -> None:
    from ..analysis.loop import loop_model, sampled_margins
    from ..control.tuning import confirmed_margins

    c, b = d.controller, d.controlled_bench()
    req = _requirements(d, ("gm", "pm", "ms", "bandwidth"))
    for model in ("secant", "jacobian"):
        lm = loop_model(b, model)
        fig = confirmed_margins(lm, c["K_p"], c["K_i"])
        v.figures[model] = fig
        if model in d.requirements.get("models", ("secant", "jacobian")):
            for name, limit in req.items():
                v.add(name, model, fig[REQUIREMENT_ROWS[name][0]], limit)
    sm = sampled_margins(loop_model(b, "jacobian"), d.Ts, c["method"])
    v.figures["sampled"] = {k: sm[k] for k in ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s",
                                               "phase_crossover_rad_s", "max_pole_modulus", "stable", "Ts_s")}
    _sampled_rows(d, v, sm)
    if nonlinear:
        from ..analysis.margins import paper_scaled_force
        from ..control.tuning import verify_nonlinear

        step = paper_scaled_force(b) if step is None else step
        nl = verify_nonlinear(b, c["K_p"], c["K_i"], step=step, sine_amplitude=step, sine_omega=sine_omega,
                              t_aw=c["T_aw"]).to_dict()
        v.figures["nonlinear"] = {"step_N": step, **nl}
        if "overshoot" in d.requirements:
            v.add("overshoot", "nonlinear", nl["overshoot_pct"], d.requirements["overshoot"])


def _sampled_rows(d: Design, v: Verification, mg: dict) -> None:
    """The sampled loop's stability (always required) and its margins against ``gm`` and ``pm``."""
    v.rows.append({"requirement": "stable", "model": "sampled", "value": float(mg["max_pole_modulus"]),
                   "limit": 1.0, "unit": "|z|", "sense": "<", "passed": bool(mg["stable"])})
    for name, limit in _requirements(d, ("gm", "pm")).items():
        v.add(name, "sampled", mg[REQUIREMENT_ROWS[name][0]], limit)


def _verify_sampled(d: Design, v: Verification, family: str) -> None:
    b = d.controlled_bench()
    if family == "smc":
        from ..control.smc_design import smc_margins

        mg = smc_margins(d.smc_design(), b)
    else:
        from ..control.mpc import discrete_model
        from ..control.mpc_margins import mpc_margins

        s = d.mpc_settings()
        if s.point_force is None:
            import dataclasses

            s = dataclasses.replace(s, point_force=0.0)
        mg = mpc_margins(discrete_model(b, s), s)
    v.figures["sampled"] = {k: (bool(x) if isinstance(x, bool) else float(x)) for k, x in mg.items()
                            if isinstance(x, int | float | bool)}
    _sampled_rows(d, v, mg)


def _verify_uncertain(d: Design, v: Verification, progress: bool) -> None:
    from ..model.uncertainty import load_uncertainty

    if d.kind not in PI_KINDS:
        raise InputError(f"design {d.source}: [requirements] uncertainty is checked on the PI's loop; the "
                         f"{d.kind} controller has no margins over the set here")
    unc = load_uncertainty(d.requirements["uncertainty"], d.controlled_bench())
    req = _requirements(d, ("gm", "pm"))
    if d.requirements.get("probability") is not None:
        import numpy as np

        from ..analysis.robust import monte_carlo

        n = int(d.requirements.get("samples", 400))
        res = monte_carlo(unc, n, seed=0, progress=progress)
        f = res.frame
        ok = (f["status"] == "ok").to_numpy()
        for name, limit in req.items():
            ok &= np.asarray(f[REQUIREMENT_ROWS[name][0]] >= limit)
        share = float(np.mean(ok))
        v.figures["uncertainty"] = {"samples": n, "share_meeting": share, "seed": 0}
        v.rows.append({"requirement": "probability", "model": "uncertainty set", "value": share,
                       "limit": float(d.requirements["probability"]), "unit": "-", "sense": ">=",
                       "passed": share >= d.requirements["probability"]})
        return
    from ..analysis.worstcase import worst_case

    fig = {}
    for name in ("gm", "pm"):
        key = REQUIREMENT_ROWS[name][0]
        w = worst_case(unc, key)
        fig[key] = float(w["value"])
        fig[f"{key}_at"] = {k: float(x) if isinstance(x, int | float) else x for k, x in w["at"].items()}
        if name in req:
            v.add(name, "worst plant", w["value"], req[name])
    v.figures["worst plant"] = fig


def _verify_loadsim(d: Design, v: Verification) -> None:
    import dataclasses

    from ..control.loadsim import load_loadsim_spec, run_loadsim

    spec = load_loadsim_spec(d.requirements["loadsim"])
    name = d.kind
    spec = dataclasses.replace(spec, bench=d.controlled_bench(), controllers=(name,))
    res = run_loadsim(spec, budget=None)
    row = next(r for r in res.summary()["controllers"] if r["name"] == name)
    v.figures["loadsim"] = {"profile": Path(d.requirements["loadsim"]).name, "surplus_rms_N": row["surplus_rms_N"],
                            "surplus_peak_N": row["surplus_peak_N"]}
    for req in ("surplus_rms", "surplus_peak"):
        if d.requirements.get(req) is not None:
            v.add(req, "nonlinear", row[REQUIREMENT_ROWS[req][0]], d.requirements[req])


@dataclass
class CheckReport:
    """What ``pneuforce check`` found: ``stale`` files (their path, the recorded and the current hash), the
    verification, and the exit status (0 all hold, 1 a requirement fails or a file is stale)."""

    design: Design
    stale: list
    verification: Verification | None

    @property
    def status(self) -> int:
        return 1 if self.stale or (self.verification is not None and not self.verification.passed) else 0

    def summary(self) -> dict:
        out = {**self.design.stamp(), "status": "stale" if self.stale else (
            "pass" if self.status == 0 else "fail"), "stale": self.stale}
        if self.verification is not None:
            out.update(self.verification.to_dict())
            out["failures"] = self.verification.failures
        return out

    def text(self) -> str:
        d = self.design
        head = f"{d.source}: {d.kind} on {d.bench.name} ({d.provenance}), design {d.hash[:12]}"
        lines = [head]
        for s in self.stale:
            lines.append(f"  stale: {s['file']} changed since the design was written (recorded sha256 "
                         f"{s['recorded'][:12]}, now {s['current'][:12]}): the design was verified on the old "
                         "content; tune it again on the new one")
        if self.verification is not None:
            lines += self.verification.lines()
            n = len(self.verification.failures)
            lines.append("  all requirements hold" if n == 0 else f"  {n} requirement(s) fail")
        return "\n".join(lines)


def check_design(path, *, nonlinear: bool = True, progress: bool = False) -> CheckReport:
    """Re-verify a design file: ``stale`` when the bench file's or the uncertainty set's content no longer matches
    the hash the design records (the requirements are then not verified: the design is not what it was), else
    :func:`verify`. A bench given instead of a design is verified as a design with no requirements."""
    d = load_design(path)
    stale = d.stale_files()
    return CheckReport(d, stale, None if stale else verify(d, nonlinear=nonlinear, progress=progress))
