"""What the design page computes, without the page: every figure through the API the command line uses.

:class:`Design` holds a bench and the PI's gains; its methods are the page's views and actions, each one call of the
toolkit's own functions (nothing here restates physics or control maths): the linear views
(:func:`~pneuforce.analysis.loop.loop_model`, :func:`~pneuforce.analysis.margins.loop_figures`,
:func:`~pneuforce.analysis.freqresp.bode_data`), the design (:func:`~pneuforce.control.tuning.tune_pi`), the
nonlinear step (:func:`~pneuforce.analysis.simulate.simulate`), Fig. 6 by sine-stream
(:func:`~pneuforce.analysis.sinestream.frequency_response`, one frequency at a time so that it can stop between
them), the bench file with the new gains and the exported C (:func:`~pneuforce.control.export.export_pi`). The page
(:mod:`pneuforce.app.studio`) only shows them; the tests compare the two.
"""

from __future__ import annotations

import io
import math
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, ParameterError
from ..model.params import PARAM_NAMES, Bench

__all__ = ["Design", "bench_groups", "page_groups", "check_value", "OMEGA"]

#: the frequency grid of the page's Bode plots [rad/s]
OMEGA = np.logspace(-1, 4, 200)


def bench_groups(bench: Bench) -> dict[str, list[str]]:
    """``{group: [key, ...]}`` of the bench's numeric parameters in the order and groups of its file (the
    ``# ---- name ----`` comment lines), the keys the file does not name under "other"."""
    import re

    groups: dict[str, list[str]] = {}
    current = "parameters"
    names = set(PARAM_NAMES)
    seen = set()
    try:
        lines = Path(bench.source).read_text(encoding="utf-8").splitlines()
    except OSError:
        lines = []
    for line in lines:
        m = re.match(r"^#\s*-+\s*(.*?)\s*-+\s*$", line)
        if m:
            current = m.group(1)
            continue
        k = re.match(r"^([A-Za-z_][A-Za-z0-9_]*)\s*=", line)
        if k and k.group(1) in names and k.group(1) not in seen:
            groups.setdefault(current, []).append(k.group(1))
            seen.add(k.group(1))
    rest = sorted(names - seen)
    if rest:
        groups["other"] = rest
    return groups


def page_groups(bench: Bench) -> list[tuple[str, list[str]]]:
    """The groups of :func:`bench_groups` as the page shows them: the numeric, non-integer parameters other than
    the PI's gains (those have inputs of their own), empty groups left out."""
    from ..model.params import SPEC_BY_NAME

    out = []
    for group, keys in bench_groups(bench).items():
        ks = [k for k in keys if k not in ("K_p", "K_i") and SPEC_BY_NAME.get(k) is not None
              and not SPEC_BY_NAME[k].integer]
        if ks:
            out.append((group, ks))
    return out


