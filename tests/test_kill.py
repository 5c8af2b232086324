"""Every command that writes, stopped while it publishes: SIGTERM and kill -9 leave the old output or the new one,
never a mix (docs/conventions.md U7; issue 26). Each command is stopped by SIGTERM at its first publishing step and
by kill -9 at its last (after every other output of the run is published).

Deterministic, no race against a timer: the command runs in a subprocess whose ``os.replace`` and
``pneuforce.outputs.exchange`` -- the only two ways the toolkit publishes a file or a folder -- are wrapped to send
the process a signal at the k-th publishing step (a rename whose target is not inside a staging folder). SIGKILL
stands for ``kill -9`` and power loss (nothing runs after it); SIGTERM goes through the command line's handler,
which must leave no temporary behind. Each output is then compared with a snapshot of the earlier run (the
"old" output: every byte equal) and with a complete run of the same command (the "new" one: the same files,
each readable, the folder's manifest true to its files and not marked incomplete).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pneuforce.app import cli
from pneuforce.outputs import MANIFEST

pytestmark = pytest.mark.slow  # about twenty subprocess runs of the command line

DRIVER = textwrap.dedent("""
    import os, signal, sys
    import pneuforce.outputs as po
    from pneuforce.app import cli
    sig, k = {"TERM": signal.SIGTERM, "KILL": signal.SIGKILL}[sys.argv[1]], int(sys.argv[2])
    steps = [0]
    parent = os.getpid()
    def hit(target):
        if ".stage-" in str(target) or os.getpid() != parent:  # a staging folder, or a worker's own temporary
            return
        steps[0] += 1
        if steps[0] == k:
            os.kill(os.getpid(), sig)
    real_replace, real_exchange = os.replace, po.exchange
    def replace(a, b, **kw):
        hit(b)
        real_replace(a, b, **kw)
    def exchange(a, b):
        hit(b)
        real_exchange(a, b)
    os.replace, po.exchange = replace, exchange
    sys.exit(cli.main(sys.argv[3:]))
""")


def _snapshot(path: Path) -> dict[str, str]:
    """``{relative name: sha256}`` of a file or of every file of a folder (hidden temporaries excluded)."""
    if path.is_file():
        return {".": hashlib.sha256(path.read_bytes()).hexdigest()}
    if not path.is_dir():
        return {}
    return {p.relative_to(path).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


def _whole(path: Path) -> bool:
    """A file that is complete by its own format (what a reader of it would check)."""
    data = path.read_bytes()
    if path.suffix == ".png":
        return data.startswith(b"\x89PNG") and data.rstrip().endswith(b"IEND\xaeB`\x82")
    if path.suffix == ".parquet":
        return data[:4] == data[-4:] == b"PAR1"
    if path.suffix in (".json",):
        json.loads(data)
        return True
    return len(data) > 0 and data.endswith(b"\n")


def _is_new(path: Path, reference: Path) -> bool:
    """The complete output of a run: the reference run's names, every file whole, a manifest true to them."""
    if reference.is_file():
        return path.is_file() and _whole(path)
    names = set(_snapshot(path)) - {MANIFEST}
    if names != set(_snapshot(reference)) - {MANIFEST} or not all(_whole(path / n) for n in names):
        return False
    manifest = json.loads((path / MANIFEST).read_text())
    return "incomplete" not in manifest and all(
        hashlib.sha256((path / n).read_bytes()).hexdigest() == h for n, h in manifest["files"].items())


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*") if ".tmp-" in p.name or ".stage-" in p.name
                  or ".old-" in p.name)


def _run(tmp: Path, sig: str, k: int, argv: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-c", DRIVER, sig, str(k), *argv], cwd=tmp, env=env,
                          capture_output=True, text=True, timeout=300)


def _mpc_spec(tmp: Path, duration: float) -> str:
    src = (Path(__file__).parents[1] / "synthesis" / "mpc_sine.toml").read_text()
    p = tmp / f"mpc_{duration:g}.toml"
    p.write_text(src.replace("duration = 1.0", f"duration = {duration}"))
    return str(p)


def _loadsim_spec(tmp: Path, duration: float) -> str:
    src = (Path(__file__).parents[1] / "synthesis" / "loadsim_sine_4mm_5Hz.toml").read_text()
    p = tmp / f"loadsim_{duration:g}.toml"
    p.write_text(src.replace('duration = "2 s"', f'duration = "{duration} s"').replace('settle = "0.6 s"',
                                                                                        'settle = "0.05 s"'))
    return str(p)


