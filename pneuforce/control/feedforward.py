"""Reference feedforward for the PI from the same linear model as the MPC, with the same preview.

A two-degree-of-freedom structure: a *nominal* copy of the MPC's discrete model is driven by the input
that makes its force follow the previewed reference best over ``N`` samples (the MPC's own cost without
its limits, solved once as a linear gain); that input is fed forward to the valve, and the PI acts on the
difference between the nominal model's measured force and the real one. With no model error the PI
sees nothing to correct; with model error it corrects the deviation from the nominal trajectory only, so
the feedforward and the feedback do not fight. Both the MPC and this feedforward see the reference
``N`` samples ahead: a comparison of the two measures control, not preview.
"""

from __future__ import annotations

import numpy as np

from .mpc import F_SCALE, DiscreteModel, MPCSettings, horizon_difference, lq_tracking_matrices

__all__ = ["PreviewFeedforward"]


class PreviewFeedforward:
    """Feedforward input and nominal force over a previewed reference.

    ``step(r)`` takes the reference over the next ``N`` samples [N] and returns ``(V_ff, F_nominal)``:
    the feedforward valve voltage [V] (absolute, within ``+-V_max``) and the nominal model's measured
    force at this sample [N], the PI's setpoint.
    """

    def __init__(self, m: DiscreteModel, s: MPCSettings):
        Phi, Gam, H = lq_tracking_matrices(m, s)
        N = s.N
        Dm, e = horizon_difference(N)
        Hinv = np.linalg.inv(H)
        # first move of -H^-1 [q Gam^T (Phi x - r) - r_du Dm^T e u_prev]: a linear law in (x, r, u_prev)
        self.K_x = -(s.q_force * Hinv @ Gam.T @ Phi)[0]
        self.K_r = (s.q_force * Hinv @ Gam.T)[0]
        self.K_u = (s.r_du * Hinv @ Dm.T @ e)[0]
        self.m, self.N = m, N
        self.x = np.zeros(m.A.shape[0])
        self.u_prev = 0.0
        self._u_lo, self._u_hi = -1.0 - m.u0 / m.V_max, 1.0 - m.u0 / m.V_max

    def step(self, r_window) -> tuple[float, float]:
        m = self.m
        F_nom = m.F0 + F_SCALE * float(m.Cy[0] @ self.x)
        r = (np.asarray(r_window, float) - m.F0) / F_SCALE
        u = float(self.K_x @ self.x + self.K_r @ r + self.K_u * self.u_prev)
        u = min(max(u, self._u_lo), self._u_hi)  # the nominal model sees the D/A limit too
        self.x = m.A @ self.x + m.B * u
        self.u_prev = u
        return m.u0 + u * m.V_max, F_nom
