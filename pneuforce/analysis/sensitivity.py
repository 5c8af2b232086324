"""Sensitivities of the secant model's coefficients and of the loop's margins (CasADi AD).

The secant coefficients (:func:`pneuforce.analysis.secant.secant_formulas`) and the loop
transfer ``L(j omega)`` of Fig. 4 are built as CasADi expressions of the bench
parameters and the rod position; derivatives come from automatic differentiation.
Margins and crossovers are implicit functions of the parameters (``|L| = 1`` at the
gain crossover, ``Im L = 0`` at the phase crossover, ``|T| = |T(0)|/sqrt(2)`` at the
bandwidth): their derivatives follow from the implicit function theorem,
``d omega/dp = -F_p/F_omega``, with ``F_p`` and ``F_omega`` from AD.

Normalised (relative) sensitivities are ``(p/y) dy/dp``: the percentage change of
``y`` per percent of ``p``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError
from ..model.params import PARAM_NAMES, Bench
from ..threads import built_once
from .fig4 import loop_blocks, loop_response_jw
from .margins import loop_figures
from .secant import secant_formulas

__all__ = ["SensitivityTable", "sensitivities", "SENSITIVITY_OUTPUTS"]

SENSITIVITY_OUTPUTS = ("K_f", "tau", "sigma_A", "xi_A", "gain_margin_db", "phase_margin_deg",
                       "gain_crossover_rad_s", "phase_crossover_rad_s", "bandwidth_hz")
POINT_NAMES = PARAM_NAMES + ("x_rod",)


@built_once(maxsize=8)
def _sensitivity_functions(pade_order: int):
    q = {k: ca.SX.sym(k) for k in PARAM_NAMES}
    x_rod = ca.SX.sym("x_rod")
    w = ca.SX.sym("w")
    pvec = ca.vertcat(*[q[k] for k in POINT_NAMES[:-1]], x_rod)
    c = secant_formulas(q, x_rod=x_rod)
    # Fig. 4 at s = j w, from the same coefficient formulas as the python-control models
    resp = loop_response_jw(loop_blocks(q, c, pade_order), q["K_tf"], w)
    (Lr, Li), (Tr, Ti) = resp["L"], resp["T"]
    exprs = {
        "mag2": Lr**2 + Li**2,
        "im_negL": -Li,
        "ang_negL": ca.atan2(-Li, -Lr),
        "T2": Tr**2 + Ti**2,
    }
    coef = ca.vertcat(*[c[k] for k in ("K_f", "tau", "sigma_A", "xi_A")])
    out = {}
    for k, e in exprs.items():
        out[k] = ca.Function(k, [pvec, w], [e, ca.jacobian(e, pvec), ca.jacobian(e, w)])
    out["coef"] = ca.Function("coef", [pvec], [coef, ca.jacobian(coef, pvec)])
    return out


@dataclass(frozen=True)
class SensitivityTable:
    """``values[y]``, ``absolute[y][p] = dy/dp`` and ``relative[y][p] = (p/y) dy/dp``."""

    values: dict[str, float]
    absolute: dict[str, dict[str, float]]
    relative: dict[str, dict[str, float]]
    point: dict[str, float]

    def ranked(self, output: str, top: int | None = None) -> list[tuple[str, float, float]]:
        """``(parameter, relative, absolute)`` by decreasing ``|relative|`` (then ``|absolute|``)."""
        rows = [(p, float(self.relative[output][p]), float(self.absolute[output][p])) for p in POINT_NAMES
                if self.absolute[output][p] != 0.0]
        rows.sort(key=lambda r: (-abs(r[1]), -abs(r[2])))
        return rows[:top] if top else rows

    def to_dict(self) -> dict:
        return {"values": self.values, "point": self.point,
                "sensitivities": {y: [{"parameter": p, "relative": r, "absolute": a} for p, r, a in self.ranked(y)]
                                  for y in self.values}}


def sensitivities(bench: Bench, x_rod: float = 0.0) -> SensitivityTable:
    """AD sensitivities of ``K_f, tau, sigma_A, xi_A`` and of the secant loop's margins.

    With respect to every bench parameter and the rod position ``x_rod`` [m] (the
    operating point is ``b_a, b_s, C_0`` and ``x_rod``). Parameters that do not enter
    the secant model get exactly zero.

    Examples
    --------
    >>> from pneuforce import load_bench
    >>> s = sensitivities(load_bench("bertolino2025"))
    >>> round(s.relative["K_f"]["C_0"], 6)   # K_f is proportional to 1/C_0
    -1.0
    """
    funs = _sensitivity_functions(bench.effective_pade_order)
    pv = np.array([float(getattr(bench, k)) for k in PARAM_NAMES] + [x_rod])
    values, absolute = {}, {}
    cval, cjac = (np.asarray(v) for v in funs["coef"](pv))
    for i, k in enumerate(("K_f", "tau", "sigma_A", "xi_A")):
        values[k] = float(cval[i, 0])
        absolute[k] = np.asarray(cjac[i]).ravel()
    if x_rod != 0.0:
        raise InputError(f"x_rod = {x_rod!r} m: the loop figures are taken at mid-stroke (x_rod = 0 m); the "
                         "derivatives with respect to x_rod are given there")
    figs = loop_figures(bench, "secant")

    def implicit(F, w0, G=None):
        # F(p, w) = 0 defines w(p); returns dw/dp, and dG/dp along it when G is given
        _, Fp, Fw = (np.asarray(v) for v in funs[F](pv, w0))
        dw = -Fp.ravel() / Fw.item()
        if G is None:
            return dw
        g, Gp, Gw = (np.asarray(v) for v in funs[G](pv, w0))
        return dw, g.item(), Gp.ravel() + Gw.item() * dw

    # gain crossover: |L|^2 = 1; PM = angle(-L) [deg]
    wgc = figs["gain_crossover_rad_s"]
    dwgc, ang, dang = implicit("mag2", wgc, "ang_negL")
    values["gain_crossover_rad_s"], absolute["gain_crossover_rad_s"] = wgc, dwgc
    values["phase_margin_deg"], absolute["phase_margin_deg"] = math.degrees(ang), np.degrees(dang)
    # phase crossover: Im(-L) = 0; GM = -10 log10 |L|^2
    wpc = figs["phase_crossover_rad_s"]
    dwpc, m2, dm2 = implicit("im_negL", wpc, "mag2")
    values["phase_crossover_rad_s"], absolute["phase_crossover_rad_s"] = wpc, dwpc
    values["gain_margin_db"] = -10.0 * math.log10(m2)
    absolute["gain_margin_db"] = -10.0 / math.log(10.0) * dm2 / m2
    # bandwidth: |T|^2 = |T(0)|^2 / 2 with |T(0)| = 1 under integral action (K_i > 0)
    wbw = 2 * math.pi * figs["bandwidth_hz"]
    T2, T2p, T2w = (np.asarray(v) for v in funs["T2"](pv, wbw))
    t0, t0p, _ = (np.asarray(v) for v in funs["T2"](pv, 1e-6))
    dF_p = T2p.ravel() - 0.5 * t0p.ravel()
    values["bandwidth_hz"] = figs["bandwidth_hz"]
    absolute["bandwidth_hz"] = -dF_p / T2w.item() / (2 * math.pi)

    abs_d = {y: dict(zip(POINT_NAMES, map(float, absolute[y]), strict=True)) for y in SENSITIVITY_OUTPUTS}
    rel_d = {y: {p: (float(pv[i] / values[y] * abs_d[y][p]) if values[y] != 0 else 0.0)
                 for i, p in enumerate(POINT_NAMES)} for y in SENSITIVITY_OUTPUTS}
    point = {"b_a": bench.b_a, "b_s": bench.b_s, "C_0": bench.C_0, "x_rod": x_rod}
    return SensitivityTable({y: float(values[y]) for y in SENSITIVITY_OUTPUTS}, abs_d, rel_d, point)
