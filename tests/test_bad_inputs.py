"""Bad input through the command line, as a user types it: exit 2, one line, no traceback, no files written.

Each row runs ``python -m pneuforce ...`` as a subprocess in an empty folder holding only the row's input
files; the line must name what is wrong (the ``needle``). Rows run two at a time.
"""

import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = (ROOT / "models" / "bertolino2025.toml").read_text()
JOB = """[job]
name = "t"
bench = "bertolino2025"
model = "secant"
[targets]
gm = 10.0
pm = 60.0
[verify]
enabled = false
[grid]
P_s = ["6 bar", "8 bar"]
"""
MPC = (ROOT / "synthesis" / "mpc_sine.toml").read_text()
#: a load-simulation spec on a trajectory file, and the file: 1 s of a 5 mm, 1 Hz sine at 1 kHz
LOADSIM_FILE = """[loadsim]
duration = "0.5 s"
[motion]
kind = "file"
path = "t.csv"
[force]
kind = "constant"
value = "1 kN"
"""
TRAJ = "t [s],x_rod [mm]\n" + "".join(f"{k / 1000},{5 * math.sin(2 * math.pi * k / 1000):.6f}\n"
                                      for k in range(1001))


def _bench(old, new):
    assert old in BENCH
    return BENCH.replace(old, new, 1)


def _mpc(old, new):
    assert old in MPC
    return MPC.replace(old, new, 1)


