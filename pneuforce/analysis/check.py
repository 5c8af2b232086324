"""The three-way check of the paper's secant model at one operating point.

(a) the paper's closed-form formulas (:func:`pneuforce.analysis.secant.secant_coefficients`);
(b) the exact Jacobian of the plant variant whose orifices follow the secant laws,
    Eqs. (10) and (14), with the coefficients extracted from the linear model;
(c) the exact Jacobian of the full ISO 6358 plant (tangents instead of secants).

(a) and (b) must agree to rounding: a disagreement would expose a slip in the hand
algebra, and is reported as a finding (``findings``), never patched over.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg

from ..model.params import Bench
from .freqresp import bode_data
from .linearize import linearize
from .loop import LoopModel, loop_model
from .operating import linear_model_bench
from .protocol import Result
from .secant import COEFFICIENT_NAMES

__all__ = ["SecantCheck", "secant_check", "AGREEMENT_RTOL"]

#: (a) vs (b): both are rational expressions of the same numbers, evaluated in double precision
AGREEMENT_RTOL = 1e-9
MODEL_KEYS = {"secant_formula": "secant", "secant_jacobian": "secant_jacobian", "iso_jacobian": "jacobian"}


def _plant_tf(lm: LoopModel) -> control.StateSpace:
    return lm.plant[0, 0]


def _balanced(sys) -> control.StateSpace:
    """Diagonal similarity that balances A (the SI Jacobian spans many decades)."""
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.shape[0] == 0:
        return sys
    _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return control.ss(A * (1 / sc)[:, None] * sc[None, :], B / sc[:, None], C * sc[None, :], D)


def _describe(sys) -> dict:
    """Poles, transmission zeros and static gain of a SISO system, with the modes that
    do not reach the output (the sensor states of the Jacobian plant) cancelled."""
    bs = _balanced(sys)
    A, B, C, D = (np.asarray(m, float) for m in (bs.A, bs.B, bs.C, bs.D))
    n = A.shape[0]
    poles = list(np.linalg.eigvals(A))
    M = np.block([[A, B], [C, D]])
    N = np.block([[np.eye(n), np.zeros((n, 1))], [np.zeros((1, n)), np.zeros((1, 1))]])
    al, be = scipy.linalg.eig(M, N, right=False, homogeneous_eigvals=True)
    finite = np.abs(be) > 1e-12 * np.abs(al).max()
    zeros = list(al[finite] / be[finite])
    kept_p, kept_z = [], list(zeros)
    for p in poles:
        match = [i for i, z in enumerate(kept_z) if abs(z - p) <= 1e-6 * max(1.0, abs(p))]
        if match:
            kept_z.pop(match[0])
        else:
            kept_p.append(p)
    poles_s = np.sort_complex(np.array(kept_p))
    zeros_s = np.sort_complex(np.array(kept_z))
    return {
        "poles": [[float(p.real), float(p.imag)] for p in poles_s],
        "zeros": [[float(z.real), float(z.imag)] for z in zeros_s],
        "static_gain": float(np.real(control.dcgain(sys))),
    }


@dataclass(frozen=True)
class SecantCheck(Result):
    """The three-way check at one point (the result protocol, docs/conventions.md U6).

    ``coefficients[model][name]`` for ``model`` in ``secant_formula``, ``secant_jacobian``,
    ``iso_jacobian`` (SI units, see :class:`~pneuforce.analysis.secant.SecantCoefficients`);
    ``relative_differences`` against the formulas; ``models``: poles, zeros and static gain of
    ``V_ref -> F_e``; ``max_differences``: largest magnitude [dB] and phase [deg] gaps over
    0.1-1000 rad/s; ``findings``: disagreements of (a) and (b), empty when the algebra holds.
    """

    coefficients: dict[str, dict[str, float]]
    relative_differences: dict[str, dict[str, float]]
    models: dict[str, dict]
    max_differences: dict[str, dict[str, float]]
    findings: list[str]
    operating_point: dict
    bench: Bench
    loops: dict[str, LoopModel]
    disturbance: dict | None = None

    def to_dict(self) -> dict:
        out = {k: self.coefficients[k] for k in MODEL_KEYS}
        out.update({
            "relative_differences": self.relative_differences,
            "models": self.models,
            "max_differences": self.max_differences,
            "findings": self.findings,
            "disturbance": self.disturbance,
            "operating_point": self.operating_point,
            "bench": self.bench.to_dict(),
        })
        return out

    def summary(self) -> dict:
        """The check as a dict (what ``linearize --json`` prints): :meth:`to_dict`."""
        return self.to_dict()

    def to_frame(self):
        """One row per coefficient: the formula's value, both Jacobians' and their relative differences."""
        import pandas as pd

        rd = self.relative_differences
        return pd.DataFrame([{"coefficient": k, **{m: self.coefficients[m][k] for m in MODEL_KEYS},
                              "secant_jacobian_rel": rd["secant_jacobian"][k],
                              "iso_jacobian_rel": rd["iso_jacobian"][k]}
                             for k in COEFFICIENT_NAMES])

    def plot(self):
        """Bode magnitude and phase of ``V_ref -> F_e`` for the three models (Figs. 2-3's overlay)."""
        from .freqresp import bode_overlay

        # the plant's V_ref -> F_e (LoopModel.plant: V_ref -> (F_e, V_fb))
        return bode_overlay({name: lm.plant[0, 0] for name, lm in self.loops.items()},
                            title=f"{self.bench.name}: V_ref -> F_e, the secant model's three forms")

    def table(self) -> str:
        lines = [f"{'coefficient':<10} {'(a) formula':>14} {'(b) secant Jac':>14} {'(c) ISO Jac':>14} "
                 f"{'(b)/(a)-1':>11} {'(c)/(a)-1':>11}"]
        for k in COEFFICIENT_NAMES:
            a, b, c = (self.coefficients[m][k] for m in MODEL_KEYS)
            rd = self.relative_differences
            lines.append(f"{k:<10} {a:>14.6g} {b:>14.6g} {c:>14.6g} {rd['secant_jacobian'][k]:>11.2e} "
                         f"{rd['iso_jacobian'][k]:>11.2e}")
        lines.append("")
        for m, d in self.models.items():
            poles = ", ".join(f"{p[0]:.4g}{p[1]:+.4g}j" for p in d["poles"])
            zeros = ", ".join(f"{z[0]:.4g}{z[1]:+.4g}j" for z in d["zeros"]) or "none"
            lines.append(f"{m}: V_ref -> F_e static gain {d['static_gain']:.6g} N/V; poles {poles}; zeros {zeros}")
        lines.append("")
        for pair, d in self.max_differences.items():
            lines.append(f"{pair}: max |dmag| {d['plant_mag_db']:.3g} dB, max |dphase| {d['plant_phase_deg']:.3g} deg "
                         f"(plant); closed loop {d['closed_loop_mag_db']:.3g} dB, {d['closed_loop_phase_deg']:.3g} deg "
                         "over 0.1-1000 rad/s")
        lines.append("")
        lines.extend(self.findings or ["(a) and (b) agree: no slip in the hand algebra at this point"])
        if self.disturbance:
            d = self.disturbance
            lines.append(f"disturbance rod speed -> F_e: hand form vs secant Jacobian (speed and acceleration terms) "
                         f"max rel. diff {d['speed_terms_max_rel_diff']:.2e}; the Jacobian's position term, "
                         f"{d['position_term_max_rel_size']:.3g} of the speed terms at most, comes from the drift")
        return "\n".join(lines)


def secant_check(bench: Bench, omega=None) -> SecantCheck:
    """Run the three-way check at the paper's operating point of ``bench``.

    All three models are taken under the assumptions of Section IV (``n = 1``, friction off, a
    leak-free valve: :func:`~pneuforce.analysis.operating.linear_model_bench`), so that a difference
    between (a) and (b) can only be the hand algebra's.

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> secant_check(load_bench("bertolino2025")).findings
    []
    """
    w = np.logspace(-1, 3, 400) if omega is None else np.asarray(omega, float)
    # all three under Section IV's assumptions (n = 1, no friction, no leakage): like with like
    lb = linear_model_bench(bench)
    loops = {k: loop_model(lb, m) for k, m in MODEL_KEYS.items()}
    coeffs = {k: lm.coefficients.to_dict() for k, lm in loops.items()}
    ref = coeffs["secant_formula"]
    rel = {k: {c: (coeffs[k][c] / ref[c] - 1.0) for c in COEFFICIENT_NAMES}
           for k in ("secant_jacobian", "iso_jacobian")}
    findings = [
        f"{c}: formula (a) = {ref[c]:.10g}, secant Jacobian (b) = {coeffs['secant_jacobian'][c]:.10g} "
        f"(relative difference {rel['secant_jacobian'][c]:.2e} > {AGREEMENT_RTOL:g})"
        for c in COEFFICIENT_NAMES if abs(rel["secant_jacobian"][c]) > AGREEMENT_RTOL
    ]
    models = {k: _describe(_plant_tf(lm)) for k, lm in loops.items()}
    bode = {k: (bode_data(_plant_tf(lm), w), bode_data(lm.T, w)) for k, lm in loops.items()}
    maxd = {}
    for a, b in (("secant_formula", "secant_jacobian"), ("secant_formula", "iso_jacobian"),
                 ("secant_jacobian", "iso_jacobian")):
        (pm_a, pp_a), (tm_a, tp_a) = bode[a]
        (pm_b, pp_b), (tm_b, tp_b) = bode[b]
        maxd[f"{a} vs {b}"] = {
            "plant_mag_db": float(np.max(np.abs(pm_a - pm_b))),
            "plant_phase_deg": float(np.max(np.abs(pp_a - pp_b))),
            "closed_loop_mag_db": float(np.max(np.abs(tm_a - tm_b))),
            "closed_loop_phase_deg": float(np.max(np.abs(tp_a - tp_b))),
        }
    disturbance = _disturbance_check(loops["secant_formula"], loops["secant_jacobian"], w)
    pt = loops["iso_jacobian"].point
    op = pt.to_dict()
    op.update({"P10_Pa": bench.P_10, "P20_Pa": bench.P_20, "C0_m3_per_s_Pa": bench.C_0, "x_rod_m": 0.0,
               "n_linear_model": 1.0, "friction": "off"})
    return SecantCheck(coeffs, rel, models, maxd, findings, op, pt.bench, loops, disturbance)


def _disturbance_check(secant: LoopModel, secant_jac: LoopModel, w) -> dict:
    """The disturbance rod speed -> F_e of the paper's model against the secant plant's Jacobian.

    The Jacobian's rod-speed and acceleration columns reproduce the hand-derived disturbance; its
    rod-position column adds a term the hand derivation cannot have: at the paper's point the valve
    still passes G10, and a change of chamber volume changes ``R T G10 / V``. It vanishes at an
    equilibrium.
    """
    pt = secant_jac.point
    lin = linearize(pt.plant, pt, inputs=["V_ref", "x_rod", "v_rod", "a_rod"], outputs=["F_e"])
    gv, ga, gx = (lin.transfer_function("F_e", k) for k in ("v_rod", "a_rod", "x_rod"))
    hand = np.array([complex(secant.disturbance(1j * x)) for x in w])
    speed = np.array([complex(gv(1j * x)) + 1j * x * complex(ga(1j * x)) for x in w])
    pos = np.array([complex(gx(1j * x)) / (1j * x) for x in w])
    return {
        "speed_terms_max_rel_diff": float(np.max(np.abs(hand / speed - 1.0))),
        "position_term_max_rel_size": float(np.max(np.abs(pos / speed))),
        "note": "the Jacobian adds a rod-position term R T G10 d(1/V)/dx from the drift at the paper's point",
    }
