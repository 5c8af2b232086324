"""The MPC prototype runner: sampled-data loops against the nonlinear plant, compared like for like.

Every ``Ts`` a controller measures the load-cell force and both chamber pressures and holds its valve
command over the interval, while IDAS integrates the nonlinear open-loop plant (the same CasADi plant as
everywhere else) between samples. Four controllers run the same scenario in the same loop -- the same
sample time, the same measurement (and noise sequence), the same D/A limit, the command applied at the
sample (no extra delay for either):

* ``mpc``: the MPC seeing the reference ``N`` samples ahead (preview);
* ``mpc_no_preview``: the same MPC with the current reference held over its horizon;
* ``pi``: the bench's PI (:class:`~pneuforce.model.pi.DiscretePI`, its gains and anti-windup), sampled;
* ``pi_ff``: the same PI with the model-based reference feedforward of the same preview length
  (:class:`~pneuforce.control.feedforward.PreviewFeedforward`).

Two comparisons are labelled with their preview length: ``no_preview`` (``mpc_no_preview`` against
``pi``) and ``preview`` (``mpc`` against ``pi_ff``). In the MPC, a solver status other than optimal or a
controller step longer than ``Ts`` (a deadline miss) is counted and logged, and the loop applies the
fallback: the previous plan shifted by one sample while it lasts, then the PI that runs alongside all
the time, tracking the applied command.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.operating import blocked_force
from ..analysis.protocol import ControllerRuns
from ..errors import InputError, JobSpecError, ParameterError
from ..model.benchfile import load_bench
from ..model.params import Bench
from ..model.pi import DiscretePI
from ..model.signals import (
    Chirp,
    Constant,
    RodConstantSpeed,
    RodSine,
    RodStill,
    Sampled,
    Sine,
    Step,
    check_events,
)
from ..specfile import read_spec
from ..threads import build_seconds
from .feedforward import PreviewFeedforward
from .mpc import F_SCALE, P_SCALE, DiscreteModel, KalmanEstimator, LinearMPC, MPCSettings, discrete_model
from .mpc_schema import MAX_STEPS, SPEC
from .sampled_loop import closed_loop, sampled_loop
from .schema import COMPARISONS, CONTROLLERS, KNOWN_CONTROLLERS
from .smc import SlidingModeController
from .smc_design import designs_for_run, run_summary

__all__ = ["MPCScenario", "load_mpc_spec", "run_mpc", "MPCRun", "tracking_metrics", "CONTROLLERS", "COMPARISONS",
           "KNOWN_CONTROLLERS",
           "run_controller", "sampled_loop", "mpc_model", "MPCController"]


@dataclass(frozen=True)
class MPCScenario:
    """One closed-loop MPC run: bench, MPC settings, setpoint [N] and rod motion signals, duration [s].

    ``noise`` is the standard deviation of the measurement noise on ``F_m`` [N], ``P1``, ``P2`` [Pa];
    ``inject_failures`` lists sample indices whose solve is declared failed (to exercise the fallback).
    """

    name: str
    bench: Bench
    settings: MPCSettings
    setpoint: object
    rod: object
    duration: float
    noise: tuple = (0.0, 0.0, 0.0)  # std of F_m [N], P1, P2 [Pa]
    seed: int = 0
    inject_failures: tuple = ()     # step indices whose solve is declared failed (testing the fallback)
    controllers: tuple = CONTROLLERS  # the controllers the spec asks for


#: signal kinds of a spec: the class of each kind
SETPOINT_CLASSES = {"constant": Constant, "step": Step, "sine": Sine, "chirp": Chirp, "sampled": Sampled}
ROD_CLASSES = {"still": RodStill, "constant_speed": RodConstantSpeed, "rod_sine": RodSine}


def _signal(values: dict, classes: dict, where: str, src: str):
    kind = values.pop("kind")
    try:
        return classes[kind](**values)
    except (TypeError, ValueError) as exc:
        raise JobSpecError(f"{src}: [{where}] kind = {kind!r}: {exc}") from None


def load_mpc_spec(path: str | Path) -> MPCScenario:
    """Read and check an MPC scenario spec (``synthesis/mpc_*.toml``) before any work.

    The file is read by its schema (:data:`SPEC`, docs/specs.md): unknown tables and keys are refused with a
    close-match suggestion, every value is read with its unit and checked for type and range. Then the run
    is checked as a whole: the sample count against a budget, sine frequencies against the sample rate,
    the rod motion against the stroke, the failure indices against the run. Every error names the file,
    the table, the key, the value and what is allowed.

    Examples
    --------
    >>> from pneuforce.model.benchfile import synthesis_dir
    >>> sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    >>> sc.settings.Ts, sc.settings.N
    (0.001, 20)
    """
    p, v = read_spec(path, SPEC)
    src = str(p)
    m = dict(v["mpc"])
    bench_name = m.pop("bench")
    settings = MPCSettings(**m)
    try:
        bench = load_bench(bench_name, **v["overrides"])
    except ParameterError as exc:
        raise JobSpecError(f"{src}: [mpc] bench / [overrides]: {exc}") from None
    sc = v["scenario"]
    duration = sc["duration"]
    steps = duration / settings.Ts
    if steps > MAX_STEPS or steps < 1:
        raise JobSpecError(f"{src}: [scenario] duration = {duration:g} s: with Ts = {settings.Ts:g} s it must "
                           f"lie in [{settings.Ts:g}, {MAX_STEPS * settings.Ts:g}] s ({MAX_STEPS} samples at most)")
    setpoint = _signal(dict(v["scenario.setpoint"]), SETPOINT_CLASSES, "scenario.setpoint", src)
    rod = _signal(dict(v["scenario.rod"]), ROD_CLASSES, "scenario.rod", src)
    nyquist = math.pi / settings.Ts
    for where, sig in (("scenario.setpoint", setpoint), ("scenario.rod", rod)):
        try:
            check_events(sig, duration, where)  # a step or a start the run would not reach
        except InputError as exc:
            raise JobSpecError(f"{src}: {exc}") from None
        key = "omega1" if hasattr(sig, "omega1") else "omega"
        w = getattr(sig, key, None)
        if w is not None and not 0 < w < nyquist:
            raise JobSpecError(f"{src}: [{where}] {key} = {w:g} rad/s: must lie in (0, {nyquist:.4g}) rad/s, below "
                               f"the Nyquist frequency pi/Ts of Ts = {settings.Ts:g} s")
    fails = sc["inject_failures"]
    n_steps = int(round(steps))
    if any(k >= n_steps for k in fails):
        raise JobSpecError(f"{src}: [scenario] inject_failures = {list(fails)!r}: expected sample indices in "
                           f"[0, {n_steps - 1}]")
    tt = np.linspace(0.0, duration, 2001)
    try:
        bench.check_stroke(rod.evaluate(tt)[0], tt)
    except InputError as exc:
        raise JobSpecError(f"{src}: [scenario.rod] {exc}") from None
    return MPCScenario(str(v[""].get("name", p.stem)), bench, settings, setpoint, rod, duration, sc["noise"],
                       sc["seed"], tuple(fails), tuple(sc["controllers"]))


def tracking_metrics(t, ref, F) -> dict:
    """RMS [N], max [N] and integral [N s] of the absolute tracking error ``ref - F`` over ``t`` [s]."""
    e = np.asarray(ref) - np.asarray(F)
    return {"rms_error_N": float(np.sqrt(np.mean(e**2))), "max_error_N": float(np.max(np.abs(e))),
            "iae": float(np.trapezoid(np.abs(e), t))}


@dataclass
class MPCRun(ControllerRuns):
    """Logs and figures of one scenario: every controller's log, and the summary with the comparisons
    (the result protocol, docs/conventions.md U6)."""

    scenario: MPCScenario
    logs: dict           # controller name -> DataFrame, one row per sample
    summary: dict = field(default_factory=dict)

    _tables, _setup = "logs", "scenario"

    @property
    def log(self):
        """The MPC (with preview) log."""
        return self.logs["mpc"]

    @property
    def pi_log(self):
        """The bench PI's log (sampled, no feedforward)."""
        return self.logs["pi"]

    def to_recordings(self) -> dict:
        """Every controller's log as a recording table (docs/calibration.md R1), as ``mpc --out`` writes them.

        Between samples the plant was driven open loop by the held valve command: the recording's input is
        ``V_ref`` as the valve received it, the loop delay after each sample (:func:`~pneuforce.control.
        sampled_loop.at_valve`), rebuilt ``zoh``; the reference tracked is the channel ``F_ref``; the rod's motion is
        rebuilt as it was given (its own reconstruction, the spline for an analytic one). ``calibrate`` reads them.
        """
        from ..analysis.recordings import log_recording
        from .sampled_loop import at_valve

        rod = self.scenario.rod
        interp = {"command": "zoh",
                  "rod": rod.interpolation if getattr(rod, "n_u", 0) and rod.interpolation != "exact" else "spline"}
        return {name: log_recording(at_valve(lg, rod), loop="open", interpolation=interp, rename={"F_set": "F_ref"})
                for name, lg in self.logs.items()}

    def plot(self):
        """Force, valve voltage and pressures of every controller; returns the figure."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 7.5))
        ref = next(iter(self.logs.values()))
        ax[0].plot(ref["t_s"], ref["F_set_N"], "k--", lw=1, label="F_set")
        styles = {"mpc": "-", "mpc_no_preview": "-", "pi": ":", "pi_ff": "--"}
        for name, lg in self.logs.items():
            ax[0].plot(lg["t_s"], lg["F_e_N"], styles.get(name, "-"), label=name)
            ax[1].plot(lg["t_s"], lg["V_ref_V"], styles.get(name, "-"), label=name)
        for name in [n for n in ("mpc", "pi", "smc") if n in self.logs]:
            lg = self.logs[name]
            ax[2].plot(lg["t_s"], lg["P1_Pa"] / 1e5, styles.get(name, "-."), label=f"P1 {name}")
            ax[2].plot(lg["t_s"], lg["P2_Pa"] / 1e5, styles.get(name, "-."), label=f"P2 {name}")
        ax[0].set_ylabel("F_e [N]")
        ax[1].set_ylabel("V_ref [V]")
        ax[2].set_ylabel("pressure [bar]")
        ax[2].set_xlabel("t [s]")
        for a in ax:
            a.grid(True, alpha=0.3)
            a.legend(fontsize=7, loc="best", ncol=2)
        rms = ", ".join(f"{n} {m['rms_error_N']:.1f} N" for n, m in self.summary()["controllers"].items())
        fig.suptitle(f"{self.scenario.name}: RMS error {rms} (preview: mpc and pi_ff see {self.scenario.settings.N} "
                     "samples ahead, the others none)", fontsize=9)
        fig.tight_layout()
        return fig


class MPCController:
    """The MPC with its Kalman filter and the fallback chain (shifted plan, then the tracking PI)."""

    def __init__(self, model, settings, bench: Bench, preview: bool, fails, v_rod=None, check_deadline: bool = True,
                 mpc: LinearMPC | None = None):
        self.m, self.s, self.b, self.preview = model, settings, bench, preview
        self.check_deadline = check_deadline  # off: the result does not depend on the machine's speed (tests)
        # with rod_preview the actuator's commanded speed is known over the horizon (a load simulation)
        self.v = np.asarray(v_rod, float) if settings.rod_preview and v_rod is not None else None
        # ``mpc``: the problem built for another controller on the same model and settings (its solver state not)
        self.mpc = LinearMPC(model, settings) if mpc is None else mpc.fresh()
        self.kf = KalmanEstimator(model, settings)
        self.pi = DiscretePI.of_bench(bench, settings.Ts)
        self.fails = set(fails)
        self.u_prev, self.plan, self.plan_age = 0.0, None, 0

    def step(self, k, y_meas, F_ref):
        m, s, b, N = self.m, self.s, self.b, self.s.N
        tic = time.perf_counter()
        y = np.array([(y_meas[0] - m.F0) / F_SCALE, (y_meas[1] - m.P0[0]) / P_SCALE,
                      (y_meas[2] - m.P0[1]) / P_SCALE])
        xa = self.kf.update(y)
        window = F_ref[k + 1:k + 1 + N] if self.preview else np.full(N, F_ref[k])
        w = self.v[k:k + N] if self.v is not None else None
        u_plan, status = self.mpc.solve(xa[:self.kf.n], xa[self.kf.n:], (window - m.F0) / F_SCALE, self.u_prev, w=w)
        t_ctrl = time.perf_counter() - tic
        if k in self.fails:
            status = "injected_failure"
        e_pi = b.K_tf * (F_ref[k] - y_meas[0])
        deadline = self.check_deadline and t_ctrl > s.Ts
        fallback = ""
        if status == "optimal" and not deadline and np.all(np.isfinite(u_plan)):
            u_dev = float(u_plan[0])
            self.plan, self.plan_age = u_plan, 0
        elif self.plan is not None and self.plan_age + 1 < N:
            self.plan_age += 1
            u_dev = float(self.plan[self.plan_age])
            fallback = "shifted_plan"
        else:
            u_dev = (self.pi.output(e_pi) - m.u0) / b.V_max
            fallback = "pi"
        V = float(np.clip(m.u0 + u_dev * b.V_max, -b.V_max, b.V_max))
        u_dev = (V - m.u0) / b.V_max
        self.pi.step(e_pi, applied=V)  # the PI alongside tracks what was applied: a bumpless take-over
        self.kf.predict(u_dev, float(self.v[k]) if self.v is not None else 0.0)
        self.u_prev = u_dev
        return V, {"controller_time_s": t_ctrl, "solver_status": status, "deadline_miss": deadline,
                   "fallback": fallback, "d_valve": float(xa[self.kf.n]),
                   "d_force_N": float(xa[self.kf.n + 1]) * F_SCALE}


class _PIController:
    """The bench's PI, sampled; with ``feedforward`` its setpoint is the nominal model's force."""

    def __init__(self, bench: Bench, Ts: float, feedforward: PreviewFeedforward | None = None):
        self.b, self.ff = bench, feedforward
        self.pi = DiscretePI.of_bench(bench, Ts)

    def step(self, k, y_meas, F_ref):
        tic = time.perf_counter()
        if self.ff is None:
            V = self.pi.step(self.b.K_tf * (F_ref[k] - y_meas[0]))
        else:
            V_ff, F_nom = self.ff.step(F_ref[k + 1:k + 1 + self.ff.N])
            V = self.pi.step(self.b.K_tf * (F_nom - y_meas[0]), ff=V_ff)
        return V, {"controller_time_s": time.perf_counter() - tic, "solver_status": "optimal",
                   "deadline_miss": False, "fallback": "", "d_valve": 0.0, "d_force_N": 0.0}


def run_mpc(sc: MPCScenario, *, progress: bool = False, model=None, controllers=None,
            check_deadline: bool = True, smc_designs: dict | None = None, smc_options: dict | None = None,
            plant_bench: Bench | None = None) -> MPCRun:
    """Run the MPC and the bench's PI, each with and without preview, on the same scenario.

    ``model`` (a :class:`~pneuforce.control.mpc.DiscreteModel`) replaces the MPC's (and the feedforward's)
    linear model, e.g. one taken from another bench, to study model mismatch; by default the model is the
    bench's, linearised at the equilibrium holding the initial setpoint. ``controllers`` selects a subset
    of :data:`KNOWN_CONTROLLERS` (default: the spec's; a comparison is summarised when both its controllers ran).
    ``smc_designs`` maps ``smc``/``smc_st`` to a :class:`~pneuforce.control.smc.SMCDesign` (default: designed from the
    bench at ``Ts`` by :func:`~pneuforce.control.smc_design.design_smc`), ``smc_options`` the keywords of their
    :class:`~pneuforce.control.smc.SlidingModeController` (a late or noisy speed). ``check_deadline=False``
    applies every optimal plan whatever the step took, so that the run does not depend on the machine's speed
    (deadline misses are then neither counted nor acted on: for tests and offline studies). ``plant_bench``: the
    bench the nonlinear plant is made of when it is not the controllers' (a mismatch study: every controller keeps
    the scenario's bench as its model).

    Examples
    --------
    >>> import dataclasses
    >>> from pneuforce.model.benchfile import synthesis_dir
    >>> sc = load_mpc_spec(synthesis_dir() / "mpc_sine.toml")
    >>> run = run_mpc(dataclasses.replace(sc, duration=0.01), controllers=("mpc", "pi"), check_deadline=False)
    >>> run.summary()["steps"], sorted(run.logs)
    (10, ['mpc', 'pi'])
    """
    own, settings = mpc_model(sc)
    model = model if model is not None else own
    loop = sampled_loop(sc if plant_bench is None else dataclasses.replace(sc, bench=plant_bench))
    controllers = tuple(sc.controllers if controllers is None else controllers)
    unknown = set(controllers) - set(KNOWN_CONTROLLERS)
    if unknown:
        raise InputError(f"controllers {sorted(unknown)}: known are {', '.join(KNOWN_CONTROLLERS)}")
    designs = designs_for_run(sc.bench, settings, controllers, smc_designs or {})
    make = _factories(sc, model, settings, loop, check_deadline, designs, smc_options or {})
    logs, times = {}, {}
    for name in controllers:  # each controller's build (its first use in the process) and run, apart (U11)
        tic, built = time.perf_counter(), build_seconds()
        logs[name] = closed_loop(sc, make[name](), loop, progress, name)
        wall, build = time.perf_counter() - tic, build_seconds() - built
        times[name] = {"wall_time_s": wall, "build_s": build, "run_s": wall - build,
                       "real_time_factor": sc.duration / max(wall - build, 1e-12)}
    summary = _summary(sc, settings, logs)
    for name, tm in times.items():
        summary["controllers"][name].update(tm)
    if designs:
        summary["sliding_mode"] = {name: run_summary(d, logs[name], sc.bench) for name, d in designs.items()}
    if "mpc" in logs:
        summary["deadline_checked"] = check_deadline
    summary["loop_delay_s"] = loop["delay"]  # every controller's command applied tau_d after its sample
    integ = loop["integ"]  # how the plant's periods went, every controller's together (docs/signals.md S5)
    lead = loop.get("integ_lead")  # the delay's lead-in part, on its own integrator
    summary["plant_periods"] = {"method": "Radau IIA", "steps_per_period": integ.steps + (lead.steps if lead else 0),
                                "halved": integ.halvings + (lead.halvings if lead else 0),
                                "on_idas": integ.fallbacks + (lead.fallbacks if lead else 0)}
    summary.update(_run_checks(sc.bench, model, settings, controllers, loop))
    return MPCRun(sc, logs, summary)


def mpc_model(sc: MPCScenario) -> tuple[DiscreteModel, MPCSettings]:
    """The MPC's linear model and settings for a scenario: the bench's plant linearised at the equilibrium
    holding the initial setpoint unless the spec names a ``point_force``. The one place the runner and the
    C export take them from."""
    s = sc.settings
    F_first = float(sc.setpoint.evaluate([0.0])[0])
    settings = s if s.point_force is not None else MPCSettings(**{**s.__dict__, "point_force": F_first})
    return discrete_model(sc.bench, settings), settings


def _factories(sc: MPCScenario, model, settings: MPCSettings, loop: dict, check_deadline: bool, designs: dict,
               smc_options: dict) -> dict:
    """Each known controller's constructor for the run: the MPC's two share one problem (the first builds it, the
    second takes a fresh copy, :meth:`~pneuforce.control.mpc.LinearMPC.fresh`), the sliding-mode laws of ``designs``
    with the rod's motion when the settings preview it."""
    b, Ts = sc.bench, settings.Ts
    shared: dict = {}

    def mpc_controller(preview: bool):
        c = MPCController(model, settings, b, preview, sc.inject_failures, loop["v_rod"] if preview else None,
                          check_deadline=check_deadline, mpc=shared.get("qp"))
        shared.setdefault("qp", c.mpc)
        return c

    make = {"mpc": lambda: mpc_controller(True), "mpc_no_preview": lambda: mpc_controller(False),
            "pi": lambda: _PIController(b, Ts),
            "pi_ff": lambda: _PIController(b, Ts, PreviewFeedforward(model, settings))}
    rod = {k: loop[k] for k in ("x_rod", "v_rod", "a_rod")} if settings.rod_preview else None
    for name, d in designs.items():
        make[name] = lambda d=d: SlidingModeController(d, b, loop["x0"], rod=rod, **smc_options)
    return make


def _run_checks(b: Bench, model, settings: MPCSettings, controllers: tuple, loop: dict) -> dict:
    """What the run's summary says about the scenario beside the logs: a setpoint beyond the force the bench can
    hold, the MPC's own loop away from its limits (docs/controllers.md K2), the PI sampled at the MPC's ``Ts``;
    ``warnings`` and, with an MPC, ``mpc_margins``."""
    x_rod0, F = loop["x_rod0"], loop["F_ref"]
    lo, hi = blocked_force(b, b.P_d, b.P_s, x_rod0), blocked_force(b, b.P_s, b.P_d, x_rod0)
    out = {"warnings": [f"the setpoint reaches {F.max() if F.max() >= hi else F.min():.6g} N, beyond the force the "
                        f"bench can hold, ({lo:.6g}, {hi:.6g}) N: no controller can follow it there"]
           if F.max() >= hi or F.min() <= lo else []}
    if any(c.startswith("mpc") for c in controllers):
        from .mpc_margins import mpc_loop_check

        mg, warn = mpc_loop_check(model, settings)
        out["mpc_margins"] = {k: mg[k] for k in ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s",
                                                  "max_pole_modulus", "stable")}
        out["warnings"] += warn
    if any(c.startswith("pi") for c in controllers):
        from .tuning import sampled_pi_check

        try:
            out["warnings"] += sampled_pi_check(b, settings.Ts)[1]
        except InputError as exc:
            out["warnings"].append(f"the PI compared: {exc}")
    return out


