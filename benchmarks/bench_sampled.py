"""Sampled signals at full speed (docs/signals.md S1): the load simulation of the shipped sampled profiles, a long
measured trajectory against a short one, a calibration's cost per evaluation against its recordings' length, and
the peers side by side.

Each case runs in its own process so that its peak memory (``ru_maxrss``) is its own. Peers:

* scipy's ``solve_ivp`` (BDF, the analytic Jacobian) on the same plant (the compiled right-hand side of
  :func:`pneuforce.analysis.simulate.explicit_ode`) with the same sampled input looked up at each call.
* For the sample period's integrator (docs/signals.md S5, ``--case periods``): IDAS over each period (compiled, the
  loop's integrator before) and CasADi's own ``collocation`` integrator (the same Radau steps, compiled, without
  an error estimate), on the same periods.

The previous mechanism (the samples as parameters of an interpolant baked into the DAE) is not kept to be run;
its figures on the same profiles are in BENCHMARKS.md.

    python benchmarks/bench_sampled.py            # every case, medians of --repeat runs
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def case_loadsim(name: str, controller: str, repeat: int) -> dict:
    from pneuforce.control.loadsim import load_loadsim_spec, run_loadsim

    load = []
    for _ in range(repeat):
        tic = time.perf_counter()
        spec = load_loadsim_spec(ROOT / "synthesis" / f"{name}.toml")
        load.append(time.perf_counter() - tic)
    spec = dataclasses.replace(spec, controllers=(controller,))
    walls = []
    for _ in range(repeat + 1):  # the first run builds and (where it pays) compiles: reported apart
        tic = time.perf_counter()
        run_loadsim(spec)
        walls.append(time.perf_counter() - tic)
    warm = statistics.median(walls[1:])
    return {"case": f"{name} {controller}", "duration_s": spec.duration, "first_run_s": walls[0],
            "median_s": warm, "real_time_factor": spec.duration / warm, "spec_load_first_s": load[0],
            "spec_load_median_s": statistics.median(load[1:]) if len(load) > 1 else load[0], "peak_mb": _peak_mb()}


def _trajectory_file(folder: Path, duration: float) -> Path:
    """A measured-looking trajectory: two tones and 2 um of encoder noise, at 1 kHz."""
    t = np.arange(0.0, duration + 1e-9, 1e-3)
    rng = np.random.default_rng(1)
    x = 0.02 * np.sin(2 * math.pi * 0.7 * t) + 0.004 * np.sin(2 * math.pi * 3.1 * t) + rng.normal(0, 2e-6, t.size)
    f = folder / f"traj_{duration:g}.csv"
    import pandas as pd

    pd.DataFrame({"t [s]": t, "x_rod [m]": x}).to_csv(f, index=False)
    return f


def case_integrators(repeat: int, span: float = 0.5) -> dict:
    """``loadsim_measured``'s PI over its first ``span`` s, the same output grid (0.2 ms), on four integrators at
    rtol 1e-6 / atol 1e-7: pneuforce's Radau run (docs/signals.md S6) and IDAS, both compiled, and scipy's
    ``solve_ivp`` Radau and BDF on the same compiled right-hand side and Jacobian, the sampled input looked up at
    each call. Errors against IDAS at rtol = atol = 1e-10 as a fraction of each state's range (the largest)."""
    from scipy.integrate import solve_ivp

    import pneuforce as pf
    from pneuforce.analysis.simulate import explicit_ode
    from pneuforce.control.loadsim import load_loadsim_spec
    from pneuforce.model.signals import Scenario

    spec = load_loadsim_spec(ROOT / "synthesis" / "loadsim_measured.toml")
    b, scen = spec.bench, Scenario(spec.force, spec.motion)
    t = np.linspace(0.0, span, int(round(span / spec.dt)) + 1)
    plant = pf.plant_for(b)
    ref = pf.simulate(b, scen, span, t=t, rtol=1e-10, atol=1e-10, jit=True)
    rng = {n: np.ptp(ref[n]) for n in plant.state_names}
    out = {}
    for name in ("radau", "idas"):
        pf.simulate(b, scen, span, t=t, jit=True, integrator=name)
        walls = []
        for _ in range(repeat):
            r = pf.simulate(b, scen, span, t=t, jit=True, integrator=name)
            walls.append(r.wall_time)
        out[f"pneuforce {name}"] = {"s": statistics.median(walls), "error": max(
            float(np.max(np.abs(r[n] - ref[n])) / rng[n]) for n in plant.state_names)}
    rhs, jac = explicit_ode(plant, scen)
    p = np.concatenate([plant.param_vector(b), scen.params()])
    x0 = np.array([ref[n][0] for n in plant.state_names]) / plant.x_scale
    for method in ("Radau", "BDF"):
        tic = time.perf_counter()
        sol = solve_ivp(lambda tt, xx: np.asarray(rhs(tt, xx, p, scen.u_columns([tt]))).ravel(), (0.0, span), x0,
                        method=method, jac=lambda tt, xx: np.asarray(jac(tt, xx, p, scen.u_columns([tt]))),
                        rtol=1e-6, atol=1e-7, t_eval=t)
        wall = time.perf_counter() - tic
        X = sol.y * plant.x_scale[:, None]
        out[f"scipy {method}"] = {"s": wall, "status": int(sol.status), "nfev": int(sol.nfev), "error": max(
            float(np.max(np.abs(X[i] - ref[n])) / rng[n]) for i, n in enumerate(plant.state_names))}
    base = out["pneuforce radau"]["s"]
    for v in out.values():
        v["ratio_to_radau"] = v["s"] / base
    print(json.dumps(out, indent=1), file=sys.stderr)
    return {"case": f"integrators on loadsim_measured's PI, {span:g} s: " + ", ".join(
        f"{k} {v['s']:.3g} s (x{v['ratio_to_radau']:.1f}, error {v['error']:.1e})" for k, v in out.items()),
        "median_s": base, "detail": out, "peak_mb": _peak_mb()}


