"""No silent wrong results (issue 26 item 3): what the physics or the statistics do not allow is refused, or
said, with the field, the value and what is allowed."""

import numpy as np
import pandas as pd
import pytest

import pneuforce as pf
from pneuforce.analysis.recordings import RecordingError, make_recording, read_recording, write_recording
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
