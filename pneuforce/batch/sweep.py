"""Batch tuning sweeps on dask.distributed, streamed to a Parquet dataset, resumable.

A job spec (TOML, in ``synthesis/``) names a bench, the linear model, the targets, the
nonlinear check and the cases: a ``[grid]`` (cartesian product) or a list of ``[[cases]]``,
over bench parameters (values with units allowed), targets (``gm``, ``pm``, ``ms``,
``crossover``), the model and the operating force (``force``: the Jacobian is then taken at
the trimmed open-loop equilibrium holding that force).

Cases are cut into fixed chunks; each finished chunk is written as one Parquet file of the
output folder (atomically: written aside, then renamed), so the folder is a Parquet dataset
that grows as cases finish. Re-running the same command skips the chunks already written:
an interrupted sweep (even ``kill -9``) resumes with only the missing cases, and the final
table equals that of an uninterrupted run. A failing case is a row with ``status = "failed"``
and its error text; the sweep goes on.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..budget import MAX_CASES, TIME_BUDGET, BudgetError, check_count, check_time
from ..control.tuning import check_targets
from ..errors import InputError, JobSpecError, ParameterError
from ..model.benchfile import load_bench
from ..outputs import atomic_path, write_text
from ..specfile import Field, check_keys, read_spec, read_toml
from ..threads import built_once
from .schema import SPEC, SPECIAL_CASE_KEYS, TARGET_KEYS, TOP_KEYS

__all__ = ["JobSpec", "load_job", "expand_cases", "case_spec", "run_case", "run_sweep", "read_results", "plot_sweep"]

@dataclass(frozen=True)
class JobSpec:
    """A parsed job spec."""

    name: str
    bench: str
    model: str
    targets: dict
    verify: dict
    overrides: dict
    cases: tuple
    chunk_size: int | None
    plot: dict
    source: str
    raw_hash: str

    @property
    def n_cases(self) -> int:
        return len(self.cases)


def load_job(path: str | os.PathLike) -> JobSpec:
    """Read and check a job spec (cases are validated when they run, one by one)."""
    from ..model.params import PARAM_NAMES

    p, data = read_toml(path, "job spec")
    src = str(p)
    _, v = read_spec(p, SPEC)
    job, targets, verify = v["job"], {"ms": None, "crossover": None, **v["targets"]}, v["verify"]
    if "t_end" in verify:  # docs/conventions.md U2: the old name, for one release
        import warnings

        if "duration" in data.get("verify", {}):
            raise JobSpecError(f"{src}: [verify] give duration (or its old name t_end), not both")
        warnings.warn(f"{src}: [verify] t_end is now called duration; the old name goes in the next release",
                      FutureWarning, stacklevel=2)
        verify["duration"] = verify.pop("t_end")
    if verify["step"] == 0:
        raise JobSpecError(f"{src}: [verify] step = 0 N: allowed a non-zero force in (-1e8, 1e8) N")
    overrides = v["overrides"]
    check_keys(overrides, set(PARAM_NAMES), "overrides", src)
    case_keys = set(PARAM_NAMES) | SPECIAL_CASE_KEYS
    grid = data.get("grid", {})
    listed = data.get("cases", [])
    if grid and listed:
        raise JobSpecError(f"{src}: give either [grid] or [[cases]], not both")
    check_keys(grid, case_keys, "grid", src)
    if not isinstance(listed, list):
        raise JobSpecError(f"{src}: cases must be a list of tables ([[cases]]), got {listed!r}")
    for c in listed:
        check_keys(c, case_keys, "cases", src)
    for k, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise JobSpecError(f"{src}: [grid] {k} must be a non-empty list, got {vals!r}")
    n_cases = math.prod(len(v) for v in grid.values()) if grid else len(listed)
    _check_case_count(src, n_cases, grid)
    cases = tuple(expand_cases(grid, listed))
    if not cases:
        cases = ({},)
    _check_case_values(grid, listed, src)
    try:
        for k in TARGET_KEYS & set(grid):
            for x in grid[k]:
                check_targets(**{k: x})
        for c in listed:
            check_targets(**{k: c[k] for k in TARGET_KEYS & set(c)})
    except InputError as exc:
        raise JobSpecError(f"{src}: [targets] {exc}") from None
    bench_name = job["bench"]
    try:
        load_bench(bench_name, **overrides)
    except ParameterError as exc:
        raise JobSpecError(f"{src}: [job] bench = {bench_name!r} with the [overrides]: {exc}") from None
    canonical = json.dumps({k: data.get(k) for k in sorted(TOP_KEYS - {'plot'})}, sort_keys=True, default=str)
    digest = hashlib.sha256(canonical.encode()).hexdigest()[:16]
    return JobSpec(str(job.get("name", p.stem)), bench_name, job["model"], targets, verify, overrides, cases,
                   job.get("chunk_size"), data.get("plot", {}), src, digest)


def _check_case_count(src: str, n_cases: int, grid: dict) -> None:
    """``JobSpecError`` when the grid's product is beyond :data:`~pneuforce.budget.MAX_CASES`, naming its factors."""
    try:
        factors = " x ".join(f"{k} {len(v)} values" for k, v in grid.items()) or "listed"
        check_count("cases", n_cases, MAX_CASES, factors, "sweep fewer values, or split the job")
    except BudgetError as exc:
        raise JobSpecError(f"{src}: [grid] {exc}") from None


