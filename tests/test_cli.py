"""The command line: JSON keys, readable output, and clean errors (exit 2, no traceback)."""

import json
import subprocess
import sys

import control
import numpy as np
import pandas as pd
import pytest

from pneuforce import load_bench, loop_model
from pneuforce.analysis.recordings import read_recording
from pneuforce.app.cli import main


def run(capsys, *args):
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_bench_list_and_show(capsys):
    rc, out, _ = run(capsys, "bench", "list")
    assert rc == 0 and "bertolino2025" in out
    rc, out, _ = run(capsys, "bench", "show", "bertolino2025")  # the text table, numbers and choices alike
    assert rc == 0 and "back-calculation" in out and "polytropic" in out and "L_line" in out
    rc, out, _ = run(capsys, "bench", "show", "bertolino2025", "--json")
    d = json.loads(out)
    assert rc == 0 and d["parameters"]["P_s"]["value"] == 8e5
    assert d["parameters"]["xi_n"]["provenance"] == "fitted" and d["parameters"]["D"]["unit"] == "m"


def test_simulate_json_and_files(capsys, tmp_path):
    csv, png = tmp_path / "s.csv", tmp_path / "s.png"
    rc, out, _ = run(capsys, "simulate", "bertolino2025", "--duration", "0.3", "--out", str(csv), "--plot", str(png),
                     "--json")
    d = json.loads(out)
    assert rc == 0
    # the default 1000 N step at 10 ms, 0.3 s: within 5 % of the step (the bench PI's slow zero leaves a tail
    # that test_simulate follows to the end), pressures in range
    assert d["final_force_N"] == pytest.approx(1000.0, abs=50.0)
    assert 1e5 <= d["min_pressure_Pa"] <= d["max_pressure_Pa"] <= 8e5 and d["sim_time_s"] == pytest.approx(0.3)
    frame = pd.read_csv(csv, comment="#")  # the recording format: a provenance and an interpolation line first
    assert len(frame) == 2001 and frame["F_e [N]"].iloc[-1] == pytest.approx(d["final_force_N"], rel=1e-9)
    assert frame["F_set [N]"].iloc[0] == 0.0 and frame["F_set [N]"].iloc[-1] == 1000.0
    assert png.stat().st_size > 1000
    rc, out, _ = run(capsys, "simulate", "bertolino2025", "--scenario", "sine", "--frequency", "50 rad/s",
                     "--duration", "0.2", "--out", str(tmp_path / "s.parquet"))
    assert rc == 0
    rec = read_recording(tmp_path / "s.parquet")  # what simulate writes, the recordings reader takes
    assert rec.loop == "closed" and rec.t.size == 2001 and rec.interpolation["command"] == "spline"


def test_simulate_on_either_integrator(capsys):
    """``--integrator radau`` (docs/signals.md S6) gives the IDAS run's final force to the tolerance (1e-3 N of
    1000 N: both at rtol 1e-6), and an unknown one is refused with the allowed names."""
    finals = []
    for name in ("idas", "radau"):
        rc, out, _ = run(capsys, "simulate", "bertolino2025", "--duration", "0.1", "--integrator", name, "--json")
        assert rc == 0
        finals.append(json.loads(out)["final_force_N"])
    assert finals[1] == pytest.approx(finals[0], abs=1e-3)
    with pytest.raises(SystemExit):
        main(["simulate", "bertolino2025", "--integrator", "rk4"])
    assert "choose from 'idas', 'radau'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, needle",
    [
        (["simulate", "nosuch"], "no bench named 'nosuch'"),
        (["bench", "show", "bertolino2024"], "did you mean 'bertolino2025'"),
        (["simulate", "bertolino2025", "--scenario", "step", "--offset", "20000"], "cannot be held"),
    ],
)
def test_errors_exit_2_with_message(capsys, args, needle):
    rc, _, err = run(capsys, *args)
    assert rc == 2 and needle in err and "Traceback" not in err