# (id, args, input files {name: text}, needle in the one line)
ROWS = [
    # ---- bench files and names
    ("bench-unknown-name", ["bench", "show", "nosuch"], {}, "no bench named 'nosuch'"),
    ("bench-unit-of-other-quantity", ["bench", "show", "b.toml"],
     {"b.toml": _bench('value = "8 bar"', 'value = "8 mm"')}, "unit 'mm' is not a unit of Pa"),
    ("bench-unknown-unit", ["bench", "show", "b.toml"], {"b.toml": _bench('value = "8 bar"', 'value = "8 barr"')},
     "did you mean 'bar'"),
    ("bench-value-below-[bench]", ["bench", "show", "b.toml"], {"b.toml": BENCH + 'P_s = "7 bar"\n'},
     "below the [bench] header"),
    ("bench-missing", ["bench", "show", "b.toml"], {"b.toml": "\n".join(
        ln for ln in BENCH.splitlines() if not ln.startswith("D "))}, "missing parameter(s): D"),
    ("bench-misspelt-key", ["bench", "show", "b.toml"], {"b.toml": BENCH.replace("P_s ", "P_ss", 1)},
     "did you mean 'P_s'"),
    ("bench-bad-provenance", ["bench", "show", "b.toml"], {"b.toml": _bench('provenance = "table-1"',
                                                                           'provenance = "guess"')}, "provenance"),
    ("bench-nan", ["bench", "show", "b.toml"], {"b.toml": _bench('value = "8 bar"', "value = nan")}, "P_s = nan"),
    ("bench-anti-windup-typo", ["bench", "show", "b.toml"], {"b.toml": _bench('value = "back-calculation"',
                                                                             'value = "back-calc"')}, "anti_windup"),
    ("bench-not-toml", ["bench", "show", "b.toml"], {"b.toml": "P_s = = 3\n"}, "not valid TOML"),
    ("bench-out-of-range", ["bench", "show", "b.toml"], {"b.toml": _bench("value = 0.2,", "value = 1.5,")},
     "out of range"),
    ("bench-cross-rule", ["bench", "show", "b.toml"], {"b.toml": _bench('value = "8 bar"', 'value = "0.5 bar"')},
     "P_s > P_d"),
    ("bench-qn-and-c-max", ["bench", "show", "b.toml"], {"b.toml": 'Qn = "1500 Nl/min"\n' + BENCH},
     "Qn and C_max are both given"),
    ("bench-qn-wrong-unit", ["bench", "show", "b.toml"],
     {"b.toml": "\n".join('Qn = "1500 bar"' if ln.startswith("C_max") else ln for ln in BENCH.splitlines())},
     "unit 'bar' is not a unit of m^3/s"),
    ("bench-line-negative", ["bench", "show", "b.toml"], {"b.toml": 'L_line = "-1 m"\n' + BENCH}, "L_line"),
    ("bench-segments-fraction", ["bench", "show", "b.toml"], {"b.toml": "n_seg = 2.5\n" + BENCH}, "n_seg"),
    ("bench-chamber-typo", ["bench", "show", "b.toml"], {"b.toml": 'chamber = "charge"\n' + BENCH},
     "charge-discharge"),
    ("bench-regulator-below-supply", ["bench", "show", "b.toml"],
     {"b.toml": 'C_reg = 2e-7\nP_res = "7 bar"\n' + BENCH}, "P_res > P_s"),
    ("bench-supply-line-without-regulator", ["bench", "show", "b.toml"], {"b.toml": 'L_sup = "2 m"\n' + BENCH},
     "supply line"),
    # ---- simulate
    ("sim-dt-tiny", ["simulate", "bertolino2025", "--dt", "1e-9"], {}, "--dt"),
    ("sim-dt-over-duration", ["simulate", "bertolino2025", "--dt", "0.5", "--duration", "0.1"], {},
     "shorter than --duration"),
    ("sim-duration-negative", ["simulate", "bertolino2025", "--duration", "-1"], {}, "--duration"),
    ("sim-duration-nan", ["simulate", "bertolino2025", "--duration", "nan"], {}, "--duration"),
    ("sim-amplitude-inf", ["simulate", "bertolino2025", "--amplitude", "inf"], {}, "--amplitude"),
    ("sim-frequency-zero", ["simulate", "bertolino2025", "--frequency", "0"], {}, "--frequency"),
    ("sim-above-nyquist", ["simulate", "bertolino2025", "--scenario", "sine", "--frequency", "5000", "--dt",
                           "1e-3"], {}, "Nyquist"),
    ("sim-rod-speed-leaves-stroke", ["simulate", "bertolino2025", "--rod-speed", "1.0"], {}, "leaves the stroke"),
    ("sim-rod-amplitude-leaves-stroke", ["simulate", "bertolino2025", "--rod-amplitude", "0.5"], {},
     "leaves the stroke"),
    ("sim-rod-position-outside", ["simulate", "bertolino2025", "--rod-position", "0.3"], {}, "leaves the stroke"),
    ("sim-t-step-after-end", ["simulate", "bertolino2025", "--t-step", "5"], {}, "--t-step"),
    ("sim-out-extension", ["simulate", "bertolino2025", "--out", "out.txt"], {}, "extension"),
    ("sim-out-is-folder", ["simulate", "bertolino2025", "--out", "adir.csv"], {"adir.csv/keep": ""}, "is a folder"),
    ("sim-plot-extension", ["simulate", "bertolino2025", "--plot", "plot.jpg"], {}, "extension"),
    ("sim-out-parent-is-file", ["simulate", "bertolino2025", "--out", "f.txt/x.csv"], {"f.txt": "x"},
     "is a file, not a folder"),
    ("sim-bad-loop", ["simulate", "bertolino2025", "--loop", "sideways"], {}, "invalid choice"),
    ("sim-two-rod-motions", ["simulate", "bertolino2025", "--rod-speed", "0.01", "--rod-amplitude", "0.01"], {},
     "two rod motions"),
    ("sim-unknown-flag", ["simulate", "bertolino2025", "--foo"], {}, "unrecognized arguments"),
    ("sim-unknown-bench", ["simulate", "nosuch"], {}, "no bench named"),
    ("sim-amplitude-text", ["simulate", "bertolino2025", "--amplitude", "lots"], {}, "--amplitude"),
    # ---- linearize, margins, sensitivity, fit-margins
    ("lin-plot-is-file", ["linearize", "bertolino2025", "--plot", "f.txt"], {"f.txt": "x"}, "is a file"),
    ("margins-bad-model", ["margins", "bertolino2025", "--model", "tangent"], {}, "invalid choice"),
    ("sens-top-zero", ["sensitivity", "bertolino2025", "--top", "0"], {}, "--top"),
    ("sens-top-text", ["sensitivity", "bertolino2025", "--top", "x"], {}, "--top"),
    ("fit-unknown-bench", ["fit-margins", "nosuch"], {}, "no bench named"),
    # ---- freqresp
    ("fr-points-one", ["freqresp", "bertolino2025", "--points", "1"], {}, "--points"),
    ("fr-omega-min-zero", ["freqresp", "bertolino2025", "--omega-min", "0"], {}, "--omega-min"),
    ("fr-omega-order", ["freqresp", "bertolino2025", "--omega-min", "100", "--omega-max", "10"], {}, "must exceed"),
    ("fr-beyond-stall", ["freqresp", "bertolino2025", "--amplitude", "50000"], {}, "stall force"),
    ("fr-amplitude-negative", ["freqresp", "bertolino2025", "--amplitude", "-5"], {}, "--amplitude"),
    ("fr-open-beyond-vmax", ["freqresp", "bertolino2025", "--path", "open", "--amplitude", "50"], {}, "V_max"),
    ("fr-fraction-zero", ["freqresp", "bertolino2025", "--map", "--fractions", "0,0.5"], {}, "--fractions"),
    ("fr-fraction-above-one", ["freqresp", "bertolino2025", "--map", "--fractions", "2"], {},
     "--fractions = '2': allowed (0, 1]"),
    ("loadsim-map-amplitude-unit", ["loadsim", "s.toml", "--map", "--amplitudes", "2 mm, 5 s"],
     {"s.toml": LOADSIM_FILE, "t.csv": TRAJ}, "--amplitudes = '5 s': unit 's' is not a unit of m"),
    ("fr-workers-zero", ["freqresp", "bertolino2025", "--workers", "0"], {}, "--workers"),
    ("fr-map-and-multisine", ["freqresp", "bertolino2025", "--map", "--multisine"], {}, "give one"),
    ("fr-out-extension", ["freqresp", "bertolino2025", "--out", "x.parquet"], {}, "extension"),
    # ---- tune
    ("tune-pm-200", ["tune", "bertolino2025", "--pm", "200", "--no-verify"], {}, "--pm"),
    ("tune-pm-negative", ["tune", "bertolino2025", "--pm", "-10"], {}, "--pm"),
    ("tune-gm-negative", ["tune", "bertolino2025", "--gm", "-5"], {}, "--gm"),
    ("tune-crossover-negative", ["tune", "bertolino2025", "--crossover", "-50"], {}, "--crossover"),
    ("tune-ms-below-one", ["tune", "bertolino2025", "--ms", "0.5"], {}, "--ms"),
    ("tune-probability-without-robust", ["tune", "bertolino2025", "--probability", "0.9"], {},
     "--probability and --samples are the robust design's: give --uncertainty UNC.toml"),
    ("tune-probability-one", ["tune", "bertolino2025", "--uncertainty", "u.toml", "--probability", "1"], {},
     "--probability = '1': allowed [0.5, 1)"),
    ("tune-unreachable-pm", ["tune", "bertolino2025", "--pm", "179", "--no-verify"], {}, "cannot all be met"),
    ("tune-sine-omega-zero", ["tune", "bertolino2025", "--sine-omega", "0"], {}, "--sine-omega"),
    # ---- sweep and job specs
    ("sweep-missing-job", ["sweep", "nosuch.toml", "--out", "o"], {}, "does not exist"),
    ("sweep-workers-zero", ["sweep", "job.toml", "--out", "o", "--workers", "0"], {"job.toml": JOB}, "--workers"),
    ("sweep-chunk-negative", ["sweep", "job.toml", "--out", "o", "--chunk-size", "-1"], {"job.toml": JOB},
     "--chunk-size"),
    ("job-misspelt-grid-key", ["sweep", "job.toml", "--out", "o"], {"job.toml": JOB.replace("P_s =", "P_ss =")},
     "did you mean 'P_s'"),
    ("job-pm-200", ["sweep", "job.toml", "--out", "o"], {"job.toml": JOB.replace("pm = 60.0", "pm = 200.0")},
     "[targets] pm = 200.0 deg: allowed (0, 180) deg"),
    ("job-verify-step-zero", ["sweep", "job.toml", "--out", "o"],
     {"job.toml": JOB.replace("enabled = false", "enabled = true\nstep = 0")}, "[verify] step"),
    ("job-unknown-bench", ["sweep", "job.toml", "--out", "o"],
     {"job.toml": JOB.replace('bench = "bertolino2025"', 'bench = "nosuch"')}, "no bench named"),
    ("job-out-is-file", ["sweep", "job.toml", "--out", "f.txt"], {"job.toml": JOB, "f.txt": "x"}, "is a file"),
    ("job-not-toml", ["sweep", "job.toml", "--out", "o"], {"job.toml": "[job\n"}, "not valid TOML"),
    ("job-model-typo", ["sweep", "job.toml", "--out", "o"],
     {"job.toml": JOB.replace('model = "secant"', 'model = "secnat"')}, "model"),
    # ---- MPC specs
    ("mpc-missing-spec", ["mpc", "nosuch.toml"], {}, "does not exist"),
    ("mpc-model-typo", ["mpc", "s.toml"], {"s.toml": _mpc('model = "jacobian"', 'model = "jacobain"')},
     "did you mean 'jacobian'"),
    ("mpc-table-typo", ["mpc", "s.toml"], {"s.toml": MPC.replace("[scenario]", "[scenaro]", 1)},
     "unknown key 'scenaro'"),
    ("mpc-key-typo", ["mpc", "s.toml"], {"s.toml": _mpc("duration = 1.0", "duraton = 1.0")},
     "unknown key 'duraton'"),
    ("mpc-empty", ["mpc", "s.toml"], {"s.toml": ""}, "no [mpc] or [scenario]"),
    ("mpc-Ts-zero", ["mpc", "s.toml"], {"s.toml": _mpc("Ts = 0.001", "Ts = 0.0")}, "Ts = 0.0"),
    ("mpc-N-zero", ["mpc", "s.toml"], {"s.toml": _mpc("N = 20", "N = 0")}, "N = 0"),
    ("mpc-N-fraction", ["mpc", "s.toml"], {"s.toml": _mpc("N = 20", "N = 2.5")}, "whole number"),
    ("mpc-kind-typo", ["mpc", "s.toml"], {"s.toml": _mpc('kind = "sine"', 'kind = "sinus"')}, "did you mean 'sine'"),
    ("mpc-above-nyquist", ["mpc", "s.toml"], {"s.toml": _mpc("omega = 20.0", "omega = 5000.0")}, "Nyquist"),
    ("mpc-rod-leaves-stroke", ["mpc", "s.toml"], {"s.toml": _mpc('kind = "still"',
                                                               'kind = "constant_speed"\nspeed = 1.0')},
     "leaves the stroke"),
    ("mpc-noise-negative", ["mpc", "s.toml"], {"s.toml": _mpc("duration = 1.0", "duration = 1.0\nnoise = [-1, 0, 0]")},
     "noise"),
    ("mpc-failure-index", ["mpc", "s.toml"], {"s.toml": _mpc("duration = 1.0",
                                                           "duration = 1.0\ninject_failures = [5000]")},
     "inject_failures"),
    ("mpc-duration-huge", ["mpc", "s.toml"], {"s.toml": _mpc("duration = 1.0", "duration = 1e6")}, "duration"),
    ("mpc-setpoint-text", ["mpc", "s.toml"], {"s.toml": _mpc("amplitude = 1000.0", 'amplitude = "big"')},
     "amplitude"),
    ("mpc-out-is-file", ["mpc", "s.toml", "--out", "f.txt"], {"s.toml": MPC, "f.txt": "x"}, "is a file"),
    # ---- found by a second round of hostile input, after the table above passed
    ("bench-empty-name", ["bench", "show", ""], {}, "the bench name is empty"),
    ("bench-is-folder", ["simulate", "adir"], {"adir/keep": ""}, "is a folder"),
    ("tune-crossover-off-grid", ["tune", "bertolino2025", "--crossover", "1e6", "--no-verify"], {},
     "outside the design grid"),
    ("sim-open-loop-beyond-vmax", ["simulate", "bertolino2025", "--loop", "open", "--amplitude", "50"], {},
     "outside the valve's input range"),
    # ---- report
    ("report-out-is-file", ["report", "bertolino2025", "--out", "f.txt"], {"f.txt": "x"}, "is a file"),
    ("report-workers-zero", ["report", "bertolino2025", "--workers", "0"], {}, "--workers"),
    ("report-unknown-bench", ["report", "nosuch", "--out", "r"], {}, "no bench named"),
    # ---- export
    ("export-mpc-without-spec", ["export", "bertolino2025", "--controller", "mpc", "--out", "x"], {},
     "--controller mpc needs --spec"),
    ("export-mpc-spec-missing", ["export", "bertolino2025", "--controller", "mpc", "--spec", "no.toml", "--out", "x"],
     {}, "'no.toml' does not exist"),
    ("export-mpc-with-ts", ["export", "bertolino2025", "--controller", "mpc", "--spec", "m.toml", "--ts", "1e-3",
                            "--out", "x"], {"m.toml": MPC}, "--ts and --method are the PI's"),
    ("export-pi-with-spec", ["export", "bertolino2025", "--spec", "m.toml", "--out", "x"], {"m.toml": MPC},
     "--spec is the MPC's"),
    ("export-plant-with-controller", ["export", "bertolino2025", "--plant", "--controller", "pi", "--out", "x"], {},
     "--plant exports the plant"),
    ("export-rate-without-plant", ["export", "bertolino2025", "--rate", "1e5", "--out", "x"], {},
     "give --plant"),
    ("export-plant-rate-too-low", ["export", "bertolino2025", "--plant", "--rate", "10", "--out", "x"], {},
     "--rate = '10': allowed [1000, 1e+07] Hz"),
    ("export-plant-unknown-scheme", ["export", "bertolino2025", "--plant", "--scheme", "rk4", "--out", "x"], {},
     "invalid choice: 'rk4'"),
    # ---- calibrate and make-data
    ("calibrate-missing-file", ["calibrate", "bertolino2025", "none.csv", "--fit", "xi_n"], {},
     "recording 'none.csv' does not exist"),
    ("calibrate-unknown-parameter", ["calibrate", "bertolino2025", "d.csv", "--fit", "xi_m"],
     {"d.csv": "t,F_set,F_m\n"}, "did you mean"),
    ("calibrate-no-time-column", ["calibrate", "bertolino2025", "d.csv", "--fit", "xi_n"],
     {"d.csv": "x,F_set,F_m\n" + "0,0,0\n" * 30}, "no time column"),
    ("make-data-bad-noise", ["make-data", "bertolino2025", "--noise", "F_m=loud", "--out", "d.csv"], {},
     "--noise: F_m = 'loud'"),
    ("make-data-unknown-channel-noise", ["make-data", "bertolino2025", "--noise", "F_x=2", "--out", "d.csv"], {},
     "'F_x' is not one of"),
    ("make-data-bad-interpolation", ["make-data", "bertolino2025", "--interpolation", "cubic", "--out", "d.csv"], {},
     "--interpolation for command = 'cubic': one of zoh, linear, spline, continuous"),
    ("make-data-interpolation-of-no-input", ["make-data", "bertolino2025", "--interpolation", "P1=zoh", "--out",
                                             "d.csv"], {}, "'P1' is not an input"),
    ("calibrate-continuous-interpolation", ["calibrate", "bertolino2025", "d.csv", "--fit", "xi_n",
                                            "--interpolation", "continuous"], {"d.csv": "t,F_set,F_m\n"},
     "--interpolation for command = 'continuous': one of zoh, linear, spline"),
    ("calibrate-file-states-a-bad-interpolation", ["calibrate", "bertolino2025", "d.csv", "--fit", "xi_n"],
     {"d.csv": "# interpolation: F_set=cubic\nt,F_set,F_m\n" + "".join(f"{k / 1000},0,0\n" for k in range(30))},
     "d.csv: interpolation for F_set = 'cubic'"),
    ("loadsim-bad-window", ["loadsim", "s.toml"],
     {"s.toml": LOADSIM_FILE.replace('path = "t.csv"', 'path = "t.csv"\nwindow = "5 s"'), "t.csv": TRAJ},
     "[motion] window = '5 s'"),
    # ---- issue 26: budgets, batch failures, weak answers made clear
    ("make-data-too-many-samples", ["make-data", "bertolino2025", "--duration", "600", "--rate", "1e5", "--out",
                                    "r.csv"], {}, "60,000,001 samples (duration 600 s x rate 100000 Hz)"),
    ("sweep-grid-too-large", ["sweep", "j.toml", "--out", "o"],
     {"j.toml": JOB.replace('P_s = ["6 bar", "8 bar"]', "\n".join(
         f"{k} = [{', '.join(str(1.0 + i / 1000) for i in range(100))}]" for k in ("xi_n", "sigma_n", "K_p")))},
     "1,000,000 cases (xi_n 100 values x sigma_n 100 values x K_p 100 values)"),
    ("sweep-bad-grid-value", ["sweep", "j.toml", "--out", "o"],
     {"j.toml": JOB.replace('"8 bar"', '"6 s"')}, "[grid] P_s = '6 s': unit 's' is not a unit of Pa"),
    ("loadsim-above-nyquist", ["loadsim", "s.toml"],
     {"s.toml": LOADSIM_FILE.replace('kind = "file"\npath = "t.csv"', 'kind = "sine"\namplitude = "0.01 mm"\n'
                                     'frequency = "9 kHz"').replace('duration = "0.5 s"',
                                                                    'duration = "0.5 s"\ndt = "0.1 ms"')},
     "frequency = 9000 Hz is at or above the Nyquist frequency"),
    ("export-unstable-rate", ["export", "bertolino2025", "--ts", "0.1", "--out", "x"], {},
     "Ts = 0.1 s: the bench's PI sampled at this rate does not stabilise the loop"),
    ("export-negative-ts", ["export", "bertolino2025", "--ts", "-1e-3", "--out", "x"], {},
     "--ts = '-1e-3': allowed (0, 0.1] s"),
    ("bench-not-utf8", ["bench", "show", "lat.toml"], {"lat.toml": b'title = "caf\xe9"\n'},
     "not UTF-8 text (byte 12"),
    ("simulate-amplitude-in-volts-closed-loop", ["simulate", "bertolino2025", "--amplitude", "5 V"], {},
     "--amplitude is in V but the closed loop's command is in N"),
    ("simulate-dt-longer-than-duration", ["simulate", "bertolino2025", "--duration", "10 ms", "--t-step", "1 ms",
                                          "--dt", "0.1"], {},
     "--dt = 0.1 s: must be shorter than --duration = 0.01 s"),
    ("calibrate-fit-a-whole-number", ["calibrate", "bertolino2025", "d.csv", "--fit", "n_seg"],
     {"d.csv": "t,F_set,F_m\n" + "".join(f"{k / 1000},0,0\n" for k in range(30))},
     "cannot fit 'n_seg': a whole number"),
    ("mpc-spec-is-a-device", ["mpc", "/dev/null"], {}, "MPC spec '/dev/null' is not a regular file"),
    ("report-out-below-a-file", ["report", "bertolino2025", "--out", "f.txt/rep"], {"f.txt": "x"},
     "--out = 'f.txt/rep': 'f.txt' is a file, not a folder"),
    ("simulate-default-step-after-the-run", ["simulate", "bertolino2025", "--duration", "10 ms"], {},
     "--t-step = 0.01 s (the default): must lie in [0, 0.01) s"),
    ("simulate-open-loop-beyond-v-max", ["simulate", "bertolino2025", "--loop", "open", "--amplitude", "20 V",
                                         "--duration", "0.05"], {}, "V_ref reaches 20 V (first beyond at t ="),
    ("robust-missing-uncertainty", ["robust", "bertolino2025", "--uncertainty", "none.toml"], {},
     "uncertainty file 'none.toml' does not exist"),
    ("robust-bad-distribution", ["robust", "bertolino2025", "--uncertainty", "u.toml"],
     {"u.toml": '[parameters]\nxi_n = { dist = "gaussian", std = 0.1 }\n'}, "xi_n.dist = 'gaussian'"),
    ("tune-robust-with-ms", ["tune", "bertolino2025", "--uncertainty", "u.toml", "--ms", "1.5"],
     {"u.toml": '[parameters]\nxi_n = { dist = "normal", std = 0.01 }\n'},
     "--uncertainty designs the PI to --gm and --pm"),
    ("tune-robust-is-uncertainty-now", ["tune", "bertolino2025", "--robust", "u.toml"], {},
     "--robust: the uncertainty set is --uncertainty, as on robust; give --uncertainty UNC.toml"),
    ("sweep-beyond-time-budget", ["sweep", "j.toml", "--out", "o", "--workers", "1", "--budget", "1 ms"],
     {"j.toml": JOB.replace('P_s = ["6 bar", "8 bar"]', 'P_s = ["5 bar", "6 bar", "7 bar", "8 bar", "9 bar"]')},
     "beyond the budget of 0.001 s; give --budget"),
    # ---- issue 46: uncertainty sets checked as a whole before any sample; mode flags; events inside the run
    ("robust-spread-infinite", ["robust", "bertolino2025", "--uncertainty", "u.toml"],
     {"u.toml": '[parameters]\nC_max = { dist = "interval", spread = "inf %" }\n'},
     "u.toml: C_max.spread = 'inf %': must be a finite percentage"),
    ("robust-choice-outside-the-range", ["robust", "bertolino2025", "--uncertainty", "u.toml"],
     {"u.toml": '[choices]\nL_line = ["-1 m", "1 km"]\n'}, "u.toml: [choices] L_line = -1.0: the bench refuses it"),
    ("robust-box-reaches-negative", ["robust", "bertolino2025", "--uncertainty", "u.toml"],
     {"u.toml": '[parameters]\nC_max = { dist = "interval", spread = "200 %" }\n'},
     "C_max: its bounds make the box [-9e-08, 2.7e-07] m^3/(s Pa), which leaves the bench's range"),
    ("robust-force-nan", ["robust", "bertolino2025", "--uncertainty", "u.toml"],
     {"u.toml": 'force = "nan N"\n[parameters]\nxi_n = { dist = "normal", std = 0.01 }\n'},
     "force = 'nan N': must be a finite number"),
    ("robust-normal-box-beyond-range", ["robust", "bertolino2025", "--uncertainty", "u.toml"],
     {"u.toml": '[parameters]\nn = { dist = "normal", std = 0.2 }\n'},
     "n: its three standard deviations make the box"),
    ("export-force-without-plant", ["export", "bertolino2025", "--operating-force", "1000", "--out", "c"], {},
     "--operating-force: the plant export's flags; give --plant"),
    ("export-force-is-not-a-number-flag", ["export", "bertolino2025", "--plant", "--force", "1000", "--out", "c"], {},
     "--force: --force means 'do it anyway' (loadsim, sweep, calibrate); the plant's initial equilibrium force is "
     "--operating-force; give --operating-force N"),
    ("fit-margins-write-is-in-place-now", ["fit-margins", "bertolino2025", "--write"], {},
     "--write: --write takes a new file's path (calibrate); the bench file itself is updated with; give --in-place"),
    ("robust-force-is-not-a-number-flag", ["robust", "bertolino2025", "--uncertainty", "u.toml", "--force", "1 kN"],
     {"u.toml": '[parameters]\nxi_n = { dist = "normal", std = 0.01 }\n'}, "give --operating-force N"),
    ("mpc-step-after-the-run", ["mpc", "m.toml"],
     {"m.toml": '[mpc]\nbench = "bertolino2025"\n[scenario]\nduration = 0.2\n[scenario.setpoint]\nkind = "step"\n'
                'final = 1000.0\nt_step = 5.0\n[scenario.rod]\nkind = "still"\n'},
     "[scenario.setpoint] t_step = 5 s: the event lies outside the run of 0.2 s"),
    ("loadsim-scurve-cut-short", ["loadsim", "s.toml"],
     {"s.toml": (ROOT / "synthesis" / "loadsim_scurve_stiffness.toml").read_text().replace(
         'duration = "3.5 s"', 'duration = "1 s"')},
     "[motion] the moves end at 2.27833 s, after the run's 1 s"),
    ("check-not-a-design", ["check", "d.toml"], {"d.toml": 'kind = "design"\n'}, "no [bench] table"),
    ("check-missing-file", ["check", "nope.toml"], {}, "design or bench file 'nope.toml' does not exist"),
    ("margins-of-an-mpc-design", ["margins", "d.toml"],
     {"d.toml": 'kind = "design"\n[bench]\npath = "b.toml"\n[controller]\nkind = "mpc"\n', "b.toml": BENCH},
     "d.toml: a design of kind 'mpc'; this command runs the PI"),
    ("check-design-negative-taw", ["check", "d.toml"],
     {"d.toml": 'kind = "design"\n[bench]\npath = "b.toml"\n[controller]\nK_p = 1.0\nK_i = 10.0\nT_aw = -1.0\n',
      "b.toml": BENCH}, "[controller] T_aw = -1.0 s: allowed (0, 1000] s"),
    ("check-design-smc-missing-gain", ["check", "d.toml"],
     {"d.toml": 'kind = "design"\n[bench]\npath = "b.toml"\n[controller]\nkind = "smc"\nlam = 10.0\n',
      "b.toml": BENCH}, "[controller] kind = 'smc' needs 'k'"),
]