def _check_case_values(grid: dict, listed: list, src: str) -> None:
    """Each value a case gives, checked alone before any case runs (a bad value would fail every case it is in):
    a bench value's unit and range, the model's name, the operating force. Combinations are the cases' own."""
    from ..model.params import SPEC_BY_NAME, check_value, coerce_value

    force = Field("force", unit="N", lo=-1e8, hi=1e8)
    where = [("grid", k, v) for k, vals in grid.items() for v in vals] + [
        (f"cases][{i}", k, v) for i, c in enumerate(listed) for k, v in c.items()]
    for table, k, v in where:
        try:
            if k in SPEC_BY_NAME:
                check_value(SPEC_BY_NAME[k], coerce_value(SPEC_BY_NAME[k], v, ""), "")
            elif k == "model" and v not in ("secant", "jacobian"):
                raise InputError(f"model = {v!r}: 'secant' or 'jacobian'")
            elif k == "force":
                force.read(v)
        except (InputError, ParameterError) as exc:
            raise JobSpecError(f"{src}: [{table}] {exc}") from None


def expand_cases(grid: dict, listed: list) -> list[dict]:
    """The cartesian product of ``grid`` (keys in file order), or the listed cases."""
    if listed:
        return [dict(c) for c in listed]
    if not grid:
        return []
    keys = list(grid)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(grid[k] for k in keys))]


@built_once(maxsize=8)
def _base_bench(name: str):
    from ..model.benchfile import load_bench

    return load_bench(name)


def _si(key: str, value: Any) -> Any:
    """SI value of a case entry (for the table)."""
    from ..model.params import SPEC_BY_NAME
    from ..units import parse_quantity

    if key in SPEC_BY_NAME and isinstance(value, str):
        try:
            return parse_quantity(value, SPEC_BY_NAME[key].unit)
        except (TypeError, ValueError):
            return value
    return value


RESULT_KEYS = ("K_p", "K_i", "gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s", "phase_crossover_rad_s",
               "bandwidth_hz", "ms")
NL_KEYS = ("overshoot_pct", "settling_time_s", "iae", "sine_rms_error_N", "final_error_N")


def run_case(spec: dict, case: dict) -> dict:
    """One case: bench variant, linear model, PI design, nonlinear check. Never raises."""
    from ..analysis.loop import jacobian_loop, loop_model
    from ..analysis.operating import trim
    from ..control.tuning import tune_pi, verify_nonlinear

    tic = time.perf_counter()
    row: dict[str, Any] = {f"in_{k}": _si(k, v) for k, v in case.items()}
    row.update({k: math.nan for k in RESULT_KEYS + NL_KEYS})
    try:
        params = {k: v for k, v in case.items() if k not in SPECIAL_CASE_KEYS}
        bench = _base_bench(spec["bench"]).replace(**{**spec["overrides"], **params})
        targets = {**spec["targets"], **{k: case[k] for k in TARGET_KEYS if k in case}}
        model = case.get("model", spec["model"])
        if "force" in case:
            if model != "jacobian":
                raise InputError("an operating force needs the jacobian model")
            op = trim(bench, float(case["force"]), loop="open")
            loop = jacobian_loop(bench, op)
        else:
            loop = loop_model(bench, model)
        res = tune_pi(loop, gm=targets["gm"], pm=targets["pm"], ms=targets["ms"], crossover=targets["crossover"],
                      confirm=False)
        row.update({k: getattr(res, k) for k in RESULT_KEYS})
        if spec["verify"]["enabled"]:
            nl = verify_nonlinear(bench, res.K_p, res.K_i, step=spec["verify"]["step"],
                                  offset=float(case.get("force", 0.0)), duration=spec["verify"]["duration"],
                                  sine_omega=spec["verify"]["sine_omega"])
            row.update({k: getattr(nl, k) for k in NL_KEYS})
        row["status"], row["error"] = "ok", ""
    except Exception as exc:  # a failed case is data, not a crash
        row["status"], row["error"] = "failed", f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    row["wall_time_s"] = time.perf_counter() - tic
    return row


