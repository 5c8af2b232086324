"""Size budgets (issue 26 item 1): a run whose product of inputs is beyond the toolkit's limits is refused before
any work, with the product, its factors and a change that fits (pneuforce.budget)."""

import numpy as np
import pandas as pd
import pytest

from pneuforce.app import cli
from pneuforce.batch.sweep import load_job
from pneuforce.budget import MAX_CASES, MAX_SAMPLES
from pneuforce.control.loadsim import load_loadsim_spec
from pneuforce.errors import JobSpecError


def test_a_recording_too_long_to_hold_is_refused_with_its_factors(tmp_path, capsys):
    rc = cli.main(["make-data", "bertolino2025", "--duration", "600", "--rate", "1e5",
                   "--out", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1
    assert "60,000,001 samples (duration 600 s x rate 100000 Hz) is beyond the 1,000,000 a run holds" in err
    assert "a rate of 1.67e+03 Hz or less fits this duration" in err


@pytest.mark.parametrize("keys, values, cases", [(3, 100, 10**6), (8, 10, 10**8)])
def test_a_sweep_grid_beyond_the_case_limit_is_refused_without_expanding_it(tmp_path, keys, values, cases):
    """The product is computed from the lengths: 1e8 cases are refused at once, not after a MemoryError."""
    names = ["P_s", "P_d", "b", "C_max", "xi_n", "sigma_n", "K_p", "K_i"][:keys]
    grid = "\n".join(f"{k} = {[float(x) for x in np.linspace(1, 2, values) * (1e5 if k.startswith('P_') else 1)]}"
                     for k in names)
    f = tmp_path / "j.toml"
    f.write_text(f"[job]\nbench = \"bertolino2025\"\n[grid]\n{grid}\n")
    with pytest.raises(JobSpecError, match=rf"\[grid\] {cases:,} cases \({names[0]} {values} values x .*"
                                           rf"is beyond the {MAX_CASES:,} a run holds"):
        load_job(f)


LOADSIM = """[loadsim]
duration = "0.2 s"
dt = "0.1 ms"
[motion]
{motion}
[force]
kind = "constant"
value = "1 kN"
"""


def test_a_rod_sine_above_the_output_grids_nyquist_frequency_is_refused(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(LOADSIM.format(motion='kind = "sine"\namplitude = "0.01 mm"\nfrequency = "9 kHz"'))
    with pytest.raises(JobSpecError, match=r"\[motion\] frequency = 9000 Hz is at or above the Nyquist frequency "
                                           r"1/\(2 dt\) = 5000 Hz of \[loadsim\] dt = 0.0001 s"):
        load_loadsim_spec(f)


def test_files_with_more_rows_than_a_run_holds_are_refused_by_name(tmp_path, capsys):
    n = MAX_SAMPLES + 1
    t = np.arange(n) * 1e-5
    pd.DataFrame({"t": t, "x_rod": 1e-3 * np.sin(t)}).to_parquet(tmp_path / "traj.parquet")
    f = tmp_path / "s.toml"
    f.write_text(LOADSIM.format(motion='kind = "file"\npath = "traj.parquet"'))
    with pytest.raises(JobSpecError, match=r"1,000,001 rows of a trajectory file are beyond the 1,000,000"):
        load_loadsim_spec(f)
    pd.DataFrame({"t": t, "F_set": np.zeros(n), "F_m": np.zeros(n)}).to_parquet(tmp_path / "rec.parquet")
    assert cli.main(["calibrate", "bertolino2025", str(tmp_path / "rec.parquet"), "--fit", "xi_n"]) == 2
    assert "1,000,001 rows (the recording rec.parquet) is beyond the 1,000,000" in capsys.readouterr().err


def test_a_sweep_beyond_its_time_budget_is_refused_before_any_part(tmp_path, capsys):
    """Two cases timed first (any case of this job takes well over 1 ms: a trim and a tuning), 63 cases on one
    worker: refused against a 1 ms budget before a part is written, with the estimate's factors and the flag
    that raises it; ``--force`` lifts it (the run itself is the sweep tests' business)."""
    from pneuforce.batch.sweep import run_sweep
    from pneuforce.budget import BudgetError

    out = tmp_path / "sweep"
    with pytest.raises(BudgetError, match=r"sweep 'pi_supply_pressure' would take about .* \(63 cases x .* s a case "
                                          r"\(timed\) / 1 workers, .*beyond the budget of 0.001 s; give --budget"):
        run_sweep("synthesis/pi_supply_pressure.toml", out, workers=1, progress=False, budget=1e-3)
    assert not list(out.glob("*.parquet")) if out.exists() else True
    rc = cli.main(["sweep", "synthesis/pi_supply_pressure.toml", "--out", str(out), "--workers", "1",
                   "--budget", "1 ms", "--json"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and "--budget" in err


def test_memory_and_time_budgets_name_their_factors():
    """The two machine budgets against stated figures: half of the memory available, the time given."""
    from pneuforce.budget import BudgetError, check_memory, check_time, format_bytes, format_duration

    check_memory("a run", 7.9e9, "x", available=16e9)  # under half: passes
    with pytest.raises(BudgetError, match=r"a run would hold about 8.1 GB \(1e6 points x 40 signals\), beyond 50% "
                                          r"of the 16 GB this machine has free; a larger dt"):
        check_memory("a run", 8.1e9, "1e6 points x 40 signals", "a larger dt", available=16e9)
    check_time("a sweep", 10.0, None, "x")  # no budget (--force): passes
    with pytest.raises(BudgetError, match=r'about 1.39 h \(x\), beyond the budget of 1 h; give --budget "2 h"'):
        check_time("a sweep", 5000.0, 3600.0, "x")
    assert (format_bytes(1.5e9), format_bytes(2.5e6), format_duration(90.0), format_duration(2 * 86400.0)) == \
        ("1.5 GB", "2.5 MB", "1.5 min", "2 d")


def test_a_calibration_and_a_load_simulation_beyond_their_time_budget_are_refused():
    """Each times a pilot (the fit its first evaluation, the load simulation its first controller over 2 % of a
    motion longer than 10 s) and refuses when the estimate is beyond the budget: a 1 ms budget, which any real
    evaluation or simulation exceeds; the message names the pilot and the factors."""
    import dataclasses

    from pneuforce.analysis.calibrate import calibrate
    from pneuforce.analysis.recordings import make_recording, recording_from_table
    from pneuforce.budget import BudgetError
    from pneuforce.control.loadsim import run_loadsim
    from pneuforce.model.benchfile import load_bench, synthesis_dir
    from pneuforce.model.signals import Scenario, Sine

    b = load_bench("bertolino2025")
    rec = recording_from_table(make_recording(b, Scenario(Sine(amplitude=300.0, omega=30.0)), 0.1))
    with pytest.raises(BudgetError, match=r"the calibration would take about .* \(one evaluation of 1 recording\(s\) "
                                          r"took .* s, at most 51 evaluations\), beyond the budget of 0.001 s"):
        calibrate(b, [rec], ["xi_n"], suggest=False, budget=1e-3)
    spec = load_loadsim_spec(synthesis_dir() / "loadsim_sine_20mm_1Hz.toml")
    long = dataclasses.replace(spec, duration=12.0, settle=1.0, dt=1e-3, controllers=("pi",))
    with pytest.raises(BudgetError, match=r"load simulation .* \(the pi run over 2 % of the 12 s took .* x 50, x 1 "
                                          r"controllers\), beyond the budget of 0.001 s"):
        run_loadsim(long, budget=1e-3)


#: run ``python -m pneuforce ARGS`` from a small process of its own and print the child's peak memory [kB]: a child
#: forked from the test process would count the test's own pages until it execs
_MEASURE = """import os, subprocess, sys
with subprocess.Popen([sys.executable, "-m", "pneuforce", *sys.argv[1:]]) as p:
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
print(usage.ru_maxrss, p.returncode)
"""


def _peak_rss_kb(cmd, cwd):
    """The command's wall time [s], its own peak resident memory [kB] (``wait4``'s rusage of that child alone, as
    /usr/bin/time reports it), its status and its standard error."""
    import subprocess
    import sys
    import time

    tic = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _MEASURE, *cmd], cwd=cwd, capture_output=True, text=True, timeout=300)
    wall = time.perf_counter() - tic
    rss, rc = (int(x) for x in r.stdout.split()[-2:])
    return wall, rss, rc, r.stderr


@pytest.mark.slow
def test_a_long_recording_is_estimated_and_refused_before_it_is_read(tmp_path):
    """Issue 46: a 600 s recording at 1 kHz (the shipped 1 s chirp repeated, 54 MB) under --budget "20 s": the
    estimate is printed and the fit refused from the first 2,000 rows, well within 5 s and 500 MB (measured 2.0 s
    and 190 MB; the limits are the issue's)."""
    import pandas as pd

    from pneuforce.model.benchfile import synthesis_dir

    src = synthesis_dir() / "data" / "calibration_chirp.csv"
    df = pd.read_csv(src, comment="#")
    t = df.iloc[:, 0].to_numpy()
    period = t[-1] - t[0] + (t[1] - t[0])
    big = pd.concat([df.assign(**{df.columns[0]: t + k * period}) for k in range(600)], ignore_index=True)
    with open(tmp_path / "big.csv", "w") as f:
        f.writelines(line for line in src.read_text().splitlines(keepends=True) if line.startswith("#"))
        big.to_csv(f, index=False)
    wall, rss, rc, err = _peak_rss_kb(["calibrate", "bertolino2025", "big.csv", "--fit", "xi_n,C_max", "--budget",
                                       "20 s"], tmp_path)
    assert rc == 2, err
    assert "600,600 samples: the fit estimated at about" in err and "beyond the budget of 20 s" in err
    assert wall < 5.0 and rss < 500_000, (wall, rss)


def test_a_spec_too_large_to_read_is_refused_from_its_size(tmp_path):
    """Issue 46: a spec of 2,000,000 setpoint samples (34 MB) took 11.7 s and 636 MB to read; refused from its
    size, within 5 s and 500 MB."""
    n = 2_000_000
    (tmp_path / "huge.toml").write_text(
        '[mpc]\nbench = "bertolino2025"\n[scenario]\nduration = 0.2\n[scenario.setpoint]\nkind = "sampled"\n'
        f"t = [{','.join(f'{k * 1e-7:.7f}' for k in range(n))}]\nvalues = [{','.join('1000.0' for _ in range(n))}]\n"
        '[scenario.rod]\nkind = "still"\n')
    wall, rss, rc, err = _peak_rss_kb(["mpc", "huge.toml"], tmp_path)
    assert rc == 2 and "beyond the 8 MB a spec file holds" in err, err
    assert wall < 5.0 and rss < 500_000, (wall, rss)
