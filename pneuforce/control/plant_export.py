"""The plant out of Python: a fixed-step implicit integrator step in C99, for HIL and as a virtual bench.

``export_plant(bench, out_dir, rate, loop, scheme)`` writes the nonlinear plant (the one CasADi plant,
:func:`pneuforce.model.plant.plant_for`, with the bench's numbers folded in) as a C library that advances
the semi-explicit DAE ``x' = f(x, z, u)``, ``0 = g(x, z, u)`` by one step ``h = 1/rate`` with the input held
over the step (docs/controllers.md K6):

* ``be``: backward Euler, the paper's ``ode1be`` (order 1, L-stable);
* ``radau2``: the two-stage Radau IIA collocation method (order 3, L-stable, stiffly accurate).

CasADi generates the residual of the step's equations (in the plant's scaled variables) and the inverse of
its Newton matrix; the C around them is a simplified Newton iteration that keeps the inverse from step to
step and refreshes it only when the iteration slows down -- the strategy of Hairer and Wanner's RADAU5.
The loop falls back to full Newton for a step that the kept inverse cannot converge (the valve's port
switch is a kink). That loop is written here, not taken from CasADi, because CasADi's fixed-step
integrators factorise the Newton matrix at every step, which at 100 kHz is most of the cost. Nothing is
allocated: the state is a caller-owned struct.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..analysis.operating import trim
from ..errors import InputError, renamed
from ..model.params import Bench
from ..model.plant import plant_for
from ..outputs import staged_folder
from .export import PRAGMA, c_string, makefile

__all__ = ["export_plant", "step_equations", "METHODS"]

#: method -> (Butcher matrix A, nodes c) of the collocation schemes (both stiffly accurate: x+ = the last stage)
METHODS = {
    "be": (np.array([[1.0]]), np.array([1.0])),
    "radau2": (np.array([[5.0 / 12.0, -1.0 / 12.0], [3.0 / 4.0, 1.0 / 4.0]]), np.array([1.0 / 3.0, 1.0])),
}


def step_equations(plant, p, method: str):
    """The step's residual ``r(w, xs, u, h)``, the inverse of its Newton matrix (row-major) and the outputs.

    ``w`` stacks the stages' scaled states and algebraic variables ``[X_1/Sx, Z_1/Sz, ..., X_s/Sx, Z_s/Sz]``;
    ``xs`` is the scaled state at the start of the step. The last stage is the state at the end of the step.
    """
    if method not in METHODS:
        raise InputError(f"scheme = {method!r}: known are {', '.join(METHODS)}")
    A, _ = METHODS[method]
    s, nx, nz = A.shape[0], plant.nx, plant.nz
    nw = s * (nx + nz)
    Sx, Sz = plant.x_scale, plant.z_scale
    w = ca.SX.sym("w", nw)
    xs = ca.SX.sym("xs", nx)
    u = ca.SX.sym("u", plant.nu * s)  # the input at each stage's time t + c_i h
    h = ca.SX.sym("h")
    stages = [w[i * (nx + nz):(i + 1) * (nx + nz)] for i in range(s)]
    F, G = [], []
    for i, st in enumerate(stages):
        ode, alg, _ = plant.f(st[:nx] * Sx, st[nx:] * Sz, u[i * plant.nu:(i + 1) * plant.nu], p)
        F.append(ode / Sx)
        G.append(alg)
    res = []
    for i, st in enumerate(stages):
        res += [st[:nx] - xs - h * sum(float(A[i, j]) * F[j] for j in range(s) if A[i, j] != 0.0), G[i]]
    r = ca.vertcat(*res)
    J = ca.jacobian(r, w)
    Jinv = ca.solve(J, ca.SX.eye(nw))
    xo, zo, uo = ca.SX.sym("xo", nx), ca.SX.sym("zo", nz), ca.SX.sym("uo", plant.nu)
    _, _, y = plant.f(xo * Sx, zo * Sz, uo, p)
    # CasADi writes a dense matrix column by column: the transpose comes out as the row-major inverse
    return (ca.Function("pf_plant_res", [w, xs, u, h], [r]), ca.Function("pf_plant_jinv", [w, xs, u, h], [Jinv.T]),
            ca.Function("pf_plant_out", [xo, zo, uo], [y]))


def _vec(values) -> str:
    return "{" + ", ".join(repr(float(v)) for v in np.ravel(values)) + "}"


def export_plant(bench: Bench, out_dir, rate: float = 1e5, loop: str = "open", scheme: str | None = None,
                 force: float = 0.0, x_rod: float = 0.0, *, method: str | None = None, overwrite: bool = False) -> dict:
    """Write the C step of the bench's plant at ``rate`` [Hz] into ``out_dir``; returns the written files.

    ``loop="open"`` (HIL: the input is the valve command ``V_ref`` and the rod motion; the outputs include the
    measured force and pressures) or ``"closed"`` (the virtual bench with its PI and delays: the input is
    ``F_set``). The initial state is the equilibrium holding ``force`` [N] with the rod at ``x_rod`` [m].
    ``scheme`` is the integration scheme, ``"be"`` (default) or ``"radau2"`` (``method``: its old name, deprecated;
    the PI export's ``method`` is its discretisation, docs/conventions.md U2).

    Examples
    --------
    >>> import tempfile
    >>> from pneuforce.model.benchfile import load_bench
    >>> files = export_plant(load_bench("bertolino2025"), tempfile.mkdtemp() + "/plant")
    >>> "pneuforce_plant.c" in files
    True
    """
    method = renamed("method", "scheme", method, scheme, "export_plant") or "be"
    if not (np.isfinite(rate) and 1e3 <= rate <= 1e7):
        raise InputError(f"rate = {rate!r} Hz: allowed [1e3, 1e7] Hz")
    if loop not in ("open", "closed"):
        raise InputError(f"loop = {loop!r}: open or closed")
    with staged_folder(out_dir, overwrite) as out:
        _write_export_plant(bench, rate, loop, method, force, x_rod, out)
        names = sorted(q.name for q in out.iterdir())
    return {n: Path(out_dir) / n for n in names}


def _write_export_plant(bench: Bench, rate: float, loop: str, method: str, force: float, x_rod: float,
                        out: Path) -> None:
    """The files of :func:`export_plant`, written into ``out`` (a staging folder)."""
    plant = plant_for(bench, loop=loop)
    p = plant.param_vector(bench)
    fres, fjinv, fout = step_equations(plant, p, method)
    op = trim(bench, force, x_rod, loop=loop, plant=plant)
    cg = ca.CodeGenerator("pf_plant_core", {"with_header": True, "casadi_real": "double", "casadi_int": "int"})
    for f in (fres, fjinv, fout):
        cg.add(f)
    cg.generate(str(out) + "/")
    core = out / "pf_plant_core.c"
    core.write_text(PRAGMA + core.read_text())
    s = METHODS[method][0].shape[0]
    nx, nz, nu, ny = plant.nx, plant.nz, plant.nu, len(plant.output_names)
    sz = {k: max(max(getattr(f, k)() for f in (fres, fjinv, fout)), 1) for k in ("sz_arg", "sz_res", "sz_iw", "sz_w")}
    lines = ["/* pneuforce: the bench's plant, generated; do not edit. */", "#ifndef PF_PLANT_PARAMS_H",
             "#define PF_PLANT_PARAMS_H", f"/* bench: {c_string(bench.name)} ({c_string(bench.source)}); "
             f"{loop}-loop plant, method {method} */"]
    for name, value in zip(plant.param_names, p, strict=True):
        prov = bench.provenance.get(name, "derived")
        lines.append(f"/* {name} = {float(value)!r} SI, {prov} */")
    lines += [f"#define PF_PLANT_NX {nx}", f"#define PF_PLANT_NZ {nz}", f"#define PF_PLANT_NU {nu}",
              f"#define PF_PLANT_NY {ny}", f"#define PF_PLANT_STAGES {s}", f"#define PF_PLANT_NW {s * (nx + nz)}",
              f"#define PF_PLANT_H {1.0 / rate!r} /* step [s] */",
              f"#define PF_PLANT_NODES {_vec(METHODS[method][1])} /* stage times, fractions of the step */",
              f"#define PF_PLANT_RATE {float(rate)!r} /* Hz */",
              "#define PF_PLANT_TOL 1e-9 /* Newton: the largest scaled correction accepted as converged */",
              "#define PF_PLANT_MAXIT 8 /* Newton iterations before the step is declared failed */",
              f"#define PF_PLANT_SZ_ARG {sz['sz_arg']}", f"#define PF_PLANT_SZ_RES {sz['sz_res']}",
              f"#define PF_PLANT_SZ_IW {sz['sz_iw']}", f"#define PF_PLANT_SZ_W {sz['sz_w']}",
              f"/* states: {', '.join(f'{n} [{u}]' for n, u in zip(plant.state_names, plant.state_units, strict=True))}"
              " */",
              f"/* algebraic: {', '.join(plant.alg_names)}; inputs: "
              f"{', '.join(f'{n} [{u}]' for n, u in zip(plant.input_names, plant.input_units, strict=True))} */",
              f"/* outputs: {', '.join(plant.output_names)} */",
              f"#define PF_PLANT_X_SCALE {_vec(plant.x_scale)}", f"#define PF_PLANT_Z_SCALE {_vec(plant.z_scale)}",
              f"#define PF_PLANT_X0 {_vec(op.x)} /* the equilibrium holding {force:g} N */",
              f"#define PF_PLANT_Z0 {_vec(op.z)}", f"#define PF_PLANT_U0 {_vec(op.u)}", "#endif", ""]
    (out / "plant_params.h").write_text("\n".join(lines))
    (out / "pneuforce_plant.h").write_text(_PLANT_H)
    (out / "pneuforce_plant.c").write_text(_PLANT_C)
    sine_input = plant.input_names.index("F_set" if loop == "closed" else "V_ref")
    amp = 1000.0 if loop == "closed" else 1.0
    (out / "main.c").write_text(_PLANT_MAIN.replace("@IN@", str(sine_input)).replace("@AMP@", repr(amp)))
    (out / "Makefile").write_text(makefile("plant", "pneuforce_plant", "pneuforce_plant.c pf_plant_core.c",
                                           "pneuforce_plant.h pf_plant_core.h plant_params.h"))


_PLANT_H = """/* pneuforce: the bench's plant as a fixed-step implicit integrator step (generated). */
#ifndef PNEUFORCE_PLANT_H
#define PNEUFORCE_PLANT_H
#include <stddef.h>
#include "plant_params.h"
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    double xs[PF_PLANT_NX], zs[PF_PLANT_NZ];   /* the state and the algebraic variables, scaled */
    double w[PF_PLANT_NW], w_prev[PF_PLANT_NW], w_prev2[PF_PLANT_NW]; /* the last three steps' stages */
    double jinv[PF_PLANT_NW * PF_PLANT_NW];     /* inverse Newton matrix, kept from step to step */
    double t;                                   /* time [s] */
    long steps, iterations, refreshes;          /* counters */
    int have_jinv, have_prev;                   /* how many earlier steps the predictor has (0, 1, 2) */
} pf_plant_state;

