"""Sliding-mode design from the bench's bounds (docs/controllers.md K8).

Three numbers make the boundary-layer law of :mod:`pneuforce.control.smc`, found in this order:

1. ``omega_s = k/phi``, the loop gain inside the layer, from the sampled loop it runs in: the law's linear part at a
   blocked-rod trim (the force dynamics cancelled, a PI on the force error with the integral's corner at
   ``lam = omega_s / LAM_RATIO``) in series with the exact Jacobian of the plant held over ``Ts`` (the MPC's ZOH
   model: the valve's second order, the chambers, the load cell, the hold's half sample) and the bench's loop delay
   ``tau_d`` on the frequency axis; ``omega_s`` is the largest that keeps the gain and phase margin targets;
2. ``k``, the switching gain, above the largest force-rate error ``Delta`` the nominal law makes on any plant of
   the uncertainty set, over an operating envelope (the blocked-rod trims between ``+-force`` and the force rates
   ``+-rate``, rod speeds ``+-speed``, the speed measured up to ``speed_error`` wrong): sampled on a mapped CasADi
   Function (corners of the box and random points in it), the worst refined by ``nlpsol`` within the box;
   ``k = (1 + ETA) Delta_max``, so outside the layer ``|s|`` falls at ``eta = ETA Delta_max`` at least and reaches the
   layer from ``s0`` within ``(|s0| - phi)/eta``;
3. ``phi = k / omega_s``.

The super-twisting variant keeps the same ``omega_s``, ``lam`` and layer and adds ``alpha = 1.5 sqrt(L)``,
``beta = 1.1 L`` (Levant's sufficient gains) with ``L = Delta_max omega_s``: the perturbation taken to change no
faster than the loop's own bandwidth (an assumption, stated in the design).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import casadi as ca
import control
import numpy as np

from ..analysis.capacity import plant_param, pressure_force_rate, valve_limits
from ..analysis.freqresp import freq_eval, margins_on_grid
from ..analysis.loop import sampled_stability
from ..analysis.operating import trim
from ..errors import InputError
from ..fastcall import on_columns
from ..jit import jit_available, jit_options
from ..model.params import Bench
from ..model.plant import Plant, plant_for
from ..threads import built_once
from .chattering import chattering
from .compensators import motion_force_rate, preview_friction, rate_inverse, valve_rate_slopes
from .mpc import F_SCALE, MPCSettings, discrete_model
from .smc import VARIANTS, SMCDesign

__all__ = ["design_smc", "smc_loop", "smc_margins", "rate_error_bound", "rate_error_function", "LAM_RATIO", "ETA",
           "MISMATCH", "mismatch_box", "mismatch_ends", "designs_for_run", "run_summary", "with_friction_band"]

#: the integral's corner below the loop gain inside the layer
LAM_RATIO = 5.0
#: the reaching margin: k = (1 + ETA) Delta_max
ETA = 0.25
#: the mismatch set of the comparisons (docs/controllers.md K9), and the design's box when no uncertainty file is
#: given: label -> (bench values scaled together, relative spread; for the temperature an absolute one [K])
MISMATCH = {"dead volume": (("x_m",), 0.5), "friction": (("F_C", "F_brk", "f_v"), 0.5), "C_max": (("C_max",), 0.2),
            "temperature": (("T",), 20.0)}


def _slope(plant: Plant, op) -> float:
    """The Jacobian's pressure-force rate per unit conductance at the trim (the mean of the port's two sides at a
    closed leak-free valve, as the plant's linearization takes it)."""
    C = ca.SX.sym("C")
    d = ca.jacobian(pressure_force_rate(plant, op.x, op.z, op.u, C), C)
    return float(ca.Function("g", [C, plant.p], [d])(0.0, plant.param_vector(op.bench)))


@built_once(maxsize=16)
def _plant_part(bench: Bench, Ts: float, point_force: float):
    """``(G, kr)``: the ZOH model from ``V/V_max`` to ``F_m`` [kN] at the trim holding ``point_force``, and the law's
    gain per unit rate there (built once per bench, sample time and point: the design's search evaluates many loop
    gains on the same plant)."""
    m = discrete_model(bench, MPCSettings(Ts=Ts, point_force=point_force))
    plant = plant_for(bench, loop="open")
    g = _slope(plant, trim(bench, point_force, loop="open", plant=plant))
    G = m.delayed_plant()[0, 0]  # to F_m, behind the hold with the loop delay (the runner's)
    return G, F_SCALE / (bench.C_max * g)  # V/V_max per (N/s) times N per kN


