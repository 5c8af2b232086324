"""Software in the loop: the exported C controllers, built and loaded through ctypes, in Python's loops.

``build(out_dir)`` runs the export's ``Makefile`` with the system compiler (``CompilerMissing`` when there is
none); ``ExportedPI`` and ``ExportedMPC`` wrap the built libraries behind the controller interface of
:func:`pneuforce.control.mpc_runner.run_controller` (``step(k, y_meas, F_ref) -> (V_ref, info)``), so an
exported controller runs against the nonlinear IDAS plant exactly as the Python one does (docs/controllers.md
K6).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

from ..errors import InputError, PneuforceError

__all__ = ["CompilerMissing", "compiler", "build", "ExportedPI", "ExportedMPC", "ExportedPlant", "ExportedSMC"]

#: the fallback codes of ``pf_mpc_info.fallback``, as the Python runner names them
FALLBACKS = {0: "", 1: "shifted_plan", 2: "pi"}


class CompilerMissing(PneuforceError, RuntimeError):
    """No C compiler (or no ``make``) on PATH."""


def compiler() -> str:
    """The system C compiler (``gcc``, else ``cc``); raises :class:`CompilerMissing` without one or without make."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None or shutil.which("make") is None:
        raise CompilerMissing("no C compiler (gcc or cc) or no make on PATH: install one (Debian: apt-get install "
                              "gcc make) to build the export")
    return cc


def build(out_dir, target: str = "all") -> Path:
    """``make`` in an export folder with ``-std=c99 -Wall -Wextra -Werror -O2``; returns the folder."""
    out = Path(out_dir)
    p = subprocess.run(["make", "-C", str(out), f"CC={compiler()}", target], capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"make in {out} failed:\n{p.stdout}{p.stderr}")
    return out


def _info(status="optimal", fallback="", d_valve=0.0, d_force=0.0, t=0.0) -> dict:
    return {"controller_time_s": t, "solver_status": status, "deadline_miss": False, "fallback": fallback,
            "d_valve": d_valve, "d_force_N": d_force}


class ExportedPI:
    """The exported PI (``libpneuforce_pi.so``) as a sampled-loop controller."""

    def __init__(self, lib):
        so = ctypes.CDLL(str(lib))
        so.pf_pi_step.restype = ctypes.c_double
        so.pf_pi_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                  ctypes.c_double, ctypes.c_int]
        so.pf_pi_sample_time.restype = ctypes.c_double
        self.so, self.state = so, ctypes.c_double(0.0)
        self.Ts = so.pf_pi_sample_time()

    def law(self, F_set: float, F_m: float, V_ff: float = 0.0, applied: float | None = None) -> float:
        """One sample of the C law; with ``applied`` the integrator tracks it."""
        return self.so.pf_pi_step(ctypes.byref(self.state), F_set, F_m, V_ff, 0.0 if applied is None else applied,
                                  0 if applied is None else 1)

    def step(self, k, y_meas, F_ref):
        tic = time.perf_counter()
        V = self.law(float(F_ref[k]), float(y_meas[0]))
        return V, _info(t=time.perf_counter() - tic)


class _SMCState(ctypes.Structure):
    _fields_ = [("q", ctypes.c_double * 4), ("started", ctypes.c_int)]


class ExportedSMC:
    """The exported sliding-mode law (``libpneuforce_smc.so``) as a sampled-loop controller; ``rod_at(k)`` gives the
    rod's ``(x, v, a, jerk)`` as the controller sees it at sample ``k`` (e.g. a Python
    :class:`~pneuforce.control.smc.SlidingModeController`'s ``rod_at``; default: a still rod)."""

    def __init__(self, lib, rod_at=None):
        so = ctypes.CDLL(str(lib))
        dp = ctypes.POINTER(ctypes.c_double)
        so.pf_smc_step.restype = ctypes.c_double
        so.pf_smc_step.argtypes = [ctypes.c_void_p, dp, dp, ctypes.c_double, dp]
        so.pf_smc_sample_time.restype = ctypes.c_double
        self.so, self.state = so, _SMCState()
        so.pf_smc_init(ctypes.byref(self.state))
        self.Ts = so.pf_smc_sample_time()
        self.rod_at = rod_at or (lambda k: np.zeros(6))
        self._out = (ctypes.c_double * 3)()

    def law(self, y, rod, F_ref: float) -> tuple[float, tuple]:
        """One sample of the C law: the command [V] and ``(s, rate, C)``."""
        ya, ra = (ctypes.c_double * 3)(*map(float, y)), (ctypes.c_double * 6)(*map(float, rod))
        V = self.so.pf_smc_step(ctypes.byref(self.state), ya, ra, float(F_ref), self._out)
        return V, tuple(self._out)

    def step(self, k, y_meas, F_ref):
        tic = time.perf_counter()
        V, (s, rate, C) = self.law(y_meas, self.rod_at(k), F_ref[k])
        info = _info(t=time.perf_counter() - tic)
        info["extra"] = {"s_N": s, "rate_N_s": rate, "C_ask": C}
        return V, info


class _Info(ctypes.Structure):
    _fields_ = [("solver_status", ctypes.c_int), ("fallback", ctypes.c_int), ("iterations", ctypes.c_int),
                ("d_valve", ctypes.c_double), ("d_force_N", ctypes.c_double)]


