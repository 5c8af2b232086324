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
import errno
import glob
import hashlib
import json
import os
import shutil
from pathlib import Path

from .errors import PneuforceError

__all__ = ["OutputError", "atomic_path", "write_text", "write_csv", "staged_folder", "exchange", "OutputFolder",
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
    _clear_stale(path.parent, f".{path.stem}.tmp-", path.suffix)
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


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # someone else's process
        return True
    return True


def _clear_stale(folder: Path, prefix: str, suffix: str) -> None:
    """Remove what a process killed while writing left beside a target (``PREFIX<pid>SUFFIX`` of a dead pid)."""
    try:
        candidates = list(folder.glob(glob.escape(prefix) + "*" + glob.escape(suffix)))
    except OSError:
        return
    for p in candidates:
        pid = p.name[len(prefix):len(p.name) - len(suffix)]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)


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
def staged_folder(path, overwrite: bool = False, collect: bool = False):
    """Build a set of files in a fresh staging folder (yielded), then publish them as ``path``, whole.

    A folder is one output (a report, an export: the new run's files replace all the earlier run's) unless
    ``collect``: a folder that gathers the outputs of several runs (``mpc --out``, ``loadsim --out``), where the
    new files replace their namesakes and the toolkit's other files stay.

    Nothing at ``path`` is touched until the files are complete. The user's own files in the folder (those the
    manifest does not list) are linked into the stage first, so they stay; the stage then takes the folder's
    place in one atomic exchange (:func:`exchange`), and a process killed at any point leaves the old folder or
    the new one, never a mix. Only where the folder cannot be swapped -- it is the working folder or holds it, or
    the user's files cannot be linked -- are the toolkit's files replaced one by one, each atomically, with the
    manifest marked incomplete until the last is in. A file the toolkit did not write, or that was edited since,
    is not overwritten unless ``overwrite`` (:class:`OutputError` otherwise, before any change).
    """
    path = Path(path)
    _recover(path)
    _clear_stale(path.parent, f".{path.name}.stage-", "")
    stage = path.with_name(f".{path.name}.stage-{os.getpid()}")
    try:
        shutil.rmtree(stage, ignore_errors=True)
        stage.mkdir(parents=True)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    try:
        yield stage
        _publish(stage, path, overwrite, collect)
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"cannot write {path}: {_reason(exc)}") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _renameat2():
    """glibc's ``renameat2`` (Linux 3.15+), or None where the C library has none."""
    import ctypes

    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return fn


def exchange(a, b) -> None:
    """Swap two existing paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``: after the call ``a`` holds
    what ``b`` held and the reverse, with no moment at which either is missing).

    Where the C library or the file system has no exchange, two renames are the fallback: ``b`` aside to a
    hidden ``.NAME.old-PID`` name, ``a`` into its place; a process killed between them leaves ``b`` absent and
    its old content at that name, which the next :func:`staged_folder` on ``b`` puts back.
    """
    import ctypes

    a, b = Path(a), Path(b)
    fn = _renameat2()
    if fn is not None:
        if fn(-100, os.fsencode(a), -100, os.fsencode(b), 2) == 0:  # AT_FDCWD, RENAME_EXCHANGE
            return
        err = ctypes.get_errno()
        if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
            raise OSError(err, os.strerror(err), str(b))
    old = b.with_name(f".{b.name}.old-{os.getpid()}")
    os.replace(b, old)
    os.replace(a, b)
    os.replace(old, a)


def _recover(path: Path) -> None:
    """Put back a folder left aside by an interrupted two-rename exchange (see :func:`exchange`)."""
    if path.exists():
        return
    for old in sorted(path.parent.glob(f".{glob.escape(path.name)}.old-*")):
        if old.is_dir() and (old / MANIFEST).is_file():
            os.replace(old, path)
            return


def _holds_cwd(path: Path) -> bool:
    try:
        cwd, p = Path.cwd().resolve(), path.resolve()
    except OSError:
        return False
    return cwd == p or p in cwd.parents


def _link_foreign(stage: Path, path: Path, foreign: list[str]) -> bool:
    """Hard-link the user's files into the stage (same inodes: nothing copied); False if any cannot be."""
    try:
        for d in (p for p in path.rglob("*") if p.is_dir()):
            (stage / d.relative_to(path)).mkdir(parents=True, exist_ok=True)
        for f in foreign:
            os.link(path / f, stage / f)
    except OSError:
        return False
    return True


def _manifest_text(files: dict, complete: bool = True) -> str:
    body = {"written_by": "pneuforce", "files": files}
    if not complete:
        body["incomplete"] = "a run was publishing these files; those not yet replaced are the earlier run's"
    return json.dumps(body, indent=2, sort_keys=True) + "\n"


def _publish(stage: Path, path: Path, overwrite: bool, collect: bool = False) -> None:
    files = sorted(p.relative_to(stage).as_posix() for p in stage.rglob("*") if p.is_file())
    target = OutputFolder(path, overwrite)
    target.check(files)
    existing = [p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file()] if path.is_dir() else []
    foreign = [f for f in existing if f != MANIFEST and f not in files and (collect or f not in target.manifest)]
    manifest = {f: _sha256(stage / f) for f in files}
    if collect:  # the toolkit's files of earlier runs stay listed
        manifest = {**{f: h for f, h in target.manifest.items() if f in foreign}, **manifest}
    if not path.exists():
        (stage / MANIFEST).write_text(_manifest_text(manifest), encoding="utf-8")
        os.replace(stage, path)
        return
    if not _holds_cwd(path) and _link_foreign(stage, path, foreign):
        (stage / MANIFEST).write_text(_manifest_text(manifest), encoding="utf-8")
        exchange(stage, path)  # the stage now holds the old folder, removed by the caller
        return
    # the working folder itself, or files that cannot be linked: one by one, the manifest saying so meanwhile
    write_text(path / MANIFEST, _manifest_text({**target.manifest, **manifest}, complete=False))
    for f in files:
        (path / f).parent.mkdir(parents=True, exist_ok=True)
        os.replace(stage / f, path / f)
    target.manifest.update(manifest)
    target.close()


def write_csv(df, path) -> Path:
    """Write a pandas table as CSV (no index) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)
    return Path(path)