/* The equilibrium of the export (PF_PLANT_X0, PF_PLANT_Z0). */
void pf_plant_init(pf_plant_state *s);
/* Any state: x [SI, PF_PLANT_NX values], z [SI]. */
void pf_plant_reset(pf_plant_state *s, const double *x, const double *z);
/* One step of PF_PLANT_H with the input u [SI, PF_PLANT_NU values] held over it (a sampled command, as
   in HIL). Returns the Newton iterations (> 0), or -1 when the iteration did not converge (the state is
   left as it was). */
int pf_plant_step(pf_plant_state *s, const double *u);
/* The same with the input at each stage's time t + c_i h (PF_PLANT_STAGES x PF_PLANT_NU values, stage by
   stage; c = PF_PLANT_NODES): the method's full order for a smooth input. */
int pf_plant_step_stages(pf_plant_state *s, const double *u);
/* The state [SI] and the outputs [SI] at the current state for the input u. */
void pf_plant_state_si(const pf_plant_state *s, double *x, double *z);
void pf_plant_outputs(const pf_plant_state *s, const double *u, double *y);
double pf_plant_step_size(void);
/* n steps with the stage inputs u (n x PF_PLANT_STAGES x PF_PLANT_NU); the SI state after each step into x
   (n x PF_PLANT_NX) and, when y is not NULL, the outputs there at the step's last input (n x PF_PLANT_NY).
   Returns the number of steps done (n, or the failed step's index). */
