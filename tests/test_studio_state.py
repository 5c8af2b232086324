"""What the design page computes, without a browser (docs/studio.md D2): the same API calls as the command line."""

import io
import zipfile

import pytest

from pneuforce.analysis.loop import loop_model
from pneuforce.analysis.margins import loop_figures
from pneuforce.app.studio_state import Design, bench_groups, check_value
from pneuforce.control.tuning import tune_pi
from pneuforce.errors import PneuforceError
from pneuforce.model.benchfile import load_bench


def test_the_views_are_the_apis(bench):
    d = Design.of(bench)
    d.set_value("K_p", 12.0)
    v = d.linear()
    ref = loop_figures(bench, loop=loop_model(bench, "jacobian").with_gains(12.0, bench.K_i), ms=True)
    assert v["jacobian"]["figures"] == ref


def test_the_design_saves_a_bench_that_loads_back(bench, tmp_path):
    """The tuner's gains (as ``tune`` gives them), written into the bench file with provenance ``tuned``, the
    targets in the note and the tracking time rewritten by K4's rule; the rest of the file kept."""
    d = Design.of(bench)
    d.design(gm=10.0, pm=60.0)
    r = tune_pi(loop_model(bench, "secant"), gm=10.0, pm=60.0, also=(loop_model(bench, "jacobian"),))
    assert (d.K_p, d.K_i) == (r.K_p, r.K_i)
    p = tmp_path / "tuned.toml"
    p.write_bytes(d.bench_toml())
    b = load_bench(p)
    assert (b.K_p, b.K_i, b.T_aw) == (d.K_p, d.K_i, d.K_p / d.K_i)
    assert b.provenance["K_p"] == "tuned" and "gm 10, pm 60" in b.notes["K_p"]
    assert b.C_max == bench.C_max and b.provenance["C_max"] == bench.provenance["C_max"]


def test_a_bad_value_changes_nothing_and_says_why(bench):
    d = Design.of(bench)
    with pytest.raises(PneuforceError, match="C_max"):
        d.set_value("C_max", -1.0)
    assert d.bench.C_max == bench.C_max
    assert "C_max" in check_value(bench, "C_max", -1.0) and check_value(bench, "C_max", 8e-8) is None
    with pytest.raises(PneuforceError, match="K_p"):
        d.set_value("K_p", float("nan"))


def test_the_export_and_the_groups(bench):
    names = zipfile.ZipFile(io.BytesIO(Design.of(bench).export_zip())).namelist()
    assert "pi/pneuforce_pi.c" in names and "pi/bench_params.h" in names
    g = bench_groups(bench)
    assert "valve" in g and "C_max" in g["valve"] and "K_p" in g["controller"]
    # the page's groups: every real-valued parameter but the gains, once, in the file's groups and order
    from pneuforce.app.studio_state import page_groups
    from pneuforce.model.params import PARAM_SPECS

    shown = [k for _, keys in page_groups(bench) for k in keys]
    assert sorted(shown) == sorted(s.name for s in PARAM_SPECS if not s.integer and s.name not in ("K_p", "K_i"))
    assert [gr for gr, _ in page_groups(bench)] == [gr for gr in g if any(k in shown for k in g[gr])]


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")  # Panel 1.9 renames name and button_type;
def test_a_group_of_the_page_is_built_when_opened_with_the_designs_values(bench):  # the floor (1.5) has only these
    """The bench's parameters on the page are built when their group is chosen (docs/studio.md D3), from the design's
    current values, once: a change there goes to the design as an input built at the start would, and a group
    chosen again shows the same inputs."""
    from pneuforce.app.studio import Studio

    s = Studio("bertolino2025")
    assert s.params == {}
    s.state.set_value("C_max", 1.1e-7)
    i = next(j for j, (_, keys) in enumerate(s._groups) if "C_max" in keys)
    s.group.value = i
    assert s.params["C_max"].value == 1.1e-7 and set(s._groups[i][1]) <= set(s.params)
    assert list(s.group_inputs.objects) == [s.params[k] for k in s._groups[i][1]]
    s.params["C_max"].value = 1.2e-7
    assert s.state.bench.C_max == 1.2e-7
    other = (i + 1) % len(s._groups)  # another group, then back: the same inputs, not built again
    s.group.value = other
    assert list(s.group_inputs.objects) == [s.params[k] for k in s._groups[other][1]]
    kept = s.params["C_max"]
    s.group.value = i
    assert s.params["C_max"] is kept and s.group_inputs.objects[s._groups[i][1].index("C_max")] is kept
    s.group.value = -1
    assert list(s.group_inputs.objects) == []


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_the_rehearsal_sends_the_texts_again_not_the_plots_and_keeps_a_message(bench):
    """What the page sends once it is on screen (docs/studio.md D3): the margins' and the link's text with a new
    revision and the same values; the Bode sources keep their data objects (nothing for the browser to redraw);
    a message shown since (a bad gain in a permalink) stays."""
    from pneuforce.app.studio import Studio

    s = Studio("bertolino2025")
    before = {k: src.data for k, src in s.sources.items()}
    text = s.margins.object
    s._say("K_p in the link: 'x' is not a number")
    s.rehearse()
    assert all(s.sources[k].data is before[k] for k in before)
    assert "data-revision='2'" in s.margins.object and "data-revision='1'" in text
    assert s.margins.object.replace("data-revision='2'", "data-revision='1'") == text
    assert s.message.visible and "not a number" in s.message.object


