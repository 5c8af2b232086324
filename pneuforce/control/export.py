"""Controllers out of Python: C99 code for the bench's real-time target.

Two exports (docs/controllers.md K6): the bench's PI, and the linear MPC with its Kalman filter, its QP and
its fallback chain.

``export_pi(bench, out_dir, Ts)`` writes a self-contained C library of the bench's PI (docs/controllers.md
K1-K2): the law is the compiled CasADi Function of :func:`pneuforce.model.pi.discrete_pi_function`, generated
by CasADi's code generator, wrapped in a small API with its state in a caller-owned struct (no allocation at
all), and the bench's numbers in a generated header with their provenance:

* ``pneuforce_pi.h`` / ``.c``: ``pf_pi_init``, ``pf_pi_reset``, ``pf_pi_step(state, F_set, F_m, V_ff,
  applied, track) -> V_ref`` (``track = 1``: the integrator follows ``applied``, for a bumpless take-over);
* ``pf_pi_core.c`` / ``.h``: the CasADi-generated law;
* ``bench_params.h``: gains, limits, sample time, each with its provenance and note from the bench file;
* ``Makefile`` and ``main.c`` (a smoke run that prints a step response of the law).

The files compile with ``-std=c99 -Wall -Wextra -Werror -O2``. CasADi's generated functions keep one
signature whose work arguments a function this small does not use; the generated file silences that one
warning (``-Wunused-parameter``) with a pragma, nothing else.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import InputError
from ..model.params import Bench
from ..model.pi import discrete_pi_function
from ..outputs import staged_folder

__all__ = ["export_pi", "export_mpc", "DAQP_VERSION", "daqp_sources", "makefile", "c_string", "PRAGMA", "define_macro",
           "stamp_lines"]

#: the DAQP release whose C sources are vendored in ``pneuforce/control/vendor/daqp`` (see its README)
DAQP_VERSION = "0.11.0"

PRAGMA = '#if defined(__GNUC__)\n#pragma GCC diagnostic ignored "-Wunused-parameter"\n#endif\n'


def c_string(text: str) -> str:
    return text.replace("*/", "* /").replace("\n", " ")


def makefile(what: str, stem: str, sources: str, headers: str, include: str = "-I.") -> str:
    """The Makefile of an export: ``lib<stem>.so`` and ``<short>_main`` from ``main.c``, with the flags the tests
    use (``make``, ``make run``, ``make clean``)."""
    exe = stem.replace("pneuforce_", "") + "_main"
    return f"""# pneuforce: build the exported {what} (make; make run)
CC ?= cc
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -O2
INC = {include}
SRC = {sources}
HDR = {headers}

all: lib{stem}.so {exe}

lib{stem}.so: $(SRC) $(HDR)
\t$(CC) $(CFLAGS) $(INC) -fPIC -shared -o $@ $(SRC) -lm

{exe}: main.c $(SRC) $(HDR)
\t$(CC) $(CFLAGS) $(INC) -o $@ main.c $(SRC) -lm

run: {exe}
\t./{exe}

