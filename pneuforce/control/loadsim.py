"""Load simulation: hold the force while the actuator under test moves the rod, and measure the surplus force.

A spec (``synthesis/loadsim_*.toml``) names the bench, the motion of the electromechanical actuator and the
force to apply; :func:`run_loadsim` runs the nonlinear plant (IDAS, the bench's PI in the loop) once per
controller -- the PI alone, with the linear velocity feedforward, with the flow feedforward
(:mod:`pneuforce.control.compensators`) -- and measures the surplus force ``F_e - F_set``: its RMS and peak
after the settling time, its spectrum, the attenuation against the PI alone, how hard the valve works.

Spec layout (values with units, as in bench files)::

    name = "loadsim_sine_20mm_1Hz"
    [loadsim]      bench, duration, dt (output step), settle (metrics after), controllers, velocity
                   ("command" or "measured"), delay (of a measured speed), jit (compile the DAE; unset: for
                   profiles of 5 s or more)
    [motion]       kind = "sine" (amplitude, frequency, offset) | "sweep" (amplitude, f0, f1, ramp)
                   | "scurve" (points, v_max, a_max, j_max, dwell) | "file" (path: t, x_rod[, v_rod, a_rod];
                   dt, window of the differentiator, interpolation)
    [force]        kind = "constant" (value) | "file" (path: t, F_set) | "stiffness" (F_0, k)
                   | "spring_damper" (F_0, k, c)
    [overrides]    bench values for this profile (e.g. friction off)

A profile the bench cannot follow is refused before any work, with the figure that is exceeded: the
stroke, or a rod speed beyond what the valve can supply at the operating pressures.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.capacity import load_bounds, valve_limits
from ..analysis.operating import stall_force
from ..analysis.protocol import ControllerRuns
from ..analysis.simcheck import MAX_GRID_POINTS
from ..analysis.simulate import simulate
from ..budget import TIME_BUDGET, check_time
from ..errors import InputError, JobSpecError, ParameterError
from ..model.benchfile import load_bench
from ..model.params import Bench
from ..model.profiles import (
    ProfileError,
    RodCoupledForce,
    RodSineSweep,
    read_force,
    read_trajectory,
    scurve_moves,
)
from ..model.sampled import SampledSpanError
from ..model.signals import Constant, RodMotion, RodSine, Scenario, Signal, check_events
from ..specfile import read_spec
from ..threads import build_seconds
from .compensators import (
    FlowFeedforward,
    VelocityFeedforward,
    linear_feedforward_gains,
    preview_flow_feedforward,
)
from .disturbance import disturbance_response, plot_disturbance_response
from .loadsim_schema import CONTROLLERS, JIT_AUTO_DURATION, SAMPLED, SPEC

__all__ = ["CONTROLLERS", "LoadSimSpec", "load_loadsim_spec", "run_loadsim", "LoadSimResult", "valve_limits",
           "attenuation_map", "plot_attenuation_map", "check_followable", "disturbance_response",
           "plot_disturbance_response"]

@dataclass(frozen=True)
class LoadSimSpec:
    """One load-simulation profile: bench, motion, force, duration [s], output step [s], settling [s]."""

    name: str
    bench: Bench
    motion: RodMotion
    force: Signal
    duration: float
    dt: float = 1e-4
    settle: float = 1.0
    controllers: tuple = CONTROLLERS
    velocity: str = "command"
    delay: float = 0.0
    noise: float = 0.0
    description: str = ""
    source: str = ""
    jit: bool | None = None  # None: compile the DAE when the profile lasts JIT_AUTO_DURATION or longer
    integrator: str = "idas"  # the continuous controllers' (simulate's ``integrator``)
    laws: tuple = ()  # sliding-mode laws given (a design's: SMCDesign), used as they are instead of designed here

    @property
    def compiled(self) -> bool:
        return self.jit if self.jit is not None else self.duration >= JIT_AUTO_DURATION


def _bad(src, msg):
    return JobSpecError(f"{src}: {msg}")


def _motion(q: dict, src, base: Path, duration: float) -> RodMotion:
    kind = q["kind"]
    try:
        if kind == "sine":
            return RodSine(amplitude=q["amplitude"], omega=2 * math.pi * q["frequency"], offset=q["offset"])
        if kind == "sweep":
            return RodSineSweep(q["amplitude"], q["f0"], q["f1"], duration, q["offset"], q["ramp"])
        if kind == "scurve":
            return scurve_moves(list(q["points"]), q["v_max"], q["a_max"], q["j_max"], dwell=q["dwell"])
        return read_trajectory(base / q["path"], dt=q.get("dt"), window=q["window"], interpolation=q["interpolation"])
    except ProfileError as exc:
        raise _bad(src, f"[motion] {exc}") from None


def _force(q: dict, src, base: Path) -> Signal:
    kind = q["kind"]
    try:
        if kind == "constant":
            return Constant(q["value"])
        if kind == "file":
            return read_force(base / q["path"], interpolation=q["interpolation"])
        return RodCoupledForce(q["F_0"], q["k"], q.get("c", 0.0))
    except ProfileError as exc:
        raise _bad(src, f"[force] {exc}") from None


def load_loadsim_spec(path) -> LoadSimSpec:
    """Read and check a load-simulation spec by its schema (:data:`SPEC`, docs/specs.md); errors name the file,
    the table, the key and what is allowed. A profile the bench cannot follow is refused here.

    Examples
    --------
    >>> from pneuforce.model.benchfile import synthesis_dir
    >>> spec = load_loadsim_spec(synthesis_dir() / "loadsim_sine_4mm_5Hz.toml")
    >>> spec.duration, round(spec.motion.omega / (2 * 3.141592653589793), 9)
    (2.0, 5.0)
    """
    p, v = read_spec(path, SPEC)
    src = str(p)
    ls = v["loadsim"]
    try:
        bench = load_bench(ls["bench"], **v["overrides"])
    except ParameterError as exc:
        raise _bad(src, f"[loadsim] bench / [overrides]: {exc}") from None
    duration, dt = ls["duration"], ls["dt"]
    if duration / dt + 1 > MAX_GRID_POINTS:
        raise _bad(src, f"[loadsim] duration = {duration:g} s at dt = {dt:g} s: {duration / dt + 1:.3g} points, at "
                        f"most {MAX_GRID_POINTS:.0e}")
    settle = ls.get("settle", min(1.0, duration / 3))
    if not settle < duration:
        raise _bad(src, f"[loadsim] settle = {settle:g} s: must lie in [0, {duration:g}) s")
    ctrl, velocity = ls["controllers"], ls["velocity"]
    if velocity == "measured" and "pi+ff_flow_preview" in ctrl:
        raise _bad(src, "[loadsim] pi+ff_flow_preview needs the actuator's command (a measured speed has no preview)")
    delay = ls.get("delay", 1e-3 if velocity == "measured" else 0.0)
    if velocity == "command" and delay:
        raise _bad(src, "[loadsim] delay applies to a measured velocity only (velocity = 'measured')")
    if ls["noise"] and velocity == "command":
        raise _bad(src, "[loadsim] noise applies to a measured velocity only (velocity = 'measured')")
    m = v["motion"]
    top = {"sine": "frequency", "sweep": "f1"}.get(m["kind"])
    for key in (k for k in (top, "f0" if m["kind"] == "sweep" else None) if k):
        if not m[key] < 0.5 / dt:  # the output grid must resolve the motion, and IDAS must follow it
            raise _bad(src, f"[motion] {key} = {m[key]:g} Hz is at or above the Nyquist frequency 1/(2 dt) = "
                            f"{0.5 / dt:g} Hz of [loadsim] dt = {dt:g} s; use a smaller dt or a lower frequency")
    motion = _motion(m, src, p.parent, duration)
    force = _force(v["force"], src, p.parent)
    for where, sig in (("motion", motion), ("force", force)):
        try:
            check_events(sig, duration, where)  # an event, or a move, that the run would not reach
        except InputError as exc:
            raise _bad(src, str(exc)) from None
    spec = LoadSimSpec(str(v[""].get("name", p.stem)), bench, motion, force, duration, dt, settle, tuple(ctrl),
                       velocity, delay, ls["noise"], v[""]["description"], src, ls.get("jit"), ls["integrator"])
    check_followable(spec)
    return spec


def _initial_force(spec: LoadSimSpec) -> float:
    if isinstance(spec.force, RodCoupledForce):
        x0 = float(spec.motion.evaluate([0.0])[0, 0])
        return spec.force.F_0 - spec.force.k * x0
    return float(spec.force.evaluate([0.0])[0])


def check_followable(spec: LoadSimSpec) -> None:
    """Refuse a profile beyond the stroke or beyond the valve's flow for the rod speed (with the figure)."""
    b = spec.bench
    for part, what in ((spec.motion, "[motion]"), (spec.force, "[force]")):
        if part.n_u:
            try:
                part.check_covers(0.0, spec.duration, f"{what} file")
            except SampledSpanError as exc:
                raise _bad(spec.source, f"{exc} ([loadsim] duration = {spec.duration:g} s)") from None
    t = np.linspace(0.0, spec.duration, 4001)
    if spec.motion.n_u:  # every sample as well, not only a grid of 4001 points
        t = np.union1d(t, spec.motion.samples.t[spec.motion.samples.t <= spec.duration])
    x, v, _ = spec.motion.evaluate(t)
    try:
        b.check_stroke(x, t)
    except InputError as exc:
        raise _bad(spec.source, f"[motion] {exc}") from None
    F0 = _initial_force(spec)
    hold = stall_force(b)
    if not abs(F0) < hold:
        raise _bad(spec.source, f"[force] {F0:g} N at t = 0: beyond the stall force {hold:.6g} N")
    cap = valve_limits(b, F0, float(x[0]))["speed_capacity_m_per_s"]
    if np.max(np.abs(v)) > cap:
        k = int(np.argmax(np.abs(v) > cap))
        raise _bad(spec.source, f"[motion] the rod speed reaches {v[k]:.4g} m/s at t = {t[k]:.4g} s, beyond the "
                                f"{cap:.4g} m/s the valve can supply at the operating pressures (C_max = "
                                f"{b.C_max:g} m^3/(s Pa), force {F0:g} N)")