def _bench_copy(tmp: Path) -> str:
    p = tmp / "mine.toml"
    shutil.copy(Path(__file__).parents[1] / "models" / "bertolino2025.toml", p)
    return str(p)


# each case: (name, outputs, argv of the earlier run, argv of the run that is stopped); the outputs are paths
# relative to the test's folder (a file or a folder)
CASES = {
    "simulate": (["sim.csv", "sim.png"],
                 lambda t: ["simulate", "bertolino2025", "--scenario", "step", "--duration", "0.05",
                            "--out", "sim.csv", "--plot", "sim.png"],
                 lambda t: ["simulate", "bertolino2025", "--scenario", "step", "--duration", "0.08",
                            "--out", "sim.csv", "--plot", "sim.png"]),
    "make-data": (["rec.csv"],
                  lambda t: ["make-data", "bertolino2025", "--scenario", "sine", "--duration", "0.1",
                             "--out", "rec.csv"],
                  lambda t: ["make-data", "bertolino2025", "--scenario", "sine", "--duration", "0.2",
                             "--out", "rec.csv"]),
    "calibrate": (["fitted.toml", "fitted_uncertainty.toml", "cal"],
                  lambda t: ["calibrate", "bertolino2025", "rec0.csv", "--fit", "xi_n", "--write", "fitted.toml",
                             "--out", "cal"],
                  lambda t: ["calibrate", "bertolino2025", "rec1.csv", "--fit", "xi_n", "--write", "fitted.toml",
                             "--out", "cal", "--overwrite"]),
    "fit-margins": (["mine.toml"],
                    lambda t: ["bench", "show", _bench_copy(t)],
                    lambda t: ["fit-margins", "mine.toml", "--in-place"]),
    "export": (["pi"],
               lambda t: ["export", "bertolino2025", "--out", "pi", "--ts", "1 ms"],
               lambda t: ["export", "bertolino2025", "--out", "pi", "--ts", "0.5 ms"]),
    "linearize": (["figs"],
                  lambda t: ["linearize", "bertolino2025", "--plot", "figs"],
                  lambda t: ["linearize", "d63_rod", "--plot", "figs"]),
    "freqresp": (["fr.csv", "fr.png"],
                 lambda t: ["freqresp", "bertolino2025", "--points", "2", "--omega-min", "10", "--omega-max", "30",
                            "--workers", "1", "--out", "fr.csv", "--plot", "fr.png"],
                 lambda t: ["freqresp", "bertolino2025", "--points", "3", "--omega-min", "10", "--omega-max", "30",
                            "--workers", "1", "--out", "fr.csv", "--plot", "fr.png"]),
    "mpc": (["mpc"],
            lambda t: ["mpc", _mpc_spec(t, 0.03), "--out", "mpc"],
            lambda t: ["mpc", _mpc_spec(t, 0.05), "--out", "mpc"]),
    "loadsim": (["ls"],
                lambda t: ["loadsim", _loadsim_spec(t, 0.1), "--out", "ls"],
                lambda t: ["loadsim", _loadsim_spec(t, 0.15), "--out", "ls"]),
    "report": (["report"],
               None,  # an earlier report made by the toolkit's publisher (a real one costs 20 s: see _reset)
               lambda t: ["report", "d63_rod", "--quick", "--out", "report", "--json"]),
}


#: the report (the slowest command: about 20 s a run) is stopped once, by kill -9 at the swap of its folder, its
#: one publishing step; SIGTERM and the clean-up after a kill are the same code for every command
STOPS = {"report": (("KILL", 1),)}
#: the commands whose clean-up after a kill -9 is checked by a complete run (a file, a folder, a collecting folder)
FINAL = {"simulate", "export", "mpc"}


def _prepare(tmp: Path, name: str) -> None:
    if name == "calibrate":
        for i, d in enumerate(("0.03", "0.04")):
            assert cli.main(["make-data", "bertolino2025", "--scenario", "sine", "--duration", d,
                             "--out", str(tmp / f"rec{i}.csv")]) == 0


def _in(tmp: Path, argv: list[str]) -> int:
    cwd = os.getcwd()
    os.chdir(tmp)
    try:
        return cli.main(argv)
    finally:
        os.chdir(cwd)


