"""``pneuforce report``: the paper reproduced end to end from one bench file.

Builds, in one folder: Figs. 2, 3 and 6, the Bode overlay of the three linear models, the
three-way secant check, the margins and bandwidth against the paper's figures, the validity map,
the tuned PI against the bench's (the paper's, fitted) PI on the linear and the nonlinear plant, and
the MPC against the PI on the shipped scenarios. ``report.md`` and ``report.html`` (figures inline)
give every number with its status (their text: :mod:`pneuforce.app.report_text`); ``report.json`` holds the same
numbers for machines.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..analysis.check import secant_check
from ..analysis.freqresp import bode_data, bode_overlay, peak_sensitivity
from ..analysis.loop import loop_model
from ..analysis.margins import compare_to_paper, loop_figures, paper_scaled_force
from ..analysis.operating import stall_force
from ..analysis.sinestream import default_workers, frequency_response, plot_validity_map, validity_map
from ..control.loadsim import check_followable, load_loadsim_spec, run_loadsim
from ..control.mpc_runner import CONTROLLERS, load_mpc_spec, run_mpc
from ..control.tuning import tune_pi, verify_nonlinear
from ..errors import JobSpecError
from ..jsonio import write_json
from ..model.benchfile import synthesis_dir
from ..model.lines import quarter_wave_hz
from ..model.params import CHAMBERS, Bench
from ..model.signals import Constant, Sampled, Sine, Step
from ..outputs import staged_folder, write_text
from .figures import DPI, fig2_charging, fig3_discharging, write_png
from .report_text import render_html, render_markdown

#: connecting-line lengths [m] of the report's fidelity study (docs/assumptions.md A11)
FIDELITY_LINES = (0.5, 1.0, 2.0)

__all__ = ["build_report", "render_markdown", "render_html", "ReportParts"]

SCENARIOS = ("mpc_sine", "mpc_steps", "mpc_rod_speed")
LOADSIM_PROFILE = "loadsim_sine_20mm_1Hz"


def _scale_signal(sig, k: float):
    """The same signal with its force values multiplied by ``k``."""
    if isinstance(sig, Constant):
        return replace(sig, value=sig.value * k)
    if isinstance(sig, Sine):
        return replace(sig, amplitude=sig.amplitude * k, offset=sig.offset * k)
    if isinstance(sig, Step):
        return replace(sig, initial=sig.initial * k, final=sig.final * k)
    if isinstance(sig, Sampled):
        return Sampled(t=sig.t, values=tuple(v * k for v in sig.values))
    return sig


class ReportParts:
    """What the report's parts share: the bench, the options, the result dict ``R`` and the figure writer."""

    def __init__(self, bench: Bench, out: Path, quick: bool, workers):
        import matplotlib.pyplot as plt

        self.bench, self.out, self.quick, self.workers = bench, out, quick, workers
        self.R: dict = {"bench": bench.name, "quick": quick}
        self.figs: dict[str, str] = {}
        self._plt = plt
        self.amp = paper_scaled_force(bench)

    def save(self, fig, name):
        path = self.out / f"{name}.png"
        write_png(fig, path)
        self._plt.close(fig)
        self.figs[name] = path.name

    # 1. the three-way check, Figs. 2-3, Bode overlay
    def secant(self):
        bench, R = self.bench, self.R
        chk = secant_check(bench)
        R["secant_check"] = chk.to_dict()
        iso = chk.coefficients["iso_jacobian"]
        self.save(fig2_charging(bench, iso["G_PQ1"]), "fig2_charging")
        self.save(fig3_discharging(bench, iso["G_PQ2"]), "fig3_discharging")
        labels = {"secant_formula": "(a) secant formulas", "secant_jacobian": "(b) secant Jacobian",
                  "iso_jacobian": "(c) ISO 6358 Jacobian"}
        self.save(bode_overlay({labels[k]: lm.T for k, lm in chk.loops.items()}, title="closed loop F_set -> F_e"),
                  "bode_closed_loop")

    # 2. margins against the paper, the chamber models and the plant's fidelity options
    def margins(self):
        bench, R = self.bench, self.R
        R["margins"] = {m: compare_to_paper(loop_figures(bench, m)) for m in ("secant", "jacobian")}
        # the chamber model: the paper's polytropic chambers against the energy balance (docs/assumptions.md A10)
        R["kappa"] = bench.kappa
        R["chamber_models"] = {c: loop_figures(bench.replace(chamber=c), "jacobian") for c in CHAMBERS}
        # the plant's fidelity options: connecting lines of 0.5, 1 and 2 m, and the thermal chambers (A10, A11)
        variants = {"as the bench file": bench}
        for length in FIDELITY_LINES:
            variants[f"{length:g} m lines"] = bench.replace(L_line=length)
        variants["thermal chambers"] = bench.replace(chamber="thermal")
        variants["charge-discharge chambers"] = bench.replace(chamber="charge-discharge")
        if not bench.C_reg > 0:  # a regulator twice the valve's size, 0.5 bar band, a 20 l tank, 2 m of supply line
            variants["regulated supply, 2 m line"] = bench.replace(C_reg=2 * bench.C_max, dP_reg=5e4,
                                                                   P_res=max(bench.P_res, bench.P_s + 2e5),
                                                                   V_res=0.02, L_sup=2.0)
        self.variants = variants
        self.fidelity_loops = {k: loop_model(b, "jacobian") for k, b in variants.items()}  # built once, used twice
        R["fidelity"] = {"segments": bench.n_seg, "d_line_m": bench.d_line,
                         "quarter_wave_1m_hz": quarter_wave_hz(1.0, bench.kappa, bench.R, bench.T),
                         "figures": {k: loop_figures(b, loop=self.fidelity_loops[k]) for k, b in variants.items()}}

    # 3. Fig. 6 (1000 N on the paper's bench: about 7 % of its stall force), and with 1 m lines
    def fig6(self):
        bench, R, amp = self.bench, self.R, self.amp
        omegas = np.logspace(-1, 3, 10 if self.quick else 40)
        fr = frequency_response(bench, omegas, amp, workers=self.workers, progress=False)
        bw = loop_figures(bench, "secant")["bandwidth_hz"]
        R["fig6"] = {"amplitude_N": amp, "summary": fr.summary(bw),
                     "points": fr.frame.drop(columns=["error"]).to_dict(orient="records")}
        self.save(fr.plot(), "fig6_frequency_response")
        # the nonlinear sine-stream where the line acts (above 20 rad/s), on the fidelity plot
        fr_line = frequency_response(self.variants["1 m lines"],
                                     np.logspace(np.log10(20.0), np.log10(700.0), 3 if self.quick else 7), amp,
                                     workers=self.workers, progress=False)
        fl = fr_line.frame
        R["fidelity"]["sine_stream_1m"] = {
            "points": fl[["omega_rad_s", "nonlinear_mag_db", "nonlinear_phase_deg", "jacobian_mag_db",
                          "jacobian_phase_deg"]].to_dict(orient="records"),
            "max_mag_diff_db": float(np.nanmax(np.abs(fl["nonlinear_mag_db"] - fl["jacobian_mag_db"]))),
            "max_phase_diff_deg": float(np.nanmax(np.abs(fl["nonlinear_phase_deg"] - fl["jacobian_phase_deg"])))}
        fig = bode_overlay({k: lm.T for k, lm in self.fidelity_loops.items()},
                           title="closed loop F_set -> F_e: exact Jacobian (lines), nonlinear sine-stream (dots)")
        a1, a2 = fig.axes[:2]
        a1.semilogx(fl["omega_rad_s"], fl["nonlinear_mag_db"], "ko", ms=4, label="1 m lines, nonlinear")
        # the sine-stream's phase on the curve's branch (a multiple of 360 deg apart)
        _, ph_lin = bode_data(self.fidelity_loops["1 m lines"].T, fl["omega_rad_s"].to_numpy())
        ph = fl["nonlinear_phase_deg"].to_numpy()
        a2.semilogx(fl["omega_rad_s"], ph + 360.0 * np.round((ph_lin - ph) / 360.0), "ko", ms=4)
        a1.legend(fontsize=7)
        self.save(fig, "fidelity_closed_loop")

    # 4. validity map
    def validity(self):
        fractions = (0.01, 0.2, 0.6) if self.quick else (0.01, 0.05, 0.1, 0.2, 0.4, 0.6)
        vm = validity_map(self.bench, fractions, np.logspace(-1, 3, 8 if self.quick else 24), workers=self.workers,
                          progress=False)
        share = (vm.groupby("fraction_of_stall")[["secant_valid", "jacobian_valid"]].mean() * 100).round(1)
        self.R["validity_map"] = {"mag_tol_db": 1.0, "phase_tol_deg": 5.0,
                                  "valid_percent": {f"{k:g}": v for k, v in share.to_dict(orient="index").items()}}
        self.save(plot_validity_map(vm), "validity_map")

    # 5. PI: the bench's (fitted to the paper's margins) against designs of the toolkit
    def pi(self):
        bench, amp = self.bench, self.amp
        lm = loop_model(bench, "secant")
        designs = {"bench": (bench.K_p, bench.K_i)}
        for name, kw in (("tuned_gm10_pm60", {"gm": 10.0, "pm": 60.0}),
                         ("tuned_gm10_pm60_ms1.4", {"gm": 10.0, "pm": 60.0, "ms": 1.4})):
            r = tune_pi(lm, **kw)
            designs[name] = (r.K_p, r.K_i)
        pi_rows = {}
        for name, (kp, ki) in designs.items():
            fig = loop_figures(bench.replace(K_p=kp, K_i=ki), "secant")
            fig["ms"] = peak_sensitivity(lm.with_gains(kp, ki).L)
            nl = verify_nonlinear(bench, kp, ki, step=amp, sine_amplitude=amp, duration=0.8 if self.quick else 1.5)
            pi_rows[name] = {"K_p": kp, "K_i": ki, **fig, **nl.to_dict()}
        self.R["pi"] = pi_rows

    # 6. MPC against the PI
    def mpc(self, only: str | None = None):
        self.R["mpc"] = {}
        for name in SCENARIOS if only is None else (only,):
            sc = load_mpc_spec(synthesis_dir() / f"{name}.toml")
            k = stall_force(self.bench) / stall_force(sc.bench)
            sc = replace(sc, bench=self.bench, setpoint=_scale_signal(sc.setpoint, k))
            if self.quick:
                sc = replace(sc, duration=min(sc.duration, 0.3))
            # the deadline is not checked: on a shared machine a slow step would change the figures (a miss
            # makes the loop fall back); the step times are reported beside them as timing only
            run = run_mpc(sc, check_deadline=False, controllers=CONTROLLERS + ("smc",))  # + the SMC (K7)
            self.R["mpc"][name] = run.summary()
            self.save(run.plot(), f"mpc_{name}")

    # 7. load simulation: the shipped 20 mm / 1 Hz profile, the force scaled like the other scenarios
    def loadsim(self):
        spec = load_loadsim_spec(synthesis_dir() / f"{LOADSIM_PROFILE}.toml")
        k = stall_force(self.bench) / stall_force(spec.bench)
        spec = replace(spec, bench=self.bench, force=_scale_signal(spec.force, k),
                       controllers=spec.controllers + ("smc",),
                       **({"duration": 1.5, "settle": 0.5} if self.quick else {}))
        try:
            check_followable(spec)
            ls = run_loadsim(spec)
            self.R["loadsim"] = ls.summary()
            self.save(ls.plot(), "loadsim")
        except JobSpecError as exc:  # another bench may not follow the paper bench's profile: say so
            self.R["loadsim"] = {"profile": spec.name, "refused": str(exc)}

    # 9. robustness over the bench's uncertainty file, when it has one (docs/robustness.md RB2-RB3)
    def robustness(self):
        from ..analysis.robust import monte_carlo
        from ..analysis.worstcase import worst_case
        from ..model.benchfile import UNCERTAINTY_SUFFIX, models_dir
        from ..model.uncertainty import load_uncertainty

        path = models_dir() / f"{self.bench.name}{UNCERTAINTY_SUFFIX}.toml"
        if not path.is_file():
            self.R["robustness"] = {"skipped": f"no uncertainty file {path.name} beside the bench"}
            return
        unc = load_uncertainty(path, self.bench)
        res = monte_carlo(unc, 200 if self.quick else 2000, seed=0)
        res.worst = worst_case(unc, starts=1 if self.quick else 3)
        self.R["robustness"] = {**res.summary(), "file": path.name}
        self.save(res.plot(), "robustness")

    # 8. calibration: one loop on synthetic data (a perturbed truth, recordings with noise, the fit, margins)
    def calibration(self):
        from ..analysis.calibration_loop import calibration_loop, plot_calibration_loop

        # interpreted: on two 1 s recordings compiling the plant does not pay even from the disk cache (3.2 s against
        # 3.0-3.4 s linked from it, 4.3 s with gcc on a machine that has not compiled it yet; the same estimates to 8
        # digits)
        cl = calibration_loop(self.bench, duration=0.6 if self.quick else 1.0, jit=False)
        cres = cl["result"]
        self.R["calibration"] = {"truth": {k: float(getattr(cl["truth"], k)) for k in cres.names},
                                 "fit": cres.summary()["parameters"], "margins": cl["margins"],
                                 "cost_initial": cres.cost_initial, "cost_final": cres.cost_final,
                                 "wall_time_s": cres.wall_time_s}
        self.save(plot_calibration_loop(cl), "calibration_loop")
        self.save(cres.plot(), "calibration_fit")