@built_once(maxsize=16)
def _plant_response(bench: Bench, Ts: float, point_force: float):
    """``(w, G(e^{j w Ts}))`` of :func:`_plant_part`'s ZOH model on the margins' grid (1 rad/s to just below
    ``pi/Ts``): the design's search evaluates many gains of the law on the same plant, whose response is the costly
    part (its poles near ``z = 1`` take direct solves)."""
    G, _ = _plant_part(bench, Ts, point_force)
    w = np.logspace(0, np.log10(0.999 * math.pi / Ts), 3000)
    return w, freq_eval(G, w)


def smc_loop(design: SMCDesign, bench: Bench, point_force: float = 0.0):
    """``(L, G, K)``: the sampled loop broken at the valve input inside the layer, ``L = K G`` (negative feedback),
    ``G`` the ZOH model from ``V/V_max`` to ``F_m`` [kN], ``K`` the law's linear part from the force error [kN].

    At the trim the law's inverse and the plant's Jacobian use the same slope, so the law's gain per unit rate is
    ``V_max/(C_max g)``; the pressures do not enter (the asked rate is zero there)."""
    d = design
    G, kr = _plant_part(bench, float(d.Ts), float(point_force))
    z = control.tf([1.0, 0.0], [1.0], d.Ts)
    integ = d.Ts / (z - 1)
    w_s = d.omega_s
    if d.variant == "smc_st":
        # the twisting integral, linear inside the layer, at the largest gain an adaptive law may reach
        w_s = w_s + integ * d.beta_ratio * max(d.alpha, d.alpha_max) / d.phi
    rate = d.lam + w_s * (1 + d.lam * integ)
    K = control.ss(kr * rate)
    return control.series(G, K), G, K


def smc_margins(design: SMCDesign, bench: Bench, point_force: float = 0.0) -> dict:
    """Margins of :func:`smc_loop` (to just below ``pi/Ts``; the loop delay ``tau_d`` in its plant, exactly, as the
    runner applies it) and its stability by the toolkit's one rule for sampled loops
    (:func:`~pneuforce.analysis.loop.sampled_stability`)."""
    L, G, K = smc_loop(design, bench, point_force)
    w, Gw = _plant_response(bench, float(design.Ts), float(point_force))
    Lw = freq_eval(K, w) * Gw  # L = K G (the loop delay in G): the plant's part once per plant
    mg = {k: float(v[0]) for k, v in margins_on_grid(w, Lw[None]).items() if k != "bandwidth_hz"}
    mg.update(_gain_margins(Lw))
    if "phase_crossover_index" in mg:
        mg["phase_crossover_rad_s"] = float(w[mg.pop("phase_crossover_index")])
    st = sampled_stability(L, G.A)
    return {**mg, **st, "omega_s_rad_s": design.omega_s,
            "lam_rad_s": design.lam, "Ts_s": design.Ts, "delay_s": bench.tau_d}


def _gain_margins(Lw) -> dict:
    """Both gain margins of a loop that may be conditionally stable (the super-twisting law's integrals make three
    at low frequency): at every -180 deg crossing, how much the gain may rise (|L| < 1 there) or fall (|L| > 1)
    before the Nyquist curve reaches -1; ``gain_margin_db`` is then the rise's (inf when the phase never crosses
    below unity gain), ``gain_reduction_margin_db`` the fall's (inf for a loop without such a crossing)."""
    ph = np.unwrap(np.angle(Lw))
    lm = 20 * np.log10(np.abs(Lw))
    k = np.floor((ph + np.pi) / (2 * np.pi))
    cross = np.nonzero(k[1:] != k[:-1])[0]
    up, down, w_up = [], [], []
    for i in cross:
        target = 2 * np.pi * max(k[i], k[i + 1]) - np.pi
        t = (target - ph[i]) / (ph[i + 1] - ph[i])
        m = lm[i] + t * (lm[i + 1] - lm[i])
        (up if m < 0 else down).append(abs(m))
        if m < 0:
            w_up.append(i)
    out = {"gain_margin_db": float(min(up)) if up else float("inf"),
            "gain_reduction_margin_db": float(min(down)) if down else float("inf")}
    if up:
        out["phase_crossover_index"] = int(w_up[int(np.argmin(up))])
    return out


