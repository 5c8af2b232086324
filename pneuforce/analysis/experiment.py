"""One recording as CasADi Functions of the fitted parameters: the calibration's experiment (docs/calibration.md).

The recording's integrator (CVODES on the ODE with the algebraic force eliminated, or IDAS on the DAE), started
from the closed loop's equilibrium at the first setpoint or, in the open loop, from the first measured pressures,
its residuals weighted by the channels' noise, and their exact Jacobian by forward sensitivities.
:func:`~pneuforce.analysis.calibrate.calibrate` fits them.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..jit import strays_removed
from ..model.params import PARAM_NAMES, Bench
from ..model.plant import plant_for
from ..model.sampled import integration_grid
from .fitcheck import CalibrationError
from .operating import equilibrium_function
from .recordings import CHANNELS, Recording
from .simulate import ode_simulator, simulator

__all__ = ["Experiment", "RTOL", "ATOL"]

#: the fit's integration tolerances
RTOL, ATOL = 1e-8, 1e-9


class Experiment:
    """One recording as CasADi Functions of the scaled fitted parameters (``names``, divided by ``scale``, see
    :func:`~pneuforce.analysis.calibrate.parameter_scales`): residuals and their Jacobian by forward sensitivities,
    integrated at ``rtol`` and ``atol`` (the fit's, :data:`RTOL` and :data:`ATOL`; a check may ask for a tighter
    integration). ``integrator``: ``auto`` takes CVODES on the ODE with the algebraic force eliminated
    (:func:`~pneuforce.analysis.simulate.ode_simulator`) unless a recorded channel is that force or an input is
    held between samples (``zoh``), then IDAS on the DAE; ``cvodes`` or ``idas`` one of them; where CVODES fails on
    a point, IDAS from then on. The one taken is :attr:`integrator`."""

    def __init__(self, bench: Bench, rec: Recording, names, scale, sigma: dict, jit: bool = False,
                 rtol: float | None = None, atol: float | None = None, integrator: str = "auto"):
        # the Jacobian below builds the sensitivity integrators, compiled as the integrator is: their generated
        # code's copies in the working folder are removed with the integrator's (pneuforce.jit.strays_removed)
        if integrator not in ("auto", "cvodes", "idas"):
            raise ValueError(f"integrator = {integrator!r}: 'auto', 'cvodes' or 'idas'")
        self._args = (bench, rec, names, scale, sigma, jit, rtol, atol)
        with strays_removed():
            self._build(*self._args, integrator)

    def _call(self, f: str, theta):
        """``self.<f>(theta)``; where CVODES fails (it did on a setpoint held at every sample of a fast chirp,
        where IDAS on the DAE steps through), the experiment rebuilt on IDAS and the call made again."""
        try:
            return getattr(self, f)(theta)
        except RuntimeError:
            if self.integrator != "cvodes":
                raise
            with strays_removed():
                self._build(*self._args, "idas")
            return getattr(self, f)(theta)

    def _build(self, bench, rec, names, scale, sigma, jit, rtol, atol, integrator):
        self.rec = rec
        plant = plant_for(bench, loop=rec.loop)
        t = rec.t - rec.t[0]
        scen = rec.scenario()
        tg, out_idx = integration_grid(t, scen.knots())
        integ = self._integrator(plant, rec, scen, tg, jit, rtol, atol, integrator)
        p_nom = plant.param_vector(bench)
        th = ca.MX.sym("theta", len(names))
        # the open loop has no equilibrium to start from: its initial chamber pressures are fitted with the rest
        # (nuisance parameters, in bar, started from the first samples)
        self.extra_names, self.extra_init, self.extra_scale, self.extra_bounds = [], [], [], []
        if rec.loop == "open":
            for k in ("P1", "P2"):
                y = rec.channels.get(k)
                first = float(y[np.isfinite(y)][0]) if y is not None else 0.5 * (bench.P_s + bench.P_d)
                self.extra_names.append(f"{rec.name}:{k}(0)")
                self.extra_init.append(first / 1e5)
                self.extra_scale.append(1e5)
                self.extra_bounds.append((0.5 * bench.P_d / 1e5, 1.5 * bench.P_s / 1e5))
        ex = ca.MX.sym("x0", len(self.extra_names))
        idx = {n: i for i, n in enumerate(names)}
        p = ca.vertcat(*[th[idx[k]] * scale[idx[k]] if k in idx else p_nom[i] for i, k in enumerate(PARAM_NAMES)])
        x_rod0 = float(rec.x_rod[0]) if rec.x_rod is not None else 0.0
        if rec.loop == "closed":
            xs0, zs0 = equilibrium_function(plant, bench, float(rec.command[0]), x_rod0)(p)
        else:  # the open loop: the fitted initial pressures, the first measured force, the spool at rest, the
            # rest (lines, thermal chambers, supply) at rest as the plant fills it in
            first = {k: float(rec.channels[k][np.isfinite(rec.channels[k])][0]) for k in plant.state_names
                     if k in rec.channels}
            first.update({"Cv": p[PARAM_NAMES.index("C_max")] / bench.V_max * float(rec.command[0]),
                          "P1": ex[0] * 1e5, "P2": ex[1] * 1e5})
            xs0 = plant.state_vector(first, bench) / ca.DM(plant.x_scale)
            zs0 = ca.DM(np.zeros(plant.nz))
        X, Z = self._run(integ, self.integrator == "cvodes", plant, scen, tg, out_idx, xs0, zs0, p)
        rows, self.channel_rows, self.model_rows = [], {}, {}
        start = 0
        for name in CHANNELS:
            if name not in rec.channels:
                continue
            y = rec.channels[name]
            keep = np.flatnonzero(np.isfinite(y))
            if name in plant.state_names:
                model = X[plant.state_names.index(name), :].T
            elif Z is not None and name in plant.alg_names:
                model = Z[plant.alg_names.index(name), :].T
            else:
                continue
            s = sigma[name]
            rows.append((model[keep.tolist()] - ca.DM(y[keep])) / s)
            self.channel_rows[name] = (start, start + keep.size, keep, s)
            self.model_rows[name] = model
            start += keep.size
        if not rows:
            raise CalibrationError(f"{rec.name}: none of its channels ({', '.join(rec.channels)}) is an output "
                                   f"of the {rec.loop}-loop plant")
        r = ca.vertcat(*rows)
        self.m = start
        w = ca.vertcat(th, ex)  # the experiment's unknowns: the bench's fitted parameters, then its own
        self.f_res = ca.Function("residuals", [w], [r])
        M = ca.horzcat(*self.model_rows.values())
        self.f_jac = ca.Function("res_jac", [w], [r, ca.jacobian(r, w), M])
        self.f_model = ca.Function("model", [w], [M])
        self._last = (None, None)  # the model channels of the last Jacobian run (the same integration)

    def _integrator(self, plant, rec, scen, tg, jit, rtol, atol, integrator):
        """The recording's integrator (which one: :attr:`integrator`). CVODES on the ODE with the algebraic force
        eliminated, unless a recorded channel is that force (its values at the samples are then IDAS's) or an input
        is held between samples: the same trajectories to the integration's tolerance, the sensitivity runs
        0.57-0.72x the cost (simulate.ode_simulator; BENCHMARKS.md "Calibration")."""
        rtol, atol = RTOL if rtol is None else rtol, ATOL if atol is None else atol
        ode = None
        held = "zoh" in rec.interpolation.values()  # a jump at every sample: IDAS steps through
        if integrator == "cvodes" or (integrator == "auto" and not held
                                      and not any(k in plant.alg_names for k in rec.channels)):
            ode = ode_simulator(plant, scen, tuple(tg), rtol, atol, scen.max_step(), 10**6,
                                sensitivity_error_control=False, jit=jit)
        self.integrator = "cvodes" if ode is not None else "idas"
        if ode is not None:
            return ode
        return simulator(plant, scen, tuple(tg), rtol, atol, scen.max_step(), 10**6, sensitivity_error_control=False,
                         jit="structure" if jit else False)

    @staticmethod
    def _run(integ, is_ode: bool, plant, scen, tg, out_idx, xs0, zs0, p):
        """The states and (IDAS's) algebraic variables, unscaled, on the recording's samples, as CasADi
        expressions."""
        args = {"x0": xs0, "p": ca.vertcat(p, scen.params()), "u": ca.DM(scen.integrator_u(tg))}
        if not is_ode:
            args["z0"] = zs0
        out = integ(**args)
        sel = out_idx.tolist()
        X = out["xf"][:, sel] * ca.DM(plant.x_scale)
        Z = out["zf"][:, sel] * ca.DM(plant.z_scale) if plant.nz and not is_ode else None
        return X, Z

    def residuals(self, theta):
        return np.asarray(self._call("f_res", theta)).ravel()

    def jacobian(self, theta):
        r, J, M = self._call("f_jac", theta)
        self._last = (np.asarray(theta, float).tobytes(), np.asarray(M))
        return np.asarray(r).ravel(), np.asarray(J)

    def model(self, theta) -> dict:
        key, M = self._last
        if key != np.asarray(theta, float).tobytes():
            M = np.asarray(self._call("f_model", theta))
        return {name: M[:, k] for k, name in enumerate(self.model_rows)}
