"""The toolkit on several threads.

Two things in CasADi are not safe to share between threads, and the toolkit keeps both apart:

- *Numeric calls.* ``Function.__call__`` runs in the Function's one shared work memory: two threads in the same
  rootfinder or integrator at once corrupt each other's Newton and linear-solver state (a segfault, seen with
  ``simulate()`` on two threads). Rootfinders and integrators called from Python go through
  :func:`pneuforce.fastcall.buffered`, whose buffers hold a memory per Function and thread.
- *Building.* The Functions built once and kept (the plant, the integrators, the rootfinders) are made under
  one lock (:func:`built_once`): two threads asking for the same one at once get the same object, built once,
  and CasADi's expression graphs are never built from two threads at the same time through these caches.

Evaluations then run side by side: CasADi releases the GIL while it integrates. Built by hand rather than taken
from a library: ``functools.lru_cache`` keeps its lock only around its dictionary, not around the call that
fills it.
"""

from __future__ import annotations

import functools
import os
import threading
import time

__all__ = ["built_once", "BUILD_LOCK", "build_seconds"]

#: held while a cached CasADi object is looked up or built (re-entrant: builders call builders)
BUILD_LOCK = threading.RLock()


def _fresh_lock_in_child() -> None:
    # a process forked while another thread held the lock (the sine-stream's and the benchmarks' pools fork)
    # would wait for it forever: the child starts with its own
    global BUILD_LOCK
    BUILD_LOCK = threading.RLock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_fresh_lock_in_child)


#: per thread: the seconds spent filling :func:`built_once` caches (outermost builds only), and the nesting depth
_BUILDS = threading.local()


def build_seconds() -> float:
    """The seconds this thread has spent building what :func:`built_once` keeps (graphs, integrators, compiled
    code; a build inside a build counted once): the ``build_s`` of a run is the difference across it, its ``run_s``
    the rest (docs/conventions.md U11)."""
    return getattr(_BUILDS, "seconds", 0.0)


def built_once(maxsize: int = 32):
    """``functools.lru_cache(maxsize)`` whose misses are filled under :data:`BUILD_LOCK`, and timed
    (:func:`build_seconds`)."""

    def decorate(fn):
        cached = functools.lru_cache(maxsize=maxsize)(fn)

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            with BUILD_LOCK:
                if getattr(_BUILDS, "depth", 0):  # inside another build: that one's time holds this one's
                    return cached(*args, **kwargs)
                misses = cached.cache_info().misses
                _BUILDS.depth = 1
                tic = time.perf_counter()
                try:
                    return cached(*args, **kwargs)
                finally:
                    _BUILDS.depth = 0
                    if cached.cache_info().misses != misses:
                        _BUILDS.seconds = build_seconds() + time.perf_counter() - tic

        wrapper.cache_clear = cached.cache_clear
        wrapper.cache_info = cached.cache_info
        return wrapper

    return decorate
