"""The quick report runs and its numbers are those of the API calls behind them."""

import json

import pytest

from pneuforce.analysis.check import secant_check
from pneuforce.analysis.margins import compare_to_paper, loop_figures
from pneuforce.app.report import build_report


@pytest.fixture(scope="module")
def report(tmp_path_factory, request):
    from pneuforce import load_bench

    out = tmp_path_factory.mktemp("report")
    R = build_report(load_bench("bertolino2025"), out, quick=True, progress=False, workers=1)
    return out, R


def test_report_files(report):
    out, R = report
    for name in ("report.md", "report.html", "report.json"):
        assert (out / name).stat().st_size > 1000
    for png in R["figures"].values():
        assert (out / png).stat().st_size > 5000
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(R["figures"])  # figures inline
    md = (out / "report.md").read_text()
    assert "matches" in md and "differs" in md and "## MPC against the PI" in md
    js = json.loads((out / "report.json").read_text())
    assert js["bench"] == "bertolino2025" and js["quick"] is True


def test_report_numbers_equal_api(report, bench):
    _, R = report
    assert R["margins"]["secant"] == compare_to_paper(loop_figures(bench, "secant"))
    chk = secant_check(bench)
    assert R["secant_check"]["secant_formula"] == chk.coefficients["secant_formula"]
    assert R["secant_check"]["iso_jacobian"] == chk.coefficients["iso_jacobian"]
    assert R["pi"]["bench"]["kp"] == bench.K_p and R["pi"]["bench"]["ki"] == bench.K_i
    assert R["pi"]["bench"]["gain_margin_db"] == loop_figures(bench, "secant")["gain_margin_db"]
    for s in R["mpc"].values():
        assert s["solver_failures"] == 0 and s["mpc_rms_error_N"] > 0
