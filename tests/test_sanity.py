"""No silent wrong results (issue 26 item 3): what the physics or the statistics do not allow is refused, or
said, with the field, the value and what is allowed."""

import numpy as np
import pandas as pd
import pytest

import pneuforce as pf
from pneuforce.analysis.recordings import RecordingError, make_recording, read_recording, write_recording
from pneuforce.app import cli
from pneuforce.errors import InputError
from pneuforce.model.signals import Constant, Scenario, Sine

B = pf.load_bench("bertolino2025")


@pytest.mark.parametrize("x0, needle", [
    ({"P1": -5e5}, r"x0: P1 = -500000 Pa: a pressure of the pneumatics lies within \[P_d, P_s\] = \[100000, 800000\]"),
    ({"P2": 9e5}, r"x0: P2 = 900000 Pa"),
    ({"P9": 1e5}, r"x0: no state 'P9'"),
    ({"F_m": float("nan")}, r"x0: F_m = nan: must be finite"),
])
def test_an_initial_state_the_physics_does_not_allow_is_refused(x0, needle):
    with pytest.raises(InputError, match=needle):
        pf.simulate(B, Scenario(Constant(0.0)), 0.01, x0=x0)


def test_an_allowed_initial_state_is_used_as_given():
    res = pf.simulate(B, Scenario(Constant(0.0)), 0.01, dt=1e-3, x0={"P1": 3e5})
    assert res["P1"][0] == 3e5


def _recording_frame(n=400):
    t = np.arange(n) * 1e-3
    return pd.DataFrame({"t [s]": t, "F_set [N]": 100.0 * np.sin(30 * t), "F_m [N]": 90.0 * np.sin(30 * t)})


@pytest.mark.parametrize("column, values, what", [
    ("t [s]", pd.date_range("2026-01-01", periods=400, freq="ms"), "dates and times"),
    ("F_m [N]", np.arange(400) % 2 == 0, "true/false values"),
])
def test_a_column_that_is_not_numbers_is_refused_by_name(tmp_path, column, values, what):
    df = _recording_frame()
    df[column] = values
    f = tmp_path / "r.parquet"
    df.to_parquet(f)
    with pytest.raises(RecordingError, match=rf"column '{column.split(' ')[0]}.*holds {what}"):
        read_recording(f)


def test_the_same_recording_twice_is_refused_and_validation_on_training_data_is_said(tmp_path):
    df = make_recording(B, Scenario(Sine(amplitude=300.0, omega=30.0)), 0.2)
    write_recording(df, tmp_path / "a.csv")
    write_recording(df, tmp_path / "b.csv")  # the same bytes under another name
    a, b = read_recording(tmp_path / "a.csv"), read_recording(tmp_path / "b.csv")
    with pytest.raises(InputError, match=r"b.csv and .*a.csv hold the same data"):
        pf.calibrate(B, [a, b], ["xi_n"], suggest=False)
    res = pf.calibrate(B, [a], ["xi_n"], validation=[b], suggest=False)
    assert any("the same data as a training recording" in n for n in res.summary()["notes"])


SWEEP = """[job]
bench = "bertolino2025"
[verify]
enabled = false
[grid]
{grid}
"""


def test_a_sweep_value_that_would_fail_every_case_is_refused_before_it_starts(tmp_path):
    from pneuforce.batch.sweep import load_job
    from pneuforce.errors import JobSpecError

    f = tmp_path / "j.toml"
    for grid, needle in (('P_s = ["6 bar", "6 s"]', r"\[grid\] P_s = '6 s': unit 's' is not a unit of Pa"),
                         ('model = ["secant", "jacobain"]', r"\[grid\] model = 'jacobain': 'secant' or 'jacobian'"),
                         ('b = [0.2, 2.0]', r"\[grid\] b = 2.0 is out of range")):
        f.write_text(SWEEP.format(grid=grid))
        with pytest.raises(JobSpecError, match=needle):
            load_job(f)