def case_long(duration: float, repeat: int, integrator: str = "idas") -> dict:
    import pneuforce as pf
    from pneuforce.model.profiles import read_trajectory
    from pneuforce.model.signals import Constant, Scenario

    with tempfile.TemporaryDirectory() as tmp:
        motion = read_trajectory(_trajectory_file(Path(tmp), duration))
    b = pf.load_bench("bertolino2025")
    t = np.linspace(0.0, duration, int(round(duration / 1e-3)) + 1)
    walls = []
    for _ in range(repeat + 1):
        tic = time.perf_counter()
        pf.simulate(b, Scenario(Constant(1500.0), motion), duration, t=t, integrator=integrator,
                    jit=integrator == "radau")
        walls.append(time.perf_counter() - tic)
    warm = statistics.median(walls[1:])
    return {"case": f"trajectory {duration:g} s at 1 kHz, PI, {integrator}", "duration_s": duration,
            "first_run_s": walls[0],
            "median_s": warm, "real_time_factor": duration / warm, "peak_mb": _peak_mb()}


def case_scipy(duration: float) -> dict:
    """The peer: scipy BDF on the same compiled right-hand side, the sampled input looked up at each call."""
    from scipy.integrate import solve_ivp

    import pneuforce as pf
    from pneuforce.analysis.simulate import explicit_ode
    from pneuforce.model.profiles import read_trajectory
    from pneuforce.model.signals import Constant, Scenario

    with tempfile.TemporaryDirectory() as tmp:
        motion = read_trajectory(_trajectory_file(Path(tmp), duration))
    b = pf.load_bench("bertolino2025")
    scen = Scenario(Constant(1500.0), motion)
    plant = pf.plant_for(b)
    rhs, jac = explicit_ode(plant, scen)
    p = np.concatenate([plant.param_vector(b), scen.params()])
    x0 = pf.trim(b, 1500.0, float(motion.evaluate([0.0])[0, 0]), plant=plant).x / plant.x_scale
    tic = time.perf_counter()
    sol = solve_ivp(lambda tt, xx: np.asarray(rhs(tt, xx, p, scen.u_columns([tt]))).ravel(), (0.0, duration), x0,
                    method="BDF", jac=lambda tt, xx: np.asarray(jac(tt, xx, p, scen.u_columns([tt]))),
                    rtol=1e-6, atol=1e-7, t_eval=np.linspace(0.0, duration, int(round(duration / 1e-3)) + 1))
    wall = time.perf_counter() - tic
    return {"case": f"scipy BDF, trajectory {duration:g} s, PI", "duration_s": duration, "median_s": wall,
            "real_time_factor": duration / wall, "status": int(sol.status), "nfev": int(sol.nfev),
            "peak_mb": _peak_mb()}


