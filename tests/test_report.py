"""The quick report: its files, its numbers against independent routes, and prose that follows the numbers."""

import copy
import json
import math
import re

import control
import numpy as np
import pytest

from pneuforce import load_bench, loop_model
from pneuforce.analysis.sinestream import default_workers
from pneuforce.app.report import build_report, render_markdown

#: the report is built once for the module (35 s): a test of the full suite's;
#: the fast tier covers its parts (tests/test_export.py, the analysis tests)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    # the default workers: a part's sine-streams in its own process while the parts run side by side
    R = build_report(load_bench("bertolino2025"), out, quick=True, progress=False)
    return out, R


def test_the_parts_in_parallel_are_the_parts_in_order(report, tmp_path):
    """The report above ran its parts side by side (jobs = the cores); two of its tasks run again in this process, in
    order, give the same numbers (exactly: the same computation, forked or not) and the same figure names."""
    from pneuforce.app.report import ReportParts
    from pneuforce.app.report_parts import TASKS, run_task

    out, R = report
    assert R["jobs"] >= 2 or (R["jobs"] == 1 and len(R["part_times_s"]) == 8)
    # by default no pool of the sine-stream's own inside a part that shares the cores with the others (U9)
    assert R["sine_stream_workers"] == (1 if R["jobs"] > 1 else default_workers())
    steps = dict(TASKS)["secant check and PI tuning"]
    part, figs, _ = run_task(ReportParts, load_bench("bertolino2025"), str(tmp_path), True, 1, steps)
    assert json.dumps(part["pi"], sort_keys=True) == json.dumps(R["pi"], sort_keys=True)
    assert json.dumps(part["secant_check"], sort_keys=True) == json.dumps(R["secant_check"], sort_keys=True)
    assert set(figs) <= set(R["figures"])


def test_the_robustness_section_holds_its_own_checks(report):
    """The report's robustness part (docs/robustness.md RB2-RB3): every sample has a loop, the percentiles are
    ordered and hold the nominal loop's margin, and the worst case of the box is at or below the smallest margin of
    the Monte Carlo samples (the box holds them all: three standard deviations of a normal entry, the bounds of the
    others)."""
    out, R = report
    rb = R["robustness"]
    assert rb["failed"] == 0 and rb["samples"] == 200
    p = rb["percentiles"]["gain_margin_db"]
    assert p["p0"] <= p["p5"] <= p["p50"] <= p["p95"] <= p["p100"]
    assert p["p0"] <= rb["nominal"]["gain_margin_db"] <= p["p100"]
    assert rb["worst_case"]["value"] <= p["p0"] + 1e-9
    assert (out / "robustness.png").stat().st_size > 5000
    assert "How robust is the paper's loop?" in (out / "report.md").read_text()


@pytest.mark.slow
def test_report_files(report):
    out, R = report
    for name in ("report.md", "report.html", "report.json"):
        assert (out / name).stat().st_size > 1000
    for png in R["figures"].values():
        assert (out / png).stat().st_size > 5000
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(R["figures"])  # figures inline
    # the HTML renders the Markdown it carries: code spans, not raw backticks
    assert "<code>pneuforce fit-margins</code>" in html and "`" not in re.sub(r"<[^>]+>", "", html)
    # every heading level rendered (the level-3 ones came out as raw text from the old converter), tables as tables
    text = re.sub(r"<[^>]+>", "", html)
    assert "<h3>" in html and "###" not in text and "|---" not in text and html.count("<table>") >= 8
    # the paper's own method first, then what the toolkit adds
    order = [html.index(h) for h in ("three ways", "Margins and bandwidth against the paper", "Fig. 6:",
                                      "Beyond the paper", "MPC against the PI", "Sliding-mode control")]
    assert order == sorted(order)
    js = json.loads((out / "report.json").read_text())
    assert js["bench"] == "bertolino2025" and js["quick"] is True


def test_report_margins_against_python_control(report, bench):
    """The margin table against python-control's own crossover search on the same loops."""
    _, R = report
    for model in ("secant", "jacobian"):
        gm, pm, _, wpc, wgc, _ = control.stability_margins(loop_model(bench, model).L)
        row = R["margins"][model]
        assert row["gain_margin_db"]["toolkit"] == pytest.approx(20 * math.log10(gm), abs=1e-4)
        assert row["phase_margin_deg"]["toolkit"] == pytest.approx(pm, abs=1e-4)
        assert row["gain_crossover_rad_s"]["toolkit"] == pytest.approx(wgc, rel=1e-6)
        assert row["phase_crossover_rad_s"]["toolkit"] == pytest.approx(wpc, rel=1e-6)


def test_report_pi_designs_meet_their_targets(report, bench):
    _, R = report
    assert (R["pi"]["bench"]["K_p"], R["pi"]["bench"]["K_i"]) == (bench.K_p, bench.K_i)
    for name in ("tuned_gm10_pm60", "tuned_gm10_pm60_ms1.4"):
        r = R["pi"][name]
        gm, pm, _, _, _, _ = control.stability_margins(loop_model(bench.replace(K_p=r["K_p"], K_i=r["K_i"])).L)
        # the tuner's targets, within the grid's resolution (0.05 dB, 0.2 deg)
        assert 20 * math.log10(gm) >= 10 - 0.05 and pm >= 60 - 0.2


def test_report_fig6_has_unit_gain_at_low_frequency(report):
    """Integral action: the nonlinear closed loop follows a slow setpoint with gain 1 (0 dB, 0 deg)."""
    _, R = report
    low = R["fig6"]["points"][0]
    assert low["omega_rad_s"] == pytest.approx(0.1)
    assert low["nonlinear_mag_db"] == pytest.approx(0.0, abs=0.01)
    assert low["nonlinear_phase_deg"] == pytest.approx(0.0, abs=0.5)


def test_prose_is_built_from_the_numbers(report):
    _, R = report
    md = render_markdown(R)
    bw = R["margins"]["secant"]["bandwidth_hz"]["toolkit"]
    assert f"the -3 dB bandwidth, {bw:.3g} Hz" in md
    # move the numbers: the sentences move with them, and no figure of the paper's bench is left behind
    R2 = copy.deepcopy(R)
    R2["bench"] = "other"
    R2["margins"]["secant"]["bandwidth_hz"].update(toolkit=7.77, within=True)
    R2["margins"]["secant"]["gain_crossover_rad_s"]["toolkit"] = 44.4
    R2["fig6"]["summary"]["bandwidth_hz"] = 7.77
    md2 = render_markdown(R2)
    assert "the -3 dB bandwidth, 7.77 Hz" in md2 and "44.4 rad/s" in md2
    assert f"the -3 dB bandwidth, {bw:.3g} Hz" not in md2
    assert "That matches the paper's 6.8 Hz" in md2 and "for `other` they are shown for reference" in md2
    for name, s in R["mpc"].items():
        assert f"{s['N']} samples" in md, name
    assert np.isfinite(R["fig6"]["summary"]["secant"]["max_mag_diff_db"])
