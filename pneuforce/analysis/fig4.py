"""The force loop of Fig. 4, written once as coefficient formulas.

Each block is a pair ``(num, den)`` of coefficient lists in *ascending* powers of ``s``; the
formulas hold on floats and on CasADi symbols alike, so the same lines give

* the python-control transfer functions of the secant model (:mod:`pneuforce.analysis.secant`,
  :mod:`pneuforce.analysis.loop`),
* the loop frequency response for vectorised margins (:mod:`pneuforce.control.tuning`),
* the CasADi expressions whose derivatives are the AD sensitivities
  (:mod:`pneuforce.analysis.sensitivity`).

Blocks (Fig. 4): servovalve ``V_ref -> C`` (Eq. 8), actuator ``C -> F_e`` (Eqs. 22-25, from the
coefficients ``K_f, tau, sigma_A, xi_A``), force sensor ``F_e -> V_fb``, the PI
(:func:`pneuforce.model.pi.pi_tf_coefficients`) and the loop delay
(:func:`pneuforce.model.delay.pade_tf_coefficients`). The loop is broken at the valve input:
``L = PI D valve actuator sensor``; the closed loop is ``T = F_e/F_set = K_tf PI D valve actuator/(1 + L)``.
"""

from __future__ import annotations

import numpy as np

from ..model.delay import pade_tf_coefficients
from ..model.pi import pi_tf_coefficients

__all__ = ["FORWARD", "valve_block", "actuator_block", "sensor_block", "loop_blocks",
           "loop_response_jw", "closed_loop_jw", "closed_loop_complex", "block_jw", "polyval_jw", "to_tf", "cmul",
           "cdiv"]


def polyval_jw(coeffs, w):
    """``(Re, Im)`` of ``sum_k c_k (j w)^k``: numpy arrays or CasADi expressions (no complex type needed)."""
    re, im = 0.0, 0.0
    for k, c in enumerate(coeffs):
        term = c * w**k
        r = k % 4
        if r == 0:
            re = re + term
        elif r == 1:
            im = im + term
        elif r == 2:
            re = re - term
        else:
            im = im - term
    return re, im


def valve_block(k_v, sigma_n, xi_n):
    """Eq. (8): ``k_v sigma_n^2/(s^2 + 2 xi_n sigma_n s + sigma_n^2)``, ``V_ref -> C``."""
    return [k_v * sigma_n**2], [sigma_n**2, 2.0 * xi_n * sigma_n, 1.0]


def actuator_block(K_f, k_v, tau, sigma_A, xi_A):
    """Eqs. (22)-(25): ``(K_f/k_v)(tau s + 1)/(s^2/sigma_A^2 + 2 xi_A s/sigma_A + 1)``, ``C -> F_e``."""
    g = K_f / k_v
    return [g, g * tau], [1.0, 2.0 * xi_A / sigma_A, 1.0 / sigma_A**2]


def sensor_block(K_tf, sigma_R, xi_R):
    """Load cell and conditioning: ``K_tf sigma_R^2/(s^2 + 2 xi_R sigma_R s + sigma_R^2)``, ``F_e -> V_fb``."""
    return [K_tf * sigma_R**2], [sigma_R**2, 2.0 * xi_R * sigma_R, 1.0]


def loop_blocks(q, coeffs, pade_order: int) -> dict:
    """Every block of Fig. 4 from bench values ``q`` (a mapping of floats or symbols) and the actuator
    coefficients ``coeffs`` (a mapping with ``K_f, tau, sigma_A, xi_A``)."""
    k_v = q["C_max"] / q["V_max"]
    return {
        "pi": pi_tf_coefficients(q["K_p"], q["K_i"]),
        "delay": pade_tf_coefficients(q["tau_d"], pade_order),
        "valve": valve_block(k_v, q["sigma_n"], q["xi_n"]),
        "actuator": actuator_block(coeffs["K_f"], k_v, coeffs["tau"], coeffs["sigma_A"], coeffs["xi_A"]),
        "sensor": sensor_block(q["K_tf"], q["sigma_R"], q["xi_R"]),
    }


#: the blocks between the error and the force, in order; the sensor closes the loop
FORWARD = ("pi", "delay", "valve", "actuator")


def cmul(a, b):
    """``a b`` of two ``(Re, Im)`` pairs (floats, arrays or CasADi expressions: CasADi has no complex type)."""
    return a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]


def cdiv(a, b):
    """``a / b`` of two ``(Re, Im)`` pairs."""
    d = b[0] ** 2 + b[1] ** 2
    return (a[0] * b[0] + a[1] * b[1]) / d, (a[1] * b[0] - a[0] * b[1]) / d


def block_jw(block, w):
    """``(Re, Im)`` of one block at ``s = j w`` (numpy arrays or CasADi expressions)."""
    return cdiv(polyval_jw(block[0], w), polyval_jw(block[1], w))


def loop_response_jw(blocks: dict, K_tf, w) -> dict:
    """``{"L": (Re, Im), "T": (Re, Im)}`` of the loop at ``s = j w``, block by block.

    ``forward`` is ``PI D valve actuator`` (error [V] -> F_e [N]), ``L`` adds the sensor and
    ``T = K_tf forward/(1 + L)``, evaluated as a product of the blocks' responses (better conditioned than the
    expanded polynomials); floats, numpy arrays or CasADi expressions.
    """
    fwd = (1.0, 0.0)
    for n in FORWARD:
        fwd = cmul(fwd, block_jw(blocks[n], w))
    L = cmul(fwd, block_jw(blocks["sensor"], w))
    return {"L": L, "T": closed_loop_jw(K_tf, fwd, L)}


def closed_loop_jw(K_tf, forward, L):
    """The closed loop ``T = K_tf forward/(1 + L)`` at one or more frequencies: the one home of this rule.

    ``forward`` (error [V] -> F_e [N]) and ``L`` are either complex numpy arrays (broadcast together, as the
    tuner's grid of gains uses them) or ``(Re, Im)`` pairs of floats, arrays or CasADi expressions (the
    symbolic Fig. 4 check). ``LoopModel.T`` is the same loop as a python-control state space; a test holds
    the two to 1e-12 (docs/controllers.md K1).
    """
    if isinstance(forward, tuple):
        return cdiv((K_tf * forward[0], K_tf * forward[1]), (1.0 + L[0], L[1]))
    return closed_loop_complex(K_tf, forward, L)


def closed_loop_complex(K_tf, forward, L):
    """:func:`closed_loop_jw` on complex numbers or arrays (also compiled as it is by
    :mod:`pneuforce.analysis.loopgrid`)."""
    return K_tf * forward / (1.0 + L)


def to_tf(block, **kw):
    """A python-control transfer function from an ascending ``(num, den)`` of floats."""
    import control

    num, den = (np.trim_zeros(np.asarray(c, float)[::-1], "f") for c in block)
    return control.tf(num, den, **kw)
