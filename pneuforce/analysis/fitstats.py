"""Statistics of a least-squares fit to recordings: how good it is, and how far its intervals can be trusted.

The normalised fit of a channel (:func:`fit_percent`), the relative offset of a Gauss-Newton point (Bates and
Watts, the calibration's stopping rule, docs/calibration.md R3), the lack-of-fit test of a channel's residuals and
the robust (sandwich) covariance of the estimates (docs/calibration.md R7). Plain numpy and scipy on residuals and
Jacobians: :mod:`pneuforce.analysis.calibrate` computes those, this module judges them.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["gauss_newton_statistics", "identifiability", "describe_direction", "WEAK_RATIO", "WEAK_STD",
           "fit_percent", "relative_offset", "lack_of_fit", "sandwich_covariance", "LJUNG_BOX_LAGS", "LACK_OF_FIT_P",
           "LACK_OF_FIT_RMS", "LACK_OF_FIT_QUIET", "SANDWICH_LAGS"]

#: a direction of the scaled sensitivities this much weaker than the strongest is not identified
WEAK_RATIO = 1e-5
#: nor is one whose combination the data know no better than this (one standard deviation, relative)
WEAK_STD = 0.5



#: the lack-of-fit test (docs/calibration.md R7): lags of the Ljung-Box statistic, and the thresholds that flag a
#: channel: whiteness rejected at this p-value, or a residual RMS this many times the channel's noise
LJUNG_BOX_LAGS = 20
LACK_OF_FIT_P = 1e-3
LACK_OF_FIT_RMS = 1.2
#: below this residual RMS over the noise, coloured residuals are not flagged (see :func:`lack_of_fit`)
LACK_OF_FIT_QUIET = 0.5


def lack_of_fit(residual, sigma: float, lags: int = LJUNG_BOX_LAGS) -> dict:
    """How well one channel's residuals (data minus model, NaN left out) look like the noise the fit assumes:
    their RMS over the channel's noise ``sigma``, and Ljung and Box's portmanteau statistic
    ``Q = n (n + 2) sum_k rho_k^2 / (n - k)`` over ``lags`` autocorrelations, chi-square with ``lags`` degrees of
    freedom for white residuals (its p-value by scipy). Flagged when white noise is rejected at
    :data:`LACK_OF_FIT_P` with an RMS above :data:`LACK_OF_FIT_QUIET` times ``sigma``, or the RMS exceeds
    :data:`LACK_OF_FIT_RMS` times ``sigma``."""
    from scipy.stats import chi2

    r = np.asarray(residual, float)
    r = r[np.isfinite(r)]
    n = r.size
    rms = float(np.sqrt(np.mean(r**2))) if n else float("nan")
    e = r - r.mean()
    den = float(np.dot(e, e))
    lags = int(min(lags, max(n - 2, 1)))
    rho = np.array([np.dot(e[:-k], e[k:]) / den for k in range(1, lags + 1)]) if den > 0 else np.zeros(lags)
    Q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    p = float(chi2.sf(Q, lags))
    ratio = rms / sigma if sigma > 0 else float("inf")
    # residuals far below the noise the weights assume (noise-free data, an over-estimated noise) make the intervals
    # wider than the data need, not narrower: their colour is then the integration's, and is not flagged
    return {"rms": rms, "rms_over_noise": float(ratio), "ljung_box_Q": Q, "lags": lags, "p_value": p,
            "flagged": bool((p < LACK_OF_FIT_P and ratio > LACK_OF_FIT_QUIET) or ratio > LACK_OF_FIT_RMS)}


#: lags of the Newey-West weight of the robust covariance (docs/calibration.md R7): 50 samples, about the
#: closed loop's settling time at 1 kHz, over which a model error keeps its residuals correlated
SANDWICH_LAGS = 50


def sandwich_covariance(J, r, blocks, n_prior: int = 0, lags: int = SANDWICH_LAGS) -> np.ndarray:
    """The covariance of least-squares estimates that stays honest when the residuals are correlated or not the
    assumed noise: ``A+ B A+`` with ``A = J'J`` and ``B`` the Newey-West (Bartlett-weighted, ``lags``) long-run
    covariance of the scores ``g_t = J_t r_t`` within each block of consecutive residuals of one channel of one
    recording (``blocks``: row ranges), the last ``n_prior`` rows (Gaussian priors) counted as independent. For
    white residuals of variance ``s^2`` it tends to the Gauss-Newton ``s^2 (J'J)^-1``."""
    J = np.asarray(J, float)
    r = np.asarray(r, float)
    N = J.shape[1]
    B = np.zeros((N, N))
    for lo, hi in blocks:
        g = J[lo:hi] * r[lo:hi, None]
        B += g.T @ g
        for lag in range(1, min(lags, hi - lo - 1) + 1):
            w = 1.0 - lag / (lags + 1.0)
            G = g[lag:].T @ g[:-lag]
            B += w * (G + G.T)
    if n_prior:
        Jp = J[-n_prior:]
        B += Jp.T @ Jp
    _, S, Vt = np.linalg.svd(J, full_matrices=False)
    with np.errstate(divide="ignore"):
        inv = np.where(S > S[0] * 1e-14, 1.0 / S**2, 0.0)
    A_inv = (Vt.T * inv) @ Vt
    return A_inv @ B @ A_inv


def fit_percent(y, yhat) -> float:
    """The normalised fit ``100 (1 - |y - yhat| / |y - mean y|)`` [%] (100: exact; 0: no better than the mean)."""
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    ok = np.isfinite(y) & np.isfinite(yhat)
    den = np.linalg.norm(y[ok] - y[ok].mean())
    return float(100.0 * (1.0 - np.linalg.norm(y[ok] - yhat[ok]) / den)) if den > 0 else float("nan")


def relative_offset(r: np.ndarray, J: np.ndarray) -> float:
    """Bates and Watts' relative offset ``sqrt(|Q1' r|^2 / p) / sqrt(|Q2' r|^2 / (m - p))``, ``Q1`` spanning the
    Jacobian's ``p`` columns: the Gauss-Newton step left over the radius of the confidence region."""
    Q, _ = np.linalg.qr(J)
    q1 = Q.T @ r
    rest = max(float(r @ r - q1 @ q1), 1e-300)
    p = J.shape[1]
    return math.sqrt(float(q1 @ q1) / p) / math.sqrt(rest / max(r.size - p, 1))


def gauss_newton_statistics(J, r, th, m_data: int, scale) -> dict:
    """Gauss-Newton statistics at the fit: the noise variance ``s2`` from the data's residuals, standard errors
    [SI] (``inf`` where the Jacobian is rank deficient), the correlation, Student's 97.5 % quantile ``tq``."""
    from scipy.stats import t as student

    N = th.size
    dof = max(m_data - N, 1)
    s2 = float(np.sum(r[:m_data] ** 2)) / dof
    _, S, Vt = np.linalg.svd(J, full_matrices=False)
    with np.errstate(divide="ignore"):
        inv = np.where(S > S[0] * 1e-14, 1.0 / S**2, 0.0)
    cov_th = s2 * (Vt.T * inv) @ Vt
    se_all = np.sqrt(np.maximum(np.diag(cov_th), 0.0)) * scale
    se_all = np.where(np.isfinite(se_all), se_all, np.inf)
    if S.size < N:
        se_all[:] = np.inf
    d = np.sqrt(np.maximum(np.diag(cov_th), 1e-300))
    return {"s2": s2, "se": se_all, "corr": cov_th / np.outer(d, d), "tq": float(student.ppf(0.975, dof))}


def identifiability(J, th, s2: float, all_names: list, names: list):
    """The weak directions of the relative sensitivities (theta is value / initial): ``(weak, identifiable,
    Jrel)``, a parameter unidentifiable when it weighs more than 0.3 in a weak direction."""
    Jrel = J * th[None, :]
    _, Sr, Vr = np.linalg.svd(Jrel, full_matrices=False)
    weak, flagged = [], set()
    for i, sv in enumerate(Sr):
        rel_std = math.sqrt(s2) / sv if sv > 0 else math.inf
        if sv < WEAK_RATIO * Sr[0] or rel_std > WEAK_STD:
            v = Vr[i] / np.max(np.abs(Vr[i])) * np.sign(Vr[i][np.argmax(np.abs(Vr[i]))])
            combo = {all_names[j]: round(float(v[j]), 4) for j in range(len(all_names)) if abs(v[j]) > 0.05}
            flagged.update(k for k, c in combo.items() if abs(c) > 0.3)
            weak.append({"singular_value_ratio": float(sv / Sr[0]), "relative_std": rel_std, "combination": combo,
                         "meaning": describe_direction(combo)})
    return weak, {k: k not in flagged for k in names}, Jrel


def describe_direction(combo: dict) -> str:
    """A weak direction in words: a parameter without effect, a product or a ratio, or the combination."""
    keys = list(combo)
    if len(keys) == 1:
        return f"{keys[0]} has no effect on the recorded channels"
    if len(keys) == 2:
        a, b = keys
        ca_, cb = combo[a], combo[b]
        if abs(abs(ca_) - abs(cb)) < 0.1:
            return (f"only {a}*{b} is seen (they enter as a product)" if ca_ * cb < 0
                    else f"only {a}/{b} is seen (they enter as a ratio)")
    terms = " ".join(f"{c:+.2f} d{k}/{k}" for k, c in combo.items())
    return f"the data cannot tell {terms} from zero"