#: the report's parts in order: (progress label, ReportParts method)
PARTS = (("secant check and Figs. 2-3", "secant"), ("margins", "margins"), ("Fig. 6 (sine-stream)", "fig6"),
         ("validity map", "validity"), ("PI tuning", "pi"), ("MPC scenarios", "mpc"), ("load simulation", "loadsim"),
         ("calibration", "calibration"), ("robustness", "robustness"))


def build_report(bench: Bench, out_dir: str | Path, *, quick: bool = False, progress: bool = True,
                 workers: int | None = None, overwrite: bool = False, jobs: int | None = None,
                 design: dict | None = None) -> dict:
    """Build the report; returns the dictionary written to ``report.json``.

    ``design``: the stamp of the design the bench is of (:meth:`~pneuforce.design.record.Design.stamp`), named in
    the report and its JSON.

    Forces are the paper's (1000 N excitation and step, the scenarios' setpoints) scaled by the
    ratio of the bench's stall force to the scenario bench's, so that another bench is driven as
    hard as the paper drives its own. The parts run side by side on ``jobs`` processes (default: the machine's
    cores; :mod:`pneuforce.app.report_parts`; each part's sine-streams then in its own process, unless ``workers``
    says otherwise), or with ``jobs = 1`` in order (:data:`PARTS`; the sine-streams on ``workers`` processes, default
    the cores), with a progress bar,
    into a staging folder published when the report is complete (docs/conventions.md U7): a report stopped midway
    leaves the earlier one as it was. The figures do not depend on ``jobs``.
    """
    import matplotlib

    matplotlib.use("Agg")
    with matplotlib.rc_context({"figure.dpi": DPI}):  # laid out at the resolution they are written at, not redone
        return _build(bench, out_dir, quick=quick, progress=progress, workers=workers, overwrite=overwrite, jobs=jobs,
                      design=design)