def _reset(tmp: Path, name: str, outputs, old_argv) -> dict:
    """The earlier run again, from scratch; returns the snapshot of its outputs."""
    for o in outputs:
        p = tmp / o
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
    if old_argv is None:  # the report: its folder as the toolkit publishes one, with a report and a figure
        from pneuforce.outputs import staged_folder, write_text

        with staged_folder(tmp / outputs[0]) as stage:
            write_text(stage / "report.md", "# the earlier report\n")
            write_text(stage / "report.json", "{}\n")
    else:
        assert _in(tmp, old_argv(tmp)) == 0
    return {o: _snapshot(tmp / o) for o in outputs}


def _count_steps(tmp: Path, argv: list[str]) -> int:
    """The publishing steps of a complete run: the same driver with the signal taken out."""
    probe = DRIVER.replace("os.kill(os.getpid(), sig)", "pass").replace(
        "sys.exit(cli.main(sys.argv[3:]))", "rc = cli.main(sys.argv[3:]); print('STEPS', steps[0]); sys.exit(rc)")
    r = subprocess.run([sys.executable, "-c", probe, "TERM", "0", *argv], cwd=tmp, capture_output=True,
                       text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stderr[-2000:]
    return int(r.stdout.rsplit("STEPS", 1)[1].split()[0])


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_stopped_command_leaves_the_old_output_or_the_new(name, tmp_path, capsys):
    outputs, old_argv, new_argv = CASES[name]
    ref, work = tmp_path / "ref", tmp_path / "work"
    ref.mkdir()
    _prepare(ref, name)
    _reset(ref, name, outputs, old_argv)
    shutil.copytree(ref, work)  # the earlier run's outputs, in the folder the stops happen in
    if name in STOPS:  # stopped before its one publishing step: the old output is what must be there
        n_steps = 1
    else:
        n_steps = _count_steps(ref, new_argv(ref))  # also the complete new output, for comparison
        assert n_steps >= len(outputs)
    old = {o: _snapshot(work / o) for o in outputs}
    assert all(old.values()), "the earlier run wrote every output"
    for sig, k in dict.fromkeys(STOPS.get(name, (("TERM", 1), ("KILL", n_steps)))):
        capsys.readouterr()
        r = _run(work, sig, k, new_argv(work))
        assert r.returncode == (-signal.SIGKILL if sig == "KILL" else 143), (sig, k, r.returncode, r.stderr[-2000:])
        states = []
        for o in outputs:
            if _snapshot(work / o) == old[o]:
                states.append("old")
            else:
                assert _is_new(work / o, ref / o), f"{name}: {o} after SIG{sig} at step {k} is neither old nor new"
                states.append("new")
        if sig == "TERM":  # the handler ran: the publishing step never happened, and nothing is left behind
            assert "stopped (SIGTERM)" in r.stderr, r.stderr[-500:]
            assert states == ["old"] * len(outputs) and _leftovers(work) == []
        if "new" in states:  # the next stop starts from the earlier run's outputs again
            old = _reset(work, name, outputs, old_argv)
    if name not in FINAL:
        return
    # after a kill -9 a complete run publishes, and clears what the killed run left (the same code for every
    # command: checked on a file output, a folder output and a folder that collects)
    assert _in(work, new_argv(work)) == 0, capsys.readouterr().err
    assert all(_is_new(work / o, ref / o) for o in outputs), outputs
    assert _leftovers(work) == [], _leftovers(work)


def test_a_report_worker_that_dies_is_one_line_and_nothing_is_published(tmp_path):
    """A worker of the report killed mid-task (as the OOM killer would): the report ends with one line naming what
    happened and how to go on, status 2 (one of the toolkit's errors, docs/conventions.md U4), the earlier report as it
    was, no staging folder left."""
    _reset(tmp_path, "report", ["report"], None)
    before = _snapshot(tmp_path / "report")
    code = textwrap.dedent("""
        import os, signal, sys
        import pneuforce.app.report_parts as rp
        from pneuforce.app import cli
        real = rp.run_task
        def run_task(parts, bench, out, quick, workers, steps):
            if steps[0][0] == "loadsim":  # the first task
                os.kill(os.getpid(), signal.SIGKILL)
            return real(parts, bench, out, quick, workers, steps)
        rp.run_task = run_task
        sys.exit(cli.main(["report", "d63_rod", "--quick", "--out", "report", "--jobs", "2", "--json"]))
    """)
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 2, r.stderr[-2000:]
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "worker of the report died" in err[0] and "--jobs 1" in err[0], r.stderr[-2000:]
    assert _snapshot(tmp_path / "report") == before
    assert not [p for p in tmp_path.iterdir() if ".stage-" in p.name or ".tmp-" in p.name]
