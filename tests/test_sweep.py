"""Batch sweeps: job specs, failures recorded, the Dask path, and resume after kill -9."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pneuforce.batch.sweep import expand_cases, load_job, read_results, run_case, run_sweep
from pneuforce.errors import JobSpecError

ROOT = Path(__file__).resolve().parents[1]

# On a loaded machine dask's LocalCluster can, while shutting down, raise inside its own callbacks after the
# cluster has closed ("Cluster is closed", seen once in about 60 runs); Python reports that as unraisable and
# pytest would fail the test for it. The sweeps' results are what these tests check.
pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")


def _write(tmp_path, text, name="job.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


JOB = """
[job]
name = "t"
bench = "bertolino2025"
model = "secant"
[targets]
gm = 10.0
pm = 60.0
[verify]
enabled = {verify}
[grid]
P_s = ["5 bar", "8 bar", "0.5 bar"]
b_a = [0.45, 0.5]
"""


def test_job_spec_and_cases(tmp_path):
    job = load_job(_write(tmp_path, JOB.format(verify="false")))
    assert job.n_cases == 6 and job.cases[0] == {"P_s": "5 bar", "b_a": 0.45}
    assert expand_cases({"a": [1, 2], "b": [3]}, []) == [{"a": 1, "b": 3}, {"a": 2, "b": 3}]
    with pytest.raises(JobSpecError, match="unknown key 'P_ss' in \\[grid\\]; did you mean 'P_s'"):
        load_job(_write(tmp_path, "[grid]\nP_ss = [1]\n", "bad.toml"))
    for name in ("pi_supply_pressure", "gain_schedule_force"):
        assert load_job(ROOT / "synthesis" / f"{name}.toml").n_cases > 1


def test_failed_case_is_recorded():
    spec = {"bench": "bertolino2025", "model": "secant", "targets": {"gm": 10.0, "pm": 60.0, "ms": None,
            "crossover": None}, "verify": {"enabled": False}, "overrides": {}}
    row = run_case(spec, {"P_s": "0.5 bar"})  # below the exhaust pressure: invalid bench
    assert row["status"] == "failed" and "P_s" in row["error"] and "P_d" in row["error"]
    row = run_case(spec, {"P_s": "6 bar"})
    assert row["status"] == "ok" and row["K_p"] > 0 and row["in_P_s"] == 6e5


@pytest.mark.slow
def test_dask_local_cluster_sweep(tmp_path):
    job = _write(tmp_path, JOB.format(verify="false"))
    df = run_sweep(job, tmp_path / "out", workers=2, progress=False, chunk_size=2)
    assert len(df) == 6 and list(df["case_index"]) == list(range(6))
    assert (df["status"] == "failed").sum() == 2  # the two 0.5 bar cases
    assert (tmp_path / "out" / "results.parquet").exists()
    assert len(list((tmp_path / "out").glob("part-*.parquet"))) == 3
    # a second run finds everything done and does nothing
    again = run_sweep(job, tmp_path / "out", workers=2, progress=False, chunk_size=2)
    pd.testing.assert_frame_equal(df.drop(columns="wall_time_s"), again.drop(columns="wall_time_s"))
    with pytest.raises(JobSpecError, match="another job"):
        run_sweep(_write(tmp_path, JOB.format(verify="true"), "other.toml"), tmp_path / "out", progress=False,
                  chunk_size=2)


def test_sweep_on_an_existing_scheduler(tmp_path):
    """--scheduler: the sweep connects to a running cluster instead of starting its own."""
    from dask.distributed import LocalCluster

    job = _write(tmp_path, JOB.format(verify="false"))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster:
        df = run_sweep(job, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False, chunk_size=3)
    assert len(df) == 6 and (df["status"] == "ok").sum() == 4


HOLD = """
import sys, time
from pathlib import Path
from pneuforce.batch.sweep import run_sweep

out = Path(sys.argv[2])

def hold(written):  # the injected fault: after 3 parts the run stops writing and waits to be killed
    if written == 3:
        (out.parent / "held").write_text("3")
        while True:
            time.sleep(60)

run_sweep(sys.argv[1], out, workers=2, progress=False, chunk_size=2, on_part=hold)
"""


@pytest.mark.slow
def test_resume_after_kill_9(tmp_path):
    """Kill a running sweep (and its Dask workers) with SIGKILL, re-run: only the missing cases run.

    Deterministic: the sweep is held after its third part is on disk (no race against a poll), then the
    whole process group is killed; whatever the workers computed and the main process had not written is
    lost, as in a real crash, and recomputed on resume.
    """
    grid = ", ".join(f'"{p} bar"' for p in (4, 4.5, 5, 5.5, 6, 6.5, 7, 7.5, 8, 8.5, 9, 9.5))
    text = JOB.format(verify="true").replace('P_s = ["5 bar", "8 bar", "0.5 bar"]', f"P_s = [{grid}]")
    job = _write(tmp_path, text)  # 24 cases with the nonlinear check, 12 parts of 2
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(job), str(out)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    held = tmp_path / "held"
    deadline = time.monotonic() + 300  # a bound on a hang, not a race: the hold waits for the kill
    while not held.exists():
        assert proc.poll() is None, "the sweep ended before it was held"
        assert time.monotonic() < deadline, "the sweep never reached its third part"
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    parts_before = {p.name: p.stat().st_mtime_ns for p in out.glob("part-*.parquet")}
    assert len(parts_before) == 3, "exactly the parts written before the hold"
    partial = read_results(out)
    assert partial["case_index"].is_unique and len(partial) == 6
    # resume through the command line
    cmd = [sys.executable, "-m", "pneuforce", "sweep", str(job), "--out", str(out), "--chunk-size", "2", "--json"]
    p2 = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p2.returncode == 0, p2.stderr
    for name, mtime in parts_before.items():
        assert (out / name).stat().st_mtime_ns == mtime, f"{name} was recomputed"
    resumed = read_results(out)
    assert len(resumed) == 24 and resumed["case_index"].is_unique
    # an uninterrupted run gives the same table (nothing lost, nothing twice)
    ref = run_sweep(job, tmp_path / "ref", workers=2, progress=False, chunk_size=2)
    cols = [c for c in ref.columns if c != "wall_time_s"]
    pd.testing.assert_frame_equal(resumed[cols], ref[cols])


@pytest.mark.slow
def test_unreadable_part_is_quarantined_and_recomputed(tmp_path):
    job = _write(tmp_path, JOB.format(verify="false"))
    out = tmp_path / "out"
    ref = run_sweep(job, out, workers=1, progress=False, chunk_size=2)
    parts = sorted(out.glob("part-*.parquet"))
    parts[0].write_bytes(parts[0].read_bytes()[:40])  # truncated
    parts[1].write_bytes(b"")                          # emptied
    again = run_sweep(job, out, workers=1, progress=False, chunk_size=2)
    cols = [c for c in ref.columns if c != "wall_time_s"]
    pd.testing.assert_frame_equal(again[cols], ref[cols])
    assert len(list(out.glob("part-*.parquet.unreadable-*"))) == 2


@pytest.mark.parametrize("kw, needle", [({"workers": 0}, "workers = 0"), ({"chunk_size": -1}, "chunk_size = -1"),
                                        ({"chunk_size": 0}, "chunk_size = 0")])
def test_bad_arguments_write_nothing(tmp_path, kw, needle):
    job = _write(tmp_path, JOB.format(verify="false"))
    with pytest.raises(JobSpecError, match=needle):
        run_sweep(job, tmp_path / "out", progress=False, **kw)
    assert not (tmp_path / "out").exists()
