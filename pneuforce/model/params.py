"""Bench parameter sets: frozen, validated, SI.

A bench is read from a TOML file in ``models/`` (by name) or from any path. Each
parameter is written as an inline table::

    P_s = { value = "8 bar", provenance = "table-1", note = "supply absolute pressure" }

``value`` is a number (SI) or a ``"<number> <unit>"`` string; ``provenance`` is one
of ``table-1`` (given by the paper), ``assumed`` (chosen by us, with a reason) or
``fitted`` (fitted with the toolkit, the note gives the command). Every value is
checked against its physical range on construction, and the cross-parameter rules
(``P_s > P_d``, ``b <= b_a < 1``, chamber volumes positive over the whole stroke, ...)
are checked too. Every error names the file, the key, the value, the unit and the
allowed range.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import InputError, ParameterError, suggest
from ..units import in_range, parse_quantity, range_text
from .pi import ANTI_WINDUP

__all__ = [
    "Bench",
    "ParamSpec",
    "piston_areas",
    "PARAM_SPECS",
    "PROVENANCES",
]

#: the bench-file reader's names, now in :mod:`pneuforce.model.benchfile`; importing them from here keeps working
#: for one release (docs/conventions.md U2)
_MOVED = ("models_dir", "synthesis_dir", "list_benches", "bench_path", "load_bench", "bench_from_mapping")


def __getattr__(name: str):
    if name in _MOVED:
        import importlib
        import warnings

        benchfile = importlib.import_module("pneuforce.model.benchfile")  # at first use: no import-time cycle
        warnings.warn(f"pneuforce.model.params.{name} moved to pneuforce.model.benchfile", DeprecationWarning,
                      stacklevel=2)
        return getattr(benchfile, name)
    raise AttributeError(f"module 'pneuforce.model.params' has no attribute {name!r}")

#: where a value comes from; "catalogue": a component data sheet
PROVENANCES = ("table-1", "paper", "catalogue", "derived", "assumed", "fitted", "tuned", "edited")
INF = math.inf


@dataclass(frozen=True)
class ParamSpec:
    """Metadata of one bench parameter."""

    name: str
    unit: str
    lo: float
    hi: float
    description: str
    lo_open: bool = True
    hi_open: bool = False
    integer: bool = False

    @property
    def unit_text(self) -> str:
        """The unit as shown in messages ('' for a dimensionless parameter)."""
        return "" if self.unit == "-" else f" {self.unit}"

    def range_text(self) -> str:
        return range_text(self.lo, self.hi, self.lo_open, self.hi_open, self.unit)

    def contains(self, v: float) -> bool:
        return in_range(v, self.lo, self.hi, self.lo_open, self.hi_open)


def _s(name, unit, lo, hi, desc, lo_open=True, hi_open=False, integer=False):
    return ParamSpec(name, unit, lo, hi, desc, lo_open, hi_open, integer)


# The order of this table is the order of the plant's parameter vector.
PARAM_SPECS: tuple[ParamSpec, ...] = (
    # supply and reference conditions
    _s("P_s", "Pa", 0.0, 5e6, "supply absolute pressure"),
    _s("P_d", "Pa", 0.0, 5e6, "exhaust absolute pressure"),
    _s("P_amb", "Pa", 0.0, 5e6, "ambient absolute pressure (acts on the rod area difference)"),
    _s("T", "K", 150.0, 600.0, "supply temperature, and chamber temperature at P_i"),
    _s("n", "-", 1.0, 1.4, "polytropic index of the chamber process", lo_open=False),
    _s("P_i", "Pa", 0.0, 5e6, "reference pressure of the polytropic law (chamber at temperature T)"),
    _s("R", "J/(kg K)", 0.0, 1e4, "specific gas constant of air"),
    _s("rho_ANR", "kg/m^3", 0.0, 10.0, "density at the ISO 8778 reference (ANR) conditions"),
    _s("T_ANR", "K", 150.0, 600.0, "temperature at the ANR reference conditions"),
    _s("P_ANR", "Pa", 0.0, 5e6, "pressure at the ANR reference conditions"),
    # valve
    _s("b", "-", 0.0, 1.0, "critical pressure ratio of the valve orifices", hi_open=True),
    _s("m_sub", "-", 0.0, 1.0, "ISO 6358 subsonic index (0.5: elliptic law)"),
    _s("C_max", "m^3/(s Pa)", 0.0, 1e-4, "sonic conductance at full spool stroke"),
    _s("V_max", "V", 0.0, 1000.0, "maximum reference voltage (valve and PI output limit)"),
    _s("sigma_n", "rad/s", 0.0, 1e6, "natural frequency of the spool/conductance dynamics, Eq. (8)"),
    _s("xi_n", "-", 0.0, 10.0, "damping ratio of the spool/conductance dynamics, Eq. (8)"),
    _s("C_leak", "m^3/(s Pa)", 0.0, 1e-4, "leakage conductance of each orifice at any spool position",
       lo_open=False),
    _s("C_eps", "-", 0.0, 0.5, "width of the smooth port switch at C = 0, as a fraction of C_max"),
    _s("b_lam", "-", 0.0, 1.0, "pressure ratio above which the flow law is regularised (laminar zone)",
       hi_open=True),
    # linearization point of the paper (Section IV)
    _s("b_a", "-", 0.0, 1.0, "charging linearization pressure ratio, P10 = b_a P_s", hi_open=True),
    _s("b_s", "-", 0.0, 1.0, "discharging linearization pressure ratio, P20 = P_d / b_s", hi_open=True),
    _s("C_0", "m^3/(s Pa)", 0.0, 1e-4, "linearization conductance"),
    # cylinder and rod
    _s("D", "m", 0.0, 5.0, "piston bore"),
    _s("d_rod", "m", 0.0, 5.0, "rod diameter on the chamber-2 side (0: equal areas)", lo_open=False),
    _s("L", "m", 0.0, 20.0, "actuator total stroke"),
    _s("x_0", "m", 0.0, 20.0, "chamber length at mid-stroke (rod coordinate x = 0)"),
    _s("x_m", "m", 0.0, 20.0, "equivalent length of each chamber's dead volume", lo_open=False),
    _s("F_max", "N", 0.0, 1e8, "actuator stall force (full scale of the load cell)"),
    _s("M", "kg", 0.0, 1e5, "equivalent mass of the moving parts"),
    _s("gamma", "N s/m", 0.0, 1e8, "viscous damping coefficient of the rod, Eq. (6)", lo_open=False),
    _s("F_C", "N", 0.0, 1e7, "Coulomb friction force", lo_open=False),
    _s("F_brk", "N", 0.0, 1e7, "breakaway (static) friction force, >= F_C", lo_open=False),
    _s("v_brk", "m/s", 0.0, 10.0, "breakaway velocity of the Stribeck curve"),
    _s("f_v", "N s/m", 0.0, 1e8, "viscous friction coefficient of the seals", lo_open=False),
    _s("k_lc", "N/m", 0.0, 1e13, "load-cell/structure stiffness (0: rigid, F_e algebraic)", lo_open=False),
    # load cell and conditioning
    _s("sigma_R", "rad/s", 0.0, 1e7, "natural frequency of the force sensor and conditioning"),
    _s("xi_R", "-", 0.0, 10.0, "damping ratio of the force sensor and conditioning"),
    _s("K_tf", "V/N", 0.0, 1e3, "static gain of the force transducer, V_fb,max / F_e,max"),
    # controller
    _s("K_p", "-", 0.0, 1e5, "PI proportional gain on V_set - V_fb [V/V]", lo_open=False),
    _s("K_i", "1/s", 0.0, 1e7, "PI integral gain [V/(V s)]", lo_open=False),
    _s("T_aw", "s", 0.0, 1e3, "anti-windup (back-calculation) tracking time constant"),
    _s("tau_d", "s", 0.0, 1.0, "total loop delay: acquisition, computation and output", lo_open=False),
    _s("pade_order", "-", 0, 10, "order of the Pade approximation of tau_d (0: no delay)",
       lo_open=False, integer=True),
    # the thermal chamber model (chamber = "thermal"; docs/assumptions.md A10): optional in a bench file
    _s("kappa", "-", 1.0, 2.0, "heat capacity ratio of air (thermal chamber model)"),
    _s("h_w", "W/(m^2 K)", 0.0, 1e7, "heat transfer coefficient between the chamber air and its walls (thermal "
       "chamber model; 0: adiabatic)", lo_open=False),
    _s("T_w", "K", 150.0, 600.0, "wall temperature of the chambers (thermal chamber model)"),
    # the charging/discharging chamber model (chamber = "charge-discharge"; docs/assumptions.md A13): optional
    _s("alpha_in", "-", 1.0, 2.0, "polytropic exponent of the air entering a chamber (charge-discharge model)",
       lo_open=False),
    _s("alpha_out", "-", 1.0, 2.0, "polytropic exponent of the air leaving a chamber (charge-discharge model)",
       lo_open=False),
    _s("alpha_v", "-", 1.0, 2.0, "polytropic exponent of the volume change (charge-discharge model)",
       lo_open=False),
    # connecting lines valve -> chambers (docs/assumptions.md A11): optional in a bench file
    _s("L_line", "m", 0.0, 100.0, "length of each connecting line from a valve port to its chamber (0: the valve "
       "on the cylinder)", lo_open=False),
    _s("d_line", "m", 0.0, 1.0, "inner diameter of the connecting lines"),
    _s("n_seg", "-", 1, 200, "number of lumped segments of each connecting line", lo_open=False, integer=True),
    _s("mu", "Pa s", 0.0, 1e-2, "dynamic viscosity of air (line friction)"),
    # the supply (docs/assumptions.md A14): optional; C_reg = 0 is the paper's ideal supply at P_s
    _s("C_reg", "m^3/(s Pa)", 0.0, 1e-4, "sonic conductance of the pressure regulator fully open (0: an ideal "
       "supply at P_s)", lo_open=False),
    _s("dP_reg", "Pa", 0.0, 5e6, "proportional band of the regulator: fully open at P_s - dP_reg, fully relieving "
       "at P_s + dP_reg"),
    _s("P_res", "Pa", 0.0, 5e6, "pressure upstream of the regulator (the reservoir's at the start)"),
    _s("V_res", "m^3", 0.0, 10.0, "volume of the reservoir feeding the regulator (0: a network that holds P_res)",
       lo_open=False),
    _s("V_sup", "m^3", 0.0, 1.0, "volume between the regulator and the valve's supply port"),
    _s("L_sup", "m", 0.0, 100.0, "length of the supply line from the regulator to the valve (0: none)",
       lo_open=False),
)

#: parameters a bench file may leave out, with the value they then take ("T" for T_w: the bench's T), and the
#: section of docs/assumptions.md that states the default
OPTIONAL_DEFAULTS = {"kappa": 1.4, "h_w": 30.0, "T_w": "T", "alpha_in": 1.4, "alpha_out": 1.0, "alpha_v": 1.2,
                     "L_line": 0.0, "d_line": 0.012, "n_seg": 10,
                     "mu": 1.81e-5, "C_reg": 0.0, "dP_reg": 5e4, "P_res": 1e6, "V_res": 0.0, "V_sup": 1e-4,
                     "L_sup": 0.0}
OPTIONAL_DOCS = {"kappa": "A10", "h_w": "A10", "T_w": "A10", "alpha_in": "A13", "alpha_out": "A13",
                 "alpha_v": "A13", "L_line": "A11", "d_line": "A11", "n_seg": "A11",
                 "mu": "A11", "C_reg": "A14", "dP_reg": "A14", "P_res": "A14", "V_res": "A14", "V_sup": "A14",
                 "L_sup": "A14"}
CHAMBERS = ("polytropic", "thermal", "charge-discharge")

SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in PARAM_SPECS}
#: catalogue values a bench file may give instead of a parameter (docs/assumptions.md A12): name -> (spec, the
#: parameter it sets)
CATALOGUE_SPECS: dict[str, tuple[ParamSpec, str]] = {
    "Qn": (ParamSpec("Qn", "m^3/s", 0.0, 1.0, "valve nominal flow at full stroke, 6 -> 5 bar gauge (ANR volume "
                     "flow; Nl/min in a catalogue)", True, False, False), "C_max"),
    "Kv": (ParamSpec("Kv", "m^3/s", 0.0, 1.0, "valve flow coefficient Kv at full stroke (write it in m^3/h)", True,
                     False, False), "C_max"),
    "Cv": (ParamSpec("Cv", "m^3/s", 0.0, 1.0, "valve flow coefficient Cv at full stroke (write it in gal/min)",
                     True, False, False), "C_max"),
    "xT": (ParamSpec("xT", "-", 0.0, 1.0, "pressure differential ratio factor of the valve (IEC 60534; sets b)",
                     True, True, False), "b"),
}
#: bench entries that are a choice among names, not a number
CHOICE_KEYS = {"anti_windup": ANTI_WINDUP, "chamber": CHAMBERS}
PARAM_NAMES: tuple[str, ...] = tuple(s.name for s in PARAM_SPECS)
META_KEYS = ("bench",)
BENCH_META_KEYS = ("name", "title", "citation", "description")


@dataclass(frozen=True)
class Bench:
    """A validated bench parameter set, every value in SI.

    Build one with :func:`load_bench`; derive a variant with :meth:`replace`, which
    validates again. Field names are the paper's symbols in ASCII (see
    :data:`PARAM_SPECS` for units and ranges).

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> bench = load_bench("bertolino2025")
    >>> round(bench.A_1 * (bench.P_s - bench.P_d))   # stall force [N]
    14074
    """

    P_s: float
    P_d: float
    P_amb: float
    T: float
    n: float
    P_i: float
    R: float
    rho_ANR: float
    T_ANR: float
    P_ANR: float
    b: float
    m_sub: float
    C_max: float
    V_max: float
    sigma_n: float
    xi_n: float
    C_leak: float
    C_eps: float
    b_lam: float
    b_a: float
    b_s: float
    C_0: float
    D: float
    d_rod: float
    L: float
    x_0: float
    x_m: float
    F_max: float
    M: float
    gamma: float
    F_C: float
    F_brk: float
    v_brk: float
    f_v: float
    k_lc: float
    sigma_R: float
    xi_R: float
    K_tf: float
    K_p: float
    K_i: float
    T_aw: float
    tau_d: float
    pade_order: int
    kappa: float = 1.4
    h_w: float = 30.0
    T_w: float = 293.15
    alpha_in: float = 1.4
    alpha_out: float = 1.0
    alpha_v: float = 1.2
    L_line: float = 0.0
    d_line: float = 0.012
    n_seg: int = 10
    mu: float = 1.81e-5
    C_reg: float = 0.0
    dP_reg: float = 5e4
    P_res: float = 1e6
    V_res: float = 0.0
    V_sup: float = 1e-4
    L_sup: float = 0.0
    anti_windup: str = "back-calculation"
    chamber: str = "polytropic"
    name: str = "unnamed"
    source: str = "<memory>"
    title: str = ""
    provenance: Mapping[str, str] = field(default_factory=dict, compare=False)
    notes: Mapping[str, str] = field(default_factory=dict, compare=False)

    def __post_init__(self):
        for spec in PARAM_SPECS:
            v = getattr(self, spec.name)
            check_value(spec, v, self.source)
        self._check_choices()
        _check_cross(self)

    def _check_choices(self) -> None:
        if self.anti_windup not in ANTI_WINDUP:
            raise ParameterError(
                f"anti_windup = {self.anti_windup!r}: must be one of {', '.join(repr(a) for a in ANTI_WINDUP)}",
                key="anti_windup", source=self.source,
            )
        if self.chamber not in CHAMBERS:
            raise ParameterError(f"chamber = {self.chamber!r}: must be one of {', '.join(repr(c) for c in CHAMBERS)}",
                                 key="chamber", source=self.source)

    # ----- derived quantities (SI) -------------------------------------------------
    @property
    def A_1(self) -> float:
        """Active piston area of chamber 1 [m^2]."""
        return piston_areas(self.D, self.d_rod)[0]

    @property
    def A_2(self) -> float:
        """Active piston area of chamber 2 [m^2]."""
        return piston_areas(self.D, self.d_rod)[1]

    @property
    def k_v(self) -> float:
        """Static valve gain C_max / V_max of Eq. (9) [m^3/(s Pa V)]."""
        return self.C_max / self.V_max

    @property
    def P_10(self) -> float:
        """Chamber-1 pressure of the paper's linearization point, b_a P_s [Pa]."""
        return self.b_a * self.P_s

    @property
    def P_20(self) -> float:
        """Chamber-2 pressure of the paper's linearization point, P_d / b_s [Pa]."""
        return self.P_d / self.b_s

    @property
    def effective_pade_order(self) -> int:
        """Pade order actually used: 0 when tau_d is 0."""
        return self.pade_order if self.tau_d > 0.0 else 0

    @property
    def supply_kind(self) -> tuple[bool, bool, int]:
        """The supply's structure: (regulated, with a reservoir, supply-line segments) (docs/assumptions.md A14)."""
        reg = self.C_reg > 0.0
        return reg, reg and self.V_res > 0.0, self.n_seg if reg and self.L_sup > 0.0 else 0

    @property
    def line_segments(self) -> int:
        """Lumped segments of each connecting line actually used: 0 when there is no line (``L_line = 0``)."""
        return self.n_seg if self.L_line > 0.0 else 0

    # ----- conversions --------------------------------------------------------------
    def to_dict(self) -> dict[str, float]:
        """Every parameter in SI keyed by symbol (the plant's parameter order)."""
        return {s.name: getattr(self, s.name) for s in PARAM_SPECS}

    def describe(self) -> dict[str, dict[str, Any]]:
        """Every parameter with its SI value, unit, provenance and note."""
        out = {
            s.name: {
                "value": getattr(self, s.name),
                "unit": s.unit,
                "provenance": self.provenance.get(s.name, "unspecified"),
                "note": self.notes.get(s.name, ""),
            }
            for s in PARAM_SPECS
        }
        for key in CHOICE_KEYS:  # the choices by name (anti_windup, chamber)
            out[key] = {"value": getattr(self, key), "unit": "", "provenance": self.provenance.get(key, "unspecified"),
                        "note": self.notes.get(key, "")}
        return out

    def check_stroke(self, x_rod, t=None) -> None:
        """``InputError`` naming the first rod position [m] (and its time [s]) outside the stroke [-L/2, L/2].

        The one stroke check of the toolkit: simulations, MPC runs and load simulations call it.
        """
        import numpy as np

        x = np.atleast_1d(np.asarray(x_rod, dtype=float))
        half = self.L / 2.0
        bad = ~(np.abs(x) <= half)
        if bad.any():
            k = int(np.argmax(bad))
            at = f" at t = {np.atleast_1d(t)[k]:.6g} s" if t is not None else ""
            raise InputError(f"x_rod = {x[k]:.6g} m{at} leaves the stroke; allowed [-{half:g}, {half:g}] m "
                             f"(L = {self.L:g} m)")

    def restated(self, provenance: Mapping[str, str], notes: Mapping[str, str] | None = None) -> Bench:
        """A copy whose ``provenance`` (and ``notes``) of the named parameters are replaced, the values unchanged:
        a design's tuned gains are labelled ``tuned``, not with the bench file's provenance of the gains it had."""
        bad = [p for p in provenance.values() if p not in PROVENANCES]
        if bad:
            raise InputError(f"provenance {bad[0]!r}: must be one of {', '.join(PROVENANCES)}")
        new = copy.copy(self)
        object.__setattr__(new, "provenance", {**self.provenance, **provenance})
        object.__setattr__(new, "notes", {**self.notes, **(notes or {})})
        return new

    def replace(self, **changes: Any) -> Bench:
        """A validated copy with some values changed (SI, or ``"<number> <unit>"``)."""
        parsed = {}
        for key, value in changes.items():
            if key in CHOICE_KEYS:
                parsed[key] = value
                continue
            if key not in SPEC_BY_NAME:
                raise ParameterError(unknown_key_message(key), key=key, source=self.source)
            parsed[key] = coerce_value(SPEC_BY_NAME[key], value, self.source)
        prov = dict(self.provenance)
        for key in parsed:
            prov.setdefault(key, "assumed")
        # This bench is already valid, so only the changed values and the rules between values are checked again
        # (what __post_init__ would find; a Monte Carlo makes ten thousand copies and the full check was most of
        # their cost). The copy is a shallow one: a Bench holds numbers, strings and two read-only mappings.
        new = copy.copy(self)
        for key, value in parsed.items():
            object.__setattr__(new, key, value)
        object.__setattr__(new, "provenance", prov)
        for key, value in parsed.items():
            if key in SPEC_BY_NAME:
                check_value(SPEC_BY_NAME[key], value, self.source)
        new._check_choices()
        _check_cross(new)
        return new


