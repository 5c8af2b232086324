"""A design applied to the runs that take one (docs/design.md DS1): a load-simulation profile or an MPC scenario run
with the design's bench and controller, nothing designed again.

The profile or scenario keeps its motion, its force and its duration; what the design fixes replaces what the spec
had: the bench with the design's PI in it (:meth:`~pneuforce.design.record.Design.controlled_bench`), a sliding-mode
design's law as recorded, an MPC design's settings. The runs' JSON then names the design (:meth:`Design.stamp`).
"""

from __future__ import annotations

import dataclasses

from ..errors import InputError
from .record import PI_KINDS, SMC_KINDS, Design

__all__ = ["loadsim_with_design", "mpc_with_design"]


def loadsim_with_design(spec, d: Design):
    """The load-simulation spec run with the design's bench and, for a sliding-mode design, its law."""
    if d.kind == "mpc":
        raise InputError(f"{d.source}: an MPC design's settings are the load simulation's own (Ts 1 ms, N 20, the "
                         "rod's preview); give a PI or sliding-mode design")
    laws = (d.smc_design(),) if d.kind in SMC_KINDS else ()
    return dataclasses.replace(spec, bench=d.controlled_bench(), laws=laws)


def mpc_with_design(sc, d: Design) -> tuple:
    """``(scenario, smc_designs)``: the MPC scenario with the design's bench, and its MPC settings (an MPC design)
    or its law (a sliding-mode design, for ``run_mpc``'s ``smc_designs``)."""
    sc = dataclasses.replace(sc, bench=d.controlled_bench())
    if d.kind == "mpc":
        sc = dataclasses.replace(sc, settings=d.mpc_settings())
        return sc, {}
    if d.kind in SMC_KINDS:
        return sc, {d.kind: d.smc_design()}
    if d.kind in PI_KINDS:
        return sc, {}
    raise InputError(f"{d.source}: controller kind {d.kind!r} has no run in the MPC runner")  # pragma: no cover
