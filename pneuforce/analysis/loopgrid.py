"""Many loops on one frequency grid in one compiled pass (docs/robustness.md RB2).

A Monte Carlo of the margins evaluates thousands of loops ``L = C_PI D_delay G_fb`` on a few hundred
frequencies. In numpy every step of that (the modal sums, the PI and delay responses, the product, the
closed loop, log-magnitude, phase and its unwrapping, ``|S|``) is a pass over a cases x frequencies array with a
temporary of its own; the margins' cost was those passes, not their arithmetic. Here they are one loop per case
and frequency, compiled by numba (the field's compiler for numeric Python loops; nothing in this module is
physics: the plant's part arrives as :func:`~pneuforce.analysis.freqresp.modal_form`'s poles and residues, the
PI's and delay's as the coefficient blocks of :func:`~pneuforce.model.pi.pi_tf_coefficients` and
:func:`~pneuforce.model.delay.pade_tf_coefficients`, and the closed loop is
:func:`~pneuforce.analysis.fig4.closed_loop_jw`'s own rule compiled from its source).

What comes out is what the margins' crossing rule and peak search read
(:func:`~pneuforce.analysis.freqresp.margins_from_curves`): ``log|L|``, the phase of ``L`` unwrapped as numpy's
``unwrap`` does it, ``20 log10 |T|``, ``|S|`` and ``|S - 1/2|`` (the disk margin's). A test holds the curves to
the numpy evaluation to 1e-12 (tests/test_robust.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .fig4 import closed_loop_complex

__all__ = ["loop_curves", "factor_blocks"]

_closed_loop = njit(cache=True, nogil=True)(closed_loop_complex)
#: ``20 log10 |z| = _DB ln |z|^2`` (libm's log10 cost a quarter of the pass)
_DB = 10.0 / math.log(10.0)


@njit(cache=True, nogil=True, inline="always")
def _horner(c, i, s):
    """``sum_k c[i, k] s^k`` of row ``i``'s ascending coefficients."""
    v = complex(c[i, c.shape[1] - 1])
    for k in range(c.shape[1] - 2, -1, -1):
        v = v * s + c[i, k]
    return v


@njit(cache=True, nogil=True, inline="always")
def _inv(z):
    """``1/z`` with one real division (numba's complex division guards against overflow that cannot occur here:
    ``z`` is a frequency point less a pole)."""
    d = 1.0 / (z.real * z.real + z.imag * z.imag)
    return complex(z.real * d, -z.imag * d)


@njit(cache=True, nogil=True, inline="always")
def _abs2(z):
    return z.real * z.real + z.imag * z.imag


@njit(cache=True, nogil=True)
def _point(i, s, g_f, g_fb, pin, pid, dn, dd, K_tf):
    """One case at one frequency: ``(ln|L|, arg L, 20 log10|T|, |S|, |S - 1/2|)``."""
    f = _horner(pin, i, s) * _inv(_horner(pid, i, s)) * (_horner(dn, i, s) * _inv(_horner(dd, i, s)))
    L = f * g_fb
    T = _closed_loop(K_tf[i], f * g_f, L)
    S = _inv(1.0 + L)
    return (0.5 * math.log(_abs2(L)), math.atan2(L.imag, L.real), _DB * math.log(_abs2(T)),
            math.sqrt(_abs2(S)), math.sqrt(_abs2(S - 0.5)))


@njit(cache=True, nogil=True)
def _unwrap(d):
    """numpy's ``unwrap`` correction of one step ``d`` of the phase: none below pi, else the step brought into
    [-pi, pi) (+pi kept for a positive step of exactly pi) less the step."""
    if abs(d) < np.pi:
        return 0.0
    dm = (d + np.pi) % (2.0 * np.pi) - np.pi
    if dm == -np.pi and d > 0:
        dm = np.pi
    return dm - d


@njit(cache=True, nogil=True)
def _modal_pass(rows, lam, res, D, w, pin, pid, dn, dd, K_tf, lmag, ph, tdb, s_abs, sh_abs):
    n = lam.shape[1]
    for i in rows:
        prev, acc = 0.0, 0.0
        for p in range(w.size):
            s = 1j * w[p]
            g_f, g_fb = complex(D[i, 0]), complex(D[i, 1])
            for j in range(n):
                q = _inv(s - lam[i, j])
                g_f += res[i, 0, j] * q
                g_fb += res[i, 1, j] * q
            lm, a, td, sa, sh = _point(i, s, g_f, g_fb, pin, pid, dn, dd, K_tf)
            if p > 0:
                acc += _unwrap(a - prev)
            lmag[i, p], ph[i, p], tdb[i, p], s_abs[i, p], sh_abs[i, p] = lm, a + acc, td, sa, sh
            prev = a


