"""Low-overhead calls of compiled CasADi Functions from numpy.

A plain ``Function.__call__`` converts every argument and result through ``DM`` (tens
of microseconds for a small Function); :class:`FastFunction` binds preallocated numpy
buffers once (``Function.buffer``) so a call costs a few microseconds. Outputs are
densified, so each result is a dense array in column-major order. Not thread-safe: one
instance per thread.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["FastFunction"]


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
