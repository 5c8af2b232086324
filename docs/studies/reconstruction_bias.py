"""What a wrong reconstruction of the recorded input does to a calibration (docs/calibration.md R7).

A digital bench holds its force setpoint for a sample period (1 kHz). Its recordings of a 2000 N step and a chirp,
with sensor noise (2 N, 300 Pa), are made with the setpoint held (``make-data --interpolation zoh``), then fitted
(``xi_n`` and ``C_max``, from 10 % off) three times: the input rebuilt as the data were made (``zoh``), and wrongly
as a broken line (``linear``) or a spline (``spline``). The table gives each fit's values against the truth, its
Gauss-Newton and robust standard errors and the lack-of-fit figures of the load cell; the figure shows the three
reconstructions of the step's samples and each fit's load-cell residuals.

    python docs/studies/reconstruction_bias.py [--quick] [--out docs/figures]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import pneuforce as pf
from pneuforce.analysis.calibrate import calibrate
from pneuforce.analysis.recordings import make_recording, read_recording, write_recording
from pneuforce.model.sampled import PiecewiseSamples

KINDS = ("zoh", "linear", "spline")


def run(duration: float = 0.6, out: Path | None = None) -> dict:
    b = pf.load_bench("bertolino2025")
    truth = b.replace(xi_n=0.4, C_max=1e-7)
    start = b.replace(xi_n=0.44, C_max=0.9e-7)
    noise = {"F_m": 2.0, "P1": 300.0, "P2": 300.0}
    scens = {"step": pf.Scenario(pf.Step(final=2000.0, t_step=0.1 * duration)),
             "chirp": pf.Scenario(pf.Chirp(amplitude=500.0, omega0=5.0, omega1=150.0, duration=duration))}
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for i, (name, sc) in enumerate(scens.items()):
            f = Path(tmp) / f"{name}.csv"
            write_recording(make_recording(truth, sc, duration, noise=noise, seed=i, interpolation="zoh"), f)
            paths.append(f)
        for kind in KINDS:
            recs = [read_recording(f, kind) for f in paths]
            res = calibrate(start, recs, ["xi_n", "C_max"], suggest=False)
            lof = res.lack_of_fit["step.csv"]["F_m"]
            results[kind] = {"res": res, "recs": recs, "lof": lof}
    rows = []
    for kind, r in results.items():
        res = r["res"]
        row = {"reconstruction": kind, "adequate": res.adequate, "trusted": res.trusted,
               "F_m rms/noise": r["lof"]["rms_over_noise"], "F_m Ljung-Box Q(20)": r["lof"]["ljung_box_Q"]}
        for k, n in enumerate(res.names):
            true = getattr(truth, n)
            row[f"{n} error %"] = 100.0 * (res.values[k] / true - 1.0)
            row[f"{n} / se"] = (res.values[k] - true) / res.std_error[k]
            row[f"{n} / robust se"] = (res.values[k] - true) / res.std_error_robust[k]
        rows.append(row)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        _figure(results, out / "reconstruction_bias.png")
    return {"rows": rows}


def _figure(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec = results["zoh"]["recs"][0]
    t, F = rec.t - rec.t[0], rec.command
    k0 = int(np.argmax(F > 0.5 * F.max()))
    sl = slice(max(k0 - 6, 0), k0 + 8)
    fine = np.linspace(t[sl][0], t[sl][-1], 2000)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5))
    a1.plot(t[sl] * 1e3, F[sl], "ko", label="samples (1 kHz)")
    for kind in KINDS:
        a1.plot(fine * 1e3, PiecewiseSamples(t, F, kind).evaluate(fine)[0], label=kind, lw=1.2)
    a1.set_xlabel("t [ms]")
    a1.set_ylabel("F_set [N]")
    a1.set_title("the held step's samples, rebuilt three ways")
    for kind in KINDS:
        r = results[kind]
        m = r["res"].models["step.csv"]["F_m"]
        a2.plot(t * 1e3, r["recs"][0].channels["F_m"] - m, lw=0.7,
                label=f"{kind}: Q(20) = {r['lof']['ljung_box_Q']:.0f}")
    a2.set_xlabel("t [ms]")
    a2.set_ylabel("load-cell residual [N]")
    a2.set_title("the fits' residuals on the step (white noise: Q(20) about 20)")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(rows: list) -> str:
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="0.3 s recordings instead of 0.6 s")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "figures")
    args = ap.parse_args()
    r = run(0.3 if args.quick else 0.6, args.out)
    print(markdown(r["rows"]))


if __name__ == "__main__":
    main()
