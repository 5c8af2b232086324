"""The plant's submodels: each adds its states, its equations and its outputs to the one CasADi model.

:class:`pneuforce.model.plant.Plant` assembles them, chosen by its options, as PyBaMM assembles a battery model
from submodels: first every submodel declares its states (the order is the state vector's, kept as it has always
been), then each writes its equations in the order the physics needs (the controller's command drives the valve,
the valve's conductance the orifices, the orifices' flows the lines, the supply and the chambers, the pressures
the rod, the rod's force the load cell). A submodel reads what the earlier ones left in :attr:`Assembly.v` and
leaves what it computes there.

* :func:`controller` -- the PI and the loop delay (closed loop), or the valve command as an input (open loop);
* :func:`valve` -- conductance dynamics, end stroke and port switch (Eqs. 7-9);
* :func:`chamber_geometry` -- rod kinematics, chamber volumes and the temperatures each chamber model implies;
* :func:`orifices` -- the four orifices' mass flows (ISO 6358 or the paper's secant laws);
* :func:`lines` -- the connecting lines valve -> chambers (docs/assumptions.md A11);
* :func:`supply` -- the regulated supply, its reservoir and supply line (A14);
* :func:`chambers` -- the chambers' mass and energy balances: polytropic (Eqs. 2-5 with docs/departures.md
  D5-D6), thermal (A10) or charge-discharge (A13);
* :func:`rod` -- the rod equilibrium (Eq. 6) with smooth friction, rigid or compliant load cell;
* :func:`load_cell` -- the load cell and its conditioning.
"""

from __future__ import annotations

import math

import casadi as ca

from .delay import pade_realization
from .flow import iso6358_mass_flow, secant_charge_flow, secant_discharge_flow
from .lines import line_rates
from .params import PARAM_NAMES, piston_areas
from .pi import pi_law
from .supply import regulator_flows

__all__ = ["Assembly", "SUBMODELS"]


class Assembly:
    """The plant being assembled: parameters ``P``, states ``X`` (declared first, in order), inputs ``U``,
    algebraic variables ``Z``, state rates ``d``, shared variables ``v`` and extra outputs ``out``."""

    def __init__(self, options):
        self.o = options
        self.P = {name: ca.SX.sym(name) for name in PARAM_NAMES}
        self.names: list[str] = []
        self.units: list[str] = []
        self.scale: list[float] = []
        self.d: dict[str, ca.SX] = {}
        self.v: dict[str, ca.SX] = {}
        self.out: dict[str, ca.SX] = {}

    def states(self, names, unit, scale) -> None:
        """Declare states (all of one unit and scale)."""
        self.names += list(names)
        self.units += [unit] * len(names)
        self.scale += [scale] * len(names)

    def symbols(self) -> None:
        """The symbols of the declared states, the inputs and the algebraic variables."""
        o = self.o
        self.X = {k: ca.SX.sym(k) for k in self.names}
        self.in_names = ["F_set" if o.loop == "closed" else "V_ref", "x_rod", "v_rod", "a_rod"]
        self.in_units = ["N" if o.loop == "closed" else "V", "m", "m/s", "m/s^2"]
        if o.loop == "closed":  # a feedforward voltage added to the PI's output, before the limit (0: none)
            self.in_names.append("V_ff")
            self.in_units.append("V")
        self.U = {k: ca.SX.sym(k) for k in self.in_names}
        self.alg_names = [] if o.compliant else ["F_e"]
        self.Z = {k: ca.SX.sym(k) for k in self.alg_names}


# ------------------------------------------------------------------------------------------------ states
def declare_states(a: Assembly) -> None:
    """Every submodel's states, in the state vector's order."""
    o = a.o
    a.states(["Cv"], "m^3/(s Pa)", 1e-7)           # valve
    a.states(["Cv_dot"], "m^3/(s^2 Pa)", 1e-4)
    a.states(["P1", "P2"], "Pa", 1e5)              # chambers
    a.states(["F_m"], "N", 1e3)                    # load cell
    a.states(["F_m_dot"], "N/s", 1e5)
    if o.chamber == "thermal":                     # thermal chambers
        a.states(["T1", "T2"], "K", 300.0)
    nl = o.line_segments
    for j in (1, 2):                               # connecting lines
        a.states([f"P{j}_l{k + 1}" for k in range(nl)], "Pa", 1e5)
        a.states([f"G{j}_l{k + 1}" for k in range(nl)], "kg/s", 1e-2)
    if o.regulated:                                # supply
        a.states(["P_sup"] + (["P_res"] if o.reservoir else []), "Pa", 1e5)
        a.states([f"Ps_l{k + 1}" for k in range(o.supply_segments)], "Pa", 1e5)
        a.states([f"Gs_l{k + 1}" for k in range(o.supply_segments)], "kg/s", 1e-2)
    if o.compliant:                                # compliant load cell: the piston moves on its own
        a.states(["x_p"], "m", 1e-3)
        a.states(["v_p"], "m/s", 1e-2)
    if o.loop == "closed":                         # PI integrator and delay
        a.states(["q"], "V", 1.0)
        a.states([f"d{k + 1}" for k in range(o.pade_order)], "V", 1.0)


