"""Robustness over the bench's uncertainty (docs/robustness.md): sampling, the batched margins against
python-control and a closed form, the worst case, bad files."""

import json
from pathlib import Path

import control
import numpy as np
import pytest

from pneuforce.analysis.loop import jacobian_loop
from pneuforce.analysis.operating import trim
from pneuforce.analysis.robust import monte_carlo
from pneuforce.analysis.worstcase import worst_case
from pneuforce.app import cli
from pneuforce.model.uncertainty import load_uncertainty

SHIPPED = str(Path(__file__).parents[1] / "models" / "bertolino2025_uncertainty.toml")


def _file(tmp_path, text, name="u.toml"):
    p = tmp_path / name
    p.write_text('bench = "bertolino2025"\nforce = "1 kN"\n' + text)
    return p


def test_the_batched_margins_are_python_controls_on_the_same_loops():
    """Five samples of the shipped set: the batched, refined margins against python-control's
    ``stability_margins`` of ``LoopModel.L`` (0.01 dB, 0.01 deg: the issue's bar; measured 1e-9), the disk margin
    against ``control.disk_margins`` on a 4000-point grid (0.5 %: that grid's own resolution), the bandwidth against
    ``freqresp.bandwidth`` of ``LoopModel.T`` (0.2 %: the 700-point grid's interpolation)."""
    from pneuforce.analysis.freqresp import bandwidth

    unc = load_uncertainty(SHIPPED)
    res = monte_carlo(unc, 5, seed=3)
    df = res.frame
    assert (df["status"] == "ok").all()
    for i in range(5):
        b = unc.bench.replace(**{k: df[k][i] for k in unc.names})
        lm = jacobian_loop(b, trim(b, unc.force, loop="open"))
        gm, pm, _, wpc, wgc, _ = control.stability_margins(lm.L)
        assert df["gain_margin_db"][i] == pytest.approx(20 * np.log10(gm), abs=0.01)
        assert df["phase_margin_deg"][i] == pytest.approx(pm, abs=0.01)
        assert df["gain_crossover_rad_s"][i] == pytest.approx(wgc, rel=1e-6)
        assert df["phase_crossover_rad_s"][i] == pytest.approx(wpc, rel=1e-6)
        dm = control.disk_margins(lm.L, np.logspace(-1, 4.5, 4000))
        assert df["disk_margin"][i] == pytest.approx(dm[0], rel=5e-3)
        assert df["bandwidth_hz"][i] == pytest.approx(bandwidth(lm.T), rel=2e-3)


def test_the_modal_sums_are_the_direct_solves():
    """``freqresp.modal_form`` / ``modal_grid`` / ``modal_at`` (the batch's responses and its refinements' single
    points) against ``C (s I - A)^-1 B + D`` solved directly, on 40 sampled loops and on a case forced to the
    solves' path (marked ill-conditioned): 1e-9 relative (the modal sum's rounding with eigenvector bases of
    condition up to about 1e7 after the balancing)."""
    from pneuforce.analysis.freqresp import modal_at, modal_form, modal_grid
    from pneuforce.analysis.robust import sample_loops

    unc = load_uncertainty(SHIPPED)
    ms = [m for m, _ in sample_loops(unc, unc.sample(40, seed=2))]
    A, B, C, D = (np.array([m[k] for m in ms]) for k in "ABCD")
    form = modal_form(A, B, C, D, shared_balance=True)
    form["good"][3] = False  # this one by direct solves
    w = np.logspace(-1, 4, 50)
    grid = modal_grid(form, 1j * w)
    at = modal_at(form, 1j * w[np.arange(40) % 50])
    for k in range(40):
        ref = np.array([C[k] @ np.linalg.solve(1j * wi * np.eye(A.shape[1]) - A[k], B[k]) + D[k] for wi in w]).T
        np.testing.assert_allclose(grid[k], ref, rtol=1e-9)
        np.testing.assert_allclose(at[k], ref[:, k % 50], rtol=1e-9)