long pf_plant_run(pf_plant_state *s, long n, const double *u, double *x, double *y);
/* nx, nz, nu, ny, stages */
void pf_plant_dims(int *d);
size_t pf_plant_state_size(void);

#ifdef __cplusplus
}
#endif
#endif
"""

_PLANT_C = """/* pneuforce: the bench's plant as a fixed-step implicit integrator step (generated). */
#include <math.h>
#include <string.h>
#include "pneuforce_plant.h"
#include "pf_plant_core.h"

static const double X_SCALE[PF_PLANT_NX] = PF_PLANT_X_SCALE, Z_SCALE[PF_PLANT_NZ] = PF_PLANT_Z_SCALE;
static const double X0[PF_PLANT_NX] = PF_PLANT_X0, Z0[PF_PLANT_NZ] = PF_PLANT_Z0;
#define NXZ (PF_PLANT_NX + PF_PLANT_NZ)

double pf_plant_step_size(void) { return PF_PLANT_H; }
size_t pf_plant_state_size(void) { return sizeof(pf_plant_state); }

void pf_plant_dims(int *d) {
    d[0] = PF_PLANT_NX; d[1] = PF_PLANT_NZ; d[2] = PF_PLANT_NU; d[3] = PF_PLANT_NY; d[4] = PF_PLANT_STAGES;
}