clean:
\trm -f lib{stem}.so {exe}
"""


def _write_pi_core(out: Path, method: str, anti_windup: str) -> str:
    """The CasADi-generated PI law (``pf_pi_core.c/.h``); returns the C name of the function."""
    f = discrete_pi_function(method, anti_windup)
    cg = ca.CodeGenerator("pf_pi_core", {"with_header": True, "casadi_real": "double", "casadi_int": "int"})
    cg.add(f)
    cg.generate(str(out) + "/")
    core = out / "pf_pi_core.c"
    core.write_text(PRAGMA + core.read_text())
    return f.name()


def define_macro(macro: str, bench: Bench, key: str, value: float, unit: str) -> str:
    prov = bench.provenance.get(key, "unspecified")
    note = c_string(bench.notes.get(key, ""))
    return f"#define {macro} {float(value)!r} /* {key} [{unit}], {prov}: {note} */"


def _bench_params_header(bench: Bench, Ts: float, method: str, extra: tuple = ()) -> str:
    """``bench_params.h``: the PI's numbers (and ``extra`` lines), each with its provenance from the bench file."""
    f = discrete_pi_function(method, bench.anti_windup)
    rows = [("PF_K_P", "K_p", bench.K_p, "V/V"), ("PF_K_I", "K_i", bench.K_i, "1/s"),
            ("PF_V_MAX", "V_max", bench.V_max, "V"), ("PF_T_AW", "T_aw", bench.T_aw, "s"),
            ("PF_K_TF", "K_tf", bench.K_tf, "V/N")]
    lines = ["/* pneuforce: the bench's numbers, generated; do not edit. */", "#ifndef PF_BENCH_PARAMS_H",
             "#define PF_BENCH_PARAMS_H", f"/* bench: {c_string(bench.name)} ({c_string(bench.source)}) */",
             f"/* PI: {method} discretisation, {bench.anti_windup} anti-windup (docs/controllers.md K1-K2) */"]
    lines += [define_macro(macro, bench, key, value, unit) for macro, key, value, unit in rows]
    lines += [f"#define PF_TS {float(Ts)!r} /* sample time [s] */",
              f"#define PF_SZ_ARG {f.sz_arg()}", f"#define PF_SZ_RES {f.sz_res()}",
              f"#define PF_SZ_IW {max(f.sz_iw(), 1)}", f"#define PF_SZ_W {max(f.sz_w(), 1)}", *extra, "#endif", ""]
    return "\n".join(lines)


def export_pi(bench: Bench, out_dir, Ts: float, method: str = "zoh", *, overwrite: bool = False,
              stamp: dict | None = None) -> dict:
    """Write the C library of the bench's PI sampled at ``Ts`` [s] into ``out_dir``; returns the file paths.

    ``stamp``: the design the PI is of (:meth:`~pneuforce.design.record.Design.stamp`: its hash and provenance),
    written into the header.

    Examples
    --------
    >>> import tempfile
    >>> from pneuforce.model.benchfile import load_bench
    >>> files = export_pi(load_bench("bertolino2025"), tempfile.mkdtemp() + "/pi", 1e-3)
    >>> sorted(files)[:3]
    ['Makefile', 'bench_params.h', 'main.c']
    """
    if not (Ts > 0 and Ts <= 0.1):
        raise InputError(f"Ts = {Ts!r} s: allowed (0, 0.1] s")
    with staged_folder(out_dir, overwrite) as out:
        _write_export_pi(bench, Ts, method, out, stamp)
        names = sorted(p.name for p in out.iterdir())
    return {n: Path(out_dir) / n for n in names}


def stamp_lines(stamp: dict | None) -> tuple:
    """The header's lines naming the design an export is of (its hash and provenance; none without one)."""
    if not stamp:
        return ()
    return (f"/* design: {c_string(stamp['design_hash'])} ({c_string(stamp['design_provenance'])}), from "
            f"{c_string(stamp['design_source'])} (docs/design.md) */",
            f'#define PF_DESIGN_HASH "{c_string(stamp["design_hash"])}"')


