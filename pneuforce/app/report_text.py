"""The report's text: ``report.md`` and ``report.html``, every sentence built from the numbers of ``report.json``.

:func:`render_markdown` writes the sections in order (the margins against the paper, the plant's fidelity, the
secant check, Fig. 6, the validity map, the PI, the MPC, the load simulation, the calibration), each from its own
function; :func:`render_html` makes one self-contained page of it, figures inline.
"""

from __future__ import annotations

import base64
import math
import re
from pathlib import Path

import numpy as np

from ..analysis.margins import PAPER_BENCH, PAPER_FIGURES

__all__ = ["render_markdown", "render_html", "fmt"]


def fmt(v, nd=4):
    """A number as the report writes it: ``nd`` significant digits, non-finite values by name."""
    if isinstance(v, float | np.floating):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.{nd}g}"
    return str(v)


def render_markdown(R: dict, paper: dict = PAPER_FIGURES) -> str:
    """The report as Markdown, every sentence built from the numbers in ``R`` (the report.json content): its
    sections in order, each from its own function."""
    # the paper's own method first, in its order (the flow curves and the secant check, the margins, Fig. 6), then
    # what the toolkit adds on top of it
    L = _head_markdown(R) + _secant_markdown(R) + _margins_markdown(R, paper) + _fig6_markdown(R)
    L += ["# Beyond the paper", ""] + _fidelity_markdown(R.get("fidelity")) + _validity_markdown(R) + _pi_markdown(R)
    L += _mpc_markdown(R) + _smc_markdown(R.get("mpc", {})) + _loadsim_markdown(R.get("loadsim"))
    L += _robust_markdown(R.get("robustness")) + _calibration_markdown(R.get("calibration"))
    L += [f"*Built in {R['wall_time_s']:.0f} s.*", ""]
    return "\n".join(L)


def _head_markdown(R: dict) -> list[str]:
    """The title, the quick-run warning and what the status means."""
    L: list[str] = []
    L += [f"# pneuforce report: {R['bench']}", ""]
    if R.get("design"):
        d = R["design"]
        L += [f"*The design `{d['design_source']}` ({d['design_provenance']}, {d['controller']}), hash "
              f"`{d['design_hash'][:12]}`: its bench with its controller (docs/design.md).*", ""]
    if R["quick"]:
        L += ["*Quick version (fewer frequencies and amplitudes, shortened MPC runs): a smoke test, not the "
              "figures to quote.*", ""]
    L += ["Every number comes from the bench file through the toolkit's API; the status says whether it "
          "matches the paper's reported figure (Section V; the crossover frequencies read as in "
          "`docs/departures.md` D7).", ""]
    if R["bench"] != PAPER_BENCH:
        L += [f"*The paper's figures belong to the `{PAPER_BENCH}` bench; for `{R['bench']}` they are shown for "
              "reference only.*", ""]
    return L


def _margins_markdown(R: dict, paper: dict) -> list[str]:
    """Margins and bandwidth against the paper's figures, and the chamber models."""
    L: list[str] = []
    L += ["## Margins and bandwidth against the paper", "",
          "| figure | paper | secant model | status | Jacobian model | status |", "|---|---|---|---|---|---|"]
    for k in paper:
        a, b = R["margins"]["secant"][k], R["margins"]["jacobian"][k]

        def st(row):
            d = row["difference"]
            dd = f"{d:+.3g}" + (" (rel.)" if row["kind"] == "rel" else "")
            return ("matches" if row["within"] else "differs") + f", {dd}"
        L.append(f"| {k} | {paper[k]:g} | {fmt(a['toolkit'])} | {st(a)} | {fmt(b['toolkit'])} | {st(b)} |")
    L += ["", _margins_prose(R["margins"]), ""]
    cm = R.get("chamber_models")
    if cm:
        L += ["### The chamber model", "",
              "The Jacobian loop with the paper's polytropic chambers, with the energy balance of each chamber "
              f"(temperature a state, heat transfer to the walls; kappa = {_kappa_text(R)}, docs/assumptions.md A10) "
              "and with Richer and Hurmuzlu's separate exponents for charging, discharging and the volume change "
              "(A13):",
              "", "| chamber model | GM [dB] | PM [deg] | phase crossover [rad/s] | bandwidth [Hz] |",
              "|---|---|---|---|---|"]
        for c, m in cm.items():
            L.append(f"| {c} | {m['gain_margin_db']:.3f} | {m['phase_margin_deg']:.3f} | "
                     f"{m['phase_crossover_rad_s']:.4g} | {m['bandwidth_hz']:.3f} |")
        d = cm["polytropic"]["gain_margin_db"] - cm["thermal"]["gain_margin_db"]
        L += ["", f"Near the phase crossover the air is compressed faster than it exchanges heat with the walls: the "
              f"thermal model is stiffer there and its gain margin is {d:.3g} dB lower.", ""]
    return L