def test_the_compiled_pass_is_the_numpy_evaluation_of_the_same_loops():
    """``loopgrid.loop_curves`` (one compiled pass, on two threads) against the loop built in numpy from its homes
    (``modal_grid``, ``robust.pi_jw``/``delay_jw``, ``fig4.closed_loop_jw``, ``np.unwrap``) on 300 sampled loops,
    with Pade orders 0-3 mixed, uncertain PI gains and two cases forced to the direct solves: 1e-12 relative (both
    are double-precision evaluations of the same sums; measured about 1e-14), the phase exactly on numpy's branch."""
    from pneuforce.analysis import loopgrid
    from pneuforce.analysis.fig4 import closed_loop_jw
    from pneuforce.analysis.freqresp import modal_form, modal_grid
    from pneuforce.analysis.robust import GRID, delay_jw, pi_jw, sample_loops

    unc = load_uncertainty(SHIPPED)
    ms = [m for m, _ in sample_loops(unc, unc.sample(300, seed=4))]
    m = {k: np.array([x[k] for x in ms]) for k in ms[0]}
    rng = np.random.default_rng(0)
    m["pade"] = np.arange(300) % 4
    m["K_p"] = m["K_p"] * rng.uniform(0.5, 2.0, 300)
    form = modal_form(m["A"], m["B"], m["C"], m["D"], shared_balance=True)
    form["good"][[5, 200]] = False
    assert 300 >= loopgrid._THREAD_MIN  # the threaded split is the one under test
    got = loopgrid.loop_curves(form, m, GRID)
    G = modal_grid(form, 1j * GRID)
    f = pi_jw(m["K_p"][:, None], m["K_i"][:, None], GRID[None, :]) * delay_jw(m["tau_d"], m["pade"], GRID)
    L = f * G[:, 1]
    T = closed_loop_jw(m["K_tf"][:, None], f * G[:, 0], L)
    S = 1.0 / (1.0 + L)
    ref = {"lmag": np.log(np.abs(L)), "ph": np.unwrap(np.angle(L), axis=1), "tdb": 20 * np.log10(np.abs(T)),
           "s_abs": np.abs(S), "sh_abs": np.abs(S - 0.5)}
    for k, v in ref.items():
        np.testing.assert_allclose(got[k], v, rtol=1e-12, atol=1e-12 * np.abs(v).max(), err_msg=k)


def test_a_gain_only_uncertainty_shifts_the_gain_margin_by_its_decibels(tmp_path):
    """K_tf scales the loop and nothing else (the equilibrium holds the force whatever the sensor gain): every
    sample's gain margin is the nominal one minus 20 log10(K_tf / K_tf0), to 1e-6 dB, its phase crossover
    unchanged; the worst case over the box is at its upper edge with exactly that value, and no larger than the
    Monte Carlo minimum."""
    unc = load_uncertainty(_file(tmp_path, '[parameters]\nK_tf = { dist = "interval", spread = "40 %" }\n'))
    res = monte_carlo(unc, 40, seed=1)
    k = res.frame["K_tf"] / unc.bench.K_tf
    expect = res.nominal["gain_margin_db"] - 20 * np.log10(k)
    assert np.max(np.abs(res.frame["gain_margin_db"] - expect)) < 1e-6
    assert np.allclose(res.frame["phase_crossover_rad_s"], res.nominal["phase_crossover_rad_s"], rtol=1e-7)
    wc = worst_case(unc, "gain_margin_db")
    assert wc["where"]["K_tf"] == "high"
    assert wc["value"] == pytest.approx(res.nominal["gain_margin_db"] - 20 * np.log10(1.4), abs=1e-6)
    assert wc["value"] <= res.frame["gain_margin_db"].min() + 1e-9


def test_the_mapped_trims_and_jacobians_are_the_one_bench_ones():
    """The batch's one mapped CasADi Function of trim and Jacobian against ``loop_matrices`` of each sample's own
    bench (``trim`` + ``linearize``, one at a time): the same rootfinder and expressions, so the same matrices to
    1e-9 of each matrix's largest entry (the two rootfinders start from different guesses); a sample whose
    structure differs (a chamber choice) goes the one-bench way and agrees too."""
    from pneuforce.analysis.robust import sample_loop, sample_loops

    unc = load_uncertainty(SHIPPED)
    samples = unc.sample(60, seed=11) + [{"chamber": "thermal"}]
    for (m, r), v in zip(sample_loops(unc, samples), samples, strict=True):
        ref, rr = sample_loop(unc, v)
        assert r == rr == "" and m["A"].shape == ref["A"].shape
        for k in "ABCD":
            assert np.max(np.abs(m[k] - ref[k])) <= 1e-9 * np.max(np.abs(ref[k]))
        assert all(m[k] == ref[k] for k in ("K_p", "K_i", "tau_d", "pade", "K_tf"))


