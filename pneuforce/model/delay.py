"""The loop delay ``exp(-s tau_d)`` as a Pade approximant: the one definition every consumer uses.

The nonlinear plant integrates the state-space realization (:func:`pade_realization`); the linear
loops (:mod:`pneuforce.analysis.fig4`) use the transfer-function coefficients
(:func:`pade_tf_coefficients`). Both come from the same coefficients :func:`pade_coefficients`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["pade_coefficients", "pade_realization", "pade_tf_coefficients"]


def pade_coefficients(order: int) -> np.ndarray:
    """Ascending coefficients ``c_k`` of ``p(sigma)`` in the Pade approximant ``p(-sigma)/p(sigma)`` of ``exp(-sigma)``.

    ``c_k = (2n-k)! n! / ((2n)! k! (n-k)!)``, ``n = order``.

    Examples
    --------
    >>> pade_coefficients(1).tolist()   # (1 - s/2)/(1 + s/2)
    [1.0, 0.5]
    """
    n = order
    return np.array([math.factorial(2 * n - k) * math.factorial(n)
                     / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k)) for k in range(n + 1)])


def pade_tf_coefficients(tau, order: int) -> tuple[list, list]:
    """``(num, den)`` in ascending powers of ``s`` of the approximant of ``exp(-s tau)``.

    ``tau`` may be a float or a CasADi symbol; order 0 gives ``(1, 1)``.
    """
    if order == 0:
        return [1.0], [1.0]
    c = pade_coefficients(order)
    num = [(-1) ** k * c[k] * tau**k for k in range(order + 1)]
    den = [c[k] * tau**k for k in range(order + 1)]
    return num, den


def pade_realization(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space ``(A, B, C, D)`` of the ``[order/order]`` Pade approximant of ``exp(-sigma)``.

    ``sigma = s tau`` is the Laplace variable in units of the delay, so the realization
    in time is ``dx/dt = (A x + B u)/tau``, ``y = C x + D u`` and its states are of the
    order of the input. Controllable canonical form of ``p(-sigma)/p(sigma)``.
    """
    n = order
    c = pade_coefficients(n)
    den = c / c[n]  # monic, ascending powers
    num = np.array([(-1) ** k * ck for k, ck in enumerate(c)]) / c[n]
    D = np.array([[num[n]]])
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[:n]
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    Cm = (num[:n] - num[n] * den[:n]).reshape(1, n)
    return A, B, Cm, D