def _secant_markdown(R: dict) -> list[str]:
    """The three-way check of the secant model, the disturbance path, Figs. 2-3."""
    L: list[str] = []
    sc = R["secant_check"]
    L += ["## The paper's secant model checked three ways", "",
          "(a) the paper's formulas, (b) the exact Jacobian of the plant with the secant laws, (c) the exact "
          "Jacobian of the ISO 6358 plant, at the point of Section IV (not an equilibrium: the drift is reported "
          "in `report.json`).", "",
          "| coefficient | (a) | (b) | (b)/(a) - 1 | (c) | (c)/(a) - 1 |", "|---|---|---|---|---|---|"]
    for k in sc["secant_formula"]:
        L.append(f"| {k} | {fmt(sc['secant_formula'][k], 6)} | {fmt(sc['secant_jacobian'][k], 6)} | "
                 f"{sc['relative_differences']['secant_jacobian'][k]:.1e} | {fmt(sc['iso_jacobian'][k], 6)} | "
                 f"{sc['relative_differences']['iso_jacobian'][k]:+.3g} |")
    L += [""]
    L += (["Findings: " + "; ".join(sc["findings"])] if sc["findings"] else
          ["(a) and (b) agree to rounding: the hand algebra of Eqs. (12)-(25) holds once the dead volume is "
           "in `w` (`docs/departures.md` D5)."])
    d = sc["disturbance"]
    L += ["", f"The disturbance rod speed -> F_e that the paper leaves out: the hand form matches the secant "
          f"Jacobian's speed and acceleration terms to {d['speed_terms_max_rel_diff']:.1e}; the Jacobian adds a "
          f"rod-position term (up to {d['position_term_max_rel_size']:.2g} of the speed terms) because the valve "
          "still passes flow at the paper's point.", ""]
    for pair, v in sc["max_differences"].items():
        L.append(f"- {pair}: closed loop differs by up to {v['closed_loop_mag_db']:.3g} dB and "
                 f"{v['closed_loop_phase_deg']:.3g} deg over 0.1-1000 rad/s")
    L += ["", "![Fig. 2](fig2_charging.png)", "", "![Fig. 3](fig3_discharging.png)", "",
          "![Bode](bode_closed_loop.png)", ""]
    return L


def _fig6_markdown(R: dict) -> list[str]:
    """Fig. 6: the nonlinear frequency response against both linear models."""
    L: list[str] = []
    s6 = R["fig6"]["summary"]
    L += [f"## Fig. 6: nonlinear frequency response at {R['fig6']['amplitude_N']:.4g} N", "",
          f"Sine-stream on the nonlinear IDAS plant, {len(R['fig6']['points'])} frequencies. Largest difference "
          f"from the secant model: {s6['secant']['max_mag_diff_db']:.3g} dB and "
          f"{s6['secant']['max_phase_diff_deg']:.3g} deg overall ({s6['secant']['max_mag_diff_db_in_band']:.3g} dB, "
          f"{s6['secant']['max_phase_diff_deg_in_band']:.3g} deg within the {s6['bandwidth_hz']:.3g} Hz bandwidth); "
          f"from the Jacobian model: {s6['jacobian']['max_mag_diff_db']:.3g} dB and "
          f"{s6['jacobian']['max_phase_diff_deg']:.3g} deg. " + _fig6_verdict(s6, R["validity_map"]), "",
          "![Fig. 6](fig6_frequency_response.png)", ""]
    return L


