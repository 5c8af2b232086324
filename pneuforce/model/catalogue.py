"""A valve from its data sheet: catalogue values of a bench file turned into the plant's parameters (A12).

``Qn`` (nominal flow at 6 -> 5 bar gauge) by the ISO 6358 law solved for the conductance; ``Kv`` or ``Cv`` (with
``xT``) by IEC 60534-2-1's choked gas flow equated with ISO 6358's (:mod:`pneuforce.model.flow` holds both laws).
Each sets ``C_max`` (``xT`` also ``b``) with provenance ``derived`` and a note quoting the value and the rule.
"""

from __future__ import annotations

from ..errors import ParameterError
from ..units import unit_registry
from .flow import NOMINAL_P1_GAUGE, NOMINAL_P2_GAUGE, conductance_from_flow_coefficient, conductance_from_nominal_flow

__all__ = ["apply_catalogue"]

#: the catalogue values that set C_max, and the unit each is quoted in
FLOW_KEYS = {"Qn": "Nl/min", "Kv": "m^3/h", "Cv": "gallon/minute"}


def apply_catalogue(values: dict, prov: dict, notes: dict, source: str, specs: dict) -> None:
    """Replace the catalogue values among a bench file's ``values`` [SI] by the parameters they set (in place);
    ``specs``: name -> (:class:`~pneuforce.model.params.ParamSpec`, target), the bench file's table of them."""
    given = [k for k in FLOW_KEYS if k in values]
    if "xT" in values:
        if not set(given) & {"Kv", "Cv"}:
            raise ParameterError("xT is given without Kv or Cv: it belongs to a valve given by its flow coefficient "
                                 "(docs/assumptions.md A12)", key="xT", source=source)
        if "b" in values:
            raise ParameterError("xT and b are both given; xT sets b = 1 - xT (docs/assumptions.md A12): give one",
                                 key="xT", source=source)
    if not given:
        return
    if len(given) > 1:
        raise ParameterError(f"{' and '.join(given)} are all given: each sets C_max (docs/assumptions.md A12); "
                             "give one", key=given[1], source=source)
    key = given[0]
    spec = specs[key][0]
    si = values.pop(key)
    if not spec.contains(si):
        raise ParameterError(f"{key} = {si!r} {spec.unit}: outside {spec.range_text()}", key=key, source=source)
    if "C_max" in values:
        raise ParameterError(f"{key} and C_max are both given; {key} sets C_max (docs/assumptions.md A12): give one",
                             key=key, source=source)
    xT = values.pop("xT", None)
    need = ["b", "m_sub", "P_ANR", "T_ANR"] if key == "Qn" else ["R", "rho_ANR", "T_ANR"] + (["b"] if xT is None
                                                                                           else [])
    missing = [k for k in need if k not in values]
    if missing:
        raise ParameterError(f"{key} needs {', '.join(missing)} to set C_max", key=key, source=source)
    quoted = unit_registry().Quantity(si, "m^3/s").to(FLOW_KEYS[key] if key != "Qn" else "m^3/s").magnitude
    if key == "Qn":
        p1, p2 = values["P_ANR"] + NOMINAL_P1_GAUGE, values["P_ANR"] + NOMINAL_P2_GAUGE
        values["C_max"] = conductance_from_nominal_flow(si, values["b"], values["m_sub"], p1=p1, p2=p2,
                                                        T_up=values["T_ANR"], T_ANR=values["T_ANR"])
        rule = (f"from Qn = {si * 60e3:.6g} Nl/min at {p1:.6g} -> {p2:.6g} Pa (6 -> 5 bar gauge) by the ISO 6358 law "
                f"with b = {values['b']:g}, m = {values['m_sub']:g}")
    else:
        how = (f"xT = 1 - b = {1.0 - values['b']:g} (the bench's b)" if xT is None
               else f"xT = {xT:g}, which sets b = {1.0 - xT:g}")
        C, b = conductance_from_flow_coefficient(quoted, key, 1.0 - values["b"] if xT is None else xT,
                                                 R=values["R"], rho_ANR=values["rho_ANR"], T_ANR=values["T_ANR"])
        values["C_max"] = C
        if xT is not None:  # xT sets b; without it b was the bench's own, left untouched
            values["b"] = b
            prov["b"], notes["b"] = "derived", f"1 - xT, xT = {xT:g} (docs/assumptions.md A12)"
        unit = "m^3/h" if key == "Kv" else "gal/min"
        rule = f"from {key} = {quoted:.6g} {unit} with {how}: IEC 60534-2-1's choked gas flow equated with ISO 6358's"
    prov["C_max"] = "derived"
    notes["C_max"] = f"{rule} (docs/assumptions.md A12)" + (f"; {notes[key]}" if notes.get(key) else "")
    for k in (key, "xT"):
        prov.pop(k, None)
        notes.pop(k, None)