@dataclass
class LoadSimResult(ControllerRuns):
    """Per controller a DataFrame (``t_s``, ``F_set_N``, ``F_e_N``, ``surplus_N``, ``V_ref_V``, ``V_ff_V``,
    ``x_rod_m``, ``v_rod_m_s``), and the summary (the result protocol, docs/conventions.md U6)."""

    spec: LoadSimSpec
    frames: dict
    summary: dict = field(default_factory=dict)

    _tables, _setup = "frames", "spec"

    def to_recordings(self) -> dict:
        """Every controller's log as a recording table (docs/calibration.md R1), as ``loadsim --out`` writes them:
        the closed loop's input ``F_set``, the valve command as ``V_valve``, the rod's motion ``x_rod``, ``v_rod``;
        the inputs rebuilt as the spec gives them (a sampled signal's own reconstruction, the spline for an
        analytic one). A log's rod motion is a load-simulation motion file (``[motion] kind = "file"``)."""
        from ..analysis.recordings import log_recording

        def rebuilt(part):
            return part.interpolation if getattr(part, "n_u", 0) and part.interpolation != "exact" else "spline"

        interp = {"command": rebuilt(self.spec.force), "rod": rebuilt(self.spec.motion)}
        return {name: log_recording(df, loop="closed", interpolation=interp, rename={"V_ref": "V_valve"})
                for name, df in self.frames.items()}

    def plot(self):
        """Surplus force against time, and its spectrum, per controller; returns the figure."""
        import matplotlib.pyplot as plt

        fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 8.5))
        for name, df in self.frames.items():
            a1.plot(df["t_s"], df["surplus_N"], lw=0.9, label=name)
            late = df["t_s"] >= self.spec.settle
            s = df["surplus_N"][late].to_numpy()
            tt = df["t_s"][late].to_numpy()
            spec = np.abs(np.fft.rfft(s - s.mean())) * 2 / s.size
            f = np.fft.rfftfreq(s.size, tt[1] - tt[0])
            a2.loglog(f[1:], spec[1:] + 1e-9, lw=0.8, label=name)
            a3.plot(df["t_s"], df["V_ref_V"], lw=0.8, label=name)
        df0 = next(iter(self.frames.values()))
        ax_x = a1.twinx()
        ax_x.plot(df0["t_s"], df0["x_rod_m"] * 1e3, "k:", lw=0.7)
        ax_x.set_ylabel("x_rod [mm] (dotted)")
        a1.set_ylabel("F_e - F_set [N]")
        a1.set_xlabel("t [s]")
        a2.set_xlabel("frequency [Hz]")
        a2.set_ylabel("surplus amplitude [N]")
        a3.set_ylabel("V_ref [V]")
        a3.set_xlabel("t [s]")
        for a in (a1, a2, a3):
            a.grid(True, which="both", alpha=0.3)
            a.legend(fontsize=8, loc="upper right")
        rows = ", ".join(f"{c['name']} {c['surplus_rms_N']:.3g} N" for c in self.summary()["controllers"])
        fig.suptitle(f"{self.spec.name}: surplus force RMS {rows}", fontsize=9)
        fig.tight_layout()
        return fig