def require_bench(bench, where: str) -> None:
    """``InputError`` unless ``bench`` is a :class:`Bench` (a name or a path is not one: load it first)."""
    if not isinstance(bench, Bench):
        hint = f"; load it with load_bench({bench!r})" if isinstance(bench, str) else ""
        raise InputError(f"{where}: bench = {bench!r} is a {type(bench).__name__}, not a Bench{hint}")


def piston_areas(D, d_rod):
    """Active areas ``(A_1, A_2)`` [m^2] of a bore ``D`` with a rod ``d_rod`` on the chamber-2 side [m].

    Floats or CasADi symbols: the plant, the secant formulas and :class:`Bench` all use this.
    """
    return math.pi * D**2 / 4.0, math.pi * (D**2 - d_rod**2) / 4.0


def unknown_key_message(key: str) -> str:
    known = PARAM_NAMES + tuple(CHOICE_KEYS) + tuple(CATALOGUE_SPECS)
    return f"unknown parameter {key!r}{suggest(key, known, n=3)} (known: {', '.join(known)})"


def check_value(spec: ParamSpec, v: Any, source: str) -> None:
    """``ParameterError`` unless ``v`` (SI) is of the parameter's type and within its range."""
    if spec.integer:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ParameterError(
                f"{spec.name} = {v!r}: expected a whole number in {spec.range_text()}",
                key=spec.name, source=source,
            )
    elif isinstance(v, bool) or not isinstance(v, int | float):
        raise ParameterError(
            f"{spec.name} = {v!r}: expected a number, allowed {spec.range_text()}",
            key=spec.name, source=source,
        )
    if not spec.contains(float(v)):
        raise ParameterError(
            f"{spec.name} = {v!r}{spec.unit_text} is out of range; allowed {spec.range_text()} "
            f"({spec.description})",
            key=spec.name, source=source,
        )