def _build(bench: Bench, out_dir, *, quick, progress, workers, overwrite, jobs, design=None) -> dict:
    from tqdm.auto import tqdm

    from .report_parts import TASKS, merge, run_parallel

    tic = time.perf_counter()
    jobs = min(os.cpu_count() or 1, len(TASKS)) if jobs is None else int(jobs)
    if workers is None and jobs > 1:  # the parts fill the cores: a sine-stream's own pool would only oversubscribe them
        workers = 1
    with staged_folder(out_dir, overwrite) as out:
        parts = ReportParts(bench, out, quick, workers)
        R, figs = parts.R, parts.figs
        if jobs > 1:
            bar = tqdm(total=len(TASKS) + 1, desc="report", disable=not progress, unit="part")
            part, fg, times = run_parallel(ReportParts, bench, out, quick, workers, jobs, bar)
            merge(R, part)
            figs.update(fg)
        else:
            bar = tqdm(total=len(PARTS) + 1, desc="report", disable=not progress, unit="part")
            times = {}
            for label, method in PARTS:
                bar.set_postfix_str(label)
                t0 = time.perf_counter()
                getattr(parts, method)()
                times[label] = time.perf_counter() - t0
                bar.update(1)
        bar.set_postfix_str("writing")
        R["jobs"], R["sine_stream_workers"], R["part_times_s"] = jobs, workers or default_workers(), times
        if design:
            R["design"] = design
        R["wall_time_s"] = time.perf_counter() - tic
        R["figures"] = figs
        write_json(out / "report.json", R)
        md = render_markdown(R)
        write_text(out / "report.md", md)
        write_text(out / "report.html", render_html(md, out, figs))
        bar.update(1)
        bar.close()
    return R