def _write_export_pi(bench, Ts, method, out: Path, stamp: dict | None = None) -> None:
    """The files of :func:`export_pi`, written into ``out`` (a staging folder)."""
    name = _write_pi_core(out, method, bench.anti_windup)
    (out / "bench_params.h").write_text(_bench_params_header(bench, Ts, method, stamp_lines(stamp)))

    (out / "pneuforce_pi.h").write_text('''/* pneuforce: the bench's PI as a C99 library (generated). */
#ifndef PNEUFORCE_PI_H
#define PNEUFORCE_PI_H
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    double q;                       /* integrator state [V] */
} pf_pi_state;

void pf_pi_init(pf_pi_state *s);    /* the integrator at 0 */
void pf_pi_reset(pf_pi_state *s, double q0);
/* One sample: setpoint and measured force [N], feedforward [V]; with track = 1 the integrator follows
   `applied` [V] (another controller in charge). Returns the limited valve command V_ref [V]. */
double pf_pi_step(pf_pi_state *s, double F_set, double F_m, double V_ff, double applied, int track);
double pf_pi_sample_time(void);

#ifdef __cplusplus
}
#endif
#endif
''')
    (out / "pneuforce_pi.c").write_text(f'''/* pneuforce: the bench's PI as a C99 library (generated). */
#include "pneuforce_pi.h"
#include "bench_params.h"
#include "pf_pi_core.h"

void pf_pi_init(pf_pi_state *s) {{ s->q = 0.0; }}

void pf_pi_reset(pf_pi_state *s, double q0) {{ s->q = q0; }}

double pf_pi_sample_time(void) {{ return PF_TS; }}

double pf_pi_step(pf_pi_state *s, double F_set, double F_m, double V_ff, double applied, int track) {{
    /* the work arrays live on the stack, sized at generation: nothing is allocated */
    const double *arg[PF_SZ_ARG];
    double *res[PF_SZ_RES];
    int iw[PF_SZ_IW];
    double w[PF_SZ_W];
    double e = PF_K_TF * (F_set - F_m), q = s->q, tr = track ? 1.0 : 0.0;
    double kp = PF_K_P, ki = PF_K_I, vmax = PF_V_MAX, taw = PF_T_AW, ts = PF_TS;
    double u = 0.0, q_next = 0.0, v = 0.0;
    arg[0] = &e; arg[1] = &q; arg[2] = &V_ff; arg[3] = &applied; arg[4] = &tr;
    arg[5] = &kp; arg[6] = &ki; arg[7] = &vmax; arg[8] = &taw; arg[9] = &ts;
    res[0] = &u; res[1] = &q_next; res[2] = &v;
    {name}(arg, res, iw, w, 0);
    s->q = q_next;
    return u;
}}
''')
    (out / "main.c").write_text('''/* pneuforce: a smoke run of the exported PI: a 1000 N step, the force held at 0. */
#include <stdio.h>
#include "pneuforce_pi.h"

int main(void) {
    pf_pi_state s;
    int k;
    pf_pi_init(&s);
    for (k = 0; k < 5; ++k) {
        printf("%d %.9g\\n", k, pf_pi_step(&s, 1000.0, 0.0, 0.0, 0.0, 0));
    }
    return 0;
}
''')
    (out / "Makefile").write_text(makefile("PI", "pneuforce_pi", "pneuforce_pi.c pf_pi_core.c",
                                           "pneuforce_pi.h pf_pi_core.h bench_params.h"))



# ---------------------------------------------------------------------------------------------- the MPC

def daqp_sources() -> Path:
    """The folder of the vendored DAQP C sources (``src/``, ``include/``, ``LICENSE``)."""
    return Path(__file__).parent / "vendor" / "daqp"


def _c_array(ctype: str, name: str, values, comment: str) -> str:
    flat = np.asarray(values).ravel()
    if ctype == "int":
        body = ", ".join(str(int(v)) for v in flat)
    else:
        body = ", ".join(repr(float(v)) for v in flat)  # shortest round-trip form: the exact double
    return f"/* {comment} */\nconst {ctype} {name}[{max(flat.size, 1)}] = {{{body or '0'}}};\n"


def export_mpc(scenario, out_dir, *, overwrite: bool = False, stamp: dict | None = None) -> dict:
    """Write the C library of the MPC of an MPC job spec (:func:`~pneuforce.control.mpc_runner.load_mpc_spec`).

    The same controller as the runner's ``mpc``/``mpc_no_preview`` (docs/controllers.md K3, K6): the scaled
    measurement, the steady-state Kalman update and prediction (with the rod speed when the spec previews
    it), the QP's vectors affine in the parameters (the data extracted from cvxpy once, the same as the
    Python fast path), DAQP warm-started from the previous active set and retried cold, the fallback chain
    (the previous plan shifted, then the PI that runs alongside tracking the applied command), the D/A limit.
    The solver's C is DAQP's own (vendored, :data:`DAQP_VERSION`). Returns the written file paths.

    Examples
    --------
    >>> import tempfile
    >>> from pneuforce.control.mpc_runner import load_mpc_spec
    >>> from pneuforce.model.benchfile import synthesis_dir
    >>> files = export_mpc(load_mpc_spec(synthesis_dir() / "mpc_sine.toml"), tempfile.mkdtemp() + "/mpc")
    >>> "pneuforce_mpc.c" in files
    True
    """
    with staged_folder(out_dir, overwrite) as out:
        _write_export_mpc(scenario, out, stamp)
        names = sorted(p.name for p in out.iterdir())
    return {n: Path(out_dir) / n for n in names}