def _meets(mg, gm, pm) -> bool:
    return mg["stable"] and mg["gain_margin_db"] >= gm and mg["phase_margin_deg"] >= pm


def _gains(Ts: float, variant: str, w_s: float, dmax: float, adaptive: bool, derivation=None) -> SMCDesign:
    """The law of the module's rule for a loop gain ``w_s`` and a bound ``dmax`` (the layer's linear loop does not
    depend on ``dmax``: ``phi`` and the twisting gains scale with it together)."""
    k = (1 + ETA) * dmax
    phi = k / w_s
    extra = {}
    if variant == "smc_st":
        L = dmax * w_s / LAM_RATIO
        alpha, beta = 1.5 * math.sqrt(L), 1.1 * L
        extra = {"alpha": 0.5 * alpha if adaptive else alpha, "beta_ratio": beta / alpha,
                 "alpha_max": 2 * alpha if adaptive else alpha, "mu": 0.5 * phi if adaptive else 0.0,
                 "adapt_rate": alpha * w_s / 10 if adaptive else 0.0}
    return SMCDesign(Ts, w_s / LAM_RATIO, k, phi, variant, **extra, derivation=derivation or {})


def _largest_gain(bench: Bench, Ts: float, gm: float, pm: float, point_force: float, variant: str = "smc",
                  adaptive: bool = False) -> float:
    """The largest ``omega_s`` [1/s] whose loop keeps ``gm`` [dB] and ``pm`` [deg]: a scan, then bisection."""
    def ok(w):
        return _meets(smc_margins(_gains(Ts, variant, w, 1.0, adaptive), bench, point_force), gm, pm)

    grid = np.geomspace(5.0, 0.5 * math.pi / Ts, 24)
    good = [w for w in grid if ok(w)]
    if not good:
        raise InputError(f"no loop gain in [{grid[0]:g}, {grid[-1]:.4g}] 1/s keeps GM >= {gm:g} dB and PM >= "
                         f"{pm:g} deg at Ts = {Ts:g} s: lower the targets or shorten Ts")
    lo = good[-1]
    hi = grid[min(np.searchsorted(grid, lo) + 1, grid.size - 1)]
    for _ in range(12):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def rate_error_function(plant: Plant) -> ca.Function:
    """``(P, rod, rate, v_err, p_nom, p_true) -> (Delta, at_limit)``: ``Delta`` [N/s] the load-cell force rate that
    the nominal law's conductance (the bench values ``p_nom``) gives on the plant of ``p_true``, less the rate asked
    (``P = (P1, P2)``, ``rod = (x_rod, v_rod, a_rod)``, ``v_err`` the error of the measured speed the law uses);
    ``at_limit`` 1 where that conductance is the valve's limit (the rate asked is beyond the nominal valve there, so
    the shortfall is the valve's, not the model's). The law's inverse and the plant's chamber equations are the ones
    of :mod:`pneuforce.control.compensators` and the plant; only the plant side takes ``p_true``."""
    P, rod, rate, v_err = ca.SX.sym("P", 2), ca.SX.sym("rod", 3), ca.SX.sym("rate"), ca.SX.sym("v_err")
    p_true, Cs = ca.SX.sym("p_true", plant.p.numel()), ca.SX.sym("C")
    rows = [0.0] * plant.nx
    names = plant.state_names
    rows[names.index("P1")], rows[names.index("P2")] = P[0], P[1]
    x, z = ca.vertcat(*rows), ca.SX.zeros(plant.nz)
    u_law = plant.input_vector(x_rod=rod[0], v_rod=rod[1] + v_err, a_rod=rod[2])
    u_true = plant.input_vector(x_rod=rod[0], v_rod=rod[1], a_rod=rod[2])
    r0 = pressure_force_rate(plant, x, z, u_law, 0.0)
    pos, neg = valve_rate_slopes(plant, x, z, u_law, r0)
    need = rate + motion_force_rate(plant, x, z, u_law, rod[2], 0.0, friction={})
    C_max = plant_param(plant, "C_max")
    C = rate_inverse(need - r0, pos, neg, C_max)  # the nominal law: the bench's own values
    at_limit = ca.fabs(C) >= C_max * (1 - 1e-12)
    # the plant that answers: its chamber equations and friction with the sample's values, at the law's conductance
    plant_rate = (pressure_force_rate(plant, x, z, u_true, Cs)
                  - motion_force_rate(plant, x, z, u_true, rod[2], 0.0, friction={}))
    got = ca.substitute(ca.substitute(plant_rate, plant.p, p_true), Cs, C)
    return ca.Function("rate_error", [P, rod, rate, v_err, plant.p, p_true], [got - rate, at_limit])


