"""Controllers out of Python: C99 code for the bench's real-time target.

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

from pathlib import Path

import casadi as ca

from ..model.params import Bench
from ..model.pi import discrete_pi_function

__all__ = ["export_pi"]

PRAGMA = '#if defined(__GNUC__)\n#pragma GCC diagnostic ignored "-Wunused-parameter"\n#endif\n'


def _c_string(text: str) -> str:
    return text.replace("*/", "* /").replace("\n", " ")


def export_pi(bench: Bench, out_dir, Ts: float, method: str = "zoh") -> dict:
    """Write the C library of the bench's PI sampled at ``Ts`` [s] into ``out_dir``; returns the file paths."""
    if not (Ts > 0 and Ts <= 0.1):
        raise ValueError(f"Ts = {Ts!r} s: allowed (0, 0.1] s")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f = discrete_pi_function(method, bench.anti_windup)
    name = f.name()
    cg = ca.CodeGenerator("pf_pi_core", {"with_header": True, "casadi_real": "double", "casadi_int": "int"})
    cg.add(f)
    cg.generate(str(out) + "/")
    core = out / "pf_pi_core.c"
    core.write_text(PRAGMA + core.read_text())

    rows = [("PF_K_P", "K_p", bench.K_p, "V/V"), ("PF_K_I", "K_i", bench.K_i, "1/s"),
            ("PF_V_MAX", "V_max", bench.V_max, "V"), ("PF_T_AW", "T_aw", bench.T_aw, "s"),
            ("PF_K_TF", "K_tf", bench.K_tf, "V/N")]
    lines = ["/* pneuforce: the bench's PI, generated; do not edit. */", "#ifndef PF_BENCH_PARAMS_H",
             "#define PF_BENCH_PARAMS_H", f"/* bench: {_c_string(bench.name)} ({_c_string(bench.source)}) */",
             f"/* PI: {method} discretisation, {bench.anti_windup} anti-windup (docs/controllers.md K1-K2) */"]
    for macro, key, value, unit in rows:
        prov = bench.provenance.get(key, "unspecified")
        note = _c_string(bench.notes.get(key, ""))
        lines.append(f"#define {macro} {value!r} /* {key} [{unit}], {prov}: {note} */")
    lines += [f"#define PF_TS {float(Ts)!r} /* sample time [s] */",
              f"#define PF_SZ_ARG {f.sz_arg()}", f"#define PF_SZ_RES {f.sz_res()}",
              f"#define PF_SZ_IW {max(f.sz_iw(), 1)}", f"#define PF_SZ_W {max(f.sz_w(), 1)}", "#endif", ""]
    (out / "bench_params.h").write_text("\n".join(lines))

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
    (out / "Makefile").write_text('''# pneuforce: build the exported PI (make; make run)
CC ?= cc
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -O2
SRC = pneuforce_pi.c pf_pi_core.c

all: libpneuforce_pi.so pi_main

libpneuforce_pi.so: $(SRC) pneuforce_pi.h pf_pi_core.h bench_params.h
\t$(CC) $(CFLAGS) -fPIC -shared -o $@ $(SRC) -lm

pi_main: main.c $(SRC)
\t$(CC) $(CFLAGS) -o $@ main.c $(SRC) -lm

run: pi_main
\t./pi_main

clean:
\trm -f libpneuforce_pi.so pi_main
''')
    return {p.name: p for p in sorted(out.iterdir())}