def _write_export_mpc(scenario, out: Path, stamp: dict | None = None) -> None:
    """The files of :func:`export_mpc`, written into ``out`` (a staging folder)."""
    from .mpc import F_SCALE, P_SCALE, KalmanEstimator, LinearMPC
    from .mpc_runner import mpc_model

    model, settings = mpc_model(scenario)
    bench = scenario.bench
    mpc, kf = LinearMPC(model, settings), KalmanEstimator(model, settings)
    for sub in ("src", "include"):
        shutil.copytree(daqp_sources() / sub, out / "daqp" / sub, dirs_exist_ok=True)
    shutil.copy2(daqp_sources() / "LICENSE", out / "daqp" / "LICENSE")
    pi_name = _write_pi_core(out, "zoh", bench.anti_windup)

    n, N = kf.n, settings.N
    Mq, _, MG = mpc._M
    nv, m = mpc._H.shape[0], mpc._F.shape[0]
    npar = Mq.shape[1]
    if npar != n + 2 + N + 1 + N:  # pragma: no cover - a developer error: the parameter layout changed
        raise RuntimeError("the MPC's parameter vector is not (x, d, r, u_prev, w)")
    extra = (f"/* MPC: spec {c_string(scenario.name)}, model {settings.model} linearised at "
             f"{model.F0:.6g} N (docs/controllers.md K3) */",
             f"#define PF_MPC_N {N} /* horizon [samples] */", f"#define PF_MPC_NX {n} /* model states */",
             f"#define PF_MPC_NA {n + 2} /* estimator states (model + valve offset + force disturbance) */",
             f"#define PF_MPC_NV {nv} /* QP variables (the moves and the pressure softening) */",
             f"#define PF_MPC_M {m} /* QP constraints */", f"#define PF_MPC_NP {npar} /* QP parameters */",
             f"#define PF_MPC_F0 {model.F0!r} /* force at the operating point [N] */",
             f"#define PF_MPC_P10 {float(model.P0[0])!r} /* P1 at the operating point [Pa] */",
             f"#define PF_MPC_P20 {float(model.P0[1])!r} /* P2 at the operating point [Pa] */",
             f"#define PF_MPC_U0 {model.u0!r} /* valve command at the operating point [V] */",
             f"#define PF_MPC_F_SCALE {F_SCALE!r} /* N per model force unit */",
             f"#define PF_MPC_P_SCALE {P_SCALE!r} /* Pa per model pressure unit */",
             f"#define PF_MPC_ROD_PREVIEW {1 if settings.rod_preview else 0} /* the rod speed over the horizon */",
             f"#define PF_MPC_PRIMAL_TOL {settings.daqp_primal_tol!r} /* DAQP's primal feasibility tolerance */",
             f"#define PF_DAQP_VERSION \"{DAQP_VERSION}\"")
    (out / "bench_params.h").write_text(_bench_params_header(bench, settings.Ts, "zoh", extra + stamp_lines(stamp)))
    data = ["/* pneuforce: the MPC's matrices (scaled deviations, docs/controllers.md K3), generated. */",
            '#include "pf_mpc_data.h"', "",
            _c_array("double", "pf_mpc_Aa", kf.Aa, "estimator: x+ = Aa x + Ba u + Bva v, row-major"),
            _c_array("double", "pf_mpc_Ba", kf.Ba, "estimator input column"),
            _c_array("double", "pf_mpc_Bva", kf.Bva, "estimator rod-speed column [per m/s]"),
            _c_array("double", "pf_mpc_Ca", kf.Ca, "measurements (F_m kN, P1 bar, P2 bar), row-major"),
            _c_array("double", "pf_mpc_L", kf.L, "steady-state Kalman gain, row-major"),
            _c_array("double", "pf_mpc_H", mpc._H, "QP Hessian (0.5 x' H x), row-major"),
            _c_array("double", "pf_mpc_A", mpc._F, "QP constraint rows (A x <= b), row-major"),
            _c_array("double", "pf_mpc_f0", mpc._base[0], "QP linear term at zero parameters"),
            _c_array("double", "pf_mpc_Mf", Mq, "its dependence on the parameters, row-major"),
            _c_array("double", "pf_mpc_b0", mpc._base[2], "QP upper bounds at zero parameters"),
            _c_array("double", "pf_mpc_Mb", MG, "their dependence on the parameters, row-major"),
            _c_array("int", "pf_mpc_u_cols", mpc._u_cols, "QP variables that are the moves u_0..u_N-1")]
    (out / "pf_mpc_data.c").write_text("\n".join(data))
    (out / "pf_mpc_data.h").write_text(_MPC_DATA_H)
    (out / "pneuforce_mpc.h").write_text(_MPC_H)
    (out / "pneuforce_mpc.c").write_text(_MPC_C.replace("@PI_NAME@", pi_name))
    (out / "main.c").write_text(_MPC_MAIN)
    (out / "Makefile").write_text(makefile(
        "MPC (DAQP built with the same flags)", "pneuforce_mpc",
        "pneuforce_mpc.c pf_mpc_data.c pf_pi_core.c $(wildcard daqp/src/*.c)",
        "pneuforce_mpc.h pf_mpc_data.h pf_pi_core.h bench_params.h $(wildcard daqp/include/*.h)", "-I. -Idaqp/include"))



