"""Compiling CasADi Functions with the system C compiler (CasADi's just-in-time option), out of the way.

One home for how the toolkit compiles: the compiler and its flags, the folder the generated code lives in, and
the whole-DAE integrator with the stray files CasADi 3.8 leaves behind removed. What is compiled (the plant,
a structure's DAE) is decided by :mod:`pneuforce.analysis.simulate`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
import threading
import time

import casadi as ca

__all__ = ["jit_available", "jit_directory", "jit_cache_directory", "jit_options", "compiled_integrator",
           "build_integrator", "strays_removed", "JIT_FLAGS"]

#: gcc's flags: -O1 evaluates the compiled plant as fast as -O2 and compiles in less time (the figures:
#: BENCHMARKS.md, "Calibration")
JIT_FLAGS = ("-O1",)


def jit_available() -> bool:
    """Whether CasADi's just-in-time compilation can run here (a C compiler on PATH)."""
    return shutil.which("gcc") is not None


def _jit_root() -> str:
    return os.path.join(tempfile.gettempdir(), f"pneuforce-jit-{os.getuid() if hasattr(os, 'getuid') else 0}")


_CLEANED: set[int] = set()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def _clean_stale(root: str) -> None:
    """Remove what killed processes left: the folders of processes that are gone, and loose files of the
    earlier layout (one folder for every process) older than an hour. Once per process."""
    if os.getpid() in _CLEANED:
        return
    _CLEANED.add(os.getpid())
    try:
        entries = list(os.scandir(root))
    except OSError:
        return
    now = time.time()
    for e in entries:
        try:
            if e.is_dir(follow_symlinks=False):
                if e.name.startswith("p") and e.name[1:].isdigit() and not _pid_alive(int(e.name[1:])):
                    shutil.rmtree(e.path, ignore_errors=True)
            elif now - e.stat(follow_symlinks=False).st_mtime > 3600.0:
                os.remove(e.path)
        except OSError:
            pass


def jit_directory() -> str:
    """The folder CasADi compiles in: ``pneuforce-jit-<uid>/p<pid>`` in the system's temporary folder, not the
    working folder, which would otherwise collect the generated C and shared objects while they are in use (and
    keep them if the process is killed). CasADi gives each file a unique name and removes it when its Function
    goes. One folder per process, because :func:`strays_removed` tells a build's own files by what appears in the
    folder during the build: with a folder shared by processes side by side (the test workers, a sweep's workers)
    it would take another process's new file for its own and remove that one's working copy while gcc reads it.
    CasADi removes each file as its Function goes, the last ones after every exit hook; the folders of processes
    that are gone are removed by the next process."""
    root = _jit_root()
    folder = os.path.join(root, f"p{os.getpid()}")
    if not os.path.isdir(folder):
        os.makedirs(root, mode=0o700, exist_ok=True)
        os.makedirs(folder, mode=0o700, exist_ok=True)
        _clean_stale(root)
    return folder


def jit_cache_directory() -> str | None:
    """Where compiled objects are kept between processes (docs/conventions.md U10): ``PNEUFORCE_JIT_CACHE`` if set
    (``0`` or ``off``: no cache), else ``pneuforce/jit`` in the user's cache folder (``XDG_CACHE_HOME`` or
    ``~/.cache``); None when caching is off or the folder cannot be made."""
    env = os.environ.get("PNEUFORCE_JIT_CACHE")
    if env is not None and env.strip().lower() in ("0", "off", "no", "false", ""):
        return None
    folder = env or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
                                 "pneuforce", "jit")
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
    except OSError:
        return None
    return folder


def _compiler_command(link: bool = False) -> str:
    """The command CasADi's shell plugin runs to compile (or, with ``link``, to link the object into a shared
    library): gcc through the caching script :mod:`pneuforce._jitcc` (the same object for the same source, flags
    and compiler; the same library for the same object), or gcc itself without a cache or where a path holds a
    space (the plugin joins the command line with spaces)."""
    folder = jit_cache_directory()
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_jitcc.py")
    parts = [sys.executable, script, folder or ""]
    if folder is None or any(" " in p for p in parts):
        return "gcc"
    return f"{sys.executable} -I -S {script}{' --link' if link else ''} {folder} gcc"


def jit_options() -> dict:
    """CasADi's just-in-time options: the system C compiler through the shell plugin, in :func:`jit_directory`, its
    objects cached on disk (:func:`jit_cache_directory`)."""
    return {"jit": True, "compiler": "shell",
            "jit_options": {"compiler": _compiler_command(), "linker": _compiler_command(link=True),
                            "flags": list(JIT_FLAGS),
                            "directory": jit_directory() + os.sep}}


def compiled_integrator(name: str, plugin: str, dae: dict, t0: float, grid: list, opts: dict) -> ca.Function:
    """``casadi.integrator`` with its functions compiled (:func:`jit_options` added to ``opts``).

    An integrator compiled as a whole writes each generated file into :func:`jit_directory` (and removes it with
    the integrator) but CasADi 3.8 also writes a copy of the same name into the working folder, which nothing
    removes (measured: two files of a load simulation's DAE per build): :func:`strays_removed` removes them.
    """
    with strays_removed():
        return ca.integrator(name, plugin, dae, t0, grid, {**opts, **jit_options()})


def build_integrator(name: str, plugin: str, dae: dict, t0: float, grid, opts: dict, compiled: bool) -> ca.Function:
    """``casadi.integrator`` compiled as a whole (:func:`compiled_integrator`) when ``compiled`` and a C compiler is
    here, else interpreted by CasADi's virtual machine: the one place every integrator of the toolkit that may be
    compiled is built."""
    build = compiled_integrator if compiled and jit_available() else ca.integrator
    return build(name, plugin, dae, t0, grid, opts)


_BUILD_LOCK = threading.RLock()


@contextlib.contextmanager
def strays_removed():
    """Remove, after the block, the copies CasADi 3.8 leaves in the working folder of the code it generated in the
    block for an integrator compiled as a whole: the integrator itself and the derivative integrators a Jacobian of
    it builds with the same options (a calibration's sensitivity equations). The names are unique temporary names,
    so a file in the working folder is removed only when the process's own jit folder holds one of the same name
    made in the block; blocks in threads of one process run one at a time."""
    folder = jit_directory()
    with _BUILD_LOCK:
        before = set(os.listdir(folder))
        try:
            yield
        finally:
            for stray in set(os.listdir(folder)) - before:
                if stray.endswith(".c") and os.path.isfile(stray):
                    os.remove(stray)