def _run_chunk(spec: dict, indexed_cases: list) -> list[dict]:
    rows = []
    for idx, case in indexed_cases:
        r = run_case(spec, case)
        r["case_index"] = idx
        rows.append(r)
    return rows


def case_spec(job: JobSpec) -> dict:
    """What every case of ``job`` needs, as :func:`run_case` takes it (plain data, sent to the workers)."""
    return {"bench": job.bench, "model": job.model, "targets": job.targets, "verify": job.verify,
            "overrides": job.overrides}


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def _part_name(a: int, b: int) -> str:
    return f"part-{a:06d}-{b - 1:06d}.parquet"


def _write_part(out: Path, a: int, b: int, rows: list[dict]) -> None:
    import pandas as pd

    df = pd.DataFrame(rows).sort_values("case_index")
    with atomic_path(out / _part_name(a, b)) as tmp:
        df.to_parquet(tmp, index=False)


def _readable(path: Path) -> bool:
    """Whether a part file is a complete Parquet file with the case index (footer and schema read)."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_metadata(path)
        return "case_index" in meta.schema.names and meta.num_rows > 0
    except Exception:  # truncated, empty or not Parquet: the reason is in the quarantined file itself
        return False


def _quarantine(path: Path) -> Path:
    """Rename an unreadable part so that its chunk is computed again; the file is kept for inspection."""
    dest = path.with_name(path.name + f".unreadable-{time.strftime('%Y%m%dT%H%M%S')}")
    os.replace(path, dest)
    return dest


def read_results(out_dir: str | os.PathLike):
    """The sweep's table so far: every written chunk, sorted by case index."""
    import pandas as pd

    out = Path(out_dir)
    parts = sorted(out.glob("part-*.parquet"))
    if not parts:
        return pd.DataFrame()
    # parts written before 0.3 name the gains kp, ki (docs/conventions.md U2): read under their names now
    df = pd.concat([pd.read_parquet(p).rename(columns={"kp": "K_p", "ki": "K_i"}) for p in parts], ignore_index=True)
    return df.sort_values("case_index").reset_index(drop=True)


def _resume_state(out: Path, job: JobSpec, size: int) -> tuple[list, int]:
    """The output folder's state for ``job`` (refused when it holds another job; half-written and unreadable
    parts of this one cleared away; nothing made yet, see :func:`_claim`). Returns the chunks still to run and the
    cases done."""
    if out.exists() and not out.is_dir():
        raise JobSpecError(f"--out {str(out)!r} exists and is not a folder")
    mpath = out / "job.json"
    if mpath.exists():
        old = json.loads(mpath.read_text())
        if old.get("spec_hash") != job.raw_hash or old.get("chunk_size") != size:
            raise JobSpecError(f"{out} holds results of another job spec (or chunk size); use a new --out folder")
    for tmp in out.glob(".part-*.tmp-*"):
        tmp.unlink(missing_ok=True)  # half-written chunks of an interrupted run
    for part in out.glob("part-*.parquet"):
        if not _readable(part):
            dest = _quarantine(part)
            print(f"pneuforce sweep: {part.name} could not be read; moved to {dest.name}, its chunk runs again",
                  file=sys.stderr)
    chunks = _chunks(job.n_cases, size)
    done = {p.name for p in out.glob("part-*.parquet")}
    todo = [(a, b) for a, b in chunks if _part_name(a, b) not in done]
    return todo, sum(b - a for a, b in chunks if _part_name(a, b) in done)


def _claim(out: Path, job: JobSpec, size: int) -> None:
    """Make the output folder and write its manifest (once the run is known to go ahead)."""
    out.mkdir(parents=True, exist_ok=True)
    if not (out / "job.json").exists():
        write_text(out / "job.json", json.dumps({"job": job.name, "source": job.source, "spec_hash": job.raw_hash,
                                                 "n_cases": job.n_cases, "chunk_size": size}, indent=2))


def _check_time(job: JobSpec, todo: list, workers: int, budget: float | None) -> None:
    """Time two of the cases left (in this process) and refuse the run if its estimate is beyond ``budget``."""
    left = [i for a, b in todo for i in range(a, b)]
    if budget is None or len(left) <= 2 * workers:
        return
    spec = case_spec(job)
    times = []
    for i in left[:2]:
        tic = time.perf_counter()
        run_case(spec, job.cases[i])
        times.append(time.perf_counter() - tic)
    per_case = times[1]
    estimate = max(times[0] - per_case, 0.0) + len(left) * per_case / workers
    check_time(f"sweep {job.name!r}", estimate, budget,
               f"{len(left):,} cases x {per_case:.3g} s a case (timed) / {workers} workers, and "
               f"{max(times[0] - per_case, 0.0):.2g} s to build the plant",
               "sweep fewer values or run it on more workers (--scheduler)")