# ------------------------------------------------------------------------------------------------ equations
def controller(a: Assembly) -> None:
    """Closed loop: the PI on ``V_set - V_fb`` with its limit and anti-windup, then the loop delay (Pade, the
    D/A limit after it); open loop: the valve command is the input ``V_ref``. Leaves ``V_ref``, ``V_fb``."""
    o, P, X, U, d = a.o, a.P, a.X, a.U, a.d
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
        a.out.update({"F_set": U["F_set"], "V_set": V_set, "V_pi": v_pi, "V_ff": U["V_ff"]})
    else:
        V_ref = U["V_ref"]
    a.v.update(V_ref=V_ref, V_fb=V_fb)


def valve(a: Assembly) -> None:
    """Conductance dynamics from ``V_ref`` (Eq. 8, gain ``k_v = C_max/V_max``, Eq. 9), the end stop
    ``|C| <= C_max`` and the port switch by the sign of ``C`` (Eq. 7, smooth over ``C_eps C_max``). Leaves the
    conductance after the stop ``C_eff`` and the two port openings ``C_pos``, ``C_neg`` (>= 0)."""
    P, X, d = a.P, a.X, a.d
    k_v = P["C_max"] / P["V_max"]
    C_eff = ca.fmin(ca.fmax(X["Cv"], -P["C_max"]), P["C_max"])
    d["Cv"] = X["Cv_dot"]
    d["Cv_dot"] = P["sigma_n"] ** 2 * (k_v * a.v["V_ref"] - X["Cv"]) - 2.0 * P["xi_n"] * P["sigma_n"] * X["Cv_dot"]
    w_pos = 0.5 * (1.0 + ca.tanh(C_eff / (P["C_eps"] * P["C_max"])))
    C_pos = C_eff * w_pos  # supply->1 and 2->exhaust open
    C_neg = C_pos - C_eff  # supply->2 and 1->exhaust open (>= 0)
    a.v.update(C_eff=C_eff, C_pos=C_pos, C_neg=C_neg)


def chamber_geometry(a: Assembly) -> None:
    """The rod's position and speed (inputs, or the piston's states when the load cell is compliant), the
    chamber volumes ``V1 = A1 (x_0 + x_m + x)``, ``V2 = A2 (x_0 + x_m - x)``, the pressures the valve's ports see
    (the chambers', the lines' first nodes, the supply's) and each chamber model's air temperatures."""
    o, P, X, U = a.o, a.P, a.X, a.U
    A1, A2 = piston_areas(P["D"], P["d_rod"])
    xr, vr = (X["x_p"], X["v_p"]) if o.compliant else (U["x_rod"], U["v_rod"])
    V1 = A1 * (P["x_0"] + P["x_m"] + xr)
    V2 = A2 * (P["x_0"] + P["x_m"] - xr)
    P1, P2 = X["P1"], X["P2"]
    nl, ns = o.line_segments, o.supply_segments
    # the pressures (and temperatures) the valve's ports see: the chambers', or the lines' first nodes
    Pv1, Pv2 = (X["P1_l1"], X["P2_l1"]) if nl else (P1, P2)
    # the pressure at the valve's supply port: the ideal supply, the regulator's outlet or the supply line's end
    Pvs = X["Ps_l1"] if ns else (X["P_sup"] if o.regulated else P["P_s"])
    if o.chamber == "thermal":
        T1, T2 = X["T1"], X["T2"]
    elif o.chamber == "charge-discharge":  # the air in the chambers at the supply's temperature (A13)
        T1, T2 = P["T"], P["T"]
    else:
        T1 = P["T"] * (P1 / P["P_i"]) ** ((P["n"] - 1.0) / P["n"])
        T2 = P["T"] * (P2 / P["P_i"]) ** ((P["n"] - 1.0) / P["n"])
    a.v.update(A1=A1, A2=A2, xr=xr, vr=vr, V1=V1, V2=V2, P1=P1, P2=P2, Pv1=Pv1, Pv2=Pv2, Pvs=Pvs, T1=T1, T2=T2)