@dataclass
class Design:
    """A bench and the PI's gains under design; ``targets`` the design panel's (``gm``, ``pm``, ``ms``,
    ``crossover``)."""

    bench: Bench
    K_p: float
    K_i: float
    targets: dict = field(default_factory=lambda: {"gm": 10.0, "pm": 60.0, "ms": None, "crossover": None})
    provenance: str = "edited"

    @classmethod
    def of(cls, bench: Bench) -> Design:
        return cls(bench, float(bench.K_p), float(bench.K_i))

    @classmethod
    def open(cls, name_or_path) -> Design:
        """A bench, or a PI design file (docs/design.md): its bench, its gains, its requirements as the targets."""
        from ..design.record import PI_KINDS, load_design

        rec = load_design(name_or_path)
        if rec.kind not in PI_KINDS:
            raise InputError(f"{rec.source}: a design of kind {rec.kind!r}; the design page tunes the PI (a PI "
                             "design or a bench)")
        d = cls(rec.bench, float(rec.controller["K_p"]), float(rec.controller["K_i"]))
        if rec.requirements:
            d.targets = {k: rec.requirements.get(k) for k in ("gm", "pm", "ms", "crossover")}
        d.provenance = rec.provenance if rec.provenance in ("tuned", "robust", "edited") else "edited"
        return d

    def design_toml(self) -> bytes:
        """The design in memory as a design file (docs/design.md) with its verification on the linear and sampled
        models (the nonlinear step is the page's own button), checked by loading it back. The bench is named by its
        file, so a bench whose values were changed on the page is saved as a bench first."""
        from ..design.record import load_design, write_design
        from ..design.verify import verify
        from ..model.benchfile import load_bench

        if load_bench(self.bench.source).to_dict() != self.bench.to_dict():
            raise InputError("the bench's values were changed on the page: save the bench (TOML) first, then open "
                             "it; a design names its bench file")
        rec = self.record()
        rec = rec.with_verification(verify(rec, nonlinear=False).to_dict())
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "design.toml"
            write_design(rec, out, absolute=True)  # the downloaded file lands anywhere: the bench by its full path
            if load_design(out).hash != rec.hash:  # pragma: no cover - the writer and the reader disagree
                raise RuntimeError("the saved design does not read back as the page's")
            return out.read_bytes()

    def record(self):
        """The design in memory as the toolkit's design record (docs/design.md): the bench's own PI while the gains
        are the bench's, else the gains with the tracking time derived from them (the one rule,
        :func:`~pneuforce.design.record.pi_parameters`) and the page's targets as requirements. Every view and the
        export run :meth:`current`, its bench."""
        from ..design.record import design_from_bench, pi_design

        if (self.K_p, self.K_i) == (self.bench.K_p, self.bench.K_i):
            return design_from_bench(self.bench)
        t = self.targets
        return pi_design(self.bench, self.K_p, self.K_i, provenance=self.provenance, requirements={
            "gm": t.get("gm"), "pm": t.get("pm"), "ms": t.get("ms"), "crossover": t.get("crossover")})

    def set_value(self, key: str, value: float) -> None:
        """One bench value [SI] or gain; a value the bench refuses raises the bench's own error (the CLI's
        message) and changes nothing."""
        if key in ("K_p", "K_i"):
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"{key} = {value!r}: must be a finite number >= 0")
            if key == "K_p" and value == 0 and self.K_i == 0:
                raise InputError("K_p = 0 with K_i = 0: the loop has no controller")
        checked = self.bench.replace(**{key: value})  # ParameterError with the key, the unit and the range
        if key in ("K_p", "K_i"):  # the design's gains; the bench keeps its own (record() compares with them)
            setattr(self, key, float(value))
            self.provenance = "edited"
        else:
            self.bench = checked

    def current(self) -> Bench:
        """The bench every view runs: the design record's (:meth:`record`), its PI and tracking time in it."""
        return self.record().controlled_bench()

    def linear(self) -> dict:
        """The live views: per model (secant, Jacobian) its margins, crossovers, bandwidth, Ms and the Bode data of
        the loop and the closed loop on :data:`OMEGA`."""
        from ..analysis.freqresp import bode_data
        from ..analysis.loop import loop_model
        from ..analysis.margins import loop_figures

        out = {}
        for model in ("secant", "jacobian"):
            lm = loop_model(self.bench, model).with_gains(self.K_p, self.K_i)
            fig = loop_figures(self.bench, loop=lm, ms=True)
            magL, phL = bode_data(lm.L, OMEGA)
            magT, phT = bode_data(lm.T, OMEGA)
            out[model] = {"figures": fig, "L_mag_db": magL, "L_phase_deg": phL, "T_mag_db": magT,
                          "T_phase_deg": phT}
        return out

    def judge(self, figures: dict) -> list[dict]:
        """Each target of the page (``gm``, ``pm``, ``ms``) judged on both linear models' figures (``figures``:
        :meth:`linear`'s per model), the worse model named: ``{target, limit, value, model, met}`` each."""
        out = []
        for key, fig, worse in (("gm", "gain_margin_db", min), ("pm", "phase_margin_deg", min), ("ms", "ms", max)):
            limit = self.targets.get(key)
            if limit is None:
                continue
            model = worse(figures, key=lambda m: figures[m][fig])
            value = float(figures[model][fig])
            out.append({"target": key, "limit": float(limit), "value": value, "model": model,
                        "met": bool(value >= limit if worse is min else value <= limit)})
        return out

    def design(self, gm=None, pm=None, ms=None, crossover=None, model: str = "secant") -> dict:
        """The tuner's gains for the targets (``tune`` on the command line); they become the design's."""
        from ..analysis.loop import loop_model
        from ..control.tuning import tune_pi

        self.targets = {"gm": gm, "pm": pm, "ms": ms, "crossover": crossover}
        other = "jacobian" if model == "secant" else "secant"  # the targets held on both models, as tune holds them
        res = tune_pi(loop_model(self.bench, model), gm=gm, pm=pm, ms=ms, crossover=crossover,
                      also=(loop_model(self.bench, other),))
        self.K_p, self.K_i = float(res.K_p), float(res.K_i)
        self.provenance = "tuned"
        return res.to_dict()

    def step(self, size: float = 1000.0, duration: float = 1.5) -> dict:
        """The nonlinear step of ``size`` [N] on IDAS: times, setpoint and load-cell force, and its overshoot [%]
        and settling time [s] -- ``tune``'s own step (:func:`~pneuforce.control.tuning.step_response`)."""
        from ..control.tuning import step_response

        res, overshoot, settle, _ = step_response(self.current(), size, duration=duration)
        return {"t": np.asarray(res.t), "F_set": np.asarray(res["F_set"]), "F_e": np.asarray(res["F_e"]),
                "overshoot_pct": overshoot, "settling_time_s": settle}

    def sine_stream(self, omegas, amplitude: float = 1000.0, cancelled=lambda: False, progress=lambda k, n: None):
        """Fig. 6 at ``omegas`` [rad/s], one frequency at a time (stopping between them when ``cancelled()``):
        rows ``(omega, nonlinear gain [dB], phase [deg], Jacobian gain [dB], phase [deg])``."""
        from ..analysis.sinestream import frequency_response

        rows = []
        for k, w in enumerate(omegas):
            if cancelled():
                break
            df = frequency_response(self.current(), [float(w)], amplitude, workers=1, progress=False).frame
            r = df.iloc[0]
            rows.append((float(w), float(r["nonlinear_mag_db"]), float(r["nonlinear_phase_deg"]),
                         float(r["jacobian_mag_db"]), float(r["jacobian_phase_deg"])))
            progress(k + 1, len(omegas))
        return rows

    def loadsim(self, profile: str = "loadsim_sine_20mm_1Hz", duration: float = 1.5, settle: float = 0.5,
                controllers=("pi", "pi+ff_flow"), cancelled=lambda: False, progress=lambda k, n: None) -> dict:
        """A shipped load-simulation profile on the design's bench (``pneuforce loadsim``), one controller at a time
        (stopping between them when ``cancelled()``): per controller its times, surplus force and RMS after
        ``settle`` [s]."""
        import dataclasses

        from ..control.loadsim import load_loadsim_spec, run_loadsim
        from ..model.benchfile import synthesis_dir

        spec = load_loadsim_spec(synthesis_dir() / f"{profile}.toml")
        spec = dataclasses.replace(spec, bench=self.current(), duration=duration, settle=settle)
        out = {}
        for k, name in enumerate(controllers):
            if cancelled():
                break
            res = run_loadsim(dataclasses.replace(spec, controllers=(name,)), budget=None)
            df = res.frames[name]
            out[name] = {"t": df["t_s"].to_numpy(), "surplus_N": df["surplus_N"].to_numpy(),
                         "rms_N": res.summary()["controllers"][0]["surplus_rms_N"]}
            progress(k + 1, len(controllers))
        return out

    def bench_toml(self) -> bytes:
        """The bench file with the design's gains (provenance ``tuned``, the targets in the note) and the tracking
        time that follows them (docs/controllers.md K4), checked by loading it back."""
        from ..analysis.fit import write_values

        targets = ", ".join(f"{k} {v:g}" for k, v in self.targets.items() if v is not None) or "none"
        note = f"tuned in pneuforce studio (targets: {targets})"
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "bench.toml"
            write_values(out, {"K_p": self.K_p, "K_i": self.K_i, "T_aw": self.K_p / self.K_i if self.K_i > 0
                               else self.bench.T_aw}, {"K_p": note, "K_i": note, "T_aw": "derived: K_p/K_i"},
                         source=self.bench.source, provenance={"K_p": "tuned", "K_i": "tuned", "T_aw": "derived"})
            return out.read_bytes()

    def export_zip(self, Ts: float = 1e-3) -> bytes:
        """The PI as ``pneuforce export`` writes it, zipped."""
        from ..control.export import export_pi

        with tempfile.TemporaryDirectory() as tmp:
            d = self.record()
            files = export_pi(self.current(), Path(tmp) / "pi", Ts, stamp=d.stamp())
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
                for name, path in sorted(files.items()):
                    z.write(path, f"pi/{name}")
            return buf.getvalue()


def check_value(bench: Bench, key: str, value) -> str | None:
    """The one-line message the bench gives for ``key = value`` (None when it takes it)."""
    try:
        bench.replace(**{key: value})
    except (ParameterError, InputError, ValueError, TypeError) as exc:
        return str(exc)
    return None