def _run_on_dask(job: JobSpec, out: Path, todo: list, scheduler, workers: int, bar, on_part) -> None:
    """The chunks ``todo`` as dask tasks, each part written as soon as its chunk is back."""
    from dask.distributed import as_completed

    from .cluster import dask_client

    spec = case_spec(job)
    with dask_client(scheduler, workers) as client:
        futs = {}
        for a, b in todo:
            f = client.submit(_run_chunk, spec, [(i, job.cases[i]) for i in range(a, b)], pure=False)
            futs[f] = (a, b)
        written = 0
        for f in as_completed(futs):
            a, b = futs[f]
            _write_part(out, a, b, f.result())
            written += 1
            bar.update(b - a)
            if on_part is not None:
                on_part(written)


def run_sweep(job_path: str | os.PathLike, out_dir: str | os.PathLike, *, scheduler: str | None = None,
              workers: int = 2, progress: bool = True, chunk_size: int | None = None,
              on_part: Callable[[int], None] | None = None, budget: float | None = TIME_BUDGET):
    """Run (or resume) a sweep; returns the final table (a pandas DataFrame).

    Parameters
    ----------
    job_path : path of the TOML job spec
    out_dir : folder of the Parquet dataset (created; resumed when it holds this job)
    scheduler : address of a running dask scheduler; default: a LocalCluster of ``workers`` processes
    workers : LocalCluster worker processes, 1 to 256
    chunk_size : cases per task and per Parquet part, >= 1 (default: from the job, or about 8 chunks per worker)
    on_part : called with the number of parts written so far in this run, after each one is on disk
        (progress reporting, and the fault-injection hook of the interruption tests)
    budget : the time the run may be estimated to take [s] (default :data:`~pneuforce.budget.TIME_BUDGET`; None:
        no limit). A job of more than two cases per worker times two of its cases here first (the first pays the
        plant's build, the second is the cost of a case) and is refused before any part is written when
        ``build + cases x case / workers`` is beyond it (docs/conventions.md U8).

    A part file that cannot be read (truncated by a crash of the disk or the machine, emptied) is renamed
    ``*.unreadable-<time>`` and its chunk computed again. Nothing is written before the job spec and the
    arguments are valid.
    """
    from tqdm.auto import tqdm

    job = load_job(job_path)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise JobSpecError(f"workers = {workers!r}: must be a whole number of processes in [1, 256]")
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1):
        raise JobSpecError(f"chunk_size = {chunk_size!r}: must be a whole number of cases >= 1")
    out = Path(out_dir)
    n = job.n_cases
    size = chunk_size or job.chunk_size or max(1, min(50, math.ceil(n / (8 * max(workers, 1)))))
    todo, n_done = _resume_state(out, job, size)
    _check_time(job, todo, workers, budget)
    _claim(out, job, size)
    bar = tqdm(total=n, initial=n_done, desc=f"sweep {job.name}", unit="case", disable=not progress, smoothing=0.1)
    if todo:
        _run_on_dask(job, out, todo, scheduler, workers, bar, on_part)
    bar.close()
    df = read_results(out)
    with atomic_path(out / "results.parquet") as tmp:
        df.to_parquet(tmp, index=False)
    return df


def plot_sweep(df, x: str | None = None, ys=("K_p", "K_i", "bandwidth_hz", "phase_margin_deg"), title: str = ""):
    """Gains and figures against the first swept input, one line per combination of the others."""
    import matplotlib.pyplot as plt

    ins = [c for c in df.columns if c.startswith("in_")]
    x = x or (ins[0] if ins else "case_index")
    others = [c for c in ins if c != x]
    fig, axes = plt.subplots(len(ys), 1, sharex=True, figsize=(7.5, 2.3 * len(ys)), squeeze=False)
    ok = df[df["status"] == "ok"]
    groups = ok.groupby(others) if others else [((), ok)]
    for key, sub in groups:
        sub = sub.sort_values(x)
        label = ", ".join(f"{o[3:]}={v:g}" if isinstance(v, float | int) else f"{o[3:]}={v}"
                          for o, v in zip(others, key if isinstance(key, tuple) else (key,), strict=False))
        for ax, y in zip(axes[:, 0], ys, strict=True):
            ax.plot(sub[x], sub[y], marker="o", ms=3, label=label or None)
    for ax, y in zip(axes[:, 0], ys, strict=True):
        ax.set_ylabel(y)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel(x[3:] if x.startswith("in_") else x)
    if others and len(groups) <= 12:
        axes[0, 0].legend(fontsize=7, ncol=2)
    failed = int((df["status"] != "ok").sum())
    fig.suptitle(title + (f" ({failed} failed cases)" if failed else ""))
    fig.tight_layout()
    return fig