def test_bad_bench_file_via_subprocess(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('P_s = { value = "8 parsec", provenance = "table-1" }\n')
    p = subprocess.run([sys.executable, "-m", "pneuforce.app.cli", "bench", "show", str(bad)], capture_output=True,
                       text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "bad.toml" in p.stderr and "P_s" in p.stderr and "Pa" in p.stderr


def test_linearize_json(capsys):
    rc, out, _ = run(capsys, "linearize", "bertolino2025", "--json")
    d = json.loads(out)
    keys = {"G_Q1", "G_PQ1", "G_Q2", "G_PQ2", "K_f", "tau", "sigma_A", "xi_A"}
    assert rc == 0 and all(set(d[m]) == keys for m in ("secant_formula", "secant_jacobian", "iso_jacobian"))
    assert "operating_point" in d and d["bench"]["C_0"] == 4.5e-8
    rc, out, _ = run(capsys, "linearize", "bertolino2025")
    assert rc == 0 and "G_PQ1" in out and "(a) formula" in out


def test_margins_json(capsys):
    for model in ("secant", "jacobian"):
        rc, out, _ = run(capsys, "margins", "bertolino2025", "--model", model, "--json")
        d = json.loads(out)
        assert rc == 0
        # against python-control's own margin computation on the same loop (another algorithm)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(loop_model(load_bench("bertolino2025"), model).L)
        assert d["gain_margin_db"] == pytest.approx(20 * np.log10(gm), abs=1e-4)
        assert d["phase_margin_deg"] == pytest.approx(pm, abs=1e-4)
        assert d["phase_crossover_rad_s"] == pytest.approx(wpc, rel=1e-6)
        assert d["gain_crossover_rad_s"] == pytest.approx(wgc, rel=1e-6)


def test_sensitivity_and_fit(capsys):
    rc, out, _ = run(capsys, "sensitivity", "bertolino2025", "--json")
    d = json.loads(out)
    assert rc == 0 and d["sensitivities"]["K_f"][0]["parameter"] == "D"  # K_f ~ D^2, the largest
    rc, out, _ = run(capsys, "sensitivity", "bertolino2025", "--top", "3")
    assert rc == 0 and "gain_margin_db" in out
    rc, out, _ = run(capsys, "fit-margins", "bertolino2025", "--json")
    d = json.loads(out)
    assert rc == 0 and d["paper"]["gain_margin_db"]["within"] and d["paper"]["phase_margin_deg"]["within"]


def test_fit_margins_write(tmp_path, capsys):
    import shutil

    from pneuforce.model.benchfile import bench_path, load_bench

    p = tmp_path / "bench.toml"
    shutil.copy(bench_path("bertolino2025"), p)
    rc, out, _ = run(capsys, "fit-margins", str(p), "--in-place", "--json")
    assert rc == 0
    b = load_bench(p)
    d = json.loads(out)
    for k, v in d["values"].items():
        assert getattr(b, k) == pytest.approx(v, rel=1e-12)
        assert b.provenance[k] == "fitted" and "pneuforce fit-margins" in b.notes[k]
    assert "# Bench of Bertolino" in p.read_text()  # comments kept


def test_the_command_line_answers_help_before_the_heavy_libraries_load():
    """Building the parser (what ``--help`` and every bad flag need) imports none of python-control, scipy's
    optimisers and signal tools, cvxpy, pandas, matplotlib, Dask, Panel or numba: in a fresh interpreter, so that
    what other tests imported does not count (``pneuforce --help`` took 2 s when the parser reached python-control
    for the targets' ranges, 0.4 s now)."""
    heavy = ("control", "scipy.optimize", "scipy.signal", "cvxpy", "pandas", "matplotlib", "dask", "panel", "numba")
    code = ("import sys\nfrom pneuforce.app.cli import build_parser\nbuild_parser()\n"
            f"print(','.join(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_the_bode_overlay_is_still_importable_from_the_figures_module():
    from pneuforce.analysis.freqresp import bode_overlay as home
    from pneuforce.app.figures import bode_overlay

    assert bode_overlay is home


def test_the_program_ends_without_the_teardown_but_with_its_output_and_status(tmp_path):
    """``python -m pneuforce`` (and the ``pneuforce`` script) end by ``os._exit`` after the exit handlers and a flush
    of the standard streams (pneuforce.app.cli.console): a large JSON answer through a pipe arrives whole, the
    status of an error is kept."""
    p = subprocess.run([sys.executable, "-m", "pneuforce", "bench", "show", "bertolino2025", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    answer = json.loads(p.stdout)  # whole: it parses (about 10 kB through the pipe)
    assert answer["bench"] == "bertolino2025" and len(answer["parameters"]) > 40 and len(p.stdout) > 10_000
    p = subprocess.run([sys.executable, "-m", "pneuforce", "simulate", "no_such_bench"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and "no bench named 'no_such_bench'" in p.stderr


def test_a_reader_that_goes_away_ends_the_command_quietly():
    """docs/conventions.md U4: the standard output a pipe whose reader has closed it: no error line, status 141 (the
    shell's 128 + SIGPIPE), where the operating-system error's one line and status 1 used to be."""
    import os

    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first byte
    try:
        p = subprocess.run([sys.executable, "-m", "pneuforce", "bench", "show", "bertolino2025", "--json"], stdout=w,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert p.returncode == 141 and p.stderr == "", (p.returncode, p.stderr)


def test_the_program_skips_the_teardown_beside_a_daemon_thread_but_not_beside_a_thread_to_join(monkeypatch):
    """``console``: a daemon thread (tqdm's monitor after a progress bar) does not keep the teardown; a non-daemon
    thread, which a normal exit joins, does (the exit is then ``sys.exit``). ``os._exit``, ``main`` and the exit
    handlers' runner replaced (the test process's own handlers must not run here)."""
    import threading

    from pneuforce.app import cli

    class Ended(Exception):
        pass

    def fake_exit(code):
        raise Ended(code)

    handlers = []
    monkeypatch.setattr(cli.os, "_exit", fake_exit)
    monkeypatch.setattr(cli.atexit, "_run_exitfuncs", lambda: handlers.append(1))
    monkeypatch.setattr(cli, "main", lambda: 3)
    hold = threading.Event()
    daemon = threading.Thread(target=hold.wait, daemon=True)
    daemon.start()
    try:
        with pytest.raises(Ended) as e:
            cli.console()
        assert e.value.args == (3,) and handlers == [1]
        joined = threading.Thread(target=hold.wait)
        joined.start()
        with pytest.raises(SystemExit) as s:
            cli.console()
        assert s.value.code == 3 and handlers == [1]  # a normal exit runs them itself
    finally:
        hold.set()
