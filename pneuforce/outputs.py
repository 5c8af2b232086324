"""Every file the toolkit writes, written whole or not at all (docs/conventions.md U7).

A file is written under a temporary name in its own folder and renamed over the target when complete
(:func:`atomic_path`; ``os.replace`` is atomic on POSIX), so a process killed midway -- SIGTERM, ``kill -9``, a
full disk -- leaves the old file or the new one, never a part. A folder of outputs (a report, an export) is built
beside the old one and published when complete (:func:`staged_folder`). A folder the toolkit writes into keeps a
manifest of the files it wrote and their SHA-256 (:class:`OutputFolder`): a file there that the toolkit did not
write, or that was edited since, is not overwritten unless the caller says so (``--overwrite``). A failed write is
an :class:`OutputError` naming the path and the operating system's reason.

Written by hand rather than taken from a library: the standard library's ``os.replace`` is the whole mechanism, and
the manifest is the toolkit's own rule.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from pathlib import Path

from .errors import PneuforceError

__all__ = ["OutputError", "atomic_path", "write_text", "write_csv", "staged_folder", "OutputFolder",
           "MANIFEST"]

#: the manifest of a folder the toolkit writes into
MANIFEST = ".pneuforce-outputs.json"


class OutputError(PneuforceError, OSError):
    """A file or folder could not be written (or may not be overwritten): the message names the path and why."""


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


@contextlib.contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` (same folder, same suffix) to write to; renamed over ``path`` when the
    block ends without an error, removed when it does not. The folder is made if needed."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class OutputFolder:
    """A folder the toolkit writes files into, with the manifest of what it wrote.

    :meth:`check` (before any change) refuses to overwrite a file the toolkit did not write or that was edited
    since, unless ``overwrite``; :meth:`close` writes the manifest.
    """

    def __init__(self, path, overwrite: bool = False):
        self.path = Path(path)
        self.overwrite = overwrite
        self.manifest: dict[str, str] = {}
        m = self.path / MANIFEST
        if m.is_file():
            try:
                self.manifest = dict(json.loads(m.read_text(encoding="utf-8")).get("files", {}))
            except (ValueError, AttributeError):
                self.manifest = {}

    def check(self, names) -> None:
        """``OutputError`` unless each of ``names`` is absent, or was written by the toolkit and not edited since."""
        if self.overwrite:
            return
        for name in names:
            p = self.path / name
            if p.is_file() and self.manifest.get(name) != _sha256(p):
                why = ("was edited since the toolkit wrote it" if name in self.manifest
                       else "was not written by pneuforce")
                raise OutputError(f"{p} exists and {why}; give --overwrite to replace it")

    def close(self) -> None:
        write_text(self.path / MANIFEST, json.dumps({"written_by": "pneuforce", "files": self.manifest}, indent=2,
                                                    sort_keys=True) + "\n")


@contextlib.contextmanager
def staged_folder(path, overwrite: bool = False):
    """Build a set of files in a fresh staging folder (yielded), then publish them into ``path``.

    Nothing at ``path`` is touched until the files are complete. A folder holding only what the toolkit wrote
    there (its manifest says so) is swapped whole, atomically; a folder with other files of the user's beside
    gets the toolkit's files one by one, each atomically. Either way a file the toolkit did not write, or that
    was edited since, is not overwritten unless ``overwrite`` (:class:`OutputError` otherwise, before any change).
    """
    path = Path(path)
    stage = path.with_name(f".{path.name}.stage-{os.getpid()}")
    try:
        shutil.rmtree(stage, ignore_errors=True)
        stage.mkdir(parents=True)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    try:
        yield stage
        _publish(stage, path, overwrite)
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _publish(stage: Path, path: Path, overwrite: bool) -> None:
    files = sorted(p.relative_to(stage).as_posix() for p in stage.rglob("*") if p.is_file())
    target = OutputFolder(path, overwrite)
    target.check(files)
    existing = [p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file()] if path.is_dir() else []
    foreign = [f for f in existing if f != MANIFEST and f not in target.manifest]
    manifest = {f: _sha256(stage / f) for f in files}
    if not foreign:  # the folder is all the toolkit's: swap it whole
        (stage / MANIFEST).write_text(json.dumps({"written_by": "pneuforce", "files": manifest}, indent=2,
                                                 sort_keys=True) + "\n", encoding="utf-8")
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        if path.exists():
            os.replace(path, old)
        os.replace(stage, path)
        shutil.rmtree(old, ignore_errors=True)
        return
    for f in files:  # the user's files stay; the toolkit's are replaced, each atomically
        (path / f).parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage / f, path / f)
    target.manifest.update(manifest)
    target.close()


def write_csv(df, path) -> Path:
    """Write a pandas table as CSV (no index) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)
    return Path(path)
