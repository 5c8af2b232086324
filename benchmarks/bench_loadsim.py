"""Benchmark: load simulation (issue 13) -- speed, and the surplus-force attenuation of each compensator.

* speed: a 10 s profile (20 mm, 1 Hz sine, 2 kN, friction on) per controller, against real time; the
  peer is the same closed loop integrated by scipy's solve_ivp (BDF) on the same CasADi right-hand side;
* attenuation of the surplus force against the PI alone at 20 mm / 1 Hz and 4 mm / 5 Hz, friction off and
  on, with the physical bound beside it (the valve's slew rate against the friction jump of a reversal);
* robustness: the flow feedforward with friction and dead volume mismatched by +-50 %, and with the speed
  measured 1 ms late;
* the curve over frequency at the same peak speed (0.126 m/s), friction off and on, as a figure.

Run: python benchmarks/bench_loadsim.py [--quick]
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from _common import machine, median_time
from scipy.integrate import solve_ivp

import pneuforce as pf
from pneuforce.analysis.simulate import explicit_ode
from pneuforce.app.figures import save_figure
from pneuforce.control.compensators import FlowFeedforward, VelocityFeedforward, linear_feedforward_gains
from pneuforce.control.loadsim import valve_limits

FRICTION_OFF = {"F_C": 0.0, "F_brk": 0.0, "f_v": 0.0}


def surplus_rms(bench, A, f, comp, T=2.0, settle=1.0, dt=1e-4):
    scen = pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=A, omega=2 * math.pi * f))
    t = np.linspace(0.0, T, int(round(T / dt)) + 1)
    r = pf.simulate(bench, scen, T, t=t, compensator=comp)
    s = (r["F_e"] - r["F_set"])[t >= settle]
    return float(np.sqrt(np.mean(s**2)))


def controllers(bench, f, model=None, delay=0.0):
    fr = bench.F_C > 0 or bench.F_brk > 0
    return {"pi": None,
            "pi+ff_linear": VelocityFeedforward(*linear_feedforward_gains(bench, 2000.0, omega0=2 * math.pi * f),
                                                delay=delay),
            "pi+ff_flow": FlowFeedforward(friction=fr, delay=delay, model=model)}


def attenuation(bench, A, f, **kw):
    rows = {k: surplus_rms(bench, A, f, c) for k, c in controllers(bench, f, **kw).items()}
    return {k: (v, 20 * math.log10(rows["pi"] / v)) for k, v in rows.items()}


def main(argv) -> int:
    quick = "--quick" in argv
    bench = pf.load_bench("bertolino2025")
    print(f"machine: {machine()}")
    # ---- speed
    T = 10.0
    scen = pf.Scenario(pf.Constant(2000.0), pf.RodSine(amplitude=0.02, omega=2 * math.pi))
    print("\n10 s profile (20 mm, 1 Hz, 2 kN, friction on), output every 1 ms; the DAE interpreted by CasADi's"
          " virtual machine, and compiled (jit=True, as a loadsim spec of 5 s or more); the structure built once")
    print(f"{'controller':<16} {'wall [s]':>9} {'x real time':>12} {'jit wall [s]':>13} {'x real time':>12} "
          f"{'compile [s]':>12}")
    for name, comp in controllers(bench, 1.0).items():
        pf.simulate(bench, scen, 0.2, dt=1e-3, compensator=comp)  # build once
        tic = time.perf_counter()
        pf.simulate(bench, scen, 0.2, dt=1e-3, compensator=comp, jit=True)
        build = time.perf_counter() - tic
        tm, _ = median_time(lambda c=comp: pf.simulate(bench, scen, T, dt=1e-3, compensator=c), repeat=7, warmup=1)
        tj, _ = median_time(lambda c=comp: pf.simulate(bench, scen, T, dt=1e-3, compensator=c, jit=True), repeat=7,
                            warmup=1)
        print(f"{name:<16} {tm:>9.3f} {T / tm:>12.0f} {tj:>13.3f} {T / tj:>12.0f} {build:>12.2f}")
    plant = pf.plant_for(bench)
    rhs, jac = explicit_ode(plant, scen)
    pv = np.concatenate([plant.param_vector(bench), scen.params()])
    x0 = pf.trim(bench, 2000.0).x / plant.x_scale
    tic = time.perf_counter()
    sol = solve_ivp(lambda t, x: rhs(t, x, pv).full().ravel(), (0, 2.0), x0, method="BDF", rtol=1e-6, atol=1e-7,
                    jac=lambda t, x: jac(t, x, pv).full(), t_eval=np.linspace(0, 2.0, 2001))
    t_bdf = (time.perf_counter() - tic) * T / 2.0
    tm_pi, _ = median_time(lambda: pf.simulate(bench, scen, T, dt=1e-3), repeat=3, warmup=0)
    print(f"{'scipy BDF, pi':<16} {t_bdf:>9.3f} {T / t_bdf:>12.0f}   (IDAS {t_bdf / tm_pi:.1f}x faster; "
          f"BDF {'ok' if sol.success else 'failed'})")
    # ---- attenuation
    print("\nsurplus force RMS after 1 s of 2 s [N] and attenuation against the PI alone [dB]")
    for label, b in (("friction off", bench.replace(**FRICTION_OFF)), ("friction on", bench)):
        lim = valve_limits(b, 2000.0)
        for A, f in ((0.02, 1.0), (0.004, 5.0)):
            rows = attenuation(b, A, f)
            text = ", ".join(f"{k} {v[0]:.3g} N ({v[1]:.1f} dB)" for k, v in rows.items())
            print(f"  {label:<12} {A * 1e3:>4g} mm / {f:g} Hz: {text}")
        jump = 2 * b.F_brk
        print(f"  {label:<12} bound: slew {lim['slew_up_N_per_s'] / 1e3:.3g}/{lim['slew_down_N_per_s'] / 1e3:.3g} "
              f"kN/s; a reversal's {jump:g} N jump takes >= "
              f"{jump / min(lim['slew_up_N_per_s'], lim['slew_down_N_per_s']) * 1e3:.3g} ms")
    # ---- robustness of the flow feedforward
    print("\nflow feedforward, 20 mm / 1 Hz, friction on: model mismatch and a measured speed")
    base = surplus_rms(bench, 0.02, 1.0, None)
    cases = {"exact model": FlowFeedforward(),
             "friction +50 %": FlowFeedforward(model=bench.replace(F_C=1.5 * bench.F_C, F_brk=1.5 * bench.F_brk)),
             "friction -50 %": FlowFeedforward(model=bench.replace(F_C=0.5 * bench.F_C, F_brk=0.5 * bench.F_brk)),
             "dead volume +50 %": FlowFeedforward(model=bench.replace(x_m=1.5 * bench.x_m)),
             "dead volume -50 %": FlowFeedforward(model=bench.replace(x_m=0.5 * bench.x_m)),
             "speed 1 ms late": FlowFeedforward(delay=1e-3)}
    for k, c in cases.items():
        v = surplus_rms(bench, 0.02, 1.0, c)
        print(f"  {k:<18} {v:>8.3g} N  {20 * math.log10(base / v):>6.1f} dB")
    # ---- the curve over frequency
    freqs = [0.5, 1, 2, 5, 10] if quick else [0.5, 1, 2, 3, 5, 7, 10, 15, 20]
    curves = {}
    for label, b in (("friction off", bench.replace(**FRICTION_OFF)), ("friction on", bench)):
        att = []
        for f in freqs:
            A = 0.126 / (2 * math.pi * f)
            T_f = max(1.0, 6.0 / f)
            pi = surplus_rms(b, A, f, None, T=T_f, settle=T_f / 2)
            flow = surplus_rms(b, A, f, FlowFeedforward(friction=label == "friction on"), T=T_f, settle=T_f / 2)
            lin = surplus_rms(b, A, f, controllers(b, f)["pi+ff_linear"], T=T_f, settle=T_f / 2)
            att.append((20 * math.log10(pi / flow), 20 * math.log10(pi / lin)))
        curves[label] = np.array(att)
        print(f"  {label}: flow " + ", ".join(f"{f:g} Hz {a[0]:.1f} dB" for f, a in zip(freqs, att, strict=True)))
        print(f"  {label}: linear " + ", ".join(f"{f:g} Hz {a[1]:.1f} dB" for f, a in zip(freqs, att, strict=True)))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for label, att in curves.items():
        ax.semilogx(freqs, att[:, 0], "o-", label=f"flow feedforward, {label}")
        ax.semilogx(freqs, att[:, 1], "s--", label=f"linear feedforward, {label}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("rod sine frequency [Hz] (peak speed 0.126 m/s)")
    ax.set_ylabel("surplus force attenuation [dB]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(__file__).with_name("loadsim_attenuation.png")
    save_figure(fig, out)
    print(f"figure: {out.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