def test_a_chunk_casadi_cannot_evaluate_goes_one_bench_at_a_time(monkeypatch):
    """An evaluation error of the mapped Function on a chunk (injected: as a singular Newton step would raise) does
    not stop the batch: that chunk's samples take the one-bench way and come out as it gives them."""
    import pneuforce.analysis.robust as R

    unc = load_uncertainty(SHIPPED)
    samples = unc.sample(5, seed=4)
    from pneuforce.model.plant import plant_for

    real = R._mapped(plant_for(unc.bench, loop="open"), unc.bench, float(unc.force))
    calls = []

    class Flaky:
        def __call__(self, P):
            calls.append(P.shape)
            if len(calls) == 1:
                raise RuntimeError("Evaluation failed (injected)")
            return real(P)

    monkeypatch.setattr(R, "_mapped", lambda *a: Flaky())
    done = R.sample_loops(unc, samples)
    assert len(calls) >= 2
    for (m, r), v in zip(done, samples, strict=True):
        ref, _ = R.sample_loop(unc, v)
        assert r == "" and np.array_equal(m["A"], ref["A"])


def test_the_optimiser_walks_to_the_worst_corner_on_its_gradients():
    """From the nominal bench alone (no corner given), IPOPT on the margins' AD gradients reaches the box's worst
    corner, found independently by evaluating all 256 corners the margin rule's way: the same value to 1e-6
    (dB, deg, Ms, alpha) for each measure."""
    unc = load_uncertainty(SHIPPED)
    for what in ("gain_margin_db", "phase_margin_deg", "ms", "disk_margin"):
        full = worst_case(unc, what, starts=0)
        alone = worst_case(unc, what, corners=False)
        assert alone["optimiser"] is not None and full["worst_corner"] is not None
        assert alone["value"] == pytest.approx(full["worst_corner"], abs=1e-6), what
        assert full["value"] <= full["worst_corner"] + 1e-12


def test_the_loop_response_gradient_is_its_finite_difference():
    """The AD gradient of ``|L(j w)|^2`` with respect to the box's scaled parameters and the frequency against
    central differences of the same Function (step 1e-5 of the box: the difference's truncation error is below
    1e-6 of the gradient's norm)."""
    import casadi as ca

    from pneuforce.analysis.worstcase import loop_response_function

    F, names, lo, hi = loop_response_function(load_uncertainty(SHIPPED))
    z = ca.MX.sym("z", len(names) + 1)
    re, im = F(z[:-1], ca.exp(z[-1]))
    f = ca.Function("f", [z], [re**2 + im**2])
    g = ca.Function("g", [z], [ca.gradient(re**2 + im**2, z)])
    z0 = np.append(np.full(len(names), 0.4), np.log(300.0))
    fd = np.array([(float(f(z0 + h)) - float(f(z0 - h))) / 2e-5 for h in 1e-5 * np.eye(z0.size)])
    ad = np.asarray(g(z0)).ravel()
    assert np.max(np.abs(ad - fd)) <= 1e-6 * np.linalg.norm(ad)


def test_the_worst_case_of_two_parameters_is_at_or_below_a_dense_grid(tmp_path):
    """A two-parameter box (valve damping and natural frequency) searched without its corners: the optimiser's
    worst gain margin against a 31 x 31 grid of the box evaluated the margin rule's way -- at or below the grid's
    minimum (1e-6 dB), and no more than the grid's resolution below it (0.05 dB)."""
    unc = load_uncertainty(_file(tmp_path, '[parameters]\nxi_n = { dist = "interval", spread = "50 %" }\n'
                                           'sigma_n = { dist = "interval", spread = "30 %" }\n'))
    from pneuforce.analysis.robust import evaluate

    box = unc.box()
    grid = [{"xi_n": a, "sigma_n": b} for a in np.linspace(*box["xi_n"], 31) for b in np.linspace(*box["sigma_n"], 31)]
    cols, status, *_ = evaluate(unc, grid)
    assert (status == "ok").all()
    wc = worst_case(unc, "gain_margin_db", corners=False)
    assert wc["value"] <= np.min(cols["gain_margin_db"]) + 1e-6
    assert wc["value"] >= np.min(cols["gain_margin_db"]) - 0.05