def _compensator(name: str, spec: LoadSimSpec, F0: float):
    b = spec.bench
    if name == "pi":
        return None
    if name == "pi+ff_linear":  # designed at the profile's frequency (a sine's), else at 1 Hz
        w = spec.motion.omega if isinstance(spec.motion, RodSine) else 2 * math.pi
        return VelocityFeedforward(*linear_feedforward_gains(b, F0, omega0=w), delay=spec.delay, noise=spec.noise)
    has_friction = b.F_C > 0 or b.F_brk > 0 or b.f_v > 0
    if name == "pi+ff_flow_preview":
        lim = valve_limits(b, F0)
        t_rev = 2.0 * b.F_brk / min(lim["slew_up_N_per_s"], lim["slew_down_N_per_s"])
        return preview_flow_feedforward(b, t_rev)
    return FlowFeedforward(friction=has_friction, delay=spec.delay, noise=spec.noise)


def _sampled_frame(spec: LoadSimSpec, F0: float, name: str = "mpc"):
    """A controller of the MPC runner at 1 ms: the linear MPC with the actuator's speed over its 20-sample horizon as
    a known disturbance, or a sliding-mode law with the actuator's present motion (designed for the profile's
    largest speed, the speed as the spec's velocity says: the command, or late and noisy)."""
    import pandas as pd

    from .mpc import MPCSettings
    from .mpc_runner import MPCScenario, run_mpc

    settings = MPCSettings(Ts=1e-3, N=20, point_force=F0, rod_preview=True)
    sc = MPCScenario(spec.name, spec.bench, settings, spec.force, spec.motion, spec.duration)
    designs, options, law = {}, {}, name
    if name != "mpc":
        from .smc_design import design_smc, with_friction_band

        tt = np.linspace(0.0, spec.duration, 4001)
        _, v, a = spec.motion.evaluate(tt)[:3]
        late = spec.velocity == "measured"
        err = (spec.delay * float(np.max(np.abs(a))) + 3 * spec.noise) if late else 0.0
        law = "smc" if name == "smc_preview" else name
        given = next((d for d in spec.laws if d.variant == law), None)
        if given is not None:  # a design's law, as recorded (its Ts the loop's)
            designs[law] = given
            settings = dataclasses.replace(settings, Ts=given.Ts)
            sc = dataclasses.replace(sc, settings=settings)
        else:
            designs[law] = design_smc(spec.bench, settings.Ts, variant=law, point_force=F0,
                                      speed=float(np.max(np.abs(v))), speed_error=err)
            # the friction's change asked from a wider speed band (docs/controllers.md K7); with preview also ahead,
            # as the preview flow feedforward asks it
            designs[law] = with_friction_band(designs[law], spec.bench, F0, preview=name == "smc_preview")
        if late:
            options = {"rod_delay": int(round(spec.delay / settings.Ts)), "rod_noise": spec.noise}
    # an offline study: every optimal plan applied, so that the attenuation does not depend on the machine's speed
    # (a Python MPC step here takes about Ts; the real-time path is the exported C, docs/controllers.md)
    lg = run_mpc(sc, controllers=(law,), check_deadline=False, smc_designs=designs, smc_options=options).logs[law]
    return pd.DataFrame({"t_s": lg["t_s"], "F_set_N": lg["F_set_N"], "F_e_N": lg["F_e_N"],
                         "surplus_N": lg["F_e_N"] - lg["F_set_N"], "V_ref_V": lg["V_ref_V"], "V_ff_V": 0.0 * lg["t_s"],
                         "x_rod_m": lg["u_x_rod"], "v_rod_m_s": lg["u_v_rod"]})


