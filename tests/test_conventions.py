"""One dialect (docs/conventions.md U1-U4): units on every flag and key, one schema per spec kind read by one
reader, the toolkit's own errors as one line and anything else as a bug."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from pneuforce.app import cli
from pneuforce.app.cli_spec import spec_kinds, specs_markdown
from pneuforce.control.loadsim import LoadSimSpec, load_loadsim_spec
from pneuforce.control.mpc import MPCSettings
from pneuforce.control.mpc_runner import load_mpc_spec
from pneuforce.errors import InputError, JobSpecError, suggest
from pneuforce.model.benchfile import synthesis_dir
from pneuforce.specfile import REQUIRED, Field
from pneuforce.units import parse_quantity, range_text

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- U1: quantities
@pytest.mark.parametrize("text, unit, expected", [
    ("2 Hz", "Hz", 2.0), (2, "Hz", 2.0), (f"{4 * math.pi!r} rad/s", "Hz", 2.0), ("120 rpm", "Hz", 2.0),
    ("1 kHz", "Hz", 1000.0), ("1 Hz", "rad/s", 2 * math.pi), (3.0, "rad/s", 3.0), ("100 ms", "s", 0.1),
    ("5 bar", "Pa", 5e5), ("1 kN", "N", 1000.0), ("10 dB", "dB", 10.0), ("1 rad", "deg", 180 / math.pi),
])
def test_a_quantity_reads_in_its_unit_and_a_bare_number_in_the_kinds_unit(text, unit, expected):
    # closed forms: 1 Hz = 2 pi rad/s, 1 rpm = 1/60 Hz; rounding of the decimal text only (rel 1e-12)
    assert parse_quantity(text, unit) == pytest.approx(expected, rel=1e-12)


def test_a_unit_of_the_wrong_kind_is_refused_with_spellings_that_work():
    with pytest.raises(InputError, match="'m' is not a unit of Hz; e.g. 'Hz', 'kHz', 'rad/s'"):
        parse_quantity("2 m", "Hz")
    assert range_text(0, 1e6, True, False, "Hz") == "(0, 1e+06] Hz" and range_text(1, 200) == "[1, 200]"


def _sim_args(*flags):
    return cli.build_parser().parse_args(["simulate", "bertolino2025", "--scenario", "sine", *flags])


def test_a_frequency_flag_is_in_hz_and_takes_a_unit_string_alike():
    """--frequency 2, "2 Hz" and "4 pi rad/s" make the same sine: omega = 2 pi 2 rad/s (U1)."""
    omegas = [cli.scenario_from_args(_sim_args("--frequency", f), None).command.omega
              for f in ("2", "2 Hz", f"{4 * math.pi!r} rad/s", "2000 mHz")]
    assert omegas == pytest.approx([4 * math.pi] * 4, rel=1e-12)
    # the defaults are the old rad/s values, written with their unit: a command without the flag is unchanged
    d = _sim_args()
    assert 2 * math.pi * d.frequency == pytest.approx(10.0, rel=1e-12)
    assert 2 * math.pi * d.rod_frequency == pytest.approx(1.0, rel=1e-12)
    assert _sim_args("--duration", "100 ms").duration == pytest.approx(0.1)


def test_a_command_in_the_wrong_unit_for_the_loop_is_refused(capsys):
    assert cli.main(["simulate", "bertolino2025", "--amplitude", "5 V"]) == 2
    assert "--amplitude is in V but the closed loop's command is in N" in capsys.readouterr().err


def test_a_flag_and_a_spec_key_of_one_target_read_alike(capsys):
    from pneuforce.control.tuning import TARGET_FIELDS

    args = cli.build_parser().parse_args(["tune", "bertolino2025", "--crossover", "5 Hz", "--pm", "1 rad"])
    assert args.crossover == pytest.approx(TARGET_FIELDS["crossover"].read("5 Hz")) == pytest.approx(10 * math.pi)
    assert args.pm == pytest.approx(180 / math.pi)


# ---------------------------------------------------------------- U3: one schema, one reader
def test_the_spec_docs_are_the_schemas():
    assert (ROOT / "docs" / "specs.md").read_text(encoding="utf-8") == specs_markdown(), (
        "docs/specs.md is stale: regenerate it with `pneuforce spec all > docs/specs.md`")


def test_every_mpc_setting_has_a_ranged_key_with_its_default():
    f = {x.name: x for x in spec_kinds()["mpc"].table("mpc").fields}
    for fld in dataclasses.fields(MPCSettings):
        assert fld.name in f, f"[mpc] {fld.name} has no schema field"
        key = f[fld.name]
        assert key.default == getattr(MPCSettings(), fld.name)
        if key.type in ("number", "integer", "numbers"):
            assert math.isfinite(key.lo) and math.isfinite(key.hi), fld.name


def test_every_loadsim_value_comes_from_a_ranged_key():
    keys = {x.name for x in spec_kinds()["loadsim"].table("loadsim").fields}
    # filled by the reader from the other tables, or (laws) by a design given with --design (docs/design.md DS6)
    filled_by_other = {"name", "bench", "motion", "force", "description", "source", "laws"}
    for fld in dataclasses.fields(LoadSimSpec):
        assert fld.name in keys or fld.name in filled_by_other, fld.name
    for t in spec_kinds()["loadsim"].tables:
        for fs in (t.fields, *t.kinds.values()):
            for x in fs:
                if x.type in ("number", "integer", "numbers"):
                    assert math.isfinite(x.lo) and math.isfinite(x.hi), (t.name, x.name)


def test_a_key_with_units_means_the_same_as_its_bare_number(tmp_path):
    src = (synthesis_dir() / "mpc_sine.toml").read_text()
    base = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    f = tmp_path / "u.toml"
    f.write_text(src.replace("Ts = 0.001", 'Ts = "1 ms"').replace("duration = 1.0", 'duration = "1000 ms"'))
    assert 'Ts = "1 ms"' in f.read_text() and 'duration = "1000 ms"' in f.read_text()
    sc = load_mpc_spec(f)
    assert sc.settings == base.settings and sc.duration == base.duration == 1.0


def test_the_mpc_keys_that_had_no_range_are_checked(tmp_path):
    """daqp_primal_tol and rod_preview crashed with a KeyError; now they are read like every key."""
    src = (synthesis_dir() / "mpc_sine.toml").read_text()
    f = tmp_path / "m.toml"
    f.write_text(src.replace("[mpc]", "[mpc]\ndaqp_primal_tol = -1"))
    with pytest.raises(JobSpecError, match=r"\[mpc\] daqp_primal_tol = -1: allowed \(0, 0.001\]"):
        load_mpc_spec(f)
    f.write_text(src.replace("[mpc]", "[mpc]\nrod_preview = 1"))
    with pytest.raises(JobSpecError, match=r"\[mpc\] rod_preview = 1: expected true or false"):
        load_mpc_spec(f)
    f.write_text(src.replace("[mpc]", "[mpc]\nrod_preview = true"))
    assert load_mpc_spec(f).settings.rod_preview is True


def test_a_required_key_is_named_with_what_it_takes(tmp_path):
    f = tmp_path / "l.toml"
    f.write_text('[loadsim]\nduration = 1\n[motion]\nkind = "sweep"\namplitude = 0.001\nf0 = 1\nf1 = 2\n'
                 '[force]\nvalue = 1\n')
    with pytest.raises(JobSpecError, match=r"\[force\] kind = None: must be one of constant"):
        load_loadsim_spec(f)
    f.write_text('[loadsim]\nduration = 1\n[motion]\nkind = "sweep"\namplitude = 0.001\nf0 = 1\n'
                 '[force]\nkind = "constant"\n')
    with pytest.raises(JobSpecError, match=r"\[motion\] kind = 'sweep' needs 'f1' \(end frequency.*Hz\)"):
        load_loadsim_spec(f)


def test_every_shipped_spec_reads_by_its_schema():
    from pneuforce.batch.sweep import load_job

    readers = {"loadsim_": load_loadsim_spec, "mpc_": load_mpc_spec}
    n = 0
    for p in sorted(synthesis_dir().glob("*.toml")):
        reader = next((r for pre, r in readers.items() if p.name.startswith(pre)), load_job)
        reader(p)
        n += 1
    assert n >= 10


def test_one_suggester():
    assert suggest("amplitde", ["amplitude", "offset"]) == "; did you mean 'amplitude'?"
    assert suggest("zzz", ["amplitude"]) == ""
    fld = Field("kind", "choice", choices=("sine", "sweep"))
    with pytest.raises(InputError, match="'swep'; did you mean 'sweep'"):
        fld.read("swep")
    assert Field("x", default=REQUIRED).required


# ---------------------------------------------------------------- U4: errors
_BUILD = cli.build_parser


def _parser_with(func):
    ap = _BUILD()
    real = ap.parse_args

    def parse(argv):
        a = real(["bench", "list"])
        a.func, a.command = func, "bench"
        return a

    ap.parse_args = parse
    return ap


def test_the_toolkits_errors_are_one_line_and_a_bug_shows_its_traceback(monkeypatch, capsys):
    def mistake(args):
        raise InputError("x = 3 m: allowed [0, 1] m")

    def bug(args):
        return np.zeros(2)[5]

    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(mistake))
    assert cli.main([]) == 2
    err = capsys.readouterr().err
    assert err == "pneuforce bench: error: x = 3 m: allowed [0, 1] m\n"
    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(bug))
    assert cli.main([]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "IndexError" in err and "is a bug in pneuforce" in err.splitlines()[-1]


def test_a_plain_value_error_is_a_bug_not_a_usage_error(monkeypatch, capsys):
    def bug(args):
        raise ValueError("an internal slip")

    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(bug))
    assert cli.main([]) == 1 and "is a bug in pneuforce" in capsys.readouterr().err


# ---------------------------------------------------------------- U5: files that flow between commands
LOADSIM = """name = "{name}"
[loadsim]
duration = "0.5 s"
dt = "0.1 ms"
settle = "0.2 s"
controllers = ["pi"]
[motion]
{motion}
[force]
kind = "constant"
value = "2 kN"
"""


def test_a_load_simulations_rod_motion_replayed_as_a_motion_file_gives_the_same_surplus(tmp_path, capsys):
    """``loadsim --out`` writes each controller's log as a recording (R1); its x_rod, v_rod read back as a
    ``[motion] kind = "file"`` give the same surplus force: RMS and peak within 0.5 % (measured 0.04 %: the
    replay's acceleration is differentiated from the logged speed, the position smoothed by the same fit)."""
    (tmp_path / "a.toml").write_text(LOADSIM.format(name="a", motion='kind = "sine"\namplitude = "4 mm"\n'
                                                                      'frequency = "5 Hz"'))
    (tmp_path / "b.toml").write_text(LOADSIM.format(name="b", motion='kind = "file"\npath = "out/a_pi.parquet"'))
    assert cli.main(["loadsim", str(tmp_path / "a.toml"), "--out", str(tmp_path / "out"), "--json"]) == 0
    import json

    a = json.loads(capsys.readouterr().out)["controllers"][0]
    from pneuforce.analysis.recordings import read_recording

    rec = read_recording(tmp_path / "out" / "a_pi.parquet")
    assert rec.loop == "closed" and rec.interpolation == {"command": "spline", "rod": "spline"}
    assert cli.main(["loadsim", str(tmp_path / "b.toml"), "--json"]) == 0
    b = json.loads(capsys.readouterr().out)["controllers"][0]
    assert b["surplus_rms_N"] == pytest.approx(a["surplus_rms_N"], rel=5e-3)
    assert b["surplus_peak_N"] == pytest.approx(a["surplus_peak_N"], rel=5e-3)


@pytest.mark.slow
def test_an_mpc_runs_log_is_a_recording_the_calibration_reads_back(tmp_path):
    """``mpc --out`` writes each log as an open-loop recording (the held valve command V_ref, zoh, as the loop
    applied it): the calibration of a bench started 10 % off recovers the bench's xi_n from the sampled PI's log
    (noise-free, to 1e-4: the two integrations' tolerances; measured 9e-7)."""
    from pneuforce.analysis.calibrate import calibrate
    from pneuforce.analysis.recordings import read_recording, write_recording
    from pneuforce.control.mpc_runner import run_mpc

    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    run = run_mpc(dataclasses.replace(sc, duration=0.3), controllers=("pi",), check_deadline=False)
    write_recording(run.to_recordings()["pi"], tmp_path / "pi_log.parquet")
    rec = read_recording(tmp_path / "pi_log.parquet")
    assert rec.loop == "open" and rec.interpolation["command"] == "zoh"
    b = sc.bench
    fit = calibrate(b.replace(xi_n=1.1 * b.xi_n), [rec], ["xi_n"], suggest=False)
    assert fit.values[0] == pytest.approx(b.xi_n, rel=1e-4)


# ---------------------------------------------------------------- U2: old names keep working for one release
def test_old_names_work_and_warn(tmp_path):
    import pneuforce as pf
    from pneuforce.batch.sweep import load_job
    from pneuforce.model.signals import Constant, Scenario

    b = pf.load_bench("bertolino2025")
    new = pf.simulate(b, Scenario(Constant(100.0)), 0.01, dt=1e-3)
    with pytest.warns(DeprecationWarning, match="t_end is now called duration"):
        old = pf.simulate(b, Scenario(Constant(100.0)), t_end=0.01, dt=1e-3)
    assert np.array_equal(old["F_e"], new["F_e"])
    with pytest.raises(InputError, match="not both"):
        pf.simulate(b, Scenario(Constant(100.0)), 0.01, t_end=0.01)
    src = (synthesis_dir() / "pi_line_length.toml").read_text()
    f = tmp_path / "j.toml"
    f.write_text(src.replace("[verify]\nenabled = false", "[verify]\nenabled = false\nt_end = 0.7"))
    with pytest.warns(FutureWarning, match=r"\[verify\] t_end is now called duration"):
        assert load_job(f).verify["duration"] == 0.7
    with pytest.warns(DeprecationWarning, match="pneuforce.units"):
        from pneuforce.model.units import parse_quantity as old_parse
    assert old_parse is parse_quantity
    with pytest.warns(FutureWarning, match="--rod-hz is now called --rod-frequency"):
        a = cli.build_parser().parse_args(["make-data", "bertolino2025", "--rod-hz", "2", "--out",
                                           str(tmp_path / "x.csv")])
    assert a.rod_frequency == 2.0


# ---------------------------------------------------------------- U6: one result protocol
def _results():
    """One small result of every kind (each a fraction of a second to a few seconds)."""
    import pneuforce as pf
    from pneuforce.analysis.check import secant_check
    from pneuforce.analysis.recordings import make_recording, recording_from_table
    from pneuforce.control.loadsim import run_loadsim
    from pneuforce.control.mpc_runner import run_mpc
    from pneuforce.model.signals import Scenario, Sine, Step

    b = pf.load_bench("bertolino2025")
    out = {"simulation": pf.simulate(b, Scenario(Step(final=500.0, t_step=0.01)), 0.05, dt=1e-3),
           "secant_check": secant_check(b)}
    sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    out["mpc"] = run_mpc(dataclasses.replace(sc, duration=0.02), controllers=("mpc", "mpc_no_preview", "pi", "pi_ff"),
                         check_deadline=False)
    ls = load_loadsim_spec(synthesis_dir() / "loadsim_sine_4mm_5Hz.toml")
    out["loadsim"] = run_loadsim(dataclasses.replace(ls, duration=0.05, settle=0.01, controllers=("pi",)))
    rec = recording_from_table(make_recording(b, Scenario(Sine(amplitude=500.0, omega=30.0)), 0.2))
    out["calibration"] = pf.calibrate(b.replace(xi_n=1.05 * b.xi_n), [rec], ["xi_n"], suggest=False)
    out["frequency_response"] = pf.frequency_response(b, [10.0, 100.0], workers=1, progress=False)
    return out


@pytest.mark.slow
def test_every_result_answers_the_same_five_questions():
    """summary() a dict, to_json() its strict JSON, to_frame() a table, plot() a figure, .bench a Bench (U6)."""
    import json

    import matplotlib.pyplot as plt
    import pandas as pd

    from pneuforce.jsonio import plain
    from pneuforce.model.params import Bench

    results = _results()
    for name, res in results.items():
        s = res.summary()
        assert type(s) is dict and s, name
        assert json.loads(res.to_json()) == plain(s), name
        df = res.to_frame()
        assert isinstance(df, pd.DataFrame) and len(df) > 0, name
        fig = res.plot()
        assert isinstance(fig, plt.Figure) and fig.axes, name
        plt.close(fig)
        assert isinstance(res.bench, Bench) and res.bench.name == "bertolino2025", name
    # the runs' summaries stay readable as the dicts they were (one release)
    res = results
    assert res["mpc"].summary["steps"] == res["mpc"].summary()["steps"] == 20
    assert set(res["mpc"].to_frame()["controller"]) == {"mpc", "mpc_no_preview", "pi", "pi_ff"}


def test_the_gains_are_named_as_in_the_bench_file(tmp_path):
    """TuningResult's K_p, K_i, T_aw (kp, ki, t_aw answer and warn); a sweep part written with the old column
    names reads under the new ones."""
    import pandas as pd

    from pneuforce.batch.sweep import read_results
    from pneuforce.control.tuning import TuningResult

    r = TuningResult(2.0, 40.0, 10.0, 60.0, 30.0, 300.0, 5.0, 1.3, "secant", {})
    assert r.summary()["K_p"] == 2.0 and r.summary()["T_aw"] == r.T_aw and "kp" not in r.summary()
    with pytest.warns(DeprecationWarning, match="kp is now called K_p"):
        assert r.kp == 2.0
    with pytest.warns(DeprecationWarning, match="t_aw is now called T_aw"):
        assert r.t_aw == r.T_aw
    pd.DataFrame({"case_index": [1], "kp": [2.0], "ki": [40.0]}).to_parquet(tmp_path / "part-000001-000002.parquet")
    pd.DataFrame({"case_index": [0], "K_p": [3.0], "K_i": [50.0]}).to_parquet(tmp_path / "part-000000-000001.parquet")
    df = read_results(tmp_path)
    assert df["K_p"].tolist() == [3.0, 2.0] and "kp" not in df.columns


def test_the_bench_file_reader_moved_and_its_old_path_still_answers():
    from pneuforce.model import benchfile, params

    with pytest.warns(DeprecationWarning, match="moved to pneuforce.model.benchfile"):
        assert params.load_bench is benchfile.load_bench
    with pytest.raises(AttributeError):
        params.no_such_name  # noqa: B018


def _spellings():
    from pneuforce.units import EXAMPLES

    return [(si, u) for si, us in EXAMPLES.items() for u in us if si != "-"]


def test_the_unit_registry_cache_is_published_whole_and_reads_as_the_parsed_one(tmp_path, monkeypatch):
    """docs/conventions.md U10: pint's parsed definitions kept between processes, built in a folder of the process's
    own and renamed into place; a registry read from it converts every spelling the toolkit shows exactly as one
    parsed afresh; with the toolkit's caches off nothing is written."""
    import pint

    from pneuforce.units import _registry_cache, unit_registry

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("PNEUFORCE_JIT_CACHE", raising=False)
    folder = _registry_cache(pint)
    assert folder and Path(folder).parent == tmp_path / "pneuforce"
    assert any(Path(folder).glob("*.pickle"))
    assert [p.name for p in (tmp_path / "pneuforce").iterdir()] == [Path(folder).name]  # no temporary left
    cached, fresh = unit_registry.__wrapped__(), pint.UnitRegistry()
    fresh.define("normal_litre = liter = Nl = NL")
    for si, u in _spellings():
        assert cached.Quantity(1.0, u).to(si).magnitude == fresh.Quantity(1.0, u).to(si).magnitude, u
    assert _registry_cache(pint) == folder  # found, not built again
    monkeypatch.setenv("PNEUFORCE_JIT_CACHE", "off")
    assert _registry_cache(pint) is None


def test_a_damaged_unit_registry_cache_is_set_aside(tmp_path, monkeypatch):
    """Cut files in the cache (a disk that filled up): the registry is parsed afresh, the units convert, and the
    damaged folder is removed so that the next process builds it again."""
    import pint

    from pneuforce.units import _registry_cache, unit_registry

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("PNEUFORCE_JIT_CACHE", raising=False)
    folder = Path(_registry_cache(pint))
    for f in folder.glob("*.pickle"):
        f.write_bytes(f.read_bytes()[:100])
    ureg = unit_registry.__wrapped__()
    assert ureg.Quantity(3.0, "bar").to("Pa").magnitude == pytest.approx(3e5)
    assert ureg.Quantity(60.0, "Nl/min").to("m^3/s").magnitude == pytest.approx(1e-3)
    assert not folder.exists()