@pytest.mark.slow  # the box searched on two plants, twice, and the command: 6 s
def test_the_worst_case_covers_the_choices_of_structure(tmp_path, capsys):
    """A set with a structural choice (the line's length) and a box (the delay): the worst case searches the box
    on each choice's own plant and reports the worst with its choice; each choice's figure is the worst case of
    the set without the choice on that bench, and the reported point evaluated the margin rule's way gives the
    reported value (1e-9 dB). The command line names the choice."""
    import dataclasses

    from pneuforce.analysis.robust import evaluate

    unc = load_uncertainty(_file(tmp_path, '[parameters]\ntau_d = { dist = "interval", spread = "50 %" }\n'
                                           '[choices]\nL_line = [0.0, 1.0]\n'))
    wc = worst_case(unc, "gain_margin_db")
    per = {c["choices"]["L_line"]: c["value"] for c in wc["per_choice"]}
    assert wc["value"] == min(per.values()) and wc["choices"] == {"L_line": 1.0} == {"L_line": wc["at"]["L_line"]}
    for L_line, v in per.items():
        alone = dataclasses.replace(unc, bench=unc.bench.replace(L_line=L_line), choices={})
        assert worst_case(alone, "gain_margin_db")["value"] == pytest.approx(v, abs=1e-12)
    cols, status, *_ = evaluate(unc, [wc["at"]])
    assert status[0] == "ok" and cols["gain_margin_db"][0] == pytest.approx(wc["value"], abs=1e-9)
    path = str(tmp_path / "u.toml")
    assert cli.main(["robust", "bertolino2025", "--uncertainty", path, "--samples", "20", "--worst-case"]) == 0
    assert "L_line=1.0 (choice)" in capsys.readouterr().out


def test_a_correlated_block_keeps_its_correlations(tmp_path):
    """20,000 draws of a two-parameter block with correlation 0.6: the sample correlation within 0.025 (five
    standard errors, (1 - 0.6^2)/sqrt(n) = 0.0045), the standard deviations within 2 %."""
    unc = load_uncertainty(_file(tmp_path, '[correlated]\nnames = ["xi_n", "C_max"]\nstd = [0.02, "5 %"]\n'
                                           'correlation = [[1.0, 0.6], [0.6, 1.0]]\n'))
    s = unc.sample(20_000, seed=4)
    x = np.array([[d["xi_n"], d["C_max"]] for d in s])
    assert np.corrcoef(x.T)[0, 1] == pytest.approx(0.6, abs=0.025)
    assert np.std(x[:, 0]) == pytest.approx(0.02, rel=0.02)
    assert np.std(x[:, 1]) == pytest.approx(0.05 * unc.bench.C_max, rel=0.02)