@built_once(maxsize=8)
def _rate_error_numeric(plant: Plant) -> ca.Function:
    """:func:`rate_error_function` with its two outputs stacked, compiled by the system C compiler where there is one
    (the same arithmetic): the bound evaluates it at every point of the envelope times the box (174,375 with a rod
    speed and its error). The refinement differentiates the symbolic one."""
    f = rate_error_function(plant)
    ins = f.sx_in()
    out = ca.vertcat(*f.call(ins))  # one output, (error, at the limit), for fastcall.on_columns
    return ca.Function("rate_error_c", ins, [out], f.name_in(), ["error_and_limit"],
                       jit_options() if jit_available() else {})


def _envelope(bench: Bench, plant: Plant, force: float, rate: float, speed: float, speed_error: float) -> np.ndarray:
    """Columns ``(P1, P2, x_rod, v_rod, a_rod, rate, v_err)`` of the operating envelope."""
    pts = []
    forces = np.linspace(-force, force, 5) if force > 0 else [0.0]
    speeds = sorted({0.0, speed, -speed, 0.5 * speed, -0.5 * speed})
    for F in forces:
        op = trim(bench, float(F), loop="open", plant=plant)
        P1, P2 = (float(op.x[plant.state_names.index(k)]) for k in ("P1", "P2"))
        rates = (-rate, -0.5 * rate, 0.0, 0.5 * rate, rate)
        for v, r, ve in itertools.product(speeds, rates, sorted({-speed_error, 0.0, speed_error})):
            pts.append((P1, P2, 0.0, v, 0.0, r, ve))
    return np.array(pts).T


def _box_points(box: dict, n: int, seed: int) -> tuple[list, np.ndarray]:
    names = sorted(box)
    lo = np.array([box[k][0] for k in names])
    hi = np.array([box[k][1] for k in names])
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True)))) if len(names) <= 10 else np.empty((0,
                                                                                                           len(names)))
    rand = lo + (hi - lo) * np.random.default_rng(seed).random((n, len(names)))
    return names, np.vstack([corners, rand, (lo + hi)[None] / 2])


def mismatch_ends(bench: Bench, name: str, sign: int) -> dict:
    """One end (``sign`` -1 or +1) of a group of :data:`MISMATCH`: its bench values [SI]."""
    names, spread = MISMATCH[name]
    return {k: float(getattr(bench, k)) + sign * spread if k == "T" else float(getattr(bench, k)) * (1 + sign * spread)
            for k in names}


def mismatch_box(bench: Bench) -> dict:
    """The comparisons' mismatch set (:data:`MISMATCH`) as an interval box of bench values [SI] (each value on its
    own: the box's corners include a breakaway below the Coulomb friction, which only widens the bound)."""
    lo = {k: v for g in MISMATCH for k, v in mismatch_ends(bench, g, -1).items()}
    hi = {k: v for g in MISMATCH for k, v in mismatch_ends(bench, g, +1).items()}
    return {k: (lo[k], hi[k]) for k in lo}