typedef int (*casadi_fun)(const double **, double **, int *, double *, int);

/* call one CasADi-generated function with the work arrays on the stack */
static void call(casadi_fun f, const double *a0, const double *a1, const double *a2, double h, double *r0) {
    const double *arg[PF_PLANT_SZ_ARG];
    double *res[PF_PLANT_SZ_RES];
    int iw[PF_PLANT_SZ_IW];
    double w[PF_PLANT_SZ_W];
    arg[0] = a0; arg[1] = a1; arg[2] = a2; arg[3] = &h;
    res[0] = r0;
    f(arg, res, iw, w, 0);
}

void pf_plant_reset(pf_plant_state *s, const double *x, const double *z) {
    int i, k;
    memset(s, 0, sizeof(*s));
    for (i = 0; i < PF_PLANT_NX; ++i) s->xs[i] = x[i] / X_SCALE[i];
    for (i = 0; i < PF_PLANT_NZ; ++i) s->zs[i] = z[i] / Z_SCALE[i];
    for (k = 0; k < PF_PLANT_STAGES; ++k) {
        memcpy(s->w + k * NXZ, s->xs, sizeof(s->xs));
        memcpy(s->w + k * NXZ + PF_PLANT_NX, s->zs, sizeof(s->zs));
    }
}

void pf_plant_init(pf_plant_state *s) { pf_plant_reset(s, X0, Z0); }

void pf_plant_state_si(const pf_plant_state *s, double *x, double *z) {
    int i;
    for (i = 0; i < PF_PLANT_NX; ++i) x[i] = s->xs[i] * X_SCALE[i];
    if (z) for (i = 0; i < PF_PLANT_NZ; ++i) z[i] = s->zs[i] * Z_SCALE[i];
}

void pf_plant_outputs(const pf_plant_state *s, const double *u, double *y) {
    const double *arg[PF_PLANT_SZ_ARG];
    double *res[PF_PLANT_SZ_RES];
    int iw[PF_PLANT_SZ_IW];
    double w[PF_PLANT_SZ_W];
    arg[0] = s->xs; arg[1] = s->zs; arg[2] = u;
    res[0] = y;
    pf_plant_out(arg, res, iw, w, 0);
}

/* Simplified Newton on the stages: w <- w - Jinv r(w) with the kept inverse; when that iteration slows down
   (a contraction worse than 1/2) or fails, the step starts again from the predictor with full Newton (the
   inverse formed at every iterate), which also crosses the kinks of the valve's port switching. */
int pf_plant_step(pf_plant_state *s, const double *u) {
    double us[PF_PLANT_NU * PF_PLANT_STAGES];
    int k;
    for (k = 0; k < PF_PLANT_STAGES; ++k) memcpy(us + k * PF_PLANT_NU, u, sizeof(double) * PF_PLANT_NU);
    return pf_plant_step_stages(s, us);
}