def orifices(a: Assembly) -> None:
    """The four orifices supply->1, 1->exhaust, supply->2, 2->exhaust, each opened by its port (plus the leak
    conductance): :func:`~pneuforce.model.flow.iso6358_mass_flow`, or the paper's secant laws (Eqs. 10 and 14)
    for the check of Section IV. Leaves the flows and what enters and leaves each chamber."""
    o, P, v = a.o, a.P, a.v
    Pvs, Pv1, Pv2, C_pos, C_neg = v["Pvs"], v["Pv1"], v["Pv2"], v["C_pos"], v["C_neg"]
    if o.orifice_law == "iso6358":
        b_lam = P["b_lam"] if o.regularise else None

        def orifice(pa, pb, Cc, Ta, Tb):
            return iso6358_mass_flow(
                pa, pb, Cc, P["b"], Ta, T_down=Tb, m=P["m_sub"], rho_ANR=P["rho_ANR"],
                T_ANR=P["T_ANR"], b_lam=b_lam, check=False,
            )

        Tv1, Tv2 = (P["T"], P["T"]) if o.line_segments else (v["T1"], v["T2"])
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
    v.update(G_s1=G_s1, G_1d=G_1d, G_s2=G_s2, G_2d=G_2d, G_in1=G_s1, G_out1=G_1d, G_in2=G_s2, G_out2=G_2d)


def lines(a: Assembly) -> None:
    """The connecting lines (docs/assumptions.md A11): the valve feeds node 1, the last segment feeds the chamber,
    whose volume grows by the line's last half-segment. Replaces what enters and leaves each chamber."""
    nl = a.o.line_segments
    if not nl:
        return
    P, X, d, v = a.P, a.X, a.d, a.v
    line = {"kappa": P["kappa"], "R": P["R"], "T": P["T"], "L": P["L_line"], "d": P["d_line"], "mu": P["mu"]}
    for j, G_valve, p_end in ((1, v["G_s1"] - v["G_1d"], v["P1"]), (2, v["G_s2"] - v["G_2d"], v["P2"])):
        pn = [X[f"P{j}_l{k + 1}"] for k in range(nl)]
        Gn = [X[f"G{j}_l{k + 1}"] for k in range(nl)]
        dp, dG, V_end = line_rates(pn, Gn, G_valve, p_end, **line)
        for k in range(nl):
            d[f"P{j}_l{k + 1}"], d[f"G{j}_l{k + 1}"] = dp[k], dG[k]
        a.out[f"Pv{j}"] = pn[0]
        a.out[f"Gv{j}"] = G_valve
        G_end = Gn[-1]
        v[f"V{j}"] = v[f"V{j}"] + V_end
        v[f"G_in{j}"], v[f"G_out{j}"] = ca.fmax(G_end, 0.0), ca.fmax(-G_end, 0.0)


def supply(a: Assembly) -> None:
    """The regulated supply (docs/assumptions.md A14): the regulator's outlet node fed through its orifices from
    the reservoir (or an ideal upstream pressure), relieving above its set point, drawn by the valve through the
    supply line when there is one; a finite reservoir isothermal at the supply temperature."""
    o = a.o
    if not o.regulated:
        return
    P, X, d, v = a.P, a.X, a.d, a.v
    ns = o.supply_segments
    draw = v["G_s1"] + v["G_s2"]  # what the valve takes from its supply port
    V_node = P["V_sup"]
    if ns:  # the supply line, node 1 at the valve: fed by minus the draw, its far end at the regulator
        line_s = {"kappa": P["kappa"], "R": P["R"], "T": P["T"], "L": P["L_sup"], "d": P["d_line"], "mu": P["mu"]}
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
    a.out.update({"P_vs": v["Pvs"], "G_reg": G_reg_in - G_relief, "G_draw": v["G_s1"] + v["G_s2"]})