@njit(cache=True, nogil=True)
def _response_pass(rows, G, w, pin, pid, dn, dd, K_tf, lmag, ph, tdb, s_abs, sh_abs):
    for r in range(rows.size):
        i = rows[r]
        prev, acc = 0.0, 0.0
        for p in range(w.size):
            lm, a, td, sa, sh = _point(i, 1j * w[p], G[r, 0, p], G[r, 1, p], pin, pid, dn, dd, K_tf)
            if p > 0:
                acc += _unwrap(a - prev)
            lmag[i, p], ph[i, p], tdb[i, p], s_abs[i, p], sh_abs[i, p] = lm, a + acc, td, sa, sh
            prev = a


def _stack(coeffs, n: int, width: int) -> np.ndarray:
    """Ascending coefficients (floats or per-case arrays) as an (n, width) array, zeros above the last."""
    out = np.zeros((n, width))
    for k, c in enumerate(coeffs):
        out[:, k] = c
    return out


def factor_blocks(m: dict) -> tuple[np.ndarray, ...]:
    """The PI's and the delay's ``(num, den)`` per case as (cases, width) arrays of ascending coefficients, from
    their one home each; cases of different Pade orders padded with zeros (the same polynomials)."""
    from ..model.delay import pade_tf_coefficients
    from ..model.pi import pi_tf_coefficients

    kp, ki = np.asarray(m["K_p"], float), np.asarray(m["K_i"], float)
    tau, pade = np.asarray(m["tau_d"], float), np.asarray(m["pade"]).astype(int)
    n = kp.size
    pin, pid = (_stack(c, n, 2) for c in pi_tf_coefficients(kp, ki))
    width = int(pade.max(initial=0)) + 1
    dn, dd = np.zeros((n, width)), np.zeros((n, width))
    for order in np.unique(pade):
        sel = pade == order
        num, den = pade_tf_coefficients(tau[sel], int(order))
        dn[sel], dd[sel] = _stack(num, int(sel.sum()), width), _stack(den, int(sel.sum()), width)
    return pin, pid, dn, dd


def loop_curves(form: dict, m: dict, w) -> dict[str, np.ndarray]:
    """``lmag`` (``ln|L|``), ``ph`` (unwrapped phase of ``L`` [rad]), ``tdb`` (``20 log10|T|``), ``s_abs``
    (``|S|``) and ``sh_abs`` (``|S - 1/2|``), each (cases, frequencies), of the loops whose plant is
    :func:`~pneuforce.analysis.freqresp.modal_form`'s ``form`` (outputs ``[F_e, V_fb]``) and whose PI, delay and
    sensor gain are ``m``'s (:func:`~pneuforce.analysis.robust.loop_matrices`' entries, stacked). Cases whose
    eigenvectors are ill-conditioned (``form["good"]`` false) take the direct solves of
    :func:`~pneuforce.analysis.freqresp.modal_grid` for their plant response, then the same pass."""
    from .freqresp import modal_grid

    w = np.ascontiguousarray(w, float)
    n = form["lam"].shape[0]
    pin, pid, dn, dd = factor_blocks(m)
    K_tf = np.broadcast_to(np.asarray(m["K_tf"], float), (n,)).copy()
    curves = {k: np.empty((n, w.size)) for k in ("lmag", "ph", "tdb", "s_abs", "sh_abs")}
    out = tuple(curves[k] for k in ("lmag", "ph", "tdb", "s_abs", "sh_abs"))
    good = np.asarray(form["good"], bool)
    if good.any():
        args = (np.ascontiguousarray(form["lam"], complex), np.ascontiguousarray(form["res"], complex),
                np.ascontiguousarray(form["D"], float), w, pin, pid, dn, dd, K_tf, *out)
        _on_threads(lambda rows: _modal_pass(rows, *args), np.flatnonzero(good))
    if not good.all():
        bad = np.flatnonzero(~good)
        sub = {k: form[k][bad] for k in ("lam", "res", "D", "good", "A", "B", "C")}
        G = np.ascontiguousarray(modal_grid(sub, 1j * w))
        _response_pass(bad, G, w, pin, pid, dn, dd, K_tf, *out)
    return curves


#: below this many cases a second thread costs more than it saves
_THREAD_MIN = 200


def _on_threads(run, rows) -> None:
    """``run`` over ``rows`` split in two halves on two threads (the passes release the GIL and write disjoint
    rows); one call below :data:`_THREAD_MIN` rows or on a one-core machine. Plain threads rather than numba's
    ``parallel=True``: its default threading layer aborts the process when two threads enter a parallel region at
    once, and the design page and Dask workers call from threads."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    if rows.size < _THREAD_MIN or (os.cpu_count() or 1) < 2:
        run(rows)
        return
    halves = np.array_split(rows, 2)
    with ThreadPoolExecutor(max_workers=2) as pool:
        for f in [pool.submit(run, h) for h in halves]:
            f.result()