def test_the_sine_stream_stops_between_frequencies(bench):
    calls = []
    rows = Design.of(bench).sine_stream([10.0, 20.0, 30.0], cancelled=lambda: len(calls) >= 1,
                                        progress=lambda k, n: calls.append(k))
    assert len(rows) == 1 and calls == [1]


@pytest.mark.slow
def test_the_load_simulation_on_request_is_loadsims_and_stops_between_controllers(bench):
    """The page's load simulation is ``run_loadsim`` on the shipped profile with the design's bench (the same RMS),
    and a stop after the first controller leaves the second unrun."""
    import dataclasses

    from pneuforce.control.loadsim import load_loadsim_spec, run_loadsim
    from pneuforce.model.benchfile import synthesis_dir

    done = []
    r = Design.of(bench).loadsim(duration=0.6, settle=0.2, cancelled=lambda: bool(done),
                                 progress=lambda k, n: done.append(k))
    assert list(r) == ["pi"] and done == [1]
    spec = load_loadsim_spec(synthesis_dir() / "loadsim_sine_20mm_1Hz.toml")
    ref = run_loadsim(dataclasses.replace(spec, bench=bench, duration=0.6, settle=0.2, controllers=("pi",)))
    assert r["pi"]["rms_N"] == ref.summary()["controllers"][0]["surplus_rms_N"]


def test_after_a_gain_change_every_view_runs_the_derived_tracking_time(bench):
    """Issue 43: the step, the load simulation and the export took the bench's old T_aw after a gain change. Now
    every view runs the design record's bench: T_aw = K_p/K_i (computed here), the export's header carries it with
    provenance ``derived``, the gains ``edited``, and the design's hash; the step's overshoot is tune's figure
    (verify_nonlinear, the command's check) for the same gains."""
    import re

    from pneuforce.control.tuning import verify_nonlinear

    d = Design.of(bench)
    assert d.current().T_aw == bench.T_aw  # the bench's own gains: its own tracking time
    d.set_value("K_p", 12.0)
    d.set_value("K_i", 400.0)
    assert d.current().T_aw == pytest.approx(12.0 / 400.0, rel=1e-12)
    with zipfile.ZipFile(io.BytesIO(d.export_zip())) as z:
        h = z.read("pi/bench_params.h").decode()
    taw = float(re.search(r"#define PF_T_AW (\S+) /\* T_aw \[s\], derived", h).group(1))
    assert taw == pytest.approx(12.0 / 400.0, rel=1e-12)
    assert re.search(r"PF_K_P 12\.0 .*edited", h) and d.record().hash in h
    step = d.step(1000.0)
    ref = verify_nonlinear(bench, 12.0, 400.0)  # its default tracking time: the gains' K_p/K_i
    assert step["overshoot_pct"] == pytest.approx(ref.overshoot_pct, rel=1e-3)


def test_the_page_opens_and_saves_a_design_file(bench, tmp_path):
    """A design file in (its gains and requirements), a design file out that reads back as the same design and
    that check verifies (docs/design.md); a bench changed on the page is refused as a design, naming what to do."""
    from pneuforce.design.record import load_design, pi_design, write_design
    from pneuforce.design.verify import check_design

    src = tmp_path / "in.toml"
    write_design(pi_design(bench, 12.0, 400.0, requirements={"gm": 8.0, "pm": 50.0}), src)
    d = Design.open(src)
    assert (d.K_p, d.K_i) == (12.0, 400.0) and d.targets["gm"] == 8.0 and d.targets["pm"] == 50.0
    out = tmp_path / "out.toml"
    out.write_bytes(d.design_toml())
    rec = load_design(out)
    assert rec.hash == load_design(src).hash  # the same design: bench, controller, requirements
    assert check_design(out, nonlinear=False).status == 0
    d.set_value("C_max", bench.C_max * 1.1)
    with pytest.raises(PneuforceError, match="save the bench"):
        d.design_toml()


def test_the_targets_are_judged_on_both_models_the_worse_named(bench):
    """Issue 43: the page judged the targets on the secant model only. The secant-tuned gains of the issue (GM 9.99
    dB on the secant, PM 58.0 deg on the Jacobian) miss both, each on its own model."""
    d = Design.of(bench)
    d.set_value("K_p", 17.58)
    d.set_value("K_i", 646.4)
    figs = {m: v["figures"] for m, v in d.linear().items()}
    j = {x["target"]: x for x in d.judge(figs)}
    assert j["gm"]["model"] == "secant" and not j["gm"]["met"] and j["gm"]["value"] < 10.0
    assert j["pm"]["model"] == "jacobian" and not j["pm"]["met"] and j["pm"]["value"] == pytest.approx(58.04, abs=0.01)
    d.design(gm=10.0, pm=60.0)
    figs = {m: v["figures"] for m, v in d.linear().items()}
    assert all(x["met"] for x in d.judge(figs))
