"""Outputs written whole, and only over the toolkit's own (docs/conventions.md U7). Faults are injected, never
raced: an exception or an os._exit inside the write stands for a full disk, SIGTERM or kill -9 at that point."""

import json
import subprocess
import sys
import textwrap

import pytest

from pneuforce.app import cli
from pneuforce.outputs import MANIFEST, OutputError, atomic_path, staged_folder, write_text


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    f = tmp_path / "a.csv"
    f.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_path(f) as tmp:
        tmp.write_text("half of the new")
        raise RuntimeError("the disk is full")
    assert f.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]
    write_text(f, "new\n")
    assert f.read_text() == "new\n" and sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


def test_a_process_killed_midway_leaves_the_old_file(tmp_path):
    """kill -9 in the middle of a write: the process dies inside the block (os._exit: no cleanup runs)."""
    f = tmp_path / "r.json"
    f.write_text('{"old": true}\n')
    code = textwrap.dedent(f"""
        import os
        from pneuforce.outputs import atomic_path
        with atomic_path({str(f)!r}) as tmp:
            tmp.write_text('{{"new": ')
            os._exit(9)
    """)
    assert subprocess.run([sys.executable, "-c", code]).returncode == 9
    assert json.loads(f.read_text()) == {"old": True}


def test_a_full_disk_is_one_line_naming_the_path(tmp_path, monkeypatch, capsys):
    import pneuforce.outputs as outputs

    def full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs.os, "replace", full)
    out = tmp_path / "s.csv"
    assert cli.main(["simulate", "bertolino2025", "--duration", "0.05", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"pneuforce simulate: error: cannot write {out}: No space left on device"]
    assert not out.exists() and not list(tmp_path.iterdir())


def test_a_report_stopped_midway_leaves_the_earlier_one(tmp_path, monkeypatch):
    """A folder built in a stage and published whole: an error (or a signal) before the end changes nothing."""
    out = tmp_path / "report"
    with staged_folder(out) as stage:
        write_text(stage / "report.md", "the earlier report\n")
        write_text(stage / "fig.png", "png")
    assert json.loads((out / MANIFEST).read_text())["files"].keys() == {"report.md", "fig.png"}
    with pytest.raises(KeyboardInterrupt), staged_folder(out) as stage:
        write_text(stage / "report.md", "half of a new report\n")
        raise KeyboardInterrupt  # what SIGINT (and, through Python's default handler, a stop) raises
    assert (out / "report.md").read_text() == "the earlier report\n" and (out / "fig.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no stage left behind
    with staged_folder(out) as stage:  # a complete run replaces the folder whole: no stale figure stays
        write_text(stage / "report.md", "the new report\n")
    assert (out / "report.md").read_text() == "the new report\n" and not (out / "fig.png").exists()


def test_the_users_files_are_not_overwritten_without_overwrite(tmp_path):
    out = tmp_path / "export"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    (out / "Makefile").write_text("# my own Makefile\n")
    with pytest.raises(OutputError, match=r"Makefile exists and was not written by pneuforce; give --overwrite"):
        with staged_folder(out) as stage:
            write_text(stage / "Makefile", "all:\n")
    assert (out / "Makefile").read_text() == "# my own Makefile\n"
    with staged_folder(out, overwrite=True) as stage:
        write_text(stage / "Makefile", "all:\n")
        write_text(stage / "main.c", "int main(void) { return 0; }\n")
    assert (out / "Makefile").read_text() == "all:\n" and (out / "notes.txt").read_text() == "mine\n"
    with staged_folder(out) as stage:  # the toolkit's own files: replaced without asking
        write_text(stage / "Makefile", "all: main\n")
        write_text(stage / "main.c", "int main(void) { return 2; }\n")
    assert (out / "notes.txt").read_text() == "mine\n"  # the user's file, linked into the new folder
    (out / "main.c").write_text("/* edited by hand */\n")
    with pytest.raises(OutputError, match="main.c exists and was edited since the toolkit wrote it"):
        with staged_folder(out) as stage:
            write_text(stage / "main.c", "int main(void) { return 1; }\n")
    assert (out / "notes.txt").exists() and (out / "main.c").read_text() == "/* edited by hand */\n"


def test_export_refuses_a_hand_edited_file_and_keeps_the_users_own(tmp_path, capsys):
    out = tmp_path / "pi"
    assert cli.main(["export", "bertolino2025", "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    assert cli.main(["export", "bertolino2025", "--out", str(out), "--json"]) == 0  # its own: replaced
    capsys.readouterr()
    (out / "main.c").write_text("/* my bench's own main */\n")
    assert cli.main(["export", "bertolino2025", "--out", str(out)]) == 2
    assert "main.c exists and was edited since the toolkit wrote it" in capsys.readouterr().err
    assert (out / "main.c").read_text() == "/* my bench's own main */\n"
    assert cli.main(["export", "bertolino2025", "--out", str(out), "--overwrite", "--json"]) == 0
    assert cli.main(["export", "bertolino2025", "--out", str(tmp_path / "fresh"), "--json"]) == 0
    assert (out / "main.c").read_text() == (tmp_path / "fresh" / "main.c").read_text()


def test_calibrate_write_does_not_replace_an_existing_bench_file(tmp_path, capsys):
    target = tmp_path / "mine.toml"
    target.write_text("# someone's bench\n")
    rec = tmp_path / "r.csv"
    assert cli.main(["make-data", "bertolino2025", "--scenario", "sine", "--duration", "0.1", "--out", str(rec)]) == 0
    capsys.readouterr()
    rc = cli.main(["calibrate", "bertolino2025", str(rec), "--fit", "xi_n", "--write", str(target), "--json"])
    assert rc == 2 and "--write" in capsys.readouterr().err and target.read_text() == "# someone's bench\n"
