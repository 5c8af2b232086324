"""The MPC's loop at its sampling rate: the margins of its unconstrained law (docs/controllers.md K2).

A constrained MPC has no transfer function, but while no limit is active it is a fixed linear controller: the
steady-state Kalman filter of :class:`~pneuforce.control.mpc.KalmanEstimator` (measurement update, then the
time update with the applied command) and the first move of the unconstrained finite-horizon solution
(:func:`~pneuforce.control.mpc.lq_first_move`, linear in the estimate, the disturbances and the previous
command). Written as a discrete state space from the measurements ``(F_m, P1, P2)`` to the valve command and put
in series with the MPC's own ZOH model of the plant, it gives the loop broken at the valve input, whose margins
and closed-loop poles say whether the MPC, away from its limits, keeps the loop stable at ``Ts`` and how far from
the edge. The command reaches the valve the bench's loop delay after the sample, as in the runner's loop: the plant
is the MPC's continuous model behind the hold with that delay (:func:`~pneuforce.analysis.loop.zoh_delayed`), and
stability is the toolkit's one rule for sampled loops (:func:`~pneuforce.analysis.loop.sampled_stability`).
"""

from __future__ import annotations

import math

import control
import numpy as np

from ..analysis.freqresp import loop_margins
from ..analysis.loop import sampled_stability
from .mpc import DiscreteModel, KalmanEstimator, MPCSettings, lq_first_move

__all__ = ["unconstrained_controller", "mpc_loop", "mpc_margins", "mpc_loop_check"]


def _first_move_gains(m: DiscreteModel, s: MPCSettings):
    """``(K_x, K_d, K_u)``: the unconstrained first move ``u = K_x x + K_d d + K_u u_prev`` for a zero reference
    deviation, read column by column from :func:`lq_first_move` (exact: the move is linear in each)."""
    n, N = m.A.shape[0], s.N
    zero_r = np.zeros(N)
    base = lq_first_move(m, s, np.zeros(n), np.zeros(2), zero_r, 0.0)[0]
    K_x = np.array([lq_first_move(m, s, e, np.zeros(2), zero_r, 0.0)[0] - base for e in np.eye(n)])
    K_d = np.array([lq_first_move(m, s, np.zeros(n), e, zero_r, 0.0)[0] - base for e in np.eye(2)])
    K_u = lq_first_move(m, s, np.zeros(n), np.zeros(2), zero_r, 1.0)[0] - base
    return K_x, K_d, K_u


def unconstrained_controller(m: DiscreteModel, s: MPCSettings) -> control.StateSpace:
    """The MPC away from its limits as a discrete state space, measurements ``y`` (scaled: kN, bar) -> command
    ``u`` (``V/V_max`` deviation), states ``[prior estimate (n + 2); previous command]``.

    Per sample: ``x_post = x_prior + L (y - C_a x_prior)``, ``u = K [x_post] + K_u u_prev``, ``x_prior+ = A_a
    x_post + B_a u``: the runner's order (update, solve, apply, predict), with a still rod.
    """
    kf = KalmanEstimator(m, s)
    K_x, K_d, K_u = _first_move_gains(m, s)
    K = np.concatenate([K_x, K_d])[None, :]
    na = kf.Aa.shape[0]
    M = np.eye(na) - kf.L @ kf.Ca  # x_post = M x_prior + L y
    Ba = kf.Ba[:, None]
    Ku = np.array([[K_u]])
    C_c = np.hstack([K @ M, Ku])
    D_c = K @ kf.L
    A_c = np.block([[kf.Aa @ M + Ba @ (K @ M), Ba * K_u], [K @ M, Ku]])
    B_c = np.vstack([kf.Aa @ kf.L + Ba @ D_c, D_c])
    return control.ss(A_c, B_c, C_c, D_c, m.Ts)


def mpc_loop(m: DiscreteModel, s: MPCSettings, plant: DiscreteModel | None = None) -> control.StateSpace:
    """The loop broken at the valve input, ``L(z) = -K(z) G(z)`` (negative-feedback convention: the closed loop
    is stable when ``1 + L`` has its zeros inside the unit circle), with ``G`` the ZOH model ``plant`` (default:
    the MPC's own model ``m``) from the command to the measurements."""
    g = plant if plant is not None else m
    return -control.series(g.delayed_plant(), unconstrained_controller(m, s))


def mpc_margins(m: DiscreteModel, s: MPCSettings, plant: DiscreteModel | None = None) -> dict:
    """Margins of :func:`mpc_loop` on a grid to just below ``pi/Ts`` and the closed loop's largest pole modulus
    (``stable`` when below 1)."""
    L = mpc_loop(m, s, plant)
    w = np.logspace(-2, np.log10(0.999 * math.pi / m.Ts), 4000)
    out = loop_margins(L, w).to_dict()
    g = plant if plant is not None else m
    st = sampled_stability(L, g.delayed_plant().A)
    return {**out, "Ts_s": m.Ts, "N": s.N, "delay_s": float(g.bench.tau_d), **st}


def mpc_loop_check(m: DiscreteModel, s: MPCSettings) -> tuple[dict, list[str]]:
    """:func:`mpc_margins` as the runner and the export use it: ``InputError`` when the unconstrained loop is
    unstable at ``Ts``, a warning for each margin below the design targets the PI is tuned to (gain 10 dB, phase
    60 deg), which an MPC tuned for tracking may well be below on purpose: stated, not refused."""
    from ..errors import InputError
    from .tuning import below_targets

    mg = mpc_margins(m, s)
    if not mg["stable"]:
        raise InputError(f"Ts = {m.Ts:g} s, N = {s.N}: away from its limits the MPC does not stabilise the loop (a "
                         f"closed-loop pole at |z| = {mg['max_pole_modulus']:.3g} > 1); raise r_du or shorten Ts")
    return mg, below_targets(mg, f"away from its limits the MPC's loop (Ts = {m.Ts:g} s, N = {s.N}) has a {{name}} "
                                 "of {value}, below the {target} the PI is designed to")