def case_reconstructions(repeat: int) -> dict:
    """A 2.5 s, 10 mm / 2 Hz rod sine against the same motion sampled at 1 kHz and rebuilt each way: IDAS's steps
    and error-test failures (what a jump or a kink at every sample costs, docs/signals.md S1) and the wall time."""
    import pneuforce as pf
    from pneuforce.analysis import simulate as S
    from pneuforce.fastcall import buffered
    from pneuforce.model.profiles import RodSampled
    from pneuforce.model.signals import Constant, RodSine, Scenario

    b = pf.load_bench("bertolino2025")
    T = 2.5
    t = np.linspace(0.0, T, 12501)
    rs = RodSine(0.01, 2 * math.pi * 2)
    ts = np.arange(2501) * 1e-3
    x, v, a = rs.evaluate(ts)
    plant = pf.plant_for(b)
    out = {}
    for kind in ("analytic", "spline", "linear", "zoh"):
        rod = rs if kind == "analytic" else RodSampled(tuple(ts), tuple(x), tuple(v), tuple(a), kind)
        scen = Scenario(Constant(1500.0), rod)
        walls = []
        for _ in range(repeat):
            r = pf.simulate(b, scen, T, t=t)
            walls.append(r.wall_time)
        tg, _ = S.integration_grid(t, scen.knots())
        integ = S.simulator(plant, scen, tuple(tg.tolist()), max_step=scen.max_step())
        st = buffered(integ).stats()
        out[kind] = {"steps": int(st["nsteps"]), "error_test_failures": int(st["netfails"]),
                     "integration_s": statistics.median(walls)}
    return {"case": "reconstructions of a 1 kHz rod sine, 2.5 s", "median_s": out["spline"]["integration_s"],
            "by_kind": out, "peak_mb": _peak_mb()}


def case_calibration_cost(total: float, pieces: int, repeat: int) -> dict:
    """One residual-and-Jacobian evaluation of the calibration over ``pieces`` recordings of ``total/pieces`` s."""
    import pneuforce as pf
    import pneuforce.analysis.calibrate as cal
    from pneuforce.analysis.recordings import make_recording, read_recording, write_recording

    b = pf.load_bench("bertolino2025")
    names = ["xi_n", "C_max"]
    scale = cal.parameter_scales(b, names)
    sig = {"F_m": 2.0, "P1": 300.0, "P2": 300.0}
    T = total / pieces
    exps = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(pieces):
            sc = pf.Scenario(pf.Chirp(amplitude=500.0, omega0=5.0, omega1=100.0, duration=T, offset=1000.0 * k % 3))
            f = Path(tmp) / f"r{k}.csv"
            write_recording(make_recording(b.replace(xi_n=0.4), sc, T, noise=sig, seed=k, interpolation="spline"), f)
            exps.append(cal.Experiment(b, read_recording(f), names, scale, sig))
    th = np.array([getattr(b, n) for n in names]) / scale
    walls = []
    for _ in range(repeat):
        tic = time.perf_counter()
        for e in exps:
            e.jacobian(th)
        walls.append(time.perf_counter() - tic)
    return {"case": f"calibration Jacobian, {pieces} x {T:g} s at 1 kHz", "median_s": statistics.median(walls),
            "peak_mb": _peak_mb()}