def test_a_sweep_whose_every_case_fails_says_why_and_exits_non_zero(tmp_path, capsys):
    """Each value passes alone, every combination with the bench breaks a cross rule (b <= b_a): the run fails."""
    from pneuforce.app import cli

    f = tmp_path / "j.toml"
    f.write_text(SWEEP.format(grid="b = [0.9, 0.95]"))
    rc = cli.main(["sweep", str(f), "--out", str(tmp_path / "out"), "--workers", "1", "--json"])
    captured = capsys.readouterr()
    assert rc == 1
    assert "case failed: ParameterError" in captured.err and "violates b <= b_a < 1" in captured.err
    import json

    obj = json.loads(captured.out)
    assert obj["ok"] == 0 and obj["failed"] == 2 and len(obj["failure_reasons"]) == 2


def test_a_name_where_an_object_belongs_is_said_plainly():
    """Weak answers made clear (issue 26 item 6): a bench name for a Bench, a word for a Scenario, a single
    parameter name for the list of names to fit."""
    with pytest.raises(InputError, match=r"stall_force: bench = 'bertolino2025' is a str, not a Bench; load it "
                                         r"with load_bench\('bertolino2025'\)"):
        pf.stall_force("bertolino2025")
    with pytest.raises(InputError, match=r"simulate: scenario = 'step' is a str, not a Scenario"):
        pf.simulate(B, "step", 1.0)
    rec = make_recording(B, Scenario(Sine(amplitude=300.0, omega=30.0)), 0.2)
    from pneuforce.analysis.recordings import recording_from_table

    res = pf.calibrate(B.replace(xi_n=1.05 * B.xi_n), [recording_from_table(rec)], "xi_n", suggest=False)
    assert res.names == ["xi_n"] and res.values[0] == pytest.approx(B.xi_n, rel=1e-3)


def test_a_bench_file_with_a_byte_order_mark_reads_as_without(tmp_path):
    from pneuforce.model.benchfile import load_bench, models_dir

    text = (models_dir() / "bertolino2025.toml").read_bytes()
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + text)
    assert load_bench(tmp_path / "bom.toml").to_dict() == B.to_dict()


@pytest.mark.slow  # two calibrations through the command line, 13 s
def test_a_recording_beyond_the_benchs_capacity_is_noted_and_not_written_without_force(tmp_path, capsys):
    """F_set and F_m scaled to 25x the stall force (14.07 kN, the plant's own blocked-rod equilibrium, which
    test_linearize holds against the closed form): the fit warns per channel, --write refuses before the fit,
    --force writes and says so in the file (docs/calibration.md R8)."""
    import pandas as pd

    from pneuforce import stall_force
    from pneuforce.analysis.fitcheck import beyond_capacity
    from pneuforce.analysis.recordings import read_recording
    from pneuforce.model.benchfile import load_bench

    rec = tmp_path / "r.csv"
    assert cli.main(["make-data", "bertolino2025", "--duration", "0.1", "--out", str(rec)]) == 0
    bench = load_bench("bertolino2025")
    assert beyond_capacity(bench, [read_recording(rec)]) == []  # the toolkit's own data are within it
    df = pd.read_csv(rec, comment="#")
    k = 25 * stall_force(bench) / df["F_set [N]"].abs().max()
    df["F_set [N]"] *= k
    df["F_m [N]"] *= k
    big = tmp_path / "big.csv"
    df.to_csv(big, index=False)
    notes = beyond_capacity(bench, [read_recording(big)])
    assert len(notes) == 2 and "F_set reaches" in notes[0] and "25x what bench 'bertolino2025'" in notes[0]
    capsys.readouterr()
    out = tmp_path / "fit.toml"
    rc = cli.main(["calibrate", "bertolino2025", str(big), "--fit", "xi_n", "--write", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists() and "not written" in err and "--force" in err
    rc = cli.main(["calibrate", "bertolino2025", str(big), "--fit", "xi_n", "--write", str(out), "--force", "--json"])
    captured = capsys.readouterr()
    assert rc == 0 and "25x what bench" in captured.err
    assert "beyond the bench's capacity" in out.read_text()
    # the fit to such data leaves xi_n unidentified: its covariance's three-sigma box reaches below zero, so it is
    # said and not written as an uncertainty set (one that could not be sampled; docs/robustness.md RB1)
    assert "the fit's covariance is not written as an uncertainty set" in captured.err
    assert not (tmp_path / "fit_uncertainty.toml").exists()
