"""One margin routine: every design figure is a grid crossing refined on the exact response (issue 43, item 4).

The reference is the same loop's response on a dense grid of 100,000 points over the same span, its crossings
interpolated linearly between neighbours: a computation that shares only the frequency response with the refined
routines (no root finding, no secant steps). 100,000 points over ten decades put neighbours 2.3e-4 apart in
``ln w``; a margin's linear interpolation error there is below 1e-6 dB, so the stated tolerances (0.005 dB, 0.05
deg, the issue's) measure the routines, not the reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from pneuforce.analysis.freqresp import loop_margins, margins_on_grid
from pneuforce.analysis.loop import loop_model
from pneuforce.analysis.robust import batch_margins, loop_matrices
from pneuforce.control.tuning import confirmed_margins, tune_pi
from pneuforce.model.benchfile import load_bench

DENSE = np.logspace(-5, 5, 100_000)


def _reference(L) -> dict:
    from pneuforce.analysis.freqresp import freq_eval

    H = freq_eval(L, DENSE)
    m = margins_on_grid(DENSE, H[None, :])
    return {k: float(v[0]) for k, v in m.items()}


@pytest.mark.parametrize("bench_name, model, gains", [
    ("bertolino2025", "secant", (17.58, 646.4)),   # the gains the issue found over-read
    ("bertolino2025", "jacobian", (17.58, 646.4)),
    ("bertolino2025", "jacobian", (4.0, 25.0)),
    ("d63_rod", "jacobian", None),
])
def test_refined_margins_match_a_dense_reference(bench_name, model, gains):
    bench = load_bench(bench_name)
    kp, ki = gains or (bench.K_p, bench.K_i)
    lm = loop_model(bench, model).with_gains(kp, ki)
    ref = _reference(lm.L)
    got = confirmed_margins(loop_model(bench, model), kp, ki)
    assert got["gain_margin_db"] == pytest.approx(ref["gain_margin_db"], abs=0.005)
    assert got["phase_margin_deg"] == pytest.approx(ref["phase_margin_deg"], abs=0.05)
    # the coarse default grid of loop_margins, refined, gives the same
    coarse = loop_margins(lm.L).to_dict()
    assert coarse["gain_margin_db"] == pytest.approx(ref["gain_margin_db"], abs=0.005)
    assert coarse["phase_margin_deg"] == pytest.approx(ref["phase_margin_deg"], abs=0.05)


def test_batch_margins_of_the_uncertainty_set_match_the_reference():
    """The uncertainty set's routine (300 points, secant steps) against the dense reference of the same loop."""
    bench = load_bench("bertolino2025")
    cases = [bench, bench.replace(K_p=17.58, K_i=646.4), bench.replace(tau_d=1.5e-4, xi_n=0.13)]
    ms = [loop_matrices(b, 1000.0) for b in cases]
    out = batch_margins({k: np.array([m[k] for m in ms]) for k in ms[0]})
    for i, b in enumerate(cases):
        from pneuforce.analysis.operating import trim

        lm = loop_model(b, "jacobian", trim(b, 1000.0, loop="open"))
        ref = _reference(lm.L)
        assert out["gain_margin_db"][i] == pytest.approx(ref["gain_margin_db"], abs=0.005)
        assert out["phase_margin_deg"][i] == pytest.approx(ref["phase_margin_deg"], abs=0.05)


def test_tuned_design_meets_the_targets_exactly_on_both_models():
    """The default targets held with no slack on the model tuned on and on the other one (the issue's 9.994 dB on
    the secant and 58.04 deg on the Jacobian), each checked against the dense reference."""
    bench = load_bench("bertolino2025")
    ls, lj = loop_model(bench, "secant"), loop_model(bench, "jacobian")
    r = tune_pi(ls, gm=10.0, pm=60.0, also=(lj,))
    for lm in (ls, lj):
        ref = _reference(lm.with_gains(r.K_p, r.K_i).L)
        assert ref["gain_margin_db"] >= 10.0 - 1e-6
        assert ref["phase_margin_deg"] >= 60.0 - 1e-5
    # and the design is not needlessly conservative: one of the targets binds (within 0.05 dB or 0.5 deg)
    worst_gm = min(_reference(lm.with_gains(r.K_p, r.K_i).L)["gain_margin_db"] for lm in (ls, lj))
    worst_pm = min(_reference(lm.with_gains(r.K_p, r.K_i).L)["phase_margin_deg"] for lm in (ls, lj))
    assert worst_gm < 10.05 or worst_pm < 60.5


def test_tuned_on_one_model_meets_there_with_no_slack():
    r = tune_pi(loop_model(load_bench("bertolino2025"), "secant"), gm=10.0, pm=60.0)
    assert r.gain_margin_db >= 10.0 and r.phase_margin_deg >= 60.0
    assert r.gain_margin_db == pytest.approx(10.0, abs=1e-6)  # GM binds, scaled to it in closed form


@pytest.mark.slow
def test_robust_design_equals_the_worst_case_search():
    """``tune --uncertainty``'s recorded worst margins against ``robust --worst-case`` (IPOPT over the box, its own
    search) on the design's gains: the design meets 10 dB and 60 deg, and the two agree to 0.01 dB / 0.05 deg."""
    from pneuforce.analysis.worstcase import worst_case
    from pneuforce.control.robust_tuning import robust_pi
    from pneuforce.model.benchfile import models_dir
    from pneuforce.model.uncertainty import load_uncertainty

    bench = load_bench("bertolino2025")
    path = models_dir() / "bertolino2025_uncertainty.toml"
    d = robust_pi(load_uncertainty(path, bench), 10.0, 60.0).robust
    assert d["gm_worst_db"] >= 10.0 and d["pm_worst_deg"] >= 60.0
    unc = load_uncertainty(path, bench.replace(K_p=d["K_p"], K_i=d["K_i"]))
    gm = worst_case(unc, "gain_margin_db")
    pm = worst_case(unc, "phase_margin_deg")
    assert gm["value"] >= 10.0 - 1e-6 and gm["value"] == pytest.approx(d["gm_worst_db"], abs=0.01)
    assert pm["value"] >= 60.0 - 1e-5 and pm["value"] == pytest.approx(d["pm_worst_deg"], abs=0.05)
    # the worst corner of the gain margin is the long delay (tau_d at the top of its box)
    assert d["worst_at"]["tau_d"] == pytest.approx(unc.box()["tau_d"][1])