def case_periods(repeat: int) -> dict:
    """600 periods of 1 ms (a 2 Hz rod sine, a jumping valve command) on each integrator, medians of ``repeat``,
    errors against IDAS at rtol 1e-11."""
    import casadi as ca

    import pneuforce as pf
    from pneuforce.analysis.periods import period_dae, period_integrator
    from pneuforce.analysis.simulate import stretch_integrator
    from pneuforce.control.mpc import MPCSettings
    from pneuforce.control.mpc_runner import MPCScenario, sampled_loop
    from pneuforce.fastcall import buffered
    from pneuforce.jit import jit_options
    from pneuforce.model.signals import RodSine, Sine

    Ts, n = 1e-3, 600
    sc = MPCScenario("periods", pf.load_bench("bertolino2025"), MPCSettings(Ts=Ts, N=10),
                     Sine(800.0, 20.0, offset=1500.0), RodSine(0.01, 4.0 * math.pi), n * Ts)
    lp = sampled_loop(sc)
    plant, held = lp["plant"], lp["held"]

    def on_stretch(f):
        return lambda x, z, p, tk: (lambda r: (r["xf"].ravel(), r["zf"].ravel()))(
            f(x0=x, z0=z, p=np.concatenate([p, [tk, Ts]])))

    local = {k: v for k, v in period_dae(plant, held).items() if k != "u"}  # the rod sine is analytic: no sampled input
    c = ca.integrator("coll", "collocation", local, 0.0, Ts, {"number_of_finite_elements": 3,
                      "interpolation_order": 3, "collocation_scheme": "radau", "rootfinder": "fast_newton",
                      "simplify": True})
    coll = buffered(ca.Function("coll_c", c.mx_in(), c.call(c.mx_in()), c.name_in(), c.name_out(), jit_options()))
    radau = period_integrator(plant, held, Ts)
    runs = {"radau": radau,
            "idas": on_stretch(buffered(stretch_integrator(plant, held, 1e-7, 1e-8))),
            "casadi_collocation": lambda x, z, p, t: (lambda r: (r["xf"].ravel(), r["zf"].ravel()))(
                coll(x0=x, z0=z, p=np.concatenate([p, [t]])))}
    ref_f = on_stretch(buffered(stretch_integrator(plant, held, 1e-11, 1e-12)))

    def drive(f):
        xs, zs = lp["x0"] / plant.x_scale, lp["z0"] / plant.z_scale
        out = []
        tic = time.perf_counter()
        for k in range(n):
            V = 0.3 * math.sin(20 * k * Ts) + 0.05 * math.copysign(1.0, math.sin(150 * k * Ts + 0.1))
            xs, zs = f(xs, zs, np.concatenate([lp["p"], [V], lp["theta_rod"]]), k * Ts)
            out.append(xs * plant.x_scale)
        return time.perf_counter() - tic, np.array(out)

    _, ref = drive(ref_f)
    rng = np.ptp(ref, axis=0)
    out = {}
    for name, f in runs.items():
        drive(f)  # builds and warms
        walls = [drive(f)[0] for _ in range(repeat)]
        err = np.max(np.abs(drive(f)[1] - ref), axis=0) / rng
        out[name] = {"per_period_us": 1e6 * statistics.median(walls) / n,
                     "max_error_of_range": dict(zip(plant.state_names, err.tolist(), strict=True))}
    for name in ("idas", "casadi_collocation"):
        out[name]["ratio_to_radau"] = out[name]["per_period_us"] / out["radau"]["per_period_us"]
    radau.halvings = radau.fallbacks = 0
    drive(radau)
    out["radau"]["halvings"], out["radau"]["fallbacks"] = radau.halvings, radau.fallbacks  # of one drive
    print(json.dumps(out, indent=1), file=sys.stderr)
    ratios = out["idas"]["ratio_to_radau"], out["casadi_collocation"]["ratio_to_radau"]
    return {"case": f"sample periods, 600 x 1 ms: Radau (IDAS x{ratios[0]:.2f}, CasADi collocation x{ratios[1]:.2f})",
            "median_s": out["radau"]["per_period_us"] * n * 1e-6, "peak_mb": _peak_mb(), "detail": out}