_MPC_DATA_H = """/* pneuforce: the MPC's matrices, generated; do not edit. */
#ifndef PF_MPC_DATA_H
#define PF_MPC_DATA_H
#include "bench_params.h"
extern const double pf_mpc_Aa[PF_MPC_NA * PF_MPC_NA], pf_mpc_Ba[PF_MPC_NA], pf_mpc_Bva[PF_MPC_NA];
extern const double pf_mpc_Ca[3 * PF_MPC_NA], pf_mpc_L[PF_MPC_NA * 3];
extern const double pf_mpc_H[PF_MPC_NV * PF_MPC_NV], pf_mpc_A[PF_MPC_M * PF_MPC_NV];
extern const double pf_mpc_f0[PF_MPC_NV], pf_mpc_Mf[PF_MPC_NV * PF_MPC_NP];
extern const double pf_mpc_b0[PF_MPC_M], pf_mpc_Mb[PF_MPC_M * PF_MPC_NP];
extern const int pf_mpc_u_cols[PF_MPC_N];
#endif
"""

_MPC_H = """/* pneuforce: the bench's linear MPC as a C99 library (generated). */
#ifndef PNEUFORCE_MPC_H
#define PNEUFORCE_MPC_H
#include <stddef.h>
#include "bench_params.h"
#include "types.h"  /* DAQP's problem and workspace */
#ifdef __cplusplus
extern "C" {
#endif

/* What one sample did. */
typedef struct {
    int solver_status;   /* DAQP's exit flag (1, 2: optimal); 0 when the solve was rejected by the caller */
    int fallback;        /* 0: the new plan, 1: the previous plan shifted, 2: the PI */
    int iterations;      /* DAQP's iterations */
    double d_valve;      /* estimated valve offset [V/V_max] */
    double d_force_N;    /* estimated force disturbance [N] */
} pf_mpc_info;

/* The controller's whole state; its storage is the caller's (static, stack or heap). */
typedef struct {
    double xa[PF_MPC_NA];                  /* the estimate (scaled deviations), prior before a step */
    double u_prev;                         /* the last applied command [V/V_max deviation] */
    double plan[PF_MPC_N];                 /* the last optimal plan */
    int has_plan, plan_age, preview;
    double pi_q;                           /* the PI alongside: its integrator [V] */
    double pv[PF_MPC_NP];                  /* QP parameters (x, d, r, u_prev, w) */
    double H[PF_MPC_NV * PF_MPC_NV], A[PF_MPC_M * PF_MPC_NV];
    double f[PF_MPC_NV], bu[PF_MPC_M], bl[PF_MPC_M], x[PF_MPC_NV], lam[PF_MPC_M];
    int sense[PF_MPC_M];                   /* the warm start: the last active set */
    DAQPProblem qp;
    DAQPSettings settings;
    DAQPWorkspace work;
    int ready;
} pf_mpc_state;

/* Set up (the only place memory is allocated: DAQP's workspace). preview = 1: the setpoint's next N samples
   are the reference over the horizon; 0: the current setpoint held over it. Returns 0, or DAQP's (< 0)
   error. */
int pf_mpc_init(pf_mpc_state *s, int preview);
/* Back to the operating point: estimate, plan, warm start and PI cleared (no allocation). */
void pf_mpc_reset(pf_mpc_state *s);
/* One sample. y: measured F_m [N], P1, P2 [Pa]; F_ref: the setpoint now and over the next N samples [N]
   (N + 1 values; only F_ref[0] is read without preview); v_rod: the rod speed [m/s] now and over the horizon
   (N values) or NULL for a still rod; reject = 1 declares this sample's solve failed (a watchdog or a test).
   Returns the valve command V_ref [V], within the D/A limit. info may be NULL. */
double pf_mpc_step(pf_mpc_state *s, const double y[3], const double *F_ref, const double *v_rod, int reject,
                   pf_mpc_info *info);
void pf_mpc_free(pf_mpc_state *s);
size_t pf_mpc_state_size(void);
double pf_mpc_sample_time(void);
int pf_mpc_horizon(void);

#ifdef __cplusplus
}
#endif
#endif
"""