class ExportedMPC:
    """The exported MPC (``libpneuforce_mpc.so``) as a sampled-loop controller.

    ``preview``: the setpoint's next N samples as the reference (the runner's ``mpc``) or the current one held
    (``mpc_no_preview``); ``v_rod``: the rod speed on the sample grid (read when the export previews it);
    ``inject_failures``: sample indices whose solve is declared failed (the fallback chain).
    """

    def __init__(self, lib, preview: bool = True, v_rod=None, inject_failures=()):
        so = ctypes.CDLL(str(lib))
        so.pf_mpc_state_size.restype = ctypes.c_size_t
        so.pf_mpc_sample_time.restype = ctypes.c_double
        so.pf_mpc_init.argtypes = [ctypes.c_void_p, ctypes.c_int]
        so.pf_mpc_step.restype = ctypes.c_double
        so.pf_mpc_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
                                   ctypes.c_void_p]
        so.pf_mpc_free.argtypes = [ctypes.c_void_p]
        so.pf_mpc_reset.argtypes = [ctypes.c_void_p]
        self.so, self.N, self.Ts = so, so.pf_mpc_horizon(), so.pf_mpc_sample_time()
        self._buf = ctypes.create_string_buffer(so.pf_mpc_state_size())
        flag = so.pf_mpc_init(self._buf, int(bool(preview)))
        if flag != 0:
            raise RuntimeError(f"pf_mpc_init failed with DAQP's flag {flag}")
        self.v = None if v_rod is None else np.ascontiguousarray(v_rod, float)
        self.fails = set(inject_failures)
        self._c_info = _Info()

    def law(self, y, F_window, v_window=None, reject: bool = False):
        """One sample: ``y`` = (F_m, P1, P2) [N, Pa], the setpoint now and over the horizon (N + 1 values)."""
        y = np.ascontiguousarray(y, float)
        F = np.ascontiguousarray(F_window, float)
        if F.size < self.N + 1:
            raise InputError(f"the setpoint window has {F.size} values; the horizon needs N + 1 = {self.N + 1}")
        v = None if v_window is None else np.ascontiguousarray(v_window, float)
        if v is not None and v.size < self.N:
            raise InputError(f"the rod-speed window has {v.size} values; the horizon needs N = {self.N}")
        V = self.so.pf_mpc_step(self._buf, y.ctypes.data, F.ctypes.data, None if v is None else v.ctypes.data,
                                int(reject), ctypes.byref(self._c_info))
        return V, self._c_info

    def step(self, k, y_meas, F_ref):
        tic = time.perf_counter()
        vw = None if self.v is None else self.v[k:k + self.N]
        V, ci = self.law(y_meas, F_ref[k:k + self.N + 1], vw, k in self.fails)
        t = time.perf_counter() - tic
        status = "optimal" if ci.solver_status in (1, 2) else ("injected_failure" if k in self.fails
                                                                else f"daqp_{ci.solver_status}")
        return V, _info(status, FALLBACKS[ci.fallback], ci.d_valve, ci.d_force_N, t)

    def reset(self) -> None:
        self.so.pf_mpc_reset(self._buf)

    def __del__(self):  # the DAQP workspace is the only allocation
        so = getattr(self, "so", None)
        if so is not None and getattr(self, "_buf", None) is not None:
            so.pf_mpc_free(self._buf)


class ExportedPlant:
    """The exported plant (``libpneuforce_plant.so``): ``run(u)`` steps it over a sequence of inputs.

    ``u``: ``(n, nu)`` held inputs, or ``(n, stages, nu)`` inputs at each stage's time. Returns the SI states
    after each step ``(n, nx)`` and the outputs ``(n, ny)``; a failed step raises with its time and state.
    """

    def __init__(self, lib):
        so = ctypes.CDLL(str(lib))
        so.pf_plant_state_size.restype = ctypes.c_size_t
        so.pf_plant_step_size.restype = ctypes.c_double
        so.pf_plant_run.restype = ctypes.c_long
        so.pf_plant_run.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        so.pf_plant_init.argtypes = [ctypes.c_void_p]
        so.pf_plant_reset.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        dims = (ctypes.c_int * 5)()
        so.pf_plant_dims(dims)
        self.nx, self.nz, self.nu, self.ny, self.stages = list(dims)
        self.so, self.h = so, so.pf_plant_step_size()
        self._buf = ctypes.create_string_buffer(so.pf_plant_state_size())
        so.pf_plant_init(self._buf)

    def reset(self, x=None, z=None) -> None:
        """Back to the export's equilibrium, or to the SI state ``x`` (and algebraic ``z``)."""
        if x is None:
            self.so.pf_plant_init(self._buf)
            return
        xa = np.ascontiguousarray(x, float)
        za = np.ascontiguousarray(np.zeros(self.nz) if z is None else z, float)
        self.so.pf_plant_reset(self._buf, xa.ctypes.data, za.ctypes.data)

    def run(self, u, outputs: bool = True):
        """Step over ``u``; the states after each step and (with ``outputs``) the outputs, else ``None``."""
        u = np.asarray(u, float)
        if u.ndim == 2:
            u = np.repeat(u[:, None, :], self.stages, axis=1)
        if u.ndim != 3 or u.shape[1:] != (self.stages, self.nu):
            raise InputError(f"u has shape {u.shape}: expected (n, {self.nu}) or (n, {self.stages}, {self.nu})")
        u = np.ascontiguousarray(u)
        n = u.shape[0]
        x, y = np.zeros((n, self.nx)), (np.zeros((n, self.ny)) if outputs else None)
        done = self.so.pf_plant_run(self._buf, n, u.ctypes.data, x.ctypes.data, None if y is None else y.ctypes.data)
        if done != n:
            last = x[done - 1] if done > 0 else None
            raise RuntimeError(f"the exported plant's Newton iteration failed at step {done} (t = {done * self.h:.6g}"
                               f" s from the start of this run); the state before it: {last}")
        return x, y