def chambers(a: Assembly) -> None:
    """The chambers' pressure (and temperature) rates from what enters and leaves them and their volume change:
    polytropic (Eqs. 2-5 with docs/departures.md D5-D6), thermal (an energy balance with heat to the walls,
    docs/assumptions.md A10) or charge-discharge (one exponent each for charging, discharging and the volume
    change, A13). Leaves the net flows ``G1`` (into chamber 1) and ``G2`` (out of chamber 2), Fig. 1's signs."""
    o, P, d, v = a.o, a.P, a.d, a.v
    A1, A2, vr, V1, V2, P1, P2, T1, T2 = (v[k] for k in ("A1", "A2", "vr", "V1", "V2", "P1", "P2", "T1", "T2"))
    G_in1, G_out1, G_in2, G_out2 = v["G_in1"], v["G_out1"], v["G_in2"], v["G_out2"]
    G1 = G_in1 - G_out1  # net flow into chamber 1 (Fig. 1 sign)
    G2 = G_out2 - G_in2  # net flow out of chamber 2 (Fig. 1 sign)
    if o.chamber == "thermal":
        # energy balance of each chamber (docs/assumptions.md A10): inflow at the upstream temperature,
        # outflow at the chamber's, heat h_w A_w (T_w - T) through the barrel, the end cap and the piston face
        k, R = P["kappa"], P["R"]
        xr = v["xr"]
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
        a.out.update({"H1": cp * (G_in1 * P["T"] - G_out1 * T1), "H2": cp * (G_in2 * P["T"] - G_out2 * T2),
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
    v.update(G1=G1, G2=G2)


def rod(a: Assembly) -> None:
    """The rod equilibrium of Eq. (6) with mass, damping and smooth Stribeck + Coulomb + viscous friction. The
    actuator imposes the rod's motion, so the load-cell force ``F_e`` is algebraic; a compliant load cell
    (``k_lc``) makes the piston a mass on a spring instead. Leaves ``F_e``, ``F_fr`` and the residual ``alg``."""
    o, P, X, U, Z, d, v = a.o, a.P, a.X, a.U, a.Z, a.d, a.v
    vr = v["vr"]
    v_st = P["v_brk"] * math.sqrt(2.0)
    v_coul = P["v_brk"] / 10.0
    F_fr = (
        math.sqrt(2.0 * math.e) * (P["F_brk"] - P["F_C"]) * ca.exp(-((vr / v_st) ** 2)) * (vr / v_st)
        + P["F_C"] * ca.tanh(vr / v_coul)
        + P["f_v"] * vr
    )
    F_press = v["P1"] * v["A1"] - v["P2"] * v["A2"] - P["P_amb"] * (v["A1"] - v["A2"])
    if o.compliant:
        F_e = P["k_lc"] * (X["x_p"] - U["x_rod"])
        d["x_p"] = X["v_p"]
        d["v_p"] = (F_press - P["gamma"] * vr - F_fr - F_e) / P["M"]
        alg = ca.SX(0, 1)
    else:
        F_e = Z["F_e"]
        F_rod = F_press - P["M"] * U["a_rod"] - P["gamma"] * vr - F_fr
        alg = (Z["F_e"] - F_rod) / 1e3
    v.update(F_e=F_e, F_fr=F_fr, alg=alg)


def load_cell(a: Assembly) -> None:
    """The load cell and its conditioning: second order (``sigma_R``, ``xi_R``) from ``F_e`` to ``F_m``."""
    P, X, d = a.P, a.X, a.d
    d["F_m"] = X["F_m_dot"]
    d["F_m_dot"] = P["sigma_R"] ** 2 * (a.v["F_e"] - X["F_m"]) - 2.0 * P["xi_R"] * P["sigma_R"] * X["F_m_dot"]


#: the submodels' equations, in the order each needs what the ones before it leave
SUBMODELS = (controller, valve, chamber_geometry, orifices, lines, supply, chambers, rod, load_cell)


def outputs(a: Assembly) -> dict:
    """The plant's outputs: the common ones, then what the submodels added (controller, lines, supply, thermal)."""
    v = a.v
    out = {"F_e": v["F_e"], "F_m": a.X["F_m"], "V_fb": v["V_fb"], "V_ref": v["V_ref"], "P1": v["P1"], "P2": v["P2"],
           "G1": v["G1"], "G2": v["G2"], "C": v["C_eff"], "T1": v["T1"], "T2": v["T2"], "F_fr": v["F_fr"],
           "x": v["xr"], "v": v["vr"]}
    out.update(a.out)
    return out