def _files(row, base: Path) -> Path:
    name, _, files, _ = row
    d = base / name
    d.mkdir()
    for fn, text in files.items():
        (d / fn).parent.mkdir(parents=True, exist_ok=True)
        if fn.endswith("/keep"):
            continue
        if isinstance(text, bytes):  # a file in another encoding
            (d / fn).write_bytes(text)
        else:
            (d / fn).write_text(text)
    return d


def _listing(d: Path) -> list:
    return sorted(p.relative_to(d) for p in d.rglob("*"))


def _run_in_process(row, base: Path):
    """The command's ``main`` in this process, in the row's folder: what a subprocess would print to stderr (the
    one error line, argparse's usage error, any warning) is collected the same way, without a Python start-up per
    row (the table ran in 93-107 s as subprocesses, most of it importing)."""
    import contextlib
    import io
    import os
    import warnings

    from pneuforce.app.cli import main

    name, args, _, needle = row
    d = _files(row, base)
    before = _listing(d)
    err = io.StringIO()
    cwd = os.getcwd()
    os.chdir(d)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
                warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rc = main(list(args))
            except SystemExit as exc:  # argparse's usage errors
                rc = exc.code if isinstance(exc.code, int) else 1
            except Exception:  # a traceback, as a subprocess would print it
                import traceback

                err.write(traceback.format_exc())
                rc = 1
        text = err.getvalue() + "".join(f"{w.category.__name__}: {w.message}\n" for w in caught)
    finally:
        os.chdir(cwd)
    return name, rc, text, needle, before, _listing(d)