CASES = {
    "measured_pi": lambda r: case_loadsim("loadsim_measured", "pi", r),
    "measured_flow": lambda r: case_loadsim("loadsim_measured", "pi+ff_flow", r),
    "scurve_pi": lambda r: case_loadsim("loadsim_scurve_stiffness", "pi", r),
    "scurve_flow": lambda r: case_loadsim("loadsim_scurve_stiffness", "pi+ff_flow", r),
    "long_6": lambda r: case_long(6.0, r),
    "long_60": lambda r: case_long(60.0, max(1, r // 2)),
    "long_6_radau": lambda r: case_long(6.0, r, "radau"),
    "long_60_radau": lambda r: case_long(60.0, max(1, r // 2), "radau"),
    "integrators": lambda r: case_integrators(r),
    "scipy_6": lambda r: case_scipy(6.0),
    "reconstructions": lambda r: case_reconstructions(r),
    "cal_1x20": lambda r: case_calibration_cost(20.0, 1, r),
    "cal_10x2": lambda r: case_calibration_cost(20.0, 10, r),
    "periods": lambda r: case_periods(r),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if args.case:
        print(json.dumps(CASES[args.case](args.repeat)))
        return
    rows = {}
    for name in CASES:
        out = subprocess.run([sys.executable, __file__, "--case", name, "--repeat", str(args.repeat)],
                             capture_output=True, text=True, check=False)
        if out.returncode:
            print(f"{name}: failed\n{out.stderr[-2000:]}")
            continue
        rows[name] = json.loads(out.stdout.strip().splitlines()[-1])
        r = rows[name]
        rtf = f", {r['real_time_factor']:.1f}x real time" if "real_time_factor" in r else ""
        print(f"{r['case']:<52} median {r['median_s']:.3f} s{rtf}, peak {r['peak_mb']:.0f} MB"
              + (f" (first run {r['first_run_s']:.2f} s)" if "first_run_s" in r else "")
              + (f", spec load {r['spec_load_median_s']:.3f} s (first {r['spec_load_first_s']:.2f} s)"
                 if "spec_load_median_s" in r else "")
              + (f", build {r['build_s']:.2f} s" if "build_s" in r else ""), flush=True)
    if "long_6" in rows and "long_60" in rows:
        a, b = rows["long_6"], rows["long_60"]
        print(f"60 s against 6 s: wall {b['median_s'] / a['median_s']:.2f}x for 10x the duration, peak memory "
              f"{b['peak_mb'] / a['peak_mb']:.2f}x")
    if "scipy_6" in rows and "long_6" in rows:
        ratio = rows["scipy_6"]["median_s"] / rows["long_6"]["median_s"]
        print(f"toolkit against scipy BDF on the 6 s trajectory: {ratio:.1f}x")
    if "reconstructions" in rows:
        for kind, v in rows["reconstructions"]["by_kind"].items():
            print(f"  {kind:<9} {v['steps']:>7} steps, {v['error_test_failures']:>6} error-test failures, "
                  f"{v['integration_s']:.3f} s")
    if "cal_1x20" in rows and "cal_10x2" in rows:
        print(f"calibration Jacobian, one 20 s recording against ten 2 s: "
              f"{rows['cal_1x20']['median_s'] / rows['cal_10x2']['median_s']:.2f}x")


if __name__ == "__main__":
    main()