#: the no-preview bound's lattice [s]: its RMS within 0.06 % of a 10 us one's on every shipped profile (tests); the
#: 20 us it had cost as much as the PI's run on the S-curve (BENCHMARKS.md "Sampled signals")
BOUND_DT = 1e-4

#: motions longer than this [s] are timed on a pilot before the run
PILOT_ABOVE = 10.0


def _check_time(spec: LoadSimSpec, scen, t, F0, budget: float | None) -> None:
    """The first controller over the first 2 % of the motion, timed: the run's estimate against ``budget``."""
    if budget is None or spec.duration <= PILOT_ABOVE:
        return
    name = spec.controllers[0]
    span = 0.02 * spec.duration
    tp = t[t <= span]
    tic = time.perf_counter()
    if name not in SAMPLED:
        simulate(spec.bench, scen, span, t=tp, compensator=_compensator(name, spec, F0), jit=spec.compiled,
                 integrator=spec.integrator)
    else:
        _sampled_frame(dataclasses.replace(spec, duration=span), F0, name)
    pilot = time.perf_counter() - tic
    check_time(f"load simulation {spec.name!r}", pilot * 50 * len(spec.controllers), budget,
               f"the {name} run over 2 % of the {spec.duration:g} s took {pilot:.3g} s, x 50, x "
               f"{len(spec.controllers)} controllers", "a shorter duration, fewer controllers or a larger dt")