def rate_error_bound(bench: Bench, box: dict, *, force: float = 12e3, rate: float | None = None, speed: float = 0.0,
                     speed_error: float = 0.0, samples: int = 400, seed: int = 0) -> dict:
    """The largest ``|Delta|`` [N/s] over the box of bench values ``{name: (low, high)}`` and the envelope: sampled
    on a mapped Function (the box's corners, ``samples`` random points, its centre), the worst refined with
    ``nlpsol`` (IPOPT) over the box from the three worst starts. ``rate`` defaults to 90 % of the valve's slew rate at
    zero force (the fastest the valve can change the force, short of its limit), taken at five levels between
    ``-rate`` and ``rate``. Returns ``{delta_max_N_s, worst: {name: value}, ...}``."""
    plant = plant_for(bench, loop="open")
    if rate is None:
        lim = valve_limits(bench, 0.0)
        rate = 0.9 * float(min(lim["slew_up_N_per_s"], lim["slew_down_N_per_s"]))
    unknown = [k for k in box if k not in plant.param_names]
    if unknown:
        raise InputError(f"{unknown[0]!r}: not a parameter of the bench's plant, so not one the bound can vary")
    env = _envelope(bench, plant, min(force, 0.85 * bench.F_max), rate, speed, speed_error)
    names, pts = _box_points(box, samples, seed)
    p_nom = plant.param_vector(bench)
    idx = [plant.param_names.index(k) for k in names]
    f = rate_error_function(plant)
    n_env = env.shape[1]
    # every box point over the whole envelope, one point a call on numpy buffers (one map of the envelope's size:
    # a single map over envelope x box took the plant's ~60 parameters per point through DM, 4 s with a rod speed)
    fnum, D, lim = _rate_error_numeric(plant), np.empty((pts.shape[0], n_env)), np.empty((pts.shape[0], n_env))
    p_true = p_nom.copy()
    for i, th_i in enumerate(pts):
        p_true[idx] = th_i
        D[i], lim[i] = on_columns(fnum, env[0:2], env[2:5], env[5:6], env[6:7], p_nom, p_true)
    # where the nominal law asks the valve's limit, the rate is beyond the valve, not a model error: not counted
    A = np.where(lim > 0.5, 0.0, np.abs(D))
    order = np.argsort(A.max(axis=1))[::-1]
    best, worst = float(A.max()), pts[order[0]]
    lo, hi = np.array([box[k][0] for k in names]), np.array([box[k][1] for k in names])
    th = ca.SX.sym("th", len(names))
    pt = ca.SX(p_nom)
    for j, i in enumerate(idx):
        pt[i] = th[j]
    for i_s in order[:3]:  # refine the worst corner or sample: the envelope point it is worst at, the box's values
        j_env = int(np.argmax(A[i_s]))
        e = env[:, j_env]
        sgn = 1.0 if D[i_s, j_env] >= 0 else -1.0
        obj = -sgn * f(e[0:2], e[2:5], e[5], e[6], p_nom, pt)[0]  # the nominal law's limit does not move with pt
        solver = ca.nlpsol("worst", "ipopt", {"x": th, "f": obj},
                           {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 50, "ipopt.sb": "yes"})
        sol = solver(x0=pts[i_s], lbx=lo, ubx=hi)
        val = -float(sol["f"])
        if val > best:
            best, worst = val, np.clip(np.asarray(sol["x"]).ravel(), lo, hi)
    return {"delta_max_N_s": best, "worst": dict(zip(names, worst.tolist(), strict=True)), "rate_N_s": rate,
            "speed_m_s": speed, "speed_error_m_s": speed_error, "force_N": force, "points": int(A.size),
            "limited_points": int((lim > 0.5).sum()),
            "rule": "max |Delta| over the box's corners, random points and centre times the envelope (where the "
                    "nominal law is within the valve's limit), refined by IPOPT"}


