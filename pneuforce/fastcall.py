"""Low-overhead calls of compiled CasADi Functions from numpy.

A plain ``Function.__call__`` converts every argument and result through ``DM`` (tens
of microseconds for a small Function); :class:`FastFunction` binds preallocated numpy
buffers once (``Function.buffer``) so a call costs a few microseconds. Outputs are
densified, so each result is a dense array in column-major order. Not thread-safe: one
instance per thread.

The same buffers make calls from several threads safe: a plain ``Function.__call__`` runs in the Function's
one shared work memory, so two threads calling a rootfinder or an integrator at once corrupt each other's
Newton or linear-solver state (a segfault, seen with ``simulate()`` on two threads); a buffer holds a memory
of its own, and :func:`buffered` keeps one per Function and thread.
"""

from __future__ import annotations

import threading
import weakref

import casadi as ca
import numpy as np

from .threads import built_once

__all__ = ["FastFunction", "BufferedCall", "buffered", "on_columns", "MAP_CHUNK"]


class FastFunction:
    """Wrap ``f`` for repeated numeric calls with numpy arrays."""

    def __init__(self, f: ca.Function):
        sx_in = [ca.SX.sym(f.name_in(i), f.size_in(i)) for i in range(f.n_in())]
        outs = [ca.densify(o) for o in f.call(sx_in)]
        self._f = ca.Function(f.name() + "_dense", sx_in, outs)
        self._in = [np.zeros(self._f.nnz_in(i)) for i in range(self._f.n_in())]
        self._in_dense = [self._f.sparsity_in(i).is_dense() for i in range(self._f.n_in())]
        if not all(self._in_dense):
            raise ValueError("FastFunction needs dense inputs")
        self._out = [np.zeros(self._f.nnz_out(i)) for i in range(self._f.n_out())]
        self._shapes = [self._f.size_out(i) for i in range(self._f.n_out())]
        self._buf, self._trigger = self._f.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, o in enumerate(self._out):
            self._buf.set_res(i, memoryview(o))

    def __call__(self, *args) -> list[np.ndarray]:
        for dst, a in zip(self._in, args, strict=True):
            dst[:] = np.ravel(a, order="F")
        self._trigger()
        return [o.reshape(s, order="F").copy() for o, s in zip(self._out, self._shapes, strict=True)]


class BufferedCall:
    """A CasADi integrator, rootfinder or any Function with dense inputs and outputs, called on numpy buffers.

    ``Function.__call__`` hands the result back as a ``DM`` whose conversion to numpy goes through a Python list
    of floats: for the 53 states of a plant with lines over 10001 output points that is a third of the
    integration's own time (BENCHMARKS.md, "Plant with connecting lines"). Here the outputs land in preallocated
    arrays. A failed evaluation raises the integrator's own ``RuntimeError``. Not thread-safe: see :func:`buffered`.
    """

    def __init__(self, f: ca.Function):
        self._f = f
        self._in = {f.name_in(i): np.zeros(f.nnz_in(i)) for i in range(f.n_in())}
        self._out = {f.name_out(i): np.zeros(f.nnz_out(i)) for i in range(f.n_out())}
        self._shape = {f.name_out(i): f.size_out(i) for i in range(f.n_out())}
        self._buf, self._trigger = f.buffer()
        for i, a in enumerate(self._in.values()):
            self._buf.set_arg(i, memoryview(a))
        for i, o in enumerate(self._out.values()):
            self._buf.set_res(i, memoryview(o))

    def __call__(self, *args, copy: bool = True, **inputs) -> dict[str, np.ndarray]:
        """Inputs by position or by name (missing ones are zero); the outputs by name. ``copy=False`` hands back
        views of the buffers, which the next call overwrites: for a caller that takes what it keeps at once."""
        inputs.update(zip(list(self._in)[:len(args)], args, strict=True))
        for name, a in self._in.items():
            a[:] = np.ravel(inputs[name], order="F") if name in inputs else 0.0
        self._trigger()
        return {k: (o.reshape(self._shape[k], order="F").copy() if copy else o.reshape(self._shape[k], order="F"))
                for k, o in self._out.items() if o.size}

    def stats(self) -> dict:
        """The statistics of this buffer's last call (a rootfinder's ``success``, ``return_status``, ...)."""
        return self._buf.stats()


_LOCAL = threading.local()


def buffered(f: ca.Function) -> BufferedCall:
    """The :class:`BufferedCall` of ``f`` for this thread (built on first use, kept while ``f`` lives)."""
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = weakref.WeakKeyDictionary()
    try:
        return cache[f]
    except (KeyError, TypeError):
        fi = BufferedCall(f)
        try:
            cache[f] = fi
        except TypeError:  # a Function that cannot be weakly referenced: no cache
            pass
        return fi


#: grid points per call of a mapped Function: evaluated over a whole long grid at once, CasADi's numeric map held
#: about 9 kB per point (560 MB for 60,000 points of a sampled motion); in chunks the memory stays flat
MAP_CHUNK = 4096


@built_once(maxsize=64)
def _mapped(fun: ca.Function, n: int) -> ca.Function:
    return fun.map(n, "serial")


def on_columns(fun: ca.Function, *args) -> np.ndarray:
    """``fun`` evaluated column by column over a grid: each argument has one column per point, or a single column
    shared by all; the outputs (one output Function) as rows x points. In chunks of :data:`MAP_CHUNK` points."""
    args = [np.asarray(a, float).reshape(-1, 1) if np.ndim(a) < 2 else np.asarray(a, float) for a in args]
    N = max(a.shape[1] for a in args)
    out = np.empty((fun.sparsity_out(0).numel(), N))
    for lo in range(0, N, MAP_CHUNK):
        hi = min(lo + MAP_CHUNK, N)
        call = buffered(_mapped(fun, hi - lo))  # numpy buffers, no DM round trip (fastcall.py)
        ins = [np.broadcast_to(a, (a.shape[0], hi - lo)) if a.shape[1] == 1 else a[:, lo:hi] for a in args]
        out[:, lo:hi] = next(iter(call(*ins).values())) if out.shape[0] else 0.0
    return out