_MPC_C = """/* pneuforce: the bench's linear MPC as a C99 library (generated). */
#include <math.h>
#include <string.h>
#include "pneuforce_mpc.h"
#include "pf_mpc_data.h"
#include "pf_pi_core.h"
#include "api.h"
#include "constants.h"
#include "utils.h"

size_t pf_mpc_state_size(void) { return sizeof(pf_mpc_state); }
double pf_mpc_sample_time(void) { return PF_TS; }
int pf_mpc_horizon(void) { return PF_MPC_N; }

/* the bench's PI (the same CasADi-generated law as the PI export): output, and the next integrator state */
static double pi_law(double e, double q, double applied, int track, double *q_next) {
    const double *arg[PF_SZ_ARG];
    double *res[PF_SZ_RES];
    int iw[PF_SZ_IW];
    double w[PF_SZ_W];
    double ff = 0.0, tr = track ? 1.0 : 0.0, kp = PF_K_P, ki = PF_K_I, vmax = PF_V_MAX, taw = PF_T_AW, ts = PF_TS;
    double u = 0.0, qn = 0.0, v = 0.0;
    arg[0] = &e; arg[1] = &q; arg[2] = &ff; arg[3] = &applied; arg[4] = &tr;
    arg[5] = &kp; arg[6] = &ki; arg[7] = &vmax; arg[8] = &taw; arg[9] = &ts;
    res[0] = &u; res[1] = &qn; res[2] = &v;
    @PI_NAME@(arg, res, iw, w, 0);
    if (q_next) *q_next = qn;
    return u;
}

/* y = c + M p for a row-major M (rows x cols) */
static void affine(double *y, const double *c, const double *M, const double *p, int rows, int cols) {
    int i, j;
    for (i = 0; i < rows; ++i) {
        double acc = c[i];
        for (j = 0; j < cols; ++j) acc += M[i * cols + j] * p[j];
        y[i] = acc;
    }
}

void pf_mpc_reset(pf_mpc_state *s) {
    int i;
    for (i = 0; i < PF_MPC_NA; ++i) s->xa[i] = 0.0;
    for (i = 0; i < PF_MPC_N; ++i) s->plan[i] = 0.0;
    for (i = 0; i < PF_MPC_M; ++i) s->sense[i] = 0;
    s->u_prev = 0.0;
    s->has_plan = 0;
    s->plan_age = 0;
    s->pi_q = 0.0;
}

int pf_mpc_init(pf_mpc_state *s, int preview) {
    int i, flag;
    memset(s, 0, sizeof(*s));
    s->preview = preview;
    memcpy(s->H, pf_mpc_H, sizeof(s->H));
    memcpy(s->A, pf_mpc_A, sizeof(s->A));
    for (i = 0; i < PF_MPC_NV; ++i) s->f[i] = pf_mpc_f0[i];
    for (i = 0; i < PF_MPC_M; ++i) { s->bu[i] = pf_mpc_b0[i]; s->bl[i] = -1e30; }
    s->qp.n = PF_MPC_NV; s->qp.m = PF_MPC_M; s->qp.ms = 0;
    s->qp.H = s->H; s->qp.f = s->f; s->qp.A = s->A; s->qp.bupper = s->bu; s->qp.blower = s->bl;
    s->qp.sense = s->sense; s->qp.break_points = NULL; s->qp.nh = 0; s->qp.problem_type = 0;
    daqp_default_settings(&s->settings);
    s->settings.primal_tol = PF_MPC_PRIMAL_TOL;
    s->work.settings = &s->settings;
    flag = setup_daqp(&s->qp, &s->work, NULL);
    if (flag < 0) return flag;
    s->ready = 1;
    pf_mpc_reset(s);
    return 0;
}

void pf_mpc_free(pf_mpc_state *s) {
    if (!s->ready) return;
    s->work.settings = NULL;  /* the settings are the caller's storage, not DAQP's */
    free_daqp_ldp(&s->work);
    free_daqp_workspace(&s->work);
    s->ready = 0;
}

/* DAQP on the current f, bu and sense; returns its exit flag */
static int solve(pf_mpc_state *s, DAQPResult *res) {
    /* the masks of DAQP's one-shot solve (daqp_quadprog), on the workspace made once in pf_mpc_init */
    const int mask = DAQP_UPDATE_v + DAQP_UPDATE_d + DAQP_UPDATE_sense + DAQP_UPDATE_unconstrained;
    int flag = daqp_update_ldp(mask, &s->work, &s->qp);
    if (flag < 0) return flag;
    res->x = s->x;
    res->lam = s->lam;
    daqp_solve(res, &s->work);
    return res->exitflag;
}

double pf_mpc_step(pf_mpc_state *s, const double y[3], const double *F_ref, const double *v_rod, int reject,
                   pf_mpc_info *info) {
    const int n = PF_MPC_NX, N = PF_MPC_N, na = PF_MPC_NA;
    double ys[3], innov[3], xp[PF_MPC_NA], u_dev, V, e_pi, v0;
    int i, j, flag, optimal, fallback = 0;
    DAQPResult res;
    memset(&res, 0, sizeof(res));
    /* measurement update on the scaled deviations */
    ys[0] = (y[0] - PF_MPC_F0) / PF_MPC_F_SCALE;
    ys[1] = (y[1] - PF_MPC_P10) / PF_MPC_P_SCALE;
    ys[2] = (y[2] - PF_MPC_P20) / PF_MPC_P_SCALE;
    for (i = 0; i < 3; ++i) {
        double acc = ys[i];
        for (j = 0; j < na; ++j) acc -= pf_mpc_Ca[i * na + j] * s->xa[j];
        innov[i] = acc;
    }
    for (j = 0; j < na; ++j) s->xa[j] += pf_mpc_L[j * 3] * innov[0] + pf_mpc_L[j * 3 + 1] * innov[1]
                                         + pf_mpc_L[j * 3 + 2] * innov[2];
    /* the QP's parameters: state, disturbances, reference, previous input, rod speed */
    for (j = 0; j < na; ++j) s->pv[j] = s->xa[j];
    for (j = 0; j < N; ++j) s->pv[na + j] = ((s->preview ? F_ref[1 + j] : F_ref[0]) - PF_MPC_F0) / PF_MPC_F_SCALE;
    s->pv[na + N] = s->u_prev;
    for (j = 0; j < N; ++j) s->pv[na + N + 1 + j] = (PF_MPC_ROD_PREVIEW && v_rod) ? v_rod[j] : 0.0;
    affine(s->f, pf_mpc_f0, pf_mpc_Mf, s->pv, PF_MPC_NV, PF_MPC_NP);
    affine(s->bu, pf_mpc_b0, pf_mpc_Mb, s->pv, PF_MPC_M, PF_MPC_NP);
    /* warm start from the last active set; a stale working set can be inconsistent: retry cold */
    flag = solve(s, &res);
    if (flag != 1 && flag != 2) {
        for (i = 0; i < PF_MPC_M; ++i) s->sense[i] = 0;
        flag = solve(s, &res);
    }
    optimal = (flag == 1 || flag == 2);
    if (optimal) {
        for (i = 0; i < PF_MPC_M; ++i) s->sense[i] = (s->lam[i] != 0.0) ? DAQP_ACTIVE : 0;
        for (j = 0; j < N; ++j) if (!isfinite(s->x[pf_mpc_u_cols[j]])) optimal = 0;
    }
    if (reject) optimal = 0;
    e_pi = PF_K_TF * (F_ref[0] - y[0]);
    if (optimal) {
        for (j = 0; j < N; ++j) s->plan[j] = s->x[pf_mpc_u_cols[j]];
        s->has_plan = 1;
        s->plan_age = 0;
        u_dev = s->plan[0];
    } else if (s->has_plan && s->plan_age + 1 < N) {
        s->plan_age += 1;
        u_dev = s->plan[s->plan_age];
        fallback = 1;
    } else {
        u_dev = (pi_law(e_pi, s->pi_q, 0.0, 0, NULL) - PF_MPC_U0) / PF_V_MAX;
        fallback = 2;
    }
    V = PF_MPC_U0 + u_dev * PF_V_MAX;
    if (V > PF_V_MAX) V = PF_V_MAX;
    if (V < -PF_V_MAX) V = -PF_V_MAX;
    u_dev = (V - PF_MPC_U0) / PF_V_MAX;
    pi_law(e_pi, s->pi_q, V, 1, &s->pi_q);  /* the PI alongside tracks what was applied */
    if (info) {
        info->solver_status = reject ? 0 : flag;
        info->fallback = fallback;
        info->iterations = res.iter;
        info->d_valve = s->xa[n];
        info->d_force_N = s->xa[n + 1] * PF_MPC_F_SCALE;
    }
    /* time update with the applied command and the rod speed over this sample */
    v0 = (PF_MPC_ROD_PREVIEW && v_rod) ? v_rod[0] : 0.0;
    for (i = 0; i < na; ++i) {
        double acc = pf_mpc_Ba[i] * u_dev + pf_mpc_Bva[i] * v0;
        for (j = 0; j < na; ++j) acc += pf_mpc_Aa[i * na + j] * s->xa[j];
        xp[i] = acc;
    }
    memcpy(s->xa, xp, sizeof(xp));
    s->u_prev = u_dev;
    return V;
}
"""