def _run(row, base: Path):
    """The row as a user types it: ``python -m pneuforce ...`` in a subprocess (a sample of rows, for the entry
    point itself)."""
    name, args, _, needle = row
    d = _files(row, base)
    before = _listing(d)
    p = subprocess.run([sys.executable, "-m", "pneuforce", *args], cwd=d, capture_output=True, text=True, timeout=60,
                       stdin=subprocess.DEVNULL)
    return name, p.returncode, p.stderr, needle, before, _listing(d)


#: rows also run as real subprocesses: one per command family
SUBPROCESS_ROWS = ("bench-unknown-name",)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    base = tmp_path_factory.mktemp("bad")
    return {r[0]: _run_in_process(r, base) for r in ROWS}


@pytest.fixture(scope="module")
def subprocess_results(tmp_path_factory):
    base = tmp_path_factory.mktemp("bad_sub")
    rows = [r for r in ROWS if r[0] in SUBPROCESS_ROWS or r is ROWS[0] or r is ROWS[len(ROWS) // 2]]
    with ThreadPoolExecutor(max_workers=2) as ex:
        return {r[0]: r for r in ex.map(lambda row: _run(row, base), rows)}


def test_the_table_is_large_enough():
    assert len(ROWS) >= 60 and len({r[0] for r in ROWS}) == len(ROWS)


def _check(result):
    _, rc, err, needle, before, after = result
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert "Traceback" not in err
    assert len(lines) == 1, err
    assert needle in lines[0], lines[0]
    assert after == before, "a file was written"


@pytest.mark.parametrize("name", [r[0] for r in ROWS])
def test_bad_input_answers_with_one_line(results, name):
    _check(results[name])


def test_bad_input_through_the_real_entry_point(subprocess_results):
    """A few rows as real subprocesses (``python -m pneuforce``), so the entry point itself is held to the rule."""
    assert len(subprocess_results) >= 2
    for result in subprocess_results.values():
        _check(result)