def _validity_markdown(R: dict) -> list[str]:
    """Where the linear models hold, per amplitude."""
    L: list[str] = []
    vm = R["validity_map"]["valid_percent"]
    L += ["## Where the linear models hold", "",
          "Share of frequencies (0.1-1000 rad/s) where each model is within 1 dB and 5 deg of the nonlinear "
          "response:", "", "| amplitude [fraction of stall] | secant [%] | Jacobian [%] |", "|---|---|---|"]
    for k, v in vm.items():
        L.append(f"| {k} | {v['secant_valid']:g} | {v['jacobian_valid']:g} |")
    L += ["", "![validity map](validity_map.png)", ""]
    return L


def _pi_markdown(R: dict) -> list[str]:
    """The bench's PI against the toolkit's designs, linear and nonlinear figures."""
    L: list[str] = []
    L += ["## PI: the bench's gains against the toolkit's designs", "",
          "| design | K_p | K_i [1/s] | GM [dB] | PM [deg] | bandwidth [Hz] | Ms | overshoot [%] | settling [s] | "
          "IAE [N s] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in R["pi"].items():
        L.append(f"| {name} | {fmt(r['K_p'])} | {fmt(r['K_i'])} | {fmt(r['gain_margin_db'])} | "
                 f"{fmt(r['phase_margin_deg'])} | {fmt(r['bandwidth_hz'])} | {fmt(r['ms'])} | "
                 f"{fmt(r['overshoot_pct'])} | {fmt(r['settling_time_s'])} | {fmt(r['iae'])} |")
    L += ["", _pi_prose(R["pi"], R["fig6"]["amplitude_N"]), ""]
    return L


def _mpc_markdown(R: dict) -> list[str]:
    """The MPC against the PI, like for like, and the controller's timing."""
    L: list[str] = []
    L += ["## MPC against the PI on the shipped scenarios, like for like", "",
          "Every controller runs in the same sampled loop against the nonlinear plant: the same sample time, "
          "measurements and D/A limit. Each comparison states how far ahead both controllers see the reference: "
          "*no preview* pits the MPC holding the current reference over its horizon against the bench's PI; "
          "*preview* pits the MPC with the reference over its horizon against the same PI with a model-based "
          "reference feedforward of the same preview length (docs/controllers.md K3).", "",
          "| scenario | comparison | preview | RMS error MPC [N] | RMS error PI [N] | max error MPC [N] | "
          "max error PI [N] | PI saturated [%] |", "|---|---|---|---|---|---|---|---|"]
    for name, s in R["mpc"].items():
        for label, c in s["comparisons"].items():
            pv = f"{c['preview_samples']} samples ({c['preview_s'] * 1e3:g} ms)" if c["preview_samples"] else "none"
            pi_name = "PI + feedforward" if label == "preview" else "PI"
            L.append(f"| {name} | {label.replace('_', ' ')}: MPC vs {pi_name} | {pv} | "
                     f"{fmt(c['mpc']['rms_error_N'])} | {fmt(c['pi']['rms_error_N'])} | "
                     f"{fmt(c['mpc']['max_error_N'])} | {fmt(c['pi']['max_error_N'])} | "
                     f"{c['pi']['saturated_fraction'] * 100:.3g} |")
    L += ["", "The MPC's steps are timed on this machine but its deadline is not enforced here: on a shared "
          "machine a slow step would make the loop fall back and change the figures above, which are the "
          "controller's own. The steps that took longer than Ts are counted as timing only (`pneuforce mpc` "
          "enforces the deadline; docs/controllers.md K3).", "",
          "| scenario | MPC step median [us] | step p99 [us] | steps over Ts (timing only) | solver failures |",
          "|---|---|---|---|---|"]
    for name, s in R["mpc"].items():
        L.append(f"| {name} | {s['step_time_median_s'] * 1e6:.0f} | {s['step_time_p99_s'] * 1e6:.0f} | "
                 f"{s.get('steps_over_Ts', s['deadline_misses'])} | {s['solver_failures']} |")
    L += ["", _mpc_prose(R["mpc"]), ""]
    for name in R["mpc"]:
        L += [f"![{name}](mpc_{name}.png)", ""]
    return L


def _smc_markdown(mpc: dict) -> list[str]:
    """The sliding-mode law beside the MPC and the PI without preview, on the same scenarios."""
    runs = {name: s for name, s in mpc.items() if "smc" in s.get("sliding_mode", {})}
    if not runs:
        return []
    L = ["## Sliding-mode control, the paper's other named strategy", "",
         "The boundary-layer law on the force error and its integral (docs/controllers.md K7), its valve command from "
         "the plant's own chamber equations, designed from the bench's bounds (docs/controllers.md K8: the loop gain "
         "inside the layer from the sampled loop's margins, the switching gain over the mismatch set, the layer "
         "between them), in the same sampled loop as the MPC and the PI. It sees no preview: its partners are the "
         "PI and the MPC holding the current reference.", "",
         "| scenario | RMS error SMC [N] | MPC, no preview [N] | PI [N] | max error SMC [N] | layer phi [N] | "
         "loop gain [1/s] | GM / PM in the layer | inside the layer [%] | command power > 100 Hz [%] |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in runs.items():
        c, d = s["controllers"], s["sliding_mode"]["smc"]
        L.append(f"| {name} | {fmt(c['smc']['rms_error_N'])} | {fmt(c['mpc_no_preview']['rms_error_N'])} | "
                 f"{fmt(c['pi']['rms_error_N'])} | {fmt(c['smc']['max_error_N'])} | {fmt(d['phi_N'])} | "
                 f"{fmt(d['omega_s_rad_s'])} | {fmt(d['gain_margin_db'])} dB / {fmt(d['phase_margin_deg'])} deg | "
                 f"{100 * d['inside_layer_fraction']:.3g} | {100 * d['hf_power_fraction']:.2g} |")
    L += ["", "Inside its layer the law is a linear controller whose loop gain the valve's resonance limits; a plant "
          "that departs from the model in the valve's conductance shows through it in proportion "
          "(docs/controllers.md K8; the mismatch table of every controller: `python benchmarks/bench_smc.py`).", ""]
    return L


def _fidelity_markdown(fd: dict | None) -> list[str]:
    if not fd:
        return []
    L = ["### Plant fidelity: lines, chambers, supply", "",
         f"The Jacobian loop of the bench with hoses between valve and cylinder ({fd['d_line_m'] * 1e3:g} mm bore, "
         f"{fd['segments']} lumped segments each, docs/assumptions.md A11), with the thermal (A10) and "
         "charge-discharge (A13) chambers, and with a regulated supply (A14: a regulator of twice the valve's "
         "conductance with a 0.5 bar band, a 20 l reservoir, 2 m of supply line), at the paper's point:", "",
         "| plant | GM [dB] | PM [deg] | phase crossover [rad/s] | gain crossover [rad/s] | bandwidth [Hz] |",
         "|---|---|---|---|---|---|"]
    figs = fd["figures"]
    for k, m in figs.items():
        L.append(f"| {k} | {m['gain_margin_db']:.2f} | {m['phase_margin_deg']:.2f} | {m['phase_crossover_rad_s']:.4g} "
                 f"| {m['gain_crossover_rad_s']:.4g} | {m['bandwidth_hz']:.3f} |")
    base = next(iter(figs.values()))["gain_margin_db"]
    worst = min(figs, key=lambda k: figs[k]["gain_margin_db"])
    verdict = (f"Of these, {worst} cost the most: {figs[worst]['gain_margin_db']:.2f} dB of gain margin left "
               f"({base - figs[worst]['gain_margin_db']:.1f} dB less than the bench as written)")
    if figs[worst]["gain_margin_db"] < 0:
        verdict += ", an unstable loop: the PI gains must come down"
    L += ["", verdict + f". A line's quarter-wave resonance ({fd['quarter_wave_1m_hz']:.3g} Hz for 1 m, lower for "
          "longer lines) sits near "
          "the loop's phase crossover and lifts the loop gain there; the phase margin and bandwidth, set at the "
          f"gain crossover near {next(iter(figs.values()))['gain_crossover_rad_s']:.3g} rad/s, move far less."]
    ss = fd.get("sine_stream_1m")
    if ss:
        worst_w = max(ss["points"], key=lambda q: abs(q["nonlinear_mag_db"] - q["jacobian_mag_db"]))["omega_rad_s"]
        L[-1] += (f" Fig. 6 with 1 m lines: the nonlinear sine-stream at {len(ss['points'])} frequencies from "
                  f"{ss['points'][0]['omega_rad_s']:.3g} to {ss['points'][-1]['omega_rad_s']:.3g} rad/s (dots) "
                  f"against that plant's exact Jacobian differs by {ss['max_mag_diff_db']:.2g} dB and "
                  f"{ss['max_phase_diff_deg']:.2g} deg at most, at {worst_w:.3g} rad/s"
                  + (": near the closed loop's line resonance the sine's own flows load the hoses with turbulent "
                     "friction, which grows with the amplitude and which a linearisation does not see "
                     "(docs/assumptions.md A11)." if ss["max_mag_diff_db"] > 1.0 else "."))
    L += ["", "![closed loop with lines, chambers and supply](fidelity_closed_loop.png)", ""]
    return L


def _kappa_text(R: dict) -> str:
    return str(R.get("kappa", 1.4))


def _robust_markdown(rb: dict | None) -> list[str]:
    """How robust the bench's loop is over its uncertainty file: percentiles, the targets' probability, the worst
    case of the box (docs/robustness.md RB2-RB3)."""
    if not rb:
        return []
    L = ["## How robust is the paper's loop?", ""]
    if "skipped" in rb:
        return L + [f"Not computed: {rb['skipped']}.", ""]
    names = {"gain_margin_db": "GM [dB]", "phase_margin_deg": "PM [deg]", "gain_crossover_rad_s": "gain crossover "
             "[rad/s]", "disk_margin": "disk margin", "ms": "Ms", "bandwidth_hz": "bandwidth [Hz]"}
    L += [f"The exact Jacobian loop at each of {rb['samples']} samples of `models/{rb['file']}` (each entry with its "
          f"reason), linearised at its own equilibrium holding {rb['force_N']:g} N (docs/robustness.md RB2); "
          f"{rb['failed']} samples without a loop.", "",
          "| figure | nominal | 5 % | median | 95 % | lowest sample (Ms: highest) |", "|---|---|---|---|---|---|"]
    for k, label in names.items():
        p = rb["percentiles"][k]
        worst = p["p100"] if k == "ms" else p["p0"]
        L.append(f"| {label} | {fmt(rb['nominal'][k])} | {fmt(p['p5'])} | {fmt(p['p50'])} | {fmt(p['p95'])} | "
                 f"{fmt(worst)} |")
    prob = ", ".join(f"{k}: {100 * v:.3g} %" for k, v in rb["probability"].items())
    L += ["", f"Probability of meeting the design targets over the samples: {prob}."]
    w = rb.get("worst_case")
    if w:
        corner = ", ".join(f"{k} {v}" for k, v in w["where"].items())
        opt = w.get("optimiser")
        alone = f"; IPOPT's own best {fmt(opt['value'])} dB" if opt else ""
        L += ["", f"The smallest gain margin over the file's box (IPOPT on the margins' AD gradients from the worst "
              f"corners and the nominal bench, each optimum evaluated by the margin rule; docs/robustness.md RB3): "
              f"{fmt(w['value'])} dB, at {corner} ({w['evaluations']} evaluations{alone})."]
    L += ["", "![robustness](robustness.png)", ""]
    return L


def _calibration_markdown(c: dict | None) -> list[str]:
    if not c:
        return []
    L = ["## Calibration from recordings (one loop on synthetic data)", "",
         "A truth made from this bench, a setpoint step and a chirp recorded from it with sensor noise (2 N, "
         "300 Pa), the fit started from the bench's own values (docs/calibration.md).", "",
         "| parameter | bench | truth | fitted | std error | 95 % interval holds the truth |",
         "|---|---|---|---|---|---|"]
    for k, p in c["fit"].items():
        holds = "yes" if p["ci95_low"] <= c["truth"][k] <= p["ci95_high"] else "no"
        L.append(f"| {k} | {fmt(p['initial'])} | {fmt(c['truth'][k])} | {fmt(p['value'], 6)} | "
                 f"{fmt(p['std_error'], 3)} | {holds} |")
    m = c["margins"]
    L += ["", "| loop (exact Jacobian) | GM [dB] | PM [deg] | bandwidth [Hz] |", "|---|---|---|---|"]
    for key in ("start", "fitted", "truth"):
        L.append(f"| {key} | {m[key]['gain_margin_db']:.3f} | {m[key]['phase_margin_deg']:.3f} | "
                 f"{m[key]['bandwidth_hz']:.3f} |")
    dgm = abs(m["fitted"]["gain_margin_db"] - m["truth"]["gain_margin_db"])
    dgm0 = abs(m["start"]["gain_margin_db"] - m["truth"]["gain_margin_db"])
    L += ["", f"The fit took {c['wall_time_s']:.1f} s (cost {c['cost_initial']:.4g} to {c['cost_final']:.4g}); "
          f"the gain margin moved from {dgm0:.3g} dB off the truth to {dgm:.3g} dB off.", "",
          "![calibration: the closed loop](calibration_loop.png)", "", "![calibration: fit and residuals]"
          "(calibration_fit.png)", ""]
    return L


def _loadsim_markdown(ls: dict | None) -> list[str]:
    if not ls:
        return []
    L = [f"## Load simulation: holding the force while the rod moves ({ls['profile']})", ""]
    if "refused" in ls:
        return L + [f"The profile was refused for this bench: {ls['refused']}", ""]
    L += [f"The actuator under test drives the rod while the bench holds its force; the surplus force "
          f"`F_e - F_set` after {ls['settle_s']:g} s of {ls['duration_s']:g} s, velocity from the actuator's "
          f"{ls['velocity']} (docs/controllers.md K5).", "",
          "| controller | surplus RMS [N] | surplus peak [N] | attenuation [dB] | max valve command [V] | "
          "saturated [%] |", "|---|---|---|---|---|---|"]
    for c in ls["controllers"]:
        att = "" if c["attenuation_db"] is None else f"{c['attenuation_db']:.3g}"
        L.append(f"| {c['name']} | {fmt(c['surplus_rms_N'])} | {fmt(c['surplus_peak_N'])} | {att} | "
                 f"{fmt(c['max_valve_command_V'])} | {c['saturated_fraction'] * 100:.2g} |")
    b = ls["bounds"]
    best = max(ls["controllers"], key=lambda c: c["attenuation_db"] or 0.0)
    slew = min(b["slew_up_N_per_s"], b["slew_down_N_per_s"])
    L += ["", f"The best here is `{best['name']}` ({best['attenuation_db']:.3g} dB). What limits it: each velocity "
          f"reversal asks the pressure force for a jump of about {b['friction_jump_N']:.4g} N (twice the breakaway "
          f"friction), which the valve delivers at most at {slew / 1e3:.3g} kN/s, so each reversal leaves a surplus "
          f"for at least {b['friction_reversal_time_s'] * 1e3:.3g} ms. The "
          f"valve can feed the piston up to {b['speed_capacity_m_per_s']:.3g} m/s at these pressures.", ""]
    if b.get("no_preview_attenuation_db") is not None:
        L += [f"No controller without preview that acts when the friction starts to change can pass "
              f"{b['no_preview_attenuation_db']:.3g} dB here ({b['no_preview_surplus_rms_N']:.4g} N RMS: the "
              f"friction's change followed at the slew rate from its start; "
              f"{b['no_preview_with_valve_lag_attenuation_db']:.3g} dB with the spool's {b['valve_lag_s'] * 1e3:.2g} "
              "ms lag; docs/controllers.md K5). Below that bound: "
              + ", ".join(f"`{c['name']}` {c['below_no_preview_bound_db']:.2g} dB" for c in ls["controllers"]
                          if c.get("below_no_preview_bound_db") is not None and c["name"] != "pi") + ".", ""]
    L += ["![load simulation](loadsim.png)", ""]
    return L


def _margins_prose(margins: dict) -> str:
    """What the margin table says, in words, from its own numbers."""
    sec, jac = margins["secant"], margins["jacobian"]
    wgc = sec["gain_crossover_rad_s"]["toolkit"]
    bw = sec["bandwidth_hz"]["toolkit"]
    pm = sec["phase_margin_deg"]["toolkit"]
    bw_paper = sec["bandwidth_hz"]["paper"]
    ratio = 2 * math.pi * bw / wgc
    text = ("The parameters the paper does not give (valve damping, sensor, PI gains, delay) come from the bench "
            f"file (`pneuforce fit-margins` fits them to the four margin figures on the secant model). With a phase "
            f"margin of {pm:.3g} deg the loop behaves like `omega_c/s` around its {wgc:.4g} rad/s crossover "
            f"({wgc / (2 * math.pi):.3g} Hz), and the -3 dB bandwidth, {bw:.3g} Hz, sits {ratio:.3g} times above it. ")
    if sec["bandwidth_hz"]["within"]:
        text += f"That matches the paper's {bw_paper:g} Hz. "
    else:
        text += (f"The paper's {bw_paper:g} Hz is not reached: with this loop shape it would need a crossover near "
                 f"{2 * math.pi * bw_paper / ratio:.3g} rad/s. ")
    wj = jac["gain_crossover_rad_s"]["toolkit"]
    text += (f"The Jacobian model (tangents of the ISO 6358 law instead of secants) with the same PI crosses over "
             f"at {wj:.4g} rad/s with a phase margin of {jac['phase_margin_deg']['toolkit']:.3g} deg and a gain "
             f"margin of {jac['gain_margin_db']['toolkit']:.3g} dB (secant: {sec['gain_margin_db']['toolkit']:.3g} "
             "dB): the differences measure how far the secant approximation moves the loop.")
    return text


def _fig6_verdict(s6: dict, vm: dict) -> str:
    tol_m, tol_p = vm["mag_tol_db"], vm["phase_tol_deg"]
    sec = s6["secant"]
    ok = sec["max_mag_diff_db_in_band"] <= tol_m and sec["max_phase_diff_deg_in_band"] <= tol_p
    return ("The paper reports a strong agreement of its linear model in the band of interest: "
            + ("matched" if ok else "not matched") + f", against the {tol_m:g} dB / {tol_p:g} deg used for the "
            "validity map.")


def _pi_prose(pi: dict, step: float) -> str:
    bench = pi["bench"]
    tuned = {k: v for k, v in pi.items() if k != "bench"}
    best = max(tuned, key=lambda k: tuned[k]["bandwidth_hz"])
    r = tuned[best]
    return (f"The paper calls its gains not yet optimised. The widest-band design here (`{best}`) trades the "
            f"bench's {bench['phase_margin_deg']:.3g} deg of phase margin for {r['phase_margin_deg']:.3g} deg and "
            f"{r['bandwidth_hz'] / bench['bandwidth_hz']:.2g} times the bandwidth ({r['bandwidth_hz']:.3g} Hz against "
            f"{bench['bandwidth_hz']:.3g} Hz); every design is checked by a {step:.4g} N step and a sine on the "
            "nonlinear plant.")


def _mpc_prose(mpc: dict) -> str:
    if not mpc:
        return ""
    p99 = max(s["step_time_p99_s"] for s in mpc.values())
    Ts = min(s["Ts_s"] for s in mpc.values())
    parts = []
    for name, s in mpc.items():
        c = s["comparisons"]
        ratios = []
        for label in ("no_preview", "preview"):
            if label in c:
                ratio = c[label]["pi"]["rms_error_N"] / max(c[label]["mpc"]["rms_error_N"], 1e-12)
                ratios.append(f"{label.replace('_', ' ')} {ratio:.3g}x")
        parts.append(f"{name}: {', '.join(ratios)}")
    return ("The PI's RMS error over the MPC's, per comparison (above 1: the MPC tracks better): "
            + "; ".join(parts) + f". The MPC's controller step takes at most {p99 * 1e6:.0f} us at the 99th "
            f"percentile, {p99 / Ts * 100:.2g} % of the {Ts * 1e3:g} ms sample.")


_INLINE = (
    (re.compile(r"`([^`]+)`"), r"<code>\1</code>"),
    (re.compile(r"\*\*([^*]+)\*\*"), r"<strong>\1</strong>"),
    (re.compile(r"(?<![*\w])\*([^*]+)\*(?![*\w])"), r"<em>\1</em>"),
)


def render_html(md: str, out: Path, figs: dict) -> str:
    """A self-contained HTML page of the report's Markdown, rendered by markdown-it-py (CommonMark with tables: every
    heading level, code spans, lists), the figures embedded as base64 data."""
    from markdown_it import MarkdownIt

    parser = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = parser.parse(md)
    for tok in tokens:
        for child in tok.children or ():
            src = child.attrGet("src") if child.type == "image" else None
            if src and (out / src).is_file():
                child.attrSet("src", "data:image/png;base64," + base64.b64encode((out / src).read_bytes()).decode())
                child.attrSet("style", "max-width:100%")
    body = parser.renderer.render(tokens, parser.options, {})
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 6px;font-size:90%}")
    return f"<!doctype html><html><head><meta charset='utf-8'><title>pneuforce report</title><style>{style}</style>" \
           f"</head><body>{body}</body></html>\n"