def _cross_error(b: Bench, key: str, rule: str) -> ParameterError:
    spec = SPEC_BY_NAME[key]
    v = getattr(b, key)
    return ParameterError(f"{key} = {v!r}{spec.unit_text} violates {rule}", key=key, source=b.source)


def _check_cross(b: Bench) -> None:
    if not b.P_s > b.P_d:
        raise _cross_error(b, "P_s", f"P_s > P_d (P_d = {b.P_d!r} Pa)")
    if not b.b <= b.b_a:
        raise _cross_error(b, "b_a", f"b <= b_a < 1 (b = {b.b!r}): P10 = b_a P_s must be subsonic")
    if not b.b <= b.b_s:
        raise _cross_error(b, "b_s", f"b <= b_s < 1 (b = {b.b!r}): P20 = P_d/b_s must be subsonic")
    if not b.b < b.b_lam:
        raise _cross_error(b, "b_lam", f"b < b_lam < 1 (b = {b.b!r})")
    if b.P_10 > b.P_s or b.P_20 > b.P_s:
        raise _cross_error(b, "b_s", f"P20 = P_d/b_s = {b.P_20:g} Pa <= P_s = {b.P_s:g} Pa")
    if not b.C_0 <= b.C_max:
        raise _cross_error(b, "C_0", f"0 < C_0 <= C_max (C_max = {b.C_max!r} m^3/(s Pa))")
    if not b.C_leak <= b.C_max:
        raise _cross_error(b, "C_leak", f"0 <= C_leak <= C_max (C_max = {b.C_max!r} m^3/(s Pa))")
    if not b.d_rod < b.D:
        raise _cross_error(b, "d_rod", f"0 <= d_rod < D (D = {b.D!r} m)")
    if not b.x_0 + b.x_m - b.L / 2.0 > 0.0:
        raise _cross_error(
            b, "x_0",
            f"x_0 + x_m > L/2 (x_m = {b.x_m!r} m, L = {b.L!r} m): a chamber volume would vanish "
            "within the stroke",
        )
    if not b.F_brk >= b.F_C:
        raise _cross_error(b, "F_brk", f"F_brk >= F_C (F_C = {b.F_C!r} N)")
    if not b.P_amb <= b.P_s:
        raise _cross_error(b, "P_amb", f"P_amb <= P_s (P_s = {b.P_s!r} Pa)")
    if b.C_reg > 0.0 and not b.P_res > b.P_s:
        raise _cross_error(b, "P_res", f"P_res > P_s (P_s = {b.P_s!r} Pa): the regulator needs a higher pressure "
                                       "upstream")
    if b.L_sup > 0.0 and not b.C_reg > 0.0:
        raise _cross_error(b, "L_sup", "C_reg > 0 with a supply line: the line runs from the regulator (an ideal "
                                       "supply has none)")


def coerce_value(spec: ParamSpec, raw: Any, source: str) -> float | int:
    if spec.integer:
        if isinstance(raw, bool) or not isinstance(raw, int):
            if isinstance(raw, float) and raw.is_integer():
                return int(raw)
            raise ParameterError(
                f"{spec.name} = {raw!r}: expected a whole number in {spec.range_text()}",
                key=spec.name, source=source,
            )
        return raw
    try:
        v = parse_quantity(raw, spec.unit)
    except (TypeError, ValueError) as exc:
        raise ParameterError(
            f"{spec.name} = {raw!r}: {exc}; expected a value in {spec.range_text()}",
            key=spec.name, source=source,
        ) from None
    return v


def _check_specs_match_fields() -> None:
    fields = [f.name for f in dataclasses.fields(Bench)][: len(PARAM_SPECS)]
    if tuple(fields) != PARAM_NAMES:  # pragma: no cover - a developer error
        raise RuntimeError("Bench fields and PARAM_SPECS are out of order")


_check_specs_match_fields()
