"""The sliding-mode law as C99 code for the bench's real-time target (docs/controllers.md K6, K7).

The law is :func:`pneuforce.control.smc.smc_law`, the Function the Python controller calls, with the design's gains,
the bench's parameters and the model's fixed states put in as constants, emitted by CasADi's code generator; a thin
wrapper keeps the law's state ``[I, w, alpha, r_prev]`` in a caller-owned struct, with no allocation:

* ``pneuforce_smc.h`` / ``.c``: ``pf_smc_init``, ``pf_smc_reset(state, F_ref0)``, ``pf_smc_step(state, y, rod,
  F_ref, out) -> V_ref`` with ``y = (F_m, P1, P2)`` [N, Pa, Pa], ``rod = (x_rod, v_rod, a_rod, jerk, v_fr, a_fr)``
  [SI] (the last two: the speed and acceleration the friction term is asked for, the actuator's command ahead with
  preview) and
  ``out`` (may be NULL) receiving ``(s, asked rate, asked conductance)``;
* ``pf_smc_core.c`` / ``.h``: the CasADi-generated law;
* ``bench_params.h``: the design's numbers and the bench's, each with its provenance;
* ``Makefile`` and ``main.c`` (a smoke run).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..analysis.operating import trim
from ..model.params import Bench
from ..model.plant import plant_for
from ..outputs import staged_folder
from .export import PRAGMA, c_string, define_macro, makefile, stamp_lines
from .smc import GAIN_NAMES, ROD_NAMES, SMCDesign, smc_law

__all__ = ["export_smc", "smc_core_function"]


def smc_core_function(design: SMCDesign, bench: Bench, x_fix) -> ca.Function:
    """``(y, rod, r, q) -> (V, q_next, s, rate, C)``: the law with the design's gains, the bench's values and the
    fixed states as constants (the function the C library carries)."""
    plant = plant_for(bench, loop="open")
    f = smc_law(plant)
    y, rod, r, q = ca.SX.sym("y", 3), ca.SX.sym("rod", len(ROD_NAMES)), ca.SX.sym("r"), ca.SX.sym("q", 4)
    outs = f(y, rod, r, q, design.gains(), np.asarray(x_fix, float), plant.param_vector(bench))
    return ca.Function("pf_smc_law", [y, rod, r, q], list(outs), ["y", "rod", "r", "q"],
                       ["V", "q_next", "s", "rate", "C"])


def export_smc(design: SMCDesign, bench: Bench, out_dir, *, point_force: float = 0.0, x_fix=None,
               overwrite: bool = False, stamp: dict | None = None) -> dict:
    """Write the C library of the sliding-mode law ``design`` for ``bench`` into ``out_dir``; ``x_fix`` (default:
    the trim holding ``point_force``) fills the model's unmeasured states. Returns the written file paths.

    Examples
    --------
    >>> import tempfile
    >>> from pneuforce.model.benchfile import load_bench
    >>> from pneuforce.control.smc import SMCDesign
    >>> d = SMCDesign(1e-3, 12.7, 1.06e4, 166.0)
    >>> files = export_smc(d, load_bench("bertolino2025"), tempfile.mkdtemp() + "/smc")
    >>> "pneuforce_smc.c" in files
    True
    """
    if x_fix is None:
        x_fix = trim(bench, point_force, loop="open").x
    with staged_folder(out_dir, overwrite) as out:
        _write(design, bench, np.asarray(x_fix, float), out, stamp)
        names = sorted(p.name for p in out.iterdir())
    return {n: Path(out_dir) / n for n in names}


def _params_header(design: SMCDesign, bench: Bench, f: ca.Function, stamp: dict | None = None) -> str:
    g = dict(zip(GAIN_NAMES, design.gains().tolist(), strict=True))
    lines = ["/* pneuforce: the sliding-mode law's numbers, generated; do not edit. */", "#ifndef PF_SMC_PARAMS_H",
             "#define PF_SMC_PARAMS_H", f"/* bench: {c_string(bench.name)} ({c_string(bench.source)}) */",
             f"/* law: {design.variant} (docs/controllers.md K7), designed as docs/controllers.md K8 states; the "
             "numbers below are built into pf_smc_core.c, listed here for the reader */", *stamp_lines(stamp)]
    units = {"Ts": "s", "lam": "1/s", "k": "N/s", "phi": "N", "st": "-", "alpha_min": "N^0.5/s",
             "alpha_max": "N^0.5/s", "beta_ratio": "1/s", "mu": "N", "adapt_rate": "N^0.5/s^2", "friction": "-",
             "v_brk_ff": "m/s"}
    lines += [f"#define PF_SMC_{k.upper()} {float(v)!r} /* {k} [{units[k]}] */" for k, v in g.items()]
    lines += [define_macro("PF_V_MAX", bench, "V_max", bench.V_max, "V"),
              define_macro("PF_C_MAX", bench, "C_max", bench.C_max, "m^3/(s Pa)"),
              f"#define PF_SMC_ALPHA0 {float(design.initial_state(0.0)[2])!r} /* the gain at the start */",
              f"#define PF_SZ_ARG {f.sz_arg()}", f"#define PF_SZ_RES {f.sz_res()}",
              f"#define PF_SZ_IW {max(f.sz_iw(), 1)}", f"#define PF_SZ_W {max(f.sz_w(), 1)}", "#endif", ""]
    return "\n".join(lines)


def _write(design: SMCDesign, bench: Bench, x_fix: np.ndarray, out: Path, stamp: dict | None = None) -> None:
    f = smc_core_function(design, bench, x_fix)
    cg = ca.CodeGenerator("pf_smc_core", {"with_header": True, "casadi_real": "double", "casadi_int": "int"})
    cg.add(f)
    cg.generate(str(out) + "/")
    core = out / "pf_smc_core.c"
    core.write_text(PRAGMA + core.read_text())
    (out / "bench_params.h").write_text(_params_header(design, bench, f, stamp))
    _write_api(f.name(), out)
    (out / "Makefile").write_text(makefile("sliding-mode law", "pneuforce_smc", "pneuforce_smc.c pf_smc_core.c",
                                           "pneuforce_smc.h pf_smc_core.h bench_params.h"))


def _write_api(core_name: str, out: Path) -> None:
    """The wrapper around the generated law (its header and source) and the smoke run."""
    (out / "pneuforce_smc.h").write_text('''/* pneuforce: a sliding-mode force law as a C99 library (generated). */
#ifndef PNEUFORCE_SMC_H
#define PNEUFORCE_SMC_H
#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    double q[4];                    /* I [N s], w [N/s], alpha, r_prev [N] */
    int started;                    /* 0 until the first sample sets r_prev */
} pf_smc_state;

void pf_smc_init(pf_smc_state *s);                  /* the first step takes its reference as r_prev */
void pf_smc_reset(pf_smc_state *s, double F_ref0);  /* no integral, the starting gain, r_prev = F_ref0 */
/* One sample: y = (F_m [N], P1 [Pa], P2 [Pa]) measured, rod = (x_rod [m], v_rod [m/s], a_rod [m/s^2], jerk [m/s^3],
   v_fr [m/s], a_fr [m/s^2]: the motion the friction term is asked for), F_ref [N]; out (NULL or 3 doubles) gets
   s [N], the asked force rate [N/s], the asked conductance [m^3/(s Pa)].
   Returns the valve command V_ref [V], within +-V_max. */
double pf_smc_step(pf_smc_state *s, const double *y, const double *rod, double F_ref, double *out);
double pf_smc_sample_time(void);

#ifdef __cplusplus
}
#endif
#endif
''')
    (out / "pneuforce_smc.c").write_text(f'''/* pneuforce: a sliding-mode force law as a C99 library (generated). */
#include "pneuforce_smc.h"
#include "bench_params.h"
#include "pf_smc_core.h"

void pf_smc_reset(pf_smc_state *s, double F_ref0) {{
    s->q[0] = 0.0; s->q[1] = 0.0; s->q[2] = PF_SMC_ALPHA0; s->q[3] = F_ref0; s->started = 1;
}}

void pf_smc_init(pf_smc_state *s) {{ pf_smc_reset(s, 0.0); s->started = 0; }}

double pf_smc_sample_time(void) {{ return PF_SMC_TS; }}

double pf_smc_step(pf_smc_state *s, const double *y, const double *rod, double F_ref, double *out) {{
    /* the work arrays live on the stack, sized at generation: nothing is allocated */
    const double *arg[PF_SZ_ARG];
    double *res[PF_SZ_RES];
    int iw[PF_SZ_IW];
    double w[PF_SZ_W];
    double V = 0.0, q_next[4], sv = 0.0, rate = 0.0, C = 0.0;
    int i;
    if (!s->started) pf_smc_reset(s, F_ref);
    arg[0] = y; arg[1] = rod; arg[2] = &F_ref; arg[3] = s->q;
    res[0] = &V; res[1] = q_next; res[2] = &sv; res[3] = &rate; res[4] = &C;
    {core_name}(arg, res, iw, w, 0);
    for (i = 0; i < 4; ++i) s->q[i] = q_next[i];
    if (out) {{ out[0] = sv; out[1] = rate; out[2] = C; }}
    return V;
}}
''')
    (out / "main.c").write_text('''/* pneuforce: a smoke run of the exported law: 100 N asked above a measured 1 kN. */
#include <stdio.h>
#include "pneuforce_smc.h"

int main(void) {
    pf_smc_state s;
    double y[3] = {1000.0, 4.75e5, 4.25e5}, rod[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    int k;
    pf_smc_init(&s);
    pf_smc_step(&s, y, rod, 1000.0, 0);
    for (k = 0; k < 5; ++k) {
        printf("%d %.9g\\n", k, pf_smc_step(&s, y, rod, 1100.0, 0));
    }
    return 0;
}
''')
