"""The report's parts run side by side: independent tasks on a pool of processes (docs/conventions.md U9).

Each task is one or more of :class:`~pneuforce.app.report.ReportParts`' methods (in order, where one builds on the
other: the margins' fidelity loops feed Fig. 6's overlay), run in a forked process of its own on a fresh
``ReportParts``; it writes its figures into the staging folder and returns its share of the results, merged in the
parent (nested dictionaries, e.g. the MPC's scenarios, key by key). The longest tasks go first. A worker dies with
the parent (``PR_SET_PDEATHSIG`` on Linux), and a report stopped midway terminates its workers before the staging
folder goes (docs/conventions.md U7).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from pathlib import Path

from ..errors import PneuforceError

__all__ = ["TASKS", "run_parallel", "run_task", "merge", "ReportWorkerDied"]

#: the report's tasks, longest first (seconds of each alone beside another on 2 cores, the full report, 2026-12-18:
#: 6.7, 6.4, 4.9, 3.9, 3.6, 3.0, 2.7, 1.9, 1.0): (label, [(method, argument or None)])
TASKS = (("load simulation", [("loadsim", None)]), ("validity map", [("validity", None)]),
         ("margins and Fig. 6", [("margins", None), ("fig6", None)]),
         ("MPC mpc_sine", [("mpc", "mpc_sine")]), ("MPC mpc_steps", [("mpc", "mpc_steps")]),
         ("calibration", [("calibration", None)]), ("MPC mpc_rod_speed", [("mpc", "mpc_rod_speed")]),
         ("robustness", [("robustness", None)]),
         ("secant check and PI tuning", [("secant", None), ("pi", None)]))


def _die_with_parent() -> None:
    """A worker's initializer: the kernel sends it SIGTERM when the report's process dies (Linux), so a killed
    report leaves no process computing into a staging folder that is gone; default SIGTERM and SIGINT handling."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except OSError:
            pass


def run_task(parts, bench, out: str, quick: bool, workers, steps) -> tuple[dict, dict, float]:
    """One task's methods on a fresh ``parts`` (the report's :class:`~pneuforce.app.report.ReportParts`): ``(its
    results, its figures, its wall time)``."""
    tic = time.perf_counter()
    p = parts(bench, Path(out), quick, workers)
    base = set(p.R)
    for method, arg in steps:
        getattr(p, method)(*(() if arg is None else (arg,)))
    return {k: v for k, v in p.R.items() if k not in base}, dict(p.figs), time.perf_counter() - tic


def merge(R: dict, part: dict) -> None:
    """``part``'s results into ``R``: a dictionary both have is merged key by key, one level down."""
    for k, v in part.items():
        if isinstance(v, dict) and isinstance(R.get(k), dict):
            R[k].update(v)
        else:
            R[k] = v


class ReportWorkerDied(PneuforceError, RuntimeError):
    """A worker process of the report ended before its task did."""


def _stop(ex) -> None:
    """Terminate the pool's workers now (not at their tasks' end) and drop what is queued."""
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        try:
            os.kill(p.pid, signal.SIGTERM)
        except ProcessLookupError:  # already gone
            pass
    ex.shutdown(wait=False, cancel_futures=True)


def run_parallel(parts, bench, out: Path, quick: bool, workers, jobs: int, bar) -> tuple[dict, dict, dict]:
    """Every task of :data:`TASKS` on ``jobs`` forked processes; ``(results, figures, wall time per task)``."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    R, figs, times = {}, {}, {}
    ex = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork"), initializer=_die_with_parent)
    try:
        pending = {ex.submit(run_task, parts, bench, str(out), quick, workers, steps): label for label, steps in TASKS}
        results = {}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                label = pending.pop(f)
                results[label] = f.result()
                bar.set_postfix_str(label)
                bar.update(1)
        for label, _ in TASKS:  # merged in the tasks' order, whatever order they finished in
            part, fg, dt = results[label]
            merge(R, part)
            figs.update(fg)
            times[label] = dt
    except BrokenProcessPool as exc:
        _stop(ex)
        raise ReportWorkerDied("a worker of the report died (killed, or out of memory) before its part was done: "
                               "nothing was written; run again, or with --jobs 1 to run the parts in order") from exc
    except BaseException:
        _stop(ex)
        raise
    ex.shutdown(wait=True)
    return R, figs, times
