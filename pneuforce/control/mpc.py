"""Linear MPC of the force loop on a linear model, run in closed loop against the nonlinear plant.

* Model: the exact Jacobian of the open-loop plant, ``V_ref -> (F_e, F_m, P1, P2)``, of the ISO 6358
  plant (``jacobian``) or of the secant plant (``secant``, which equals the paper's formulas), taken
  about a trimmed equilibrium (or the paper's point, drift ignored as the paper does), scaled to
  order one (kN, bar, ``C/C_max``-like states, ``V/V_max``) and discretised with a zero-order hold.
* Problem (cvxpy, DPP): horizon ``N``, cost ``sum q (F_e - r)^2 + r_du (du)^2 + rho eps^2 + rho1 eps``,
  hard limits ``|V_ref| <= V_max`` and ``|du| <= du_max``, soft limits ``P_d - eps <= P_j <= P_s + eps``.
  Parameters: the state estimate, the disturbance estimate, the reference over the horizon, the
  previous input.
* Estimator: a steady-state Kalman filter on the measured load-cell force and both chamber
  pressures, the model augmented with an input disturbance (valve offset) and a force
  disturbance (friction of a moving rod): offset-free tracking of the force.
* Fast path: the QP is extracted from cvxpy once; its vectors are affine in the parameters
  (DPP), so they are probed once and then updated directly each step, and the small dense QP is solved
  by DAQP (a dual active-set solver, the same one the exported C vendors); OSQP, warm-started, and
  plain cvxpy remain as ``solve(backend=...)`` choices for comparison (BENCHMARKS.md).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg
import scipy.sparse as sp

from ..analysis.linearize import linearize
from ..analysis.operating import paper_point, trim
from ..budget import check_memory
from ..errors import InputError
from ..model.params import Bench
from ..model.plant import plant_for
from .mpc_schema import MPCSettings

__all__ = ["MPCSettings", "DiscreteModel", "discrete_model", "LinearMPC", "KalmanEstimator", "lq_first_move",
           "lq_tracking_matrices", "horizon_difference"]

F_SCALE = 1e3  # N per model force unit (kN)
P_SCALE = 1e5  # Pa per model pressure unit (bar)


@dataclass(frozen=True)
class DiscreteModel:
    """ZOH model in scaled deviation coordinates about ``x0, u0``.

    ``x+ = A x + B u + Bv v``, tracked force ``F = Cf x`` [kN], measurements ``y = Cy x`` (F_m [kN], P1, P2
    [bar]); ``v`` the rod speed [m/s] over the sample (a known disturbance: the actuator's command).
    """

    A: np.ndarray
    B: np.ndarray
    Cf: np.ndarray
    Cy: np.ndarray
    Cp: np.ndarray
    x0: np.ndarray        # SI operating state
    u0: float             # V
    F0: float             # N
    P0: np.ndarray        # Pa
    x_scale: np.ndarray
    V_max: float
    Ts: float
    state_names: tuple
    bench: Bench = field(repr=False)
    Bv: np.ndarray | None = None
    #: the continuous model the ZOH model was made from (scaled states, input V/V_max, measurements' rows as Cy's),
    #: before the unobservable part is dropped: the sampled loops discretise it again with the loop delay
    #: (:func:`~pneuforce.analysis.loop.zoh_delayed`)
    Ac: np.ndarray | None = field(default=None, repr=False)
    Bc: np.ndarray | None = field(default=None, repr=False)
    Cyc: np.ndarray | None = field(default=None, repr=False)

    def delayed_plant(self, delay: float | None = None):
        """The plant from the command (``V/V_max``) to the measurements ``(F_m, P1, P2)`` (kN, bar) behind the
        hold with the loop delay (default: the bench's ``tau_d``), exactly (:func:`~pneuforce.analysis.loop.
        zoh_delayed`); without the continuous model, the ZOH model itself."""
        import control

        from ..analysis.loop import zoh_delayed

        delay = self.bench.tau_d if delay is None else delay
        if self.Ac is None:
            return control.ss(self.A, self.B[:, None], self.Cy, np.zeros((self.Cy.shape[0], 1)), self.Ts)
        return zoh_delayed(self.Ac, self.Bc[:, None], self.Cyc, np.zeros((self.Cyc.shape[0], 1)), self.Ts, delay)


def discrete_model(bench: Bench, settings: MPCSettings = MPCSettings()) -> DiscreteModel:
    """Linearise, scale and discretise the open-loop plant for the MPC."""
    law = "iso6358" if settings.model == "jacobian" else "secant"
    if settings.point_force is None and settings.model == "secant":
        pt = paper_point(bench, loop="open", orifice_law="secant")
    else:
        pl = plant_for(bench, loop="open", orifice_law=law)
        pt = trim(bench, float(settings.point_force or 0.0), loop="open", plant=pl)
    lin = linearize(pt.plant, pt, inputs=["V_ref"], outputs=["F_e", "F_m", "P1", "P2"])
    # the rod speed's column on the friction-free plant: at a still rod the smooth friction law's slope is its
    # Coulomb step's, which a linear model cannot use (the friction stays a disturbance, estimated by the KF)
    smooth = dataclasses.replace(pt, bench=pt.bench.replace(F_C=0.0, F_brk=0.0, f_v=0.0))
    lin_v = linearize(pt.plant, smooth, inputs=["v_rod"], outputs=["F_e"])
    S = pt.plant.x_scale
    A = lin.A * (1.0 / S)[:, None] * S[None, :]
    B = lin.B[:, 0] / S * bench.V_max
    Bv = lin_v.B[:, 0] / S
    C = lin.C * S[None, :]
    Cf, Cy = C[0] / F_SCALE, np.vstack([C[1] / F_SCALE, C[2] / P_SCALE, C[3] / P_SCALE])
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[:n, n + 1] = A, B, Bv
    E = scipy.linalg.expm(M * settings.Ts)  # ZOH of both inputs held over the sample
    outs = pt.plant.outputs_dict(pt.x, pt.z, pt.u, pt.plant.param_vector(pt.bench))
    Ad, Bd, Bvd, names = E[:n, :n], E[:n, n], E[:n, n + 1], tuple(pt.plant.state_names)
    Ad, (Bd, Bvd), (Cf, Cy), kept = observable_part(Ad, [Bd, Bvd], [Cf, Cy])
    if kept < n:  # e.g. a regulated supply behind a closed valve: states the measurements never see
        names = tuple(f"mode{k + 1}" for k in range(kept))
    Cy_full = np.vstack([C[1] / F_SCALE, C[2] / P_SCALE, C[3] / P_SCALE])
    return DiscreteModel(Ad, Bd, Cf, Cy, Cy[1:], pt.x.copy(), float(pt.inputs["V_ref"]),
                         float(outs["F_e"]), np.array([outs["P1"], outs["P2"]]), S, bench.V_max, settings.Ts,
                         names, pt.bench, Bvd, A, B, Cy_full)


def observable_part(A, Bs, Cs, tol: float = 1e-10):
    """The part of ``x+ = A x + B u``, ``y = C x`` that the outputs see.

    An orthonormal basis ``T`` of the observable subspace, the span of ``C^T, A^T C^T, A^T^2 C^T, ...``, grown
    block by block with two passes of Gram-Schmidt (directions under ``tol`` of the block's size dropped); that
    subspace is ``A^T``-invariant, so ``(T^T A T, T^T B, C T)`` has the same response from every input to every
    output. Hand-written, not SLICOT's TB01PD through slycot: installing slycot also reroutes python-control's
    frequency responses through SLICOT, which loses the plant's unscaled loop (GM 2.8 dB instead of 18.5,
    measured), and python-control is this project's independent check.

    ``Bs``: input columns (vectors), ``Cs``: output rows (vectors or matrices); returns them in the kept
    coordinates and the kept order. A model that is observable comes back unchanged.
    """
    n = A.shape[0]
    rows = [np.atleast_2d(np.asarray(c, float)) for c in Cs]
    C = np.vstack(rows)
    basis = np.zeros((n, 0))
    block = C.T
    for _ in range(n):
        for _ in range(2):  # project out what is already there, twice (Gram-Schmidt's loss of orthogonality)
            block = block - basis @ (basis.T @ block)
        if block.size == 0:
            break
        U, sv, _ = np.linalg.svd(block, full_matrices=False)
        ref = max(np.linalg.norm(C, 2), 1.0) if basis.shape[1] == 0 else 1.0
        new = U[:, sv > tol * ref]
        if new.shape[1] == 0:
            break
        basis = np.hstack([basis, new])
        if basis.shape[1] >= n:
            break
        block = A.T @ new
    if basis.shape[1] >= n:
        return A, list(Bs), list(Cs), n
    T = basis
    out_c = [(r @ T)[0] if np.ndim(c) == 1 else r @ T for c, r in zip(Cs, rows, strict=True)]
    return T.T @ A @ T, [T.T @ np.asarray(b, float).reshape(n) for b in Bs], out_c, T.shape[1]


def _ztext(z) -> str:
    return f"{z.real:.6g}" if abs(z.imag) < 1e-12 else f"{z.real:.6g}{z.imag:+.6g}j"


class KalmanEstimator:
    """Steady-state Kalman filter on (F_m, P1, P2), augmented with two constant disturbances.

    An input disturbance (a valve offset, entering like ``V_ref``) and a force disturbance added to
    ``F_e`` (friction and damping of a moving rod, which the still-rod model does not have), seen by
    the load cell and tracked by the MPC. Offsets on the pressure readings cannot be told apart from
    the chamber pressures themselves, which integrate the valve flow (the augmented model would not
    be observable); a load-cell bias cannot be told apart from a force disturbance.
    """

    def __init__(self, m: DiscreteModel, s: MPCSettings):
        n = m.A.shape[0]
        nd = 2
        Bd = np.zeros((n, nd))
        Bd[:, 0] = m.B  # valve offset enters like the input
        Cd = np.zeros((3, nd))
        Cd[0, 1] = 1.0  # force disturbance, seen by the load cell
        self.Aa = np.block([[m.A, Bd], [np.zeros((nd, n)), np.eye(nd)]])
        self.Ba = np.concatenate([m.B, np.zeros(nd)])
        self.Bva = np.concatenate([m.Bv if m.Bv is not None else np.zeros(n), np.zeros(nd)])
        self.Ca = np.hstack([m.Cy, Cd])
        Q = np.diag([s.kf_q_x] * n + list(s.kf_q_d))
        R = np.diag(s.kf_r)
        self._check_detectable(m)
        P = scipy.linalg.solve_discrete_are(self.Aa.T, self.Ca.T, Q, R)
        self.L = P @ self.Ca.T @ np.linalg.inv(self.Ca @ P @ self.Ca.T + R)
        self.n, self.nd = n, nd
        self.xa = np.zeros(n + nd)  # prior estimate (deviation, scaled)

    def _check_detectable(self, m) -> None:
        """``InputError`` unless every mode on or outside the unit circle (the two constant disturbances at
        ``z = 1`` among them) is seen by the measurements: the PBH test ``rank [z I - A; C] = n`` at each such
        ``z``, the condition for the steady-state filter to exist. (The rank of the observability matrix is not
        used: its powers of ``A`` lose rank numerically on the larger models with lines, 47 of 48 on a bench with
        1 m lines in 10 segments, that are in fact detectable.)"""
        na = self.Aa.shape[0]
        lam = np.linalg.eigvals(self.Aa)
        for z in np.unique(np.round(np.append(lam[np.abs(lam) >= 1.0 - 1e-9], 1.0), 12)):
            sv = np.linalg.svd(np.vstack([z * np.eye(na) - self.Aa, self.Ca]), compute_uv=False)
            if sv[-1] <= 1e-10 * sv[0]:
                b = m.bench
                lines = (f"; its lines (L_line = {b.L_line:g} m in n_seg = {b.n_seg} segments) add "
                         f"{na - self.nd} states in all: try fewer segments or L_line = 0" if b.L_line > 0 else "")
                raise InputError(
                    f"the MPC's Kalman filter cannot be built for bench {b.name!r}: the mode z = {_ztext(z)} of the "
                    f"disturbance-augmented model is not seen by F_m, P1, P2 (PBH rank test, smallest singular "
                    f"value {sv[-1]:.2e} of {sv[0]:.2e}){lines}")

    def update(self, y: np.ndarray) -> np.ndarray:
        """Measurement update with scaled deviations ``y``; returns the posterior [x; d]."""
        self.xa = self.xa + self.L @ (y - self.Ca @ self.xa)
        return self.xa

    def predict(self, u: float, v: float = 0.0) -> None:
        """Time update with the applied input ``u`` (scaled deviation, ``V/V_max``) and the rod speed ``v`` [m/s]."""
        self.xa = self.Aa @ self.xa + self.Ba * u + self.Bva * v


class LinearMPC:
    """The MPC problem, built once in cvxpy; solved each step through the extracted QP by DAQP (default), OSQP or
    cvxpy itself (``solve(backend=...)``).

    ``solve(x, d, r, u_prev)`` takes scaled deviations: state ``x``, disturbances ``d`` (input
    ``V/V_max``, force kN), reference ``r`` (N values, kN deviation), previous input
    (``V/V_max`` deviation); returns ``(u_plan, status)``.
    """

    def __init__(self, m: DiscreteModel, s: MPCSettings = MPCSettings()):
        self.m, self.s = m, s
        n, N = m.A.shape[0], s.N
        # the condensed predictions (three N n x (N + n) blocks) and cvxpy's canonical copies of them, about ten
        check_memory("the MPC's QP", 8.0 * 10 * 3 * N * n * (N + n), f"horizon N = {N} x {n} model states, three "
                     f"prediction blocks of {N * n:,} x {N + n} entries, 8 B each, ten copies",
                     "a shorter horizon N, or a model without lines")
        self.x0 = cp.Parameter(n, name="x0")
        self.d = cp.Parameter(2, name="d")
        self.r = cp.Parameter(N, name="r")
        self.u_prev = cp.Parameter(name="u_prev")
        self.w = cp.Parameter(N, name="w")  # the rod speed over the horizon [m/s] (0: a still rod)
        self.u = cp.Variable(N, name="u")
        self.eps = cp.Variable(nonneg=True, name="eps")
        # condensed predictions: x_k = A^k x0 + sum_j A^(k-1-j) B (u_j + d_u), k = 1..N
        Phi, Gam = _prediction_matrices(m.A, m.B, N)
        _, Gam_v = _prediction_matrices(m.A, m.Bv if m.Bv is not None else np.zeros(n), N)
        self.Phi, self.Gam = Phi, Gam
        Phi_f, Gam_f = _output_rows(m.Cf, Phi), _output_rows(m.Cf, Gam)
        Gam_fv = _output_rows(m.Cf, Gam_v)
        ones = np.ones(N)
        u_abs0 = m.u0 / m.V_max
        P0 = m.P0 / P_SCALE
        D, e0 = horizon_difference(N)
        du = D @ self.u - e0 * self.u_prev
        # two-sided linear limits (cp.abs would add an auxiliary variable per entry)
        cons = [du <= s.du_max, du >= -s.du_max, self.u + u_abs0 <= 1.0, self.u + u_abs0 >= -1.0]
        for j in range(2):
            Phi_p, Gam_p, Gam_pv = (_output_rows(m.Cp[j], M) for M in (Phi, Gam, Gam_v))
            Pj = Phi_p @ self.x0 + Gam_p @ (self.u + self.d[0] * ones) + Gam_pv @ self.w + P0[j]
            cons += [Pj <= m.bench.P_s / P_SCALE + self.eps, Pj >= m.bench.P_d / P_SCALE - self.eps]
        # q |F - r|^2 + r_du |du|^2 with F = Phi_f x0 + Gam_f (u + d_u 1), expanded so that the QP's
        # Hessian is the constant H and the parameters enter the linear term only (DPP)
        H = _tracking_hessian(Gam_f, D, s)
        H = 0.5 * (H + H.T)
        free = Phi_f @ self.x0 + (Gam_f @ ones) * self.d[0] + self.d[1] + Gam_fv @ self.w - self.r
        lin = 2.0 * (s.q_force * (Gam_f.T @ free) - s.r_du * (D.T @ e0) * self.u_prev)
        cost = cp.quad_form(self.u, H) + lin @ self.u + s.rho * cp.square(self.eps) + s.rho1 * self.eps
        self.Phi_f, self.Gam_f = Phi_f, Gam_f
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        if not self.problem.is_dpp():  # pragma: no cover - a developer error
            raise RuntimeError("the MPC problem is not DPP")
        self._params = [self.x0, self.d, self.r, self.u_prev, self.w]
        self._build_fast_path()
        self._last_x = None

    def fresh(self) -> LinearMPC:
        """The same problem and extracted QP without this one's solver state (the active set it warm-starts from,
        OSQP's workspace): a second controller on the same model and settings without building them again (the
        cvxpy problem and its extraction are most of a controller's set-up)."""
        other = copy.copy(self)
        other._sense = np.zeros_like(self._sense)
        other._osqp, other._last_x = None, None
        return other

    # ------------------------------------------------------------------ plain cvxpy
    def solve_cvxpy(self, x, d, r, u_prev, w=None, **kw):
        """The same problem with ``cvxpy.Problem.solve`` (DPP, warm start)."""
        self.x0.value, self.d.value, self.r.value, self.u_prev.value = x, d, r, float(u_prev)
        self.w.value = np.zeros(self.s.N) if w is None else np.asarray(w, float)
        kw.setdefault("solver", cp.OSQP)
        kw.setdefault("warm_start", True)
        if kw["solver"] == cp.OSQP:
            kw.setdefault("eps_abs", self.s.osqp_eps)
            kw.setdefault("eps_rel", self.s.osqp_eps)
            kw.setdefault("max_iter", 20000)
        self.problem.solve(**kw)
        return np.asarray(self.u.value, float).copy(), self.problem.status

    # ------------------------------------------------------------------ fast path
    def _param_vector(self, x, d, r, u_prev, w=None):
        w = np.zeros(self.s.N) if w is None else np.ravel(w)
        return np.concatenate([np.ravel(x), np.ravel(d), np.ravel(r), [float(u_prev)], w])

    def _set(self, pv):
        i = 0
        for prm in self._params:
            size = int(np.prod(prm.shape)) if prm.shape else 1
            prm.value = pv[i:i + size].reshape(prm.shape) if prm.shape else float(pv[i])
            i += size

    def _build_fast_path(self):
        """Extract the QP once; probe its affine dependence on the parameters."""
        npar = sum(int(np.prod(p.shape)) if p.shape else 1 for p in self._params)
        self._set(np.zeros(npar))
        data, _, _ = self.problem.get_problem_data(cp.OSQP)
        P, A, F = data["P"], data["A"], data["F"]
        base = (data["q"].copy(), data["b"].copy(), data["G"].copy())
        Mq = np.zeros((base[0].size, npar))
        Mb = np.zeros((base[1].size, npar))
        MG = np.zeros((base[2].size, npar))
        for j in range(npar):
            e = np.zeros(npar)
            e[j] = 1.0
            self._set(e)
            dj, _, _ = self.problem.get_problem_data(cp.OSQP)
            if _differs(dj["P"], P) or _differs(dj["A"], A) or _differs(dj["F"], F):
                raise RuntimeError("a parameter enters the QP matrices; the fast path needs it in the vectors only")
            Mq[:, j] = dj["q"] - base[0]
            Mb[:, j] = dj["b"] - base[1]
            MG[:, j] = dj["G"] - base[2]
        if base[1].size:  # pragma: no cover - the condensed problem has no equalities
            raise RuntimeError("the fast path expects inequality constraints only")
        self._base, self._M = base, (Mq, Mb, MG)
        col = data["param_prob"].var_id_to_col
        self._u_cols = np.arange(col[self.u.id], col[self.u.id] + self.s.N)
        self._H = np.ascontiguousarray(P.toarray())
        self._F = np.ascontiguousarray(F.toarray())
        self._lower = np.full(base[2].size, -1e30)
        self._sense = np.zeros(base[2].size, dtype=np.int32)
        self._Pcsc, self._Fcsc = _csc32(sp.triu(P)), _csc32(F)
        self._osqp = None

    def _vectors(self, pv):
        Mq, _, MG = self._M
        return self._base[0] + Mq @ pv, self._base[2] + MG @ pv

    def solve(self, x, d, r, u_prev, backend: str = "daqp", w=None):
        """Fast path on the extracted QP; returns ``(u_plan, status)``.

        ``backend="daqp"`` (default: a dual active-set solver for small dense QPs, chosen by
        measurement, see BENCHMARKS.md; warm-started from the previous active set) or ``"osqp"``
        (warm-started ADMM on the same QP).
        Status is ``"optimal"`` or the solver's word for what went wrong.
        """
        q, g = self._vectors(self._param_vector(x, d, r, u_prev, w))
        if backend == "daqp":
            import daqp

            # warm start: the previous step's active set (constraints with a non-zero multiplier)
            tol = self.s.daqp_primal_tol
            xs, _, flag, info = daqp.solve(self._H, q, self._F, g, self._lower, self._sense.copy(), primal_tol=tol)
            if flag not in (1, 2):  # a stale working set can be inconsistent: retry cold
                xs, _, flag, info = daqp.solve(self._H, q, self._F, g, self._lower, primal_tol=tol)
            status = "optimal" if flag in (1, 2) else _DAQP_STATUS.get(flag, f"daqp_{flag}")
            if status == "optimal":
                self._sense = np.where(np.asarray(info["lam"]) != 0.0, 1, 0).astype(np.int32)
            return np.asarray(xs)[self._u_cols].copy(), status
        if self._osqp is None:
            import osqp

            self._osqp = osqp.OSQP()
            self._osqp.setup(self._Pcsc, q, self._Fcsc, self._lower, g, verbose=False, eps_abs=self.s.osqp_eps,
                             eps_rel=self.s.osqp_eps, max_iter=self.s.osqp_max_iter, polishing=False,
                             warm_starting=True)
        else:
            self._osqp.update(q=q, u=g)
        res = self._osqp.solve(raise_error=False)
        st = str(res.info.status)
        return res.x[self._u_cols].copy(), ("optimal" if st == "solved" else st)


def horizon_difference(N: int):
    """``(D, e0)``: the command's increments over the horizon are ``D u - e0 u_prev``."""
    e0 = np.zeros(N)
    e0[0] = 1.0
    return np.eye(N) - np.eye(N, k=-1), e0


def _output_rows(c, M) -> np.ndarray:
    """One output's row of each predicted state's matrix: ``c @ M[k]`` for k = 1..N."""
    return np.array([c @ M[k] for k in range(M.shape[0])])


def _tracking_hessian(Gam_f, D, s: MPCSettings) -> np.ndarray:
    """The Hessian of ``q |F - r|^2 + r_du |D u - e0 u_prev|^2`` in the plan ``u``."""
    return s.q_force * Gam_f.T @ Gam_f + s.r_du * D.T @ D


def _prediction_matrices(A, B, N):
    """``Phi[k] = A^(k+1)`` and ``Gam[k][:, j] = A^(k-j) B`` (j <= k), for the states x_1..x_N."""
    n = A.shape[0]
    powers = [np.eye(n)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    Phi = np.array([powers[k + 1] for k in range(N)])
    Gam = np.zeros((N, n, N))
    for k in range(N):
        for j in range(k + 1):
            Gam[k][:, j] = powers[k - j] @ B
    return Phi, Gam


_DAQP_STATUS = {-1: "infeasible", -2: "cycling", -3: "unbounded", -4: "iteration_limit", -5: "nonconvex",
                -6: "initial_working_set_overdetermined"}


def _differs(X, Y) -> bool:
    return X.shape != Y.shape or (sp.csr_matrix(X) - sp.csr_matrix(Y)).count_nonzero() > 0


def _csc32(M) -> sp.csc_matrix:
    """CSC with 32-bit indices, as OSQP wants them."""
    M = sp.csc_matrix(M, dtype=float)
    M.indices = M.indices.astype(np.int32)
    M.indptr = M.indptr.astype(np.int32)
    return M


def lq_tracking_matrices(m: DiscreteModel, s: MPCSettings):
    """``(Phi, Gam, H)`` of the unconstrained finite-horizon tracking cost on the tracked force.

    Predictions ``F = Phi x + Gam (u + d_u)`` over the horizon; cost
    ``q |F - r|^2 + r_du |D u - e u_prev|^2`` with the Hessian ``H`` (the MPC's cost without its limits).
    """
    Phi, Gam = _prediction_matrices(m.A, m.B, s.N)  # the MPC's own predictions and Hessian
    Phi_f, Gam_f = _output_rows(m.Cf, Phi), _output_rows(m.Cf, Gam)
    return Phi_f, Gam_f, _tracking_hessian(Gam_f, horizon_difference(s.N)[0], s)


def lq_first_move(m: DiscreteModel, s: MPCSettings, x, d, r, u_prev) -> np.ndarray:
    """The unconstrained finite-horizon LQ solution of the same cost (batch least squares, numpy): the plan.

    Predictions ``F = Phi x + Gamma (u + d_u)``; cost ``q |F - r|^2 + r_du |D u - e u_prev|^2``.
    """
    Phi, Gam, H = lq_tracking_matrices(m, s)
    N = s.N
    Dm, e = horizon_difference(N)
    free = Phi @ x + Gam @ np.full(N, d[0]) + d[1]
    g = s.q_force * Gam.T @ (free - r) - s.r_du * Dm.T @ e * u_prev
    return np.linalg.solve(H, -g)