int pf_plant_step_stages(pf_plant_state *s, const double *u) {
    double w[PF_PLANT_NW], r[PF_PLANT_NW], dw, norm, prev;
    int i, j, it, attempt;
    for (attempt = 0; attempt < 2; ++attempt) {
        /* predictor: the last stages extrapolated quadratically (linearly, or held, on the first steps) */
        for (i = 0; i < PF_PLANT_NW; ++i)
            w[i] = s->have_prev >= 2 ? 3.0 * s->w[i] - 3.0 * s->w_prev[i] + s->w_prev2[i]
                 : s->have_prev == 1 ? 2.0 * s->w[i] - s->w_prev[i] : s->w[i];
        if (!s->have_jinv || attempt > 0) {
            call(pf_plant_jinv, w, s->xs, u, PF_PLANT_H, s->jinv);
            s->have_jinv = 1;
            s->refreshes += 1;
        }
        prev = INFINITY;
        for (it = 1; it <= PF_PLANT_MAXIT; ++it) {
            if (attempt > 0 && it > 1) {  /* full Newton: the inverse at the iterate (a kink, e.g. a port switch) */
                call(pf_plant_jinv, w, s->xs, u, PF_PLANT_H, s->jinv);
                s->refreshes += 1;
            }
            call(pf_plant_res, w, s->xs, u, PF_PLANT_H, r);
            norm = 0.0;
            for (i = 0; i < PF_PLANT_NW; ++i) {
                const double *row = s->jinv + i * PF_PLANT_NW;
                double acc = 0.0;
                for (j = 0; j < PF_PLANT_NW; ++j) acc += row[j] * r[j];
                w[i] -= acc;
                dw = fabs(acc);
                if (dw > norm || dw != dw) norm = dw;  /* a NaN counts as the largest */
            }
            if (norm <= PF_PLANT_TOL) {
                memcpy(s->w_prev2, s->w_prev, sizeof(w));
                memcpy(s->w_prev, s->w, sizeof(w));
                memcpy(s->w, w, sizeof(w));
                memcpy(s->xs, w + (PF_PLANT_STAGES - 1) * NXZ, sizeof(s->xs));
                memcpy(s->zs, w + (PF_PLANT_STAGES - 1) * NXZ + PF_PLANT_NX, sizeof(s->zs));
                if (s->have_prev < 2) s->have_prev += 1;
                s->t += PF_PLANT_H;
                s->steps += 1;
                s->iterations += it;
                return it;
            }
            if (attempt == 0 && !(norm < 0.5 * prev)) break;  /* too slow (or diverging): full Newton */
            prev = norm;
        }
    }
    return -1;
}

long pf_plant_run(pf_plant_state *s, long n, const double *u, double *x, double *y) {
    long k;
    for (k = 0; k < n; ++k) {
        const double *uk = u + k * PF_PLANT_STAGES * PF_PLANT_NU;
        if (pf_plant_step_stages(s, uk) < 0) return k;
        pf_plant_state_si(s, x + k * PF_PLANT_NX, NULL);
        if (y) pf_plant_outputs(s, uk + (PF_PLANT_STAGES - 1) * PF_PLANT_NU, y + k * PF_PLANT_NY);
    }
    return n;
}
"""

_PLANT_MAIN = """/* pneuforce: a smoke run of the exported plant: 1 s of a 10 rad/s sine on its command input from the
   exported equilibrium; prints the state at the end and the speed against real time. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <math.h>
#include <time.h>
#include "pneuforce_plant.h"

int main(void) {
    static pf_plant_state s;
    double u[PF_PLANT_NU] = PF_PLANT_U0, u0 = u[@IN@], x[PF_PLANT_NX], t;
    long k, n = (long)(1.0 / PF_PLANT_H + 0.5);
    struct timespec a, b;
    int i;
    pf_plant_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (k = 0; k < n; ++k) {
        t = (k + 1) * PF_PLANT_H;
        u[@IN@] = u0 + @AMP@ * sin(10.0 * t);
        if (pf_plant_step(&s, u) < 0) { fprintf(stderr, "step %ld failed at t = %g s\\n", k, t); return 1; }
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    t = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
    pf_plant_state_si(&s, x, NULL);
    for (i = 0; i < PF_PLANT_NX; ++i) printf("%.12g\\n", x[i]);
    printf("%ld steps in %.4f s: %.1fx real time, %.2f Newton iterations per step, %ld refreshes\\n", n, t,
           1.0 / t, (double)s.iterations / s.steps, s.refreshes);
    return 0;
}
"""