def run_controller(sc: MPCScenario, controller, *, progress: bool = False, label: str = "controller"):
    """Any controller in the scenario's sampled loop against the nonlinear plant; its log (a DataFrame).

    ``controller.step(k, y_meas, F_ref) -> (V_ref, info)``: the sample index, the measured ``(F_m, P1, P2)``
    [N, Pa, Pa] and the setpoint over the whole run [N]; ``info`` holds ``controller_time_s``,
    ``solver_status``, ``deadline_miss``, ``fallback``, ``d_valve``, ``d_force_N`` (zeros where they do not
    apply). For software-in-the-loop runs of exported controllers.
    """
    return closed_loop(sc, controller, sampled_loop(sc), progress, label)


def _summary(sc: MPCScenario, settings: MPCSettings, logs: dict) -> dict:
    metrics = {}
    for name, lg in logs.items():
        mm = tracking_metrics(lg["t_s"].to_numpy(), lg["F_set_N"], lg["F_e_N"])
        mm["max_abs_V_ref_V"] = float(lg["V_ref_V"].abs().max())
        mm["saturated_fraction"] = float((lg["V_ref_V"].abs() >= sc.bench.V_max * (1 - 1e-9)).mean())
        metrics[name] = mm
    comparisons = {}
    for label, (a, b) in COMPARISONS.items():
        if a in metrics and b in metrics:
            comparisons[label] = {"preview_samples": settings.N if label == "preview" else 0,
                                  "preview_s": settings.N * settings.Ts if label == "preview" else 0.0,
                                  "mpc": {"controller": a, **metrics[a]}, "pi": {"controller": b, **metrics[b]}}
    summary = {"scenario": sc.name, "model": settings.model, "Ts_s": settings.Ts, "N": settings.N,
               "steps": int(next(iter(logs.values())).shape[0]), "controllers": metrics, "comparisons": comparisons,
               "sampling": "every controller sampled at Ts in the same loop, its command applied the bench's loop "
                           "delay tau_d after the sample, the same measurement noise and D/A limit"}
    if "mpc" in logs:
        lg = logs["mpc"]
        ct = lg["controller_time_s"].to_numpy()
        summary.update({
            "step_time_median_s": float(np.median(ct)), "step_time_p99_s": float(np.percentile(ct, 99)),
            "step_time_max_s": float(np.max(ct)),
            "deadline_misses": int(lg["deadline_miss"].sum()),
            "steps_over_Ts": int((ct > settings.Ts).sum()),  # timing only: counted whether or not acted on
            "solver_failures": int((lg["solver_status"] != "optimal").sum()),
            "solver_status_counts": {str(k): int(v) for k, v in lg["solver_status"].value_counts().items()},
            "fallbacks": {str(k): int(v) for k, v in lg["fallback"][lg["fallback"] != ""].value_counts().items()},
            "mpc_min_pressure_Pa": float(min(lg["P1_Pa"].min(), lg["P2_Pa"].min())),
            "mpc_max_pressure_Pa": float(max(lg["P1_Pa"].max(), lg["P2_Pa"].max())),
        })
    return summary