def design_smc(bench: Bench, Ts: float = 1e-3, *, variant: str = "smc", box: dict | None = None, gm: float = 10.0,
               pm: float = 60.0, point_force: float = 0.0, force: float = 12e3, rate: float | None = None,
               speed: float = 0.0, speed_error: float = 0.0, adaptive: bool = False, samples: int = 400,
               seed: int = 0) -> SMCDesign:
    """The sliding-mode law for ``bench`` at ``Ts`` [s] (the module's rule). ``box``: the uncertain bench values
    ``{name: (low, high)}`` (default :func:`mismatch_box`); the envelope's ``force`` [N], ``rate`` [N/s], ``speed``
    [m/s], ``speed_error`` [m/s] as :func:`rate_error_bound` takes them."""
    w_s = _largest_gain(bench, Ts, gm, pm, point_force, variant, adaptive)
    bound = rate_error_bound(bench, mismatch_box(bench) if box is None else box, force=force, rate=rate,
                             speed=speed, speed_error=speed_error, samples=samples, seed=seed)
    dmax = bound["delta_max_N_s"]
    if not dmax > 0:
        raise InputError("the uncertainty set changes nothing the law sees (Delta_max = 0): give a box of bench values")
    d = _gains(Ts, variant, w_s, dmax, adaptive)
    mg = smc_margins(d, bench, point_force)
    why = {"omega_s_rad_s": w_s, "lam_rule": f"omega_s / {LAM_RATIO:g}", "k_rule": f"(1 + {ETA:g}) Delta_max",
           "phi_rule": "k / omega_s", "targets": {"gm_db": gm, "pm_deg": pm}, "margins": mg, "bound": bound,
           "reach_rate_N_s": ETA * dmax}
    if variant == "smc_st":
        why["st_rule"] = (f"alpha = 1.5 sqrt(L), beta = 1.1 L (Levant 1998), L = Delta_max omega_s / {LAM_RATIO:g}"
                          + ("; adaptive: alpha from alpha/2 to 2 alpha, band mu = phi/2" if adaptive else ""))
    return _gains(Ts, variant, w_s, dmax, adaptive, why)


def designs_for_run(bench: Bench, settings: MPCSettings, controllers, given: dict) -> dict:
    """The sliding-mode laws a sampled run asks for (the names of :data:`~pneuforce.control.smc.VARIANTS` among
    ``controllers``): given, or designed from the bench at the run's ``Ts`` about its linearization point (once per
    bench, ``Ts``, variant and point in a process: the report's four scenarios on one bench share it)."""
    return {name: given.get(name) or _default_design(bench, float(settings.Ts), name,
                                                     float(settings.point_force or 0.0))
            for name in controllers if name in VARIANTS}


@built_once(maxsize=16)
def _default_design(bench: Bench, Ts: float, variant: str, point_force: float) -> SMCDesign:
    return design_smc(bench, Ts, variant=variant, point_force=point_force)


def run_summary(d: SMCDesign, log, bench: Bench) -> dict:
    """A sliding-mode run's design and how it behaved: the time inside the layer, the chattering figures
    (:func:`~pneuforce.control.chattering.chattering`)."""
    s = log["s_N"].to_numpy()
    mg = d.derivation.get("margins", {})
    return {"variant": VARIANTS[d.variant], "lam_rad_s": d.lam, "k_N_s": d.k, "phi_N": d.phi,
            "omega_s_rad_s": d.omega_s, "alpha": d.alpha, "inside_layer_fraction": float(np.mean(np.abs(s) <= d.phi)),
            "gain_margin_db": mg.get("gain_margin_db"), "phase_margin_deg": mg.get("phase_margin_deg"),
            "delta_max_N_s": d.derivation.get("bound", {}).get("delta_max_N_s"),
            **chattering(log["t_s"].to_numpy(), log["V_ref_V"].to_numpy(), bench, log["x_Cv"].to_numpy())}


def with_friction_band(d: SMCDesign, bench: Bench, force: float = 0.0, preview: bool = False) -> SMCDesign:
    """The law ``d`` with the wider friction band of :func:`~pneuforce.control.compensators.preview_friction`
    (``5 v_brk``): its equivalent control starts asking for a reversal's friction change while the present speed is
    still well away from zero, from the present speed and acceleration alone (no preview). With ``preview`` the
    friction term also reads the actuator's command the rule's lead ahead (the preview flow feedforward's rule, for
    the valve's reversal time at ``force`` [N]), rounded to whole samples (at least one)."""
    lim = valve_limits(bench, force)
    t_rev = 2.0 * bench.F_brk / min(lim["slew_up_N_per_s"], lim["slew_down_N_per_s"])
    lead, v_brk = preview_friction(bench, t_rev)
    n = max(1, int(round(lead / d.Ts))) if preview else 0
    return dataclasses.replace(d, lead=n, v_brk_ff=v_brk,
                               derivation={**d.derivation, "friction_band": {
                                   "lead_s": n * d.Ts, "v_brk_ff_m_s": v_brk, "reversal_time_s": t_rev}})