_MPC_MAIN = """/* pneuforce: a smoke run of the exported MPC: a 500 N step from the operating point, the plant
   replaced by
   the MPC's own linear model; prints the sample, V_ref, the force and the fallback. */
#include <stdio.h>
#include "pneuforce_mpc.h"
#include "pf_mpc_data.h"

int main(void) {
    static pf_mpc_state s;   /* about 60 kB: static storage, not the stack */
    double F_ref[PF_MPC_N + 1], x[PF_MPC_NA] = {0}, xn[PF_MPC_NA], y[3], V;
    int k, i, j;
    pf_mpc_info info;
    if (pf_mpc_init(&s, 1) != 0) { fprintf(stderr, "pf_mpc_init failed\\n"); return 1; }
    for (k = 0; k < 50; ++k) {
        for (i = 0; i <= PF_MPC_N; ++i) F_ref[i] = PF_MPC_F0 + 500.0;
        y[0] = PF_MPC_F0; y[1] = PF_MPC_P10; y[2] = PF_MPC_P20;
        for (j = 0; j < PF_MPC_NA; ++j) {
            y[0] += pf_mpc_Ca[j] * x[j] * PF_MPC_F_SCALE;
            y[1] += pf_mpc_Ca[PF_MPC_NA + j] * x[j] * PF_MPC_P_SCALE;
            y[2] += pf_mpc_Ca[2 * PF_MPC_NA + j] * x[j] * PF_MPC_P_SCALE;
        }
        V = pf_mpc_step(&s, y, F_ref, NULL, 0, &info);
        for (i = 0; i < PF_MPC_NA; ++i) {
            xn[i] = pf_mpc_Ba[i] * (V - PF_MPC_U0) / PF_V_MAX;
            for (j = 0; j < PF_MPC_NA; ++j) xn[i] += pf_mpc_Aa[i * PF_MPC_NA + j] * x[j];
        }
        for (i = 0; i < PF_MPC_NA; ++i) x[i] = xn[i];
        if (k % 10 == 0 || k == 49) printf("%d %.6g %.6g %d\\n", k, V, y[0], info.fallback);
    }
    pf_mpc_free(&s);
    return 0;
}
"""

