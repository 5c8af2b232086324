"""The nonlinear servo plant, built once as CasADi expressions with symbolic parameters.

Sections II-III of the paper, with the departures D1-D2 and D5-D6 of ``docs/departures.md``:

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

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError, ParameterError
from ..threads import built_once
from .delay import pade_realization
from .flow import iso6358_mass_flow, secant_charge_flow, secant_discharge_flow
from .lines import line_rates
from .params import CHAMBERS, PARAM_NAMES, Bench, piston_areas
from .pi import ANTI_WINDUP, pi_law
from .supply import regulator_flows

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
        o = self.options
        P = {name: ca.SX.sym(name) for name in PARAM_NAMES}
        p = ca.vertcat(*[P[k] for k in PARAM_NAMES])

        names: list[str] = ["Cv", "Cv_dot", "P1", "P2", "F_m", "F_m_dot"]
        units: list[str] = ["m^3/(s Pa)", "m^3/(s^2 Pa)", "Pa", "Pa", "N", "N/s"]
        scale: list[float] = [1e-7, 1e-4, 1e5, 1e5, 1e3, 1e5]
        thermal = o.chamber == "thermal"
        if thermal:
            names += ["T1", "T2"]
            units += ["K", "K"]
            scale += [300.0, 300.0]
        nl = o.line_segments
        for j in (1, 2):
            names += [f"P{j}_l{k + 1}" for k in range(nl)] + [f"G{j}_l{k + 1}" for k in range(nl)]
            units += ["Pa"] * nl + ["kg/s"] * nl
            scale += [1e5] * nl + [1e-2] * nl
        ns = o.supply_segments
        if o.regulated:
            names += ["P_sup"] + (["P_res"] if o.reservoir else [])
            units += ["Pa"] * (2 if o.reservoir else 1)
            scale += [1e5] * (2 if o.reservoir else 1)
            names += [f"Ps_l{k + 1}" for k in range(ns)] + [f"Gs_l{k + 1}" for k in range(ns)]
            units += ["Pa"] * ns + ["kg/s"] * ns
            scale += [1e5] * ns + [1e-2] * ns
        if o.compliant:
            names += ["x_p", "v_p"]
            units += ["m", "m/s"]
            scale += [1e-3, 1e-2]
        if o.loop == "closed":
            names += ["q"]
            units += ["V"]
            scale += [1.0]
            names += [f"d{k + 1}" for k in range(o.pade_order)]
            units += ["V"] * o.pade_order
            scale += [1.0] * o.pade_order
        X = {k: ca.SX.sym(k) for k in names}
        x = ca.vertcat(*[X[k] for k in names])

        in_names = ["F_set" if o.loop == "closed" else "V_ref", "x_rod", "v_rod", "a_rod"]
        in_units = ["N" if o.loop == "closed" else "V", "m", "m/s", "m/s^2"]
        if o.loop == "closed":  # a feedforward voltage added to the PI's output, before the limit (0: none)
            in_names.append("V_ff")
            in_units.append("V")
        U = {k: ca.SX.sym(k) for k in in_names}
        u = ca.vertcat(*[U[k] for k in in_names])

        alg_names = [] if o.compliant else ["F_e"]
        Z = {k: ca.SX.sym(k) for k in alg_names}
        z = ca.vertcat(*[Z[k] for k in alg_names]) if alg_names else ca.SX(0, 1)

        A1, A2 = piston_areas(P["D"], P["d_rod"])
        k_v = P["C_max"] / P["V_max"]
        d: dict[str, ca.SX] = {}

        # ---- controller and delay (closed loop) ----
        out_extra: dict[str, ca.SX] = {}
        V_fb = P["K_tf"] * X["F_m"]
        if o.loop == "closed":
            V_set = P["K_tf"] * U["F_set"]
            e = V_set - V_fb
            v_pi, v_sat, d["q"] = pi_law(e, X["q"], P["K_p"], P["K_i"], P["V_max"], P["T_aw"], o.anti_windup,
                                         feedforward=U["V_ff"])
            if o.pade_order > 0:
                Ad, Bd, Cd, Dd = pade_realization(o.pade_order)
                xd = ca.vertcat(*[X[f"d{k + 1}"] for k in range(o.pade_order)])
                dxd = (ca.mtimes(ca.DM(Ad), xd) + ca.DM(Bd) * v_sat) / P["tau_d"]
                for k in range(o.pade_order):
                    d[f"d{k + 1}"] = dxd[k]
                # the D/A output is limited too: the Pade approximant of a delayed saturated signal
                # overshoots, the delayed signal itself does not
                V_ref = ca.mtimes(ca.DM(Cd), xd) + float(Dd[0, 0]) * v_sat
                V_ref = ca.fmin(ca.fmax(V_ref, -P["V_max"]), P["V_max"])
            else:
                V_ref = v_sat
            out_extra = {"F_set": U["F_set"], "V_set": V_set, "V_pi": v_pi, "V_ff": U["V_ff"]}
        else:
            V_ref = U["V_ref"]

        # ---- valve: conductance dynamics, end stroke, port switch (Eqs. 7-9) ----
        C_eff = ca.fmin(ca.fmax(X["Cv"], -P["C_max"]), P["C_max"])
        d["Cv"] = X["Cv_dot"]
        d["Cv_dot"] = P["sigma_n"] ** 2 * (k_v * V_ref - X["Cv"]) - 2.0 * P["xi_n"] * P["sigma_n"] * X["Cv_dot"]
        w_pos = 0.5 * (1.0 + ca.tanh(C_eff / (P["C_eps"] * P["C_max"])))
        C_pos = C_eff * w_pos  # supply->1 and 2->exhaust open
        C_neg = C_pos - C_eff  # supply->2 and 1->exhaust open (>= 0)

        # ---- rod kinematics ----
        if o.compliant:
            xr, vr = X["x_p"], X["v_p"]
        else:
            xr, vr = U["x_rod"], U["v_rod"]
        V1 = A1 * (P["x_0"] + P["x_m"] + xr)
        V2 = A2 * (P["x_0"] + P["x_m"] - xr)
        P1, P2 = X["P1"], X["P2"]
        # the pressures (and temperatures) the valve's ports see: the chambers', or the lines' first nodes
        Pv1, Pv2 = (X["P1_l1"], X["P2_l1"]) if nl else (P1, P2)
        # the pressure at the valve's supply port: the ideal supply, the regulator's outlet or the supply line's end
        Pvs = X["Ps_l1"] if ns else (X["P_sup"] if o.regulated else P["P_s"])
        if thermal:
            T1, T2 = X["T1"], X["T2"]
        elif o.chamber == "charge-discharge":  # the air in the chambers at the supply's temperature (A13)
            T1, T2 = P["T"], P["T"]
        else:
            T1 = P["T"] * (P1 / P["P_i"]) ** ((P["n"] - 1.0) / P["n"])
            T2 = P["T"] * (P2 / P["P_i"]) ** ((P["n"] - 1.0) / P["n"])

        # ---- orifices ----
        if o.orifice_law == "iso6358":
            b_lam = P["b_lam"] if o.regularise else None

            def orifice(pa, pb, Cc, Ta, Tb):
                return iso6358_mass_flow(
                    pa, pb, Cc, P["b"], Ta, T_down=Tb, m=P["m_sub"], rho_ANR=P["rho_ANR"],
                    T_ANR=P["T_ANR"], b_lam=b_lam, check=False,
                )

            Tv1, Tv2 = (P["T"], P["T"]) if nl else (T1, T2)
            G_s1 = orifice(Pvs, Pv1, C_pos + P["C_leak"], P["T"], Tv1)
            G_1d = orifice(Pv1, P["P_d"], C_neg + P["C_leak"], Tv1, P["T"])
            G_s2 = orifice(Pvs, Pv2, C_neg + P["C_leak"], P["T"], Tv2)
            G_2d = orifice(Pv2, P["P_d"], C_pos + P["C_leak"], Tv2, P["T"])
        else:
            rho = P["rho_ANR"]
            G_s1 = secant_charge_flow(Pvs, Pv1, C_pos + P["C_leak"], P["b_a"], rho)
            G_1d = secant_discharge_flow(Pv1, P["P_d"], C_neg + P["C_leak"], P["b"], P["b_s"], rho)
            G_s2 = secant_charge_flow(Pvs, Pv2, C_neg + P["C_leak"], P["b_a"], rho)
            G_2d = secant_discharge_flow(Pv2, P["P_d"], C_pos + P["C_leak"], P["b"], P["b_s"], rho)
        # what enters and leaves each chamber (>= 0 each), the inflow at the supply (or line) temperature T
        G_in1, G_out1, G_in2, G_out2 = G_s1, G_1d, G_s2, G_2d
        if nl:  # the lines (docs/assumptions.md A11): the valve feeds node 1, the last segment feeds the chamber
            line = {"kappa": P["kappa"], "R": P["R"], "T": P["T"], "L": P["L_line"], "d": P["d_line"], "mu": P["mu"]}
            for j, G_valve, p_end in ((1, G_s1 - G_1d, P1), (2, G_s2 - G_2d, P2)):
                pn = [X[f"P{j}_l{k + 1}"] for k in range(nl)]
                Gn = [X[f"G{j}_l{k + 1}"] for k in range(nl)]
                dp, dG, V_end = line_rates(pn, Gn, G_valve, p_end, **line)
                for k in range(nl):
                    d[f"P{j}_l{k + 1}"], d[f"G{j}_l{k + 1}"] = dp[k], dG[k]
                out_extra[f"Pv{j}"] = pn[0]
                out_extra[f"Gv{j}"] = G_valve
                G_end = Gn[-1]
                if j == 1:
                    V1 = V1 + V_end
                    G_in1, G_out1 = ca.fmax(G_end, 0.0), ca.fmax(-G_end, 0.0)
                else:
                    V2 = V2 + V_end
                    G_in2, G_out2 = ca.fmax(G_end, 0.0), ca.fmax(-G_end, 0.0)
        if o.regulated:  # the supply (docs/assumptions.md A14)
            draw = G_s1 + G_s2  # what the valve takes from its supply port
            V_node = P["V_sup"]
            if ns:  # the supply line, node 1 at the valve: fed by minus the draw, its far end at the regulator
                line_s = {"kappa": P["kappa"], "R": P["R"], "T": P["T"], "L": P["L_sup"], "d": P["d_line"],
                          "mu": P["mu"]}
                pn = [X[f"Ps_l{k + 1}"] for k in range(ns)]
                Gn = [X[f"Gs_l{k + 1}"] for k in range(ns)]
                dp, dG, V_end = line_rates(pn, Gn, -draw, X["P_sup"], **line_s)
                for k in range(ns):
                    d[f"Ps_l{k + 1}"], d[f"Gs_l{k + 1}"] = dp[k], dG[k]
                draw, V_node = -Gn[-1], V_node + V_end
            P_up = X["P_res"] if o.reservoir else P["P_res"]

            def reg_orifice(pa, pb, Cc):  # the regulator's orifices: ISO 6358 with the valve's b and m, regularised
                return iso6358_mass_flow(pa, pb, Cc, P["b"], P["T"], m=P["m_sub"], rho_ANR=P["rho_ANR"],
                                         T_ANR=P["T_ANR"], b_lam=P["b_lam"], check=False)

            G_reg_in, G_relief = regulator_flows(X["P_sup"], P_up, P["P_s"], P["dP_reg"], P["C_reg"], P["P_amb"],
                                                 reg_orifice)
            d["P_sup"] = P["kappa"] * P["R"] * P["T"] / V_node * (G_reg_in - G_relief - draw)
            if o.reservoir:  # a large tank: isothermal at the supply temperature
                d["P_res"] = -P["R"] * P["T"] / P["V_res"] * G_reg_in
            out_extra.update({"P_vs": Pvs, "G_reg": G_reg_in - G_relief, "G_draw": G_s1 + G_s2})
        G1 = G_in1 - G_out1  # net flow into chamber 1 (Fig. 1 sign)
        G2 = G_out2 - G_in2  # net flow out of chamber 2 (Fig. 1 sign)

        # ---- chambers (Eqs. 2-5 with docs/departures.md D5-D6) ----
        if thermal:
            # energy balance of each chamber (docs/assumptions.md A10): inflow at the upstream temperature,
            # outflow at the chamber's, heat h_w A_w (T_w - T) through the barrel, the end cap and the piston face
            k, R = P["kappa"], P["R"]
            Vd1, Vd2 = A1 * vr, -A2 * vr
            Aw1 = 2.0 * A1 + math.pi * P["D"] * (P["x_0"] + P["x_m"] + xr)
            Aw2 = 2.0 * A2 + math.pi * P["D"] * (P["x_0"] + P["x_m"] - xr)
            Q1 = P["h_w"] * Aw1 * (P["T_w"] - T1)
            Q2 = P["h_w"] * Aw2 * (P["T_w"] - T2)
            d["P1"] = (k * R * (G_in1 * P["T"] - G_out1 * T1) - k * P1 * Vd1 + (k - 1.0) * Q1) / V1
            d["P2"] = (k * R * (G_in2 * P["T"] - G_out2 * T2) - k * P2 * Vd2 + (k - 1.0) * Q2) / V2
            # T = P V / (m R): dT/dt = T (dP/P + dV/V - dm/m), dm/dt the net inflow
            d["T1"] = T1 * (d["P1"] / P1 + Vd1 / V1 - R * T1 * G1 / (P1 * V1))
            d["T2"] = T2 * (d["P2"] / P2 + Vd2 / V2 + R * T2 * G2 / (P2 * V2))
            cp = k * R / (k - 1.0)
            # the energy terms as outputs, for balances: enthalpy inflow and heat into each chamber [W]
            out_extra.update({"H1": cp * (G_in1 * P["T"] - G_out1 * T1), "H2": cp * (G_in2 * P["T"] - G_out2 * T2),
                              "Q1": Q1, "Q2": Q2})
        elif o.chamber == "charge-discharge":
            # Richer and Hurmuzlu's chamber (docs/assumptions.md A13): one exponent for the air coming in, one for
            # the air going out, one for the volume change
            a_in, a_out, a_v = P["alpha_in"], P["alpha_out"], P["alpha_v"]
            d["P1"] = P["R"] * T1 / V1 * (a_in * G_in1 - a_out * G_out1) - a_v * P1 / V1 * (A1 * vr)
            d["P2"] = P["R"] * T2 / V2 * (a_in * G_in2 - a_out * G_out2) + a_v * P2 / V2 * (A2 * vr)
        else:
            n = P["n"]
            d["P1"] = n * P["R"] * T1 / V1 * G1 - n * P1 / V1 * (A1 * vr)
            d["P2"] = -n * P["R"] * T2 / V2 * G2 + n * P2 / V2 * (A2 * vr)

        # ---- rod equilibrium (Eq. 6) with smooth friction ----
        v_st = P["v_brk"] * math.sqrt(2.0)
        v_coul = P["v_brk"] / 10.0
        F_fr = (
            math.sqrt(2.0 * math.e) * (P["F_brk"] - P["F_C"]) * ca.exp(-((vr / v_st) ** 2)) * (vr / v_st)
            + P["F_C"] * ca.tanh(vr / v_coul)
            + P["f_v"] * vr
        )
        F_press = P1 * A1 - P2 * A2 - P["P_amb"] * (A1 - A2)
        if o.compliant:
            F_e = P["k_lc"] * (X["x_p"] - U["x_rod"])
            d["x_p"] = X["v_p"]
            d["v_p"] = (F_press - P["gamma"] * vr - F_fr - F_e) / P["M"]
            alg = ca.SX(0, 1)
        else:
            F_e = Z["F_e"]
            F_rod = F_press - P["M"] * U["a_rod"] - P["gamma"] * vr - F_fr
            alg = (Z["F_e"] - F_rod) / 1e3

        # ---- load cell and conditioning ----
        d["F_m"] = X["F_m_dot"]
        d["F_m_dot"] = P["sigma_R"] ** 2 * (F_e - X["F_m"]) - 2.0 * P["xi_R"] * P["sigma_R"] * X["F_m_dot"]

        outputs = {
            "F_e": F_e, "F_m": X["F_m"], "V_fb": V_fb, "V_ref": V_ref, "P1": P1, "P2": P2,
            "G1": G1, "G2": G2, "C": C_eff, "T1": T1, "T2": T2, "F_fr": F_fr,
            "x": xr, "v": vr,
        }
        outputs.update(out_extra)

        self.state_names = tuple(names)
        self.state_units = tuple(units)
        self.alg_names = tuple(alg_names)
        self.input_names = tuple(in_names)
        self.input_units = tuple(in_units)
        self.output_names = tuple(outputs)
        self.param_names = PARAM_NAMES
        self.x_scale = np.array(scale)
        self.z_scale = np.array([1e3] * len(alg_names))
        self.x, self.z, self.u, self.p = x, z, u, p
        self.t = ca.SX.sym("t")
        self.ode = ca.vertcat(*[d[k] for k in names])
        self.alg = alg
        self.y = ca.vertcat(*outputs.values())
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
    >>> from pneuforce.model.params import load_bench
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
