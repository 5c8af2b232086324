"""Compiling CasADi Functions with the system C compiler (CasADi's just-in-time option), out of the way.

One home for how the toolkit compiles: the compiler and its flags, the folder the generated code lives in, and
the whole-DAE integrator with the stray files CasADi 3.8 leaves behind removed. What is compiled (the plant,
a structure's DAE) is decided by :mod:`pneuforce.analysis.simulate`.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import casadi as ca

__all__ = ["jit_available", "jit_directory", "jit_options", "compiled_integrator", "JIT_FLAGS"]

#: gcc's flags: -O1 evaluates the compiled plant as fast as -O2 and compiles in less time (the figures:
#: BENCHMARKS.md, "Calibration")
JIT_FLAGS = ("-O1",)


def jit_available() -> bool:
    """Whether CasADi's just-in-time compilation can run here (a C compiler on PATH)."""
    return shutil.which("gcc") is not None


def jit_directory() -> str:
    """The folder CasADi compiles in: ``pneuforce-jit-<uid>`` in the system's temporary folder, not the working
    folder, which would otherwise collect the generated C and shared objects while they are in use (and keep
    them if the process is killed). CasADi gives each file a unique name and removes it when its Function goes."""
    folder = os.path.join(tempfile.gettempdir(), f"pneuforce-jit-{os.getuid() if hasattr(os, 'getuid') else 0}")
    os.makedirs(folder, mode=0o700, exist_ok=True)
    return folder


def jit_options() -> dict:
    """CasADi's just-in-time options: the system C compiler through the shell plugin, in :func:`jit_directory`."""
    return {"jit": True, "compiler": "shell",
            "jit_options": {"compiler": "gcc", "flags": list(JIT_FLAGS), "directory": jit_directory() + os.sep}}


def compiled_integrator(name: str, plugin: str, dae: dict, t0: float, grid: list, opts: dict) -> ca.Function:
    """``casadi.integrator`` with its functions compiled (:func:`jit_options` added to ``opts``).

    An integrator compiled as a whole writes each generated file into :func:`jit_directory` (and removes it with
    the integrator) but CasADi 3.8 also writes a copy of the same name into the working folder, which nothing
    removes (measured: two files of a load simulation's DAE per build). The names are unique temporary names, so
    a file in the working folder is removed only when the jit folder holds one of the same name made by this
    build.
    """
    folder = jit_directory()
    before = set(os.listdir(folder))
    out = ca.integrator(name, plugin, dae, t0, grid, {**opts, **jit_options()})
    for stray in set(os.listdir(folder)) - before:
        if stray.endswith(".c") and os.path.isfile(stray):
            os.remove(stray)
    return out