def run_loadsim(spec: LoadSimSpec, *, progress: bool = False, budget: float | None = TIME_BUDGET) -> LoadSimResult:
    """Run every controller of ``spec`` on the nonlinear plant; the surplus force of each.

    A run of more than :data:`PILOT_ABOVE` seconds of motion first times its first controller over 2 % of it and is
    refused when that, scaled to the run and the controllers, is beyond ``budget`` [s] (None: no limit;
    docs/conventions.md U8).

    Examples
    --------
    >>> import dataclasses
    >>> from pneuforce.model.benchfile import synthesis_dir
    >>> spec = load_loadsim_spec(synthesis_dir() / "loadsim_sine_4mm_5Hz.toml")
    >>> res = run_loadsim(dataclasses.replace(spec, duration=0.05, settle=0.01, controllers=("pi",)))
    >>> [c["name"] for c in res.summary()["controllers"]]
    ['pi']
    """
    import pandas as pd
    from tqdm.auto import tqdm

    b = spec.bench
    scen = Scenario(spec.force, spec.motion)
    t = np.linspace(0.0, spec.duration, int(round(spec.duration / spec.dt)) + 1)
    F0 = _initial_force(spec)
    _check_time(spec, scen, t, F0, budget)
    frames, rows, warnings = {}, [], []
    for name in tqdm(spec.controllers, disable=not progress, desc=f"loadsim {spec.name}", unit="controller"):
        tic, built = time.perf_counter(), build_seconds()
        if name in SAMPLED:
            df = _sampled_frame(spec, F0, name)
        else:
            res = simulate(b, scen, spec.duration, t=t, compensator=_compensator(name, spec, F0), jit=spec.compiled,
                           integrator=spec.integrator)
            warnings += [w for w in res.meta.get("warnings", []) if w not in warnings]
            df = pd.DataFrame({"t_s": res.t, "F_set_N": res["F_set"], "F_e_N": res["F_e"],
                               "surplus_N": res["F_e"] - res["F_set"], "V_ref_V": res["V_ref"],
                               "V_ff_V": res["V_ff"], "x_rod_m": res["x_rod"], "v_rod_m_s": res["v_rod"]})
        wall = time.perf_counter() - tic
        build = build_seconds() - built  # first use in the process: its graphs, integrators and compiled code
        frames[name] = df
        late = df["t_s"] >= spec.settle
        s = df["surplus_N"][late].to_numpy()
        V = df["V_ref_V"][late].to_numpy()
        rows.append({"name": name, "surplus_rms_N": float(np.sqrt(np.mean(s**2))),
                     "surplus_peak_N": float(np.max(np.abs(s))), "max_valve_command_V": float(np.max(np.abs(V))),
                     "saturated_fraction": float(np.mean(np.abs(V) >= b.V_max * (1 - 1e-9))),
                     "wall_time_s": wall, "build_s": build, "run_s": wall - build,
                     "real_time_factor": spec.duration / max(wall - build, 1e-12)})
    base = next((r["surplus_rms_N"] for r in rows if r["name"] == "pi"), None)
    for r in rows:
        r["attenuation_db"] = (20 * math.log10(base / r["surplus_rms_N"]) if base and r["surplus_rms_N"] > 0
                               else None)
    tb = np.arange(0.0, spec.duration, BOUND_DT)
    bounds = load_bounds(b, F0, tb, spec.motion.evaluate(tb)[1], spec.settle, base)
    for r in rows:  # how far each controller is from what no controller without preview can pass
        r["below_no_preview_bound_db"] = (bounds["no_preview_attenuation_db"] - r["attenuation_db"]
                                          if r["attenuation_db"] is not None and bounds["no_preview_attenuation_db"]
                                          is not None else None)
    summary = {"bench": b.name, "profile": spec.name, "duration_s": spec.duration, "settle_s": spec.settle,
               "velocity": spec.velocity, "delay_s": spec.delay, "noise_m_per_s": spec.noise,
               "integrator": spec.integrator, "controllers": rows, "bounds": bounds, "warnings": warnings}
    return LoadSimResult(spec, frames, summary)


