"""Shared helpers of the benchmarks: median timing and the machine line."""

from __future__ import annotations

import os
import platform
import statistics
import time


def median_time(fn, repeat: int = 7, warmup: int = 1) -> tuple[float, object]:
    """Median wall time [s] of ``fn()`` over ``repeat`` runs, and the last result."""
    out = None
    for _ in range(warmup):
        out = fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {cpu}, Python {platform.python_version()}"