def test_a_calibrations_covariance_written_as_a_set_reads_back_and_samples_it(tmp_path):
    """``write_uncertainty`` (what ``calibrate --write`` puts beside the fitted bench): a fitted bench file named by
    a path relative to the set, two parameters with correlation -0.7; read back, the block's std and correlation
    are the ones written (to the 12 digits written), and 20,000 draws keep the correlation within 0.02 (five
    standard errors); a matrix that is not a correlation is refused and nothing is left behind."""
    import shutil

    from pneuforce.model.uncertainty import write_uncertainty

    shutil.copy(Path(__file__).parents[1] / "models" / "bertolino2025.toml", tmp_path / "fitted.toml")
    out = tmp_path / "fitted_uncertainty.toml"
    write_uncertainty(out, "fitted.toml", ["xi_n", "C_max"], [0.01, 2e-9], [[1.0, -0.7], [-0.7, 1.0]], note="test")
    unc = load_uncertainty(out)
    assert unc.bench.source.endswith("fitted.toml") and unc.correlated.names == ("xi_n", "C_max")
    assert np.allclose(unc.correlated.std, [0.01, 2e-9], rtol=1e-12)
    assert np.allclose(unc.correlated.corr, [[1.0, -0.7], [-0.7, 1.0]], atol=1e-12)
    x = np.array([[d["xi_n"], d["C_max"]] for d in unc.sample(20_000, seed=5)])
    assert np.corrcoef(x.T)[0, 1] == pytest.approx(-0.7, abs=0.02)
    with pytest.raises(ValueError, match="correlation"):
        write_uncertainty(tmp_path / "bad.toml", "fitted.toml", ["xi_n", "C_max"], [0.01, 2e-9], [[1, 2], [2, 1]])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fitted.toml", "fitted_uncertainty.toml"]


def test_samples_the_bench_refuses_are_recorded_and_the_rest_go_on(tmp_path):
    """b beyond the paper's b_s = 0.24 breaks the bench's own cross-check (the secant point must stay subsonic):
    those samples are failed with that reason, the others are evaluated."""
    unc = load_uncertainty(_file(tmp_path, '[parameters]\nb = { dist = "uniform", low = 0.15, high = 0.30 }\n'))
    res = monte_carlo(unc, 30, seed=2)
    s = res.summary()
    bad = res.frame["b"] > 0.24
    assert (res.frame.loc[bad, "status"] == "failed").all() and (res.frame.loc[~bad, "status"] == "ok").all()
    assert s["failed"] == int(bad.sum()) > 0 and any("b <= b_s" in r for r in s["failure_reasons"])


@pytest.mark.parametrize("text, message", [
    ('[parameters]\nxi_m = { dist = "normal", std = 0.1 }\n', "'xi_m' is not a bench parameter"),
    ('[parameters]\nxi_n = { dist = "gauss", std = 0.1 }\n', "xi_n.dist = 'gauss'"),
    ('[parameters]\nxi_n = { dist = "normal" }\n', "missing ['std']"),
    ('[parameters]\nb = { dist = "uniform", low = 0.3, high = 0.2 }\n', "low = 0.3 must be below high = 0.2"),
    ('[parameters]\nT = { dist = "normal", std = "10 bar" }\n', "T.std = '10 bar'"),
    ('[parameters]\nn_seg = { dist = "normal", std = 1 }\n', "a whole number; give its values under [choices]"),
    ('[correlated]\nnames = ["xi_n", "C_max"]\nstd = [0.02, 0.1]\ncorrelation = [[1, 2], [2, 1]]\n',
     "not positive semi-definite"),
    ('[choices]\nchamber = ["polytropic", "steam"]\n', "'steam' is not one of"),
    ('samples = 5\n', "unknown key 'samples'"),
])
def test_bad_uncertainty_files_get_one_clear_error(tmp_path, text, message):
    with pytest.raises(ValueError, match=None) as ei:
        load_uncertainty(_file(tmp_path, text))
    assert message in str(ei.value) and "u.toml" in str(ei.value)