def attenuation_map(bench: Bench, amplitudes, frequencies, *, force: float = 2000.0, controllers=CONTROLLERS[1:],
                    periods: int = 6, progress: bool = False):
    """Surplus-force attenuation [dB] of each controller against the PI alone over rod amplitude x frequency.

    One sine per (amplitude [m], frequency [Hz]) on the nonlinear plant, ``max(1 s, periods/f)`` long,
    measured over its second half; the force ``force`` [N] held. A motion the bench cannot follow (stroke,
    valve flow) is recorded as such, not run. Returns a DataFrame with ``amplitude_m``, ``frequency_hz``,
    ``peak_speed_m_s``, ``pi_rms_N``, one ``<controller>_db`` column per controller and ``note``.
    """
    import pandas as pd
    from tqdm.auto import tqdm

    rows = []
    grid = [(float(A), float(f)) for A in amplitudes for f in frequencies]
    cap = valve_limits(bench, force)["speed_capacity_m_per_s"]
    for A, f in tqdm(grid, disable=not progress, desc="attenuation map", unit="case"):
        w = 2 * math.pi * f
        row = {"amplitude_m": A, "frequency_hz": f, "peak_speed_m_s": A * w, "note": ""}
        if A > bench.L / 2 or A * w > cap:
            row["note"] = "beyond the stroke" if A > bench.L / 2 else f"beyond the valve's {cap:.3g} m/s"
            rows.append(row)
            continue
        T = max(1.0, periods / f)
        spec = LoadSimSpec("map", bench, RodSine(amplitude=A, omega=w), Constant(force), T,
                           dt=min(1e-4, 1 / (200 * f)), settle=T / 2, controllers=("pi",) + tuple(controllers))
        res = run_loadsim(spec)
        for r in res.summary()["controllers"]:
            if r["name"] == "pi":
                row["pi_rms_N"] = r["surplus_rms_N"]
            else:
                row[f"{r['name']}_db"] = r["attenuation_db"]
        rows.append(row)
    return pd.DataFrame(rows)


def plot_attenuation_map(df):
    """One heat map per controller: attenuation [dB] over amplitude and frequency; returns the figure."""
    import matplotlib.pyplot as plt

    cols = [c for c in df.columns if c.endswith("_db")]
    amps = np.sort(df["amplitude_m"].unique())
    freqs = np.sort(df["frequency_hz"].unique())
    fig, axes = plt.subplots(1, len(cols), figsize=(4.2 * len(cols), 3.6), squeeze=False)
    for ax, c in zip(axes[0], cols, strict=True):
        M = np.full((amps.size, freqs.size), np.nan)
        for _, r in df.iterrows():
            M[np.searchsorted(amps, r["amplitude_m"]), np.searchsorted(freqs, r["frequency_hz"])] = r.get(c, np.nan)
        pc = ax.pcolormesh(freqs, amps * 1e3, M, cmap="RdYlGn", vmin=-10, vmax=40, shading="nearest")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("frequency [Hz]")
        ax.set_title(c[:-3], fontsize=9)
        for i, A in enumerate(amps):
            for j, f in enumerate(freqs):
                if np.isfinite(M[i, j]):
                    ax.text(f, A * 1e3, f"{M[i, j]:.0f}", ha="center", va="center", fontsize=7)
    axes[0, 0].set_ylabel("rod amplitude [mm]")
    fig.colorbar(pc, ax=list(axes[0]), label="attenuation [dB] (grey: not followable)")
    return fig
