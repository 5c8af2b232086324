"""The nonlinear servo plant, built once as CasADi expressions with symbolic parameters.

Sections II-III of the paper, with the departures D1-D2 and D5-D6 of ``docs/departures.md``, assembled from the
submodels of :mod:`pneuforce.model.submodels` (one function each):

* valve: second-order conductance dynamics (state ``Cv``) from ``V_ref`` (Eq. 8) with the static
  gain ``k_v = C_max/V_max`` (Eq. 9), end-stroke saturation ``|C| <= C_max``, port
  switching by the sign of ``C`` (Eq. 7; smooth over a width ``C_eps C_max``), and an
  optional leakage conductance on each of the four orifices; the output ``C`` is the
  conductance after the end stop;
* four orifices, supply->1, 1->exhaust, supply->2, 2->exhaust, each with
  :func:`pneuforce.model.flow.iso6358_mass_flow` (or, for the check of Section IV, the
  paper's secant laws, Eqs. (10) and (14));
* two polytropic chambers, ``dP/dt = n R T_j/V (G_in - G_out) - n P/V dV/dt`` with
  ``T_j = T (P/P_i)^((n-1)/n)``, ``V1 = A1 (x_0 + x_m + x)``, ``V2 = A2 (x_0 + x_m - x)``;
* the rod equilibrium of Eq. (6) with mass, damping and smooth Stribeck + Coulomb +
  viscous friction. The electromechanical actuator imposes the rod motion (position,
  speed, acceleration are inputs), so the load-cell force ``F_e`` is an algebraic
  variable; with ``k_lc > 0`` a compliant load cell makes the piston position a state;
* load cell and conditioning, second order (``sigma_R``, ``xi_R``), gain ``K_tf``;
* closed loop: the PI of :mod:`pneuforce.model.pi` on ``V_set - V_fb`` (``V_set = K_tf F_set``)
  with output saturation ``+-V_max`` and its anti-windup, then the loop delay as the Pade
  approximation of :mod:`pneuforce.model.delay` of order ``pade_order``.

Options beyond the paper (docs/assumptions.md): the thermal (A10) and charge-discharge (A13) chambers, connecting
lines valve -> chambers of lumped segments (A11, :mod:`pneuforce.model.lines`), and a regulated supply with
reservoir and supply line (A14, :mod:`pneuforce.model.supply`).

Each plant structure (loop, orifice law, regularisation, Pade order, compliance, options) is
built once per process (:func:`build_plant` is cached); the bench enters only as the
numeric parameter vector ``p``, so one compiled Function serves every bench file.
Numerical methods see the states scaled to order one (:attr:`Plant.x_scale`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError, ParameterError
from ..threads import built_once
from .params import CHAMBERS, PARAM_NAMES, Bench
from .pi import ANTI_WINDUP
from .submodels import SUBMODELS, Assembly, declare_states, outputs

__all__ = ["PlantOptions", "Plant", "build_plant", "plant_for"]

LOOPS = ("closed", "open")
ORIFICE_LAWS = ("iso6358", "secant")


@dataclass(frozen=True)
class PlantOptions:
    """Structural choices of a plant (everything that is not a parameter value).

    Attributes
    ----------
    loop : {"closed", "open"}
        ``closed``: the PI loop with its delay, input ``F_set``; ``open``: the valve
        driven directly by the input ``V_ref``.
    orifice_law : {"iso6358", "secant"}
        ``secant`` uses the paper's Eqs. (10) and (14) (the object of Section IV's check).
    regularise : bool
        Smooth the ISO 6358 law near zero pressure drop (ratio above ``b_lam``).
        Needed by IDAS and by Jacobians at zero pressure drop; ``False`` gives the exact law.
    pade_order : int
        Order of the Pade approximation of the loop delay (closed loop only).
    compliant : bool
        Compliant load cell (``k_lc``): the piston position becomes a state.
    anti_windup : {"back-calculation", "clamping"}
        The PI's anti-windup (closed loop only), see :mod:`pneuforce.model.pi`.
    chamber : {"polytropic", "thermal", "charge-discharge"}
        ``polytropic``: the paper's chambers (Eqs. 2-5, a fixed exponent ``n``); ``thermal``: an energy balance
        of each chamber with its air temperature a state and heat transfer ``h_w`` to walls at ``T_w``
        (docs/assumptions.md A10); ``charge-discharge``: Richer and Hurmuzlu's chambers, separate exponents for
        charging, discharging and the volume change (A13).
    line_segments : int
        Lumped segments of each connecting line between a valve port and its chamber (0: the valve on the
        cylinder, the paper's plant; docs/assumptions.md A11). The line's states are ``P1_l1..`` (node
        pressures, node 1 at the valve) and ``G1_l1..`` (segment mass flows toward the chamber), and the same
        for side 2; the orifices see the node-1 pressures, outputs ``Pv1``, ``Pv2``.
    regulated, reservoir, supply_segments
        The supply (docs/assumptions.md A14): a pressure regulator (state ``P_sup``, its outlet) instead of an
        ideal supply at ``P_s``; a finite reservoir upstream of it (state ``P_res``); a supply line of that many
        segments from the regulator to the valve (states ``Ps_l1..``, ``Gs_l1..``, node 1 at the valve).
    """

    loop: str = "closed"
    orifice_law: str = "iso6358"
    regularise: bool = True
    pade_order: int = 0
    compliant: bool = False
    anti_windup: str = "back-calculation"
    chamber: str = "polytropic"
    line_segments: int = 0
    regulated: bool = False
    reservoir: bool = False
    supply_segments: int = 0

    def __post_init__(self):
        if self.loop not in LOOPS:
            raise InputError(f"loop must be one of {LOOPS}, got {self.loop!r}")
        if self.orifice_law not in ORIFICE_LAWS:
            raise InputError(f"orifice_law must be one of {ORIFICE_LAWS}, got {self.orifice_law!r}")
        if self.anti_windup not in ANTI_WINDUP:
            raise InputError(f"anti_windup must be one of {ANTI_WINDUP}, got {self.anti_windup!r}")
        if self.chamber not in CHAMBERS:
            raise InputError(f"chamber must be one of {CHAMBERS}, got {self.chamber!r}")
        if not (isinstance(self.pade_order, int) and 0 <= self.pade_order <= 10):
            raise InputError(f"pade_order must be a whole number in [0, 10], got {self.pade_order!r}")
        if not (isinstance(self.line_segments, int) and 0 <= self.line_segments <= 200):
            raise InputError(f"line_segments must be a whole number in [0, 200], got {self.line_segments!r}")
        if not (isinstance(self.supply_segments, int) and 0 <= self.supply_segments <= 200):
            raise InputError(f"supply_segments must be a whole number in [0, 200], got {self.supply_segments!r}")
        if (self.reservoir or self.supply_segments) and not self.regulated:
            raise InputError("a reservoir or a supply line needs the regulated supply (regulated=True)")


class Plant:
    """One plant structure: CasADi expressions, Functions and signal metadata.

    Build with :func:`build_plant` or :func:`plant_for` (both cached). All quantities
    are SI; ``x_scale``/``z_scale`` are the constant scales that numerical methods use.

    Attributes
    ----------
    state_names, alg_names, input_names, output_names : tuple of str
    x, z, u, p, t : casadi.SX
        Symbols of the states, algebraic variables, inputs, parameters and time.
    ode, alg, y : casadi.SX
        ``dx/dt``, the algebraic residual (scaled to order one) and the outputs.
    f : casadi.Function
        ``(x, z, u, p) -> (ode, alg, y)``.
    """

    def __init__(self, options: PlantOptions):
        self.options = options
        self._build()

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        """Assemble the submodels the options choose (:mod:`pneuforce.model.submodels`) into one CasADi model."""
        a = Assembly(self.options)
        declare_states(a)
        a.symbols()
        for submodel in SUBMODELS:
            submodel(a)
        out = outputs(a)
        x = ca.vertcat(*[a.X[k] for k in a.names])
        z = ca.vertcat(*[a.Z[k] for k in a.alg_names]) if a.alg_names else ca.SX(0, 1)
        u = ca.vertcat(*[a.U[k] for k in a.in_names])
        p = ca.vertcat(*[a.P[k] for k in PARAM_NAMES])
        self.state_names = tuple(a.names)
        self.state_units = tuple(a.units)
        self.alg_names = tuple(a.alg_names)
        self.input_names = tuple(a.in_names)
        self.input_units = tuple(a.in_units)
        self.output_names = tuple(out)
        self.param_names = PARAM_NAMES
        self.x_scale = np.array(a.scale)
        self.z_scale = np.array([1e3] * len(a.alg_names))
        self.x, self.z, self.u, self.p = x, z, u, p
        self.t = ca.SX.sym("t")
        self.ode = ca.vertcat(*[a.d[k] for k in a.names])
        self.alg = a.v["alg"]
        self.y = ca.vertcat(*out.values())
        self.f = ca.Function(
            "plant", [x, z, u, p], [self.ode, self.alg, self.y], ["x", "z", "u", "p"], ["ode", "alg", "y"]
        )

    # ------------------------------------------------------------------ helpers
    @property
    def nx(self) -> int:
        return len(self.state_names)

    @property
    def nz(self) -> int:
        return len(self.alg_names)

    @property
    def nu(self) -> int:
        return len(self.input_names)

    def param_vector(self, bench: Bench) -> np.ndarray:
        """The numeric parameter vector of ``bench`` in the plant's order [SI].

        Raises
        ------
        ParameterError
            The bench does not fit this structure (a Pade delay with ``tau_d = 0``,
            a compliant plant with ``k_lc = 0``).
        """
        o = self.options
        if o.loop == "closed" and o.pade_order > 0 and not bench.tau_d > 0:
            raise ParameterError(
                f"tau_d = {bench.tau_d!r} s: a plant with a Pade delay of order {o.pade_order} needs "
                "tau_d in (0, 1] s", key="tau_d", source=bench.source,
            )
        if o.compliant and not bench.k_lc > 0:
            raise ParameterError(
                f"k_lc = {bench.k_lc!r} N/m: a compliant plant needs k_lc in (0, 1e13] N/m",
                key="k_lc", source=bench.source,
            )
        return np.array([float(getattr(bench, k)) for k in PARAM_NAMES])

    def input_vector(self, **values) -> np.ndarray:
        """The input vector in the plant's order from named inputs; missing ones are 0 [SI].

        With CasADi symbols among the values the result is a CasADi column instead.

        Examples
        --------
        >>> plant = build_plant(PlantOptions(loop="open"))
        >>> plant.input_vector(V_ref=1.5, x_rod=0.01).tolist()
        [1.5, 0.01, 0.0, 0.0]
        """
        unknown = set(values) - set(self.input_names)
        if unknown:
            raise KeyError(f"no input {sorted(unknown)[0]!r} in this plant; inputs are {', '.join(self.input_names)}")
        col = [values.get(k, 0.0) for k in self.input_names]
        if any(isinstance(v, ca.SX | ca.MX | ca.DM) for v in col):
            return ca.vertcat(*col)
        return np.array([float(v) for v in col])

    def state_vector(self, values: dict, bench: Bench | None = None) -> np.ndarray:
        """A state vector [SI] from named values, the rest filled in as at rest: a line's node pressures at its
        chamber's pressure and its flows 0; with ``bench``, the supply at its set pressure (regulator outlet and
        supply line at ``P_s``, the reservoir at ``P_res``) and thermal chambers at the walls' ``T_w``; every
        other state missing from ``values`` 0. With CasADi symbols among the values the result is a CasADi column
        (for a start that depends on fitted quantities)."""
        rest = {}
        if bench is not None:
            rest = {"P_sup": bench.P_s, "P_res": bench.P_res, "T1": bench.T_w, "T2": bench.T_w}
        out = []
        for k in self.state_names:
            if k in values:
                out.append(values[k])
            elif k[:4] in ("P1_l", "P2_l") and k[:2] in values:
                out.append(values[k[:2]])
            elif k[:4] == "Ps_l" and bench is not None:
                out.append(values.get("P_sup", bench.P_s))
            else:
                out.append(rest.get(k, 0.0))
        if any(isinstance(v, ca.SX | ca.MX | ca.DM) for v in out):
            return ca.vertcat(*out)
        return np.array([float(v) for v in out])

    def index(self, name: str) -> tuple[str, int]:
        """``("x"|"z"|"u"|"y", position)`` of a named signal."""
        for kind, names in (("x", self.state_names), ("z", self.alg_names), ("u", self.input_names),
                            ("y", self.output_names)):
            if name in names:
                return kind, names.index(name)
        known = self.state_names + self.alg_names + self.input_names + self.output_names
        raise KeyError(f"no signal {name!r} in this plant; known: {', '.join(dict.fromkeys(known))}")

    def evaluate(self, x, z, u, p) -> dict[str, np.ndarray]:
        """Numeric ``ode``, ``alg`` and ``y`` at one point."""
        r = self.f(x=x, z=z, u=u, p=p)
        return {k: r[k].full().ravel() for k in ("ode", "alg", "y")}  # full(): a copy at C speed

    def outputs_dict(self, x, z, u, p) -> dict[str, float]:
        """The outputs at one point, by name (SI)."""
        y = self.evaluate(x, z, u, p)["y"]
        return dict(zip(self.output_names, y.tolist(), strict=True))

    def __repr__(self) -> str:
        o = self.options
        return (f"Plant(loop={o.loop!r}, orifice_law={o.orifice_law!r}, regularise={o.regularise}, "
                f"pade_order={o.pade_order}, compliant={o.compliant}, anti_windup={o.anti_windup!r}, "
                f"chamber={o.chamber!r}, line_segments={o.line_segments}, regulated={o.regulated}, "
                f"reservoir={o.reservoir}, supply_segments={o.supply_segments}, "
                f"states={list(self.state_names)})")


@built_once(maxsize=64)
def build_plant(options: PlantOptions = PlantOptions()) -> Plant:
    """The plant of one structure, built once per process."""
    return Plant(options)


def plant_for(bench: Bench, loop: str = "closed", orifice_law: str = "iso6358", regularise: bool = True) -> Plant:
    """The plant structure that ``bench`` calls for (its Pade order and compliance).

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> plant = plant_for(load_bench("bertolino2025"))
    >>> plant.input_names
    ('F_set', 'x_rod', 'v_rod', 'a_rod', 'V_ff')
    """
    return build_plant(
        PlantOptions(
            loop=loop,
            orifice_law=orifice_law,
            regularise=regularise,
            pade_order=bench.effective_pade_order if loop == "closed" else 0,
            compliant=bench.k_lc > 0,
            anti_windup=bench.anti_windup,
            chamber=bench.chamber,
            line_segments=bench.line_segments,
            regulated=bench.supply_kind[0],
            reservoir=bench.supply_kind[1],
            supply_segments=bench.supply_kind[2],
        )
    )