def test_the_command_line_writes_the_samples_and_says_the_probabilities(tmp_path, capsys):
    out = tmp_path / "rob"
    rc = cli.main(["robust", "bertolino2025", "--uncertainty", SHIPPED, "--samples", "40", "--workers", "1",
                   "--out", str(out), "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["samples"] == 40 and s["failed"] == 0
    assert 0.0 <= s["probability"]["all targets"] <= 1.0
    assert s["percentiles"]["gain_margin_db"]["p0"] <= s["nominal"]["gain_margin_db"] <= \
        s["percentiles"]["gain_margin_db"]["p100"]
    import pandas as pd

    df = pd.read_parquet(out / "robust_samples.parquet")
    assert len(df) == 40 and {"xi_n", "gain_margin_db", "status"} <= set(df.columns)
    assert (out / "robust.png").stat().st_size > 0


def test_the_shipped_uncertainty_set_reads_and_is_not_a_bench():
    """Every entry of the shipped set says why it is uncertain; the file sits beside the benches without being
    listed as one."""
    import tomllib

    from pneuforce.model.benchfile import list_benches

    unc = load_uncertainty(SHIPPED)
    from pathlib import Path

    raw = tomllib.loads(Path(SHIPPED).read_text())["parameters"]
    assert len(unc.params) == len(raw) >= 6 and all(v.get("note") for v in raw.values())
    assert "bertolino2025_uncertainty" not in list_benches()


def test_the_robust_pi_holds_its_targets_at_every_corner_by_python_control(tmp_path):
    """Three uncertain parameters (8 corners): the robust design's gains, put into each corner's bench and its
    exact Jacobian loop, meet GM >= 10 dB and PM >= 60 deg by python-control's ``stability_margins`` (less 0.1 dB
    / 0.3 deg: the design's 360-point grid); the nominal design's worst margins are reported as they are, and the
    robust design pays for its margins with bandwidth (docs/robustness.md RB4)."""
    from pneuforce.control.robust_tuning import robust_pi

    unc = load_uncertainty(_file(tmp_path, '[parameters]\nC_max = { dist = "interval", spread = "20 %" }\n'
                                           'xi_n = { dist = "lognormal", std = "30 %" }\n'
                                           'tau_d = { dist = "interval", spread = "50 %" }\n'))
    d = robust_pi(unc, 10.0, 60.0)
    r, nom = d.robust, d.nominal
    assert d.plants == 9 and r["gm_worst_db"] >= 10.0 and r["pm_worst_deg"] >= 60.0
    assert r["bandwidth_hz"] <= nom["bandwidth_hz"] + 1e-9
    assert nom["gm_nominal_db"] >= 10.0 and nom["pm_nominal_deg"] >= 60.0
    from itertools import product

    box = unc.box()
    for corner in product(*box.values()):
        b = unc.bench.replace(**dict(zip(box, corner, strict=True)), K_p=r["K_p"], K_i=r["K_i"])
        gm, pm, *_ = control.stability_margins(jacobian_loop(b, trim(b, unc.force, loop="open")).L)
        assert 20 * np.log10(gm) >= 10.0 - 0.1 and pm >= 60.0 - 0.3, (corner, 20 * np.log10(gm), pm)
    json.loads(d.to_json())


@pytest.mark.slow  # two designs and 200 python-control margins: 12 s
def test_the_design_by_probability_meets_its_share_by_python_control(tmp_path):
    """The same three parameters, the targets held with probability 0.9 over 200 draws: the design's gains, put
    into each draw's bench and exact Jacobian loop, meet GM >= 10 dB and PM >= 60 deg by python-control's
    ``stability_margins`` at 180 draws or more (less 0.1 dB / 0.3 deg, the design's grid), and fail at more than
    none (a chance constraint, not a worst case); its bandwidth lies between the worst-case design's and the
    nominal one's; the 95 % lower bound is Clopper-Pearson's, held to its closed form where every draw succeeds,
    ``0.05 ** (1/n)``."""
    from pneuforce.control.robust_tuning import _lower_bound, robust_pi

    unc = load_uncertainty(_file(tmp_path, '[parameters]\nC_max = { dist = "interval", spread = "20 %" }\n'
                                           'xi_n = { dist = "lognormal", std = "30 %" }\n'
                                           'tau_d = { dist = "interval", spread = "50 %" }\n'))
    d = robust_pi(unc, 10.0, 60.0, samples=200, probability=0.9)
    worst = robust_pi(unc, 10.0, 60.0)
    r = d.robust
    assert r["share_meeting_targets"] >= 0.9 and r["share_lower_95"] < r["share_meeting_targets"]
    assert worst.robust["bandwidth_hz"] <= r["bandwidth_hz"] <= d.nominal["bandwidth_hz"] + 1e-9
    met = 0
    for v in unc.sample(200, 0):
        b = unc.bench.replace(**v, K_p=r["K_p"], K_i=r["K_i"])
        gm, pm, *_ = control.stability_margins(jacobian_loop(b, trim(b, unc.force, loop="open")).L)
        met += 20 * np.log10(gm) >= 10.0 - 0.1 and pm >= 60.0 - 0.3
    assert 180 <= met < 200
    assert _lower_bound(50, 50) == pytest.approx(0.05 ** (1 / 50), rel=1e-10)
    with pytest.raises(ValueError, match="needs samples >= 100"):
        robust_pi(unc, 10.0, 60.0, samples=20, probability=0.9)


@pytest.mark.slow  # the sine-stream on IDAS at four points
def test_the_linear_verdict_is_confirmed_on_the_nonlinear_plant(capsys):
    """The samples at the lowest and the median gain margin: the sine-stream on IDAS at their crossovers, 200 N
    about 1 kN, against each sample's own linear closed loop, within 1.5 dB (measured 0.1-0.8 dB: at the phase
    crossover the valve's resonance is where the amplitude shows first)."""
    rc = cli.main(["robust", "bertolino2025", "--uncertainty", SHIPPED, "--samples", "60", "--workers", "1",
                   "--nonlinear", "2", "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and len(s["nonlinear"]) == 2
    for r in s["nonlinear"]:
        assert len(r["omega_rad_s"]) == 2 and r["max_difference_db"] < 1.5, r


@pytest.mark.slow  # a local Dask cluster and five sine-streams on IDAS
def test_more_than_a_handful_of_nonlinear_checks_go_to_dask_with_the_same_numbers(capsys):
    """``--nonlinear 5`` (more than the handful) runs on a local Dask cluster of two processes; each loop's
    figures are the ones the same check gives in this process (1e-9 dB: the same IDAS runs, elsewhere)."""
    from pneuforce.analysis.robust import confirm_one
    from pneuforce.app.cli_robust import HANDFUL

    assert HANDFUL < 5
    rc = cli.main(["robust", "bertolino2025", "--uncertainty", SHIPPED, "--samples", "60", "--workers", "2",
                   "--nonlinear", "5", "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and len(s["nonlinear"]) == 5 and all("error" not in r for r in s["nonlinear"])
    unc = load_uncertainty(SHIPPED)
    for r in s["nonlinear"][:2]:
        here = confirm_one(unc, r["which"], r["values"])
        assert np.allclose(here["nonlinear_mag_db"], r["nonlinear_mag_db"], rtol=0, atol=1e-9)


def test_a_failed_nonlinear_check_is_recorded_and_not_raised():
    """A loop the bench refuses (b above b_s) comes back as a row naming why; the others go on."""
    from pneuforce.analysis.robust import confirm_one

    r = confirm_one(load_uncertainty(SHIPPED), "injected", {"b": 0.5})
    assert r["which"] == "injected" and "b <= b_s" in r["error"] and "omega_rad_s" not in r


def test_the_pi_and_the_delay_on_the_frequency_axis_are_their_closed_forms():
    """The batched PI and Pade factors (from model.pi's and model.delay's own coefficients) against K_p + K_i/(jw)
    and the first- and second-order Pade forms written out, to 1e-12; on a grid and one frequency per case."""
    from pneuforce.analysis.robust import delay_jw, pi_jw

    w = np.logspace(-1, 4, 50)
    kp, ki, tau = np.array([2.0, 7.76]), np.array([1.0, 12.95]), np.array([1e-4, 3e-4])
    assert np.allclose(pi_jw(kp[:, None], ki[:, None], w[None, :]), kp[:, None] + ki[:, None] / (1j * w[None, :]),
                       rtol=1e-12, atol=0)
    s = 1j * w[None, :]
    pade1 = (1 - s * tau[:, None] / 2) / (1 + s * tau[:, None] / 2)
    pade2 = (1 - s * tau[:, None] / 2 + (s * tau[:, None]) ** 2 / 12) / (1 + s * tau[:, None] / 2
                                                                        + (s * tau[:, None]) ** 2 / 12)
    got = delay_jw(tau, np.array([1, 2]), w)
    assert np.allclose(got[0], pade1[0], rtol=1e-12, atol=0) and np.allclose(got[1], pade2[1], rtol=1e-12, atol=0)
    assert np.allclose(delay_jw(tau, np.array([1, 2]), w[:2], per_case=True), [pade1[0, 0], pade2[1, 1]],
                       rtol=1e-12, atol=0)
