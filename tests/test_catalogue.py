"""A valve given by its catalogue nominal flow Qn instead of its sonic conductance (docs/assumptions.md A12)."""

import math

import pytest

import pneuforce as pf
from pneuforce.errors import ParameterError
from pneuforce.model.benchfile import models_dir
from pneuforce.model.flow import conductance_from_nominal_flow, iso6358_mass_flow


def bench_text(replace_c_max: str | None) -> str:
    lines = (models_dir() / "bertolino2025.toml").read_text().splitlines()
    out = []
    for line in lines:
        if line.startswith("C_max") and replace_c_max is not None:
            line = replace_c_max
        out.append(line)
    return "\n".join(out) + "\n"


def test_qn_gives_the_conductance_that_passes_it():
    """C from Qn = 1500 Nl/min at 6 -> 5 bar gauge: the ISO 6358 law run forwards with that C passes Qn (as a mass
    flow rho_ANR Qn) to 1e-12; and C equals the law's inverse written out by hand, Qn / (p1 psi) with
    psi = sqrt(1 - ((r - b)/(1 - b))^2), r = p2/p1 (to 1e-12)."""
    Qn = 1500e-3 / 60.0
    b, P_ANR = 0.2, 101325.0
    p1, p2 = P_ANR + 6e5, P_ANR + 5e5
    C = conductance_from_nominal_flow(Qn, b, 0.5, p1=p1, p2=p2)
    G = iso6358_mass_flow(p1, p2, C, b, 293.15, m=0.5, rho_ANR=1.2, T_ANR=293.15)
    assert float(G) == pytest.approx(1.2 * Qn, rel=1e-12)
    r = p2 / p1
    assert C == pytest.approx(Qn / (p1 * math.sqrt(1 - ((r - b) / (1 - b)) ** 2)), rel=1e-12)
    with pytest.raises(ValueError, match="p1 > p2"):
        conductance_from_nominal_flow(Qn, b, p1=p2, p2=p1)


def test_a_bench_file_with_qn(tmp_path):
    f = tmp_path / "qn.toml"
    f.write_text(bench_text('Qn = { value = "1500 Nl/min", provenance = "catalog", note = "valve data sheet" }'))
    with pytest.raises(ParameterError, match="provenance 'catalog'"):
        pf.load_bench(f)
    f.write_text(bench_text('Qn = { value = "1500 Nl/min", provenance = "catalogue", note = "valve data sheet" }'))
    b = pf.load_bench(f)
    assert b.provenance["C_max"] == "derived" and "Qn = 1500 Nl/min" in b.notes["C_max"]
    assert "valve data sheet" in b.notes["C_max"] and "A12" in b.notes["C_max"]
    assert b.C_max == pytest.approx(conductance_from_nominal_flow(0.025, b.b, b.m_sub, p1=b.P_ANR + 6e5,
                                                                  p2=b.P_ANR + 5e5), rel=1e-12)
    assert pf.loop_figures(b, "jacobian")["gain_margin_db"] > 0  # the bench runs
    f.write_text('Qn = "1500 Nl/min"\n' + bench_text(None))
    with pytest.raises(ParameterError, match="Qn and C_max are both given"):
        pf.load_bench(f)
    f.write_text(bench_text('Qn = "-5 Nl/min"'))
    with pytest.raises(ParameterError, match="Qn = .* m\\^3/s: outside"):
        pf.load_bench(f)


def test_kv_gives_the_conductance_with_the_iec_choked_flow():
    """Kv = 2 m^3/h, xT = 0.7: ISO 6358's choked flow with the derived C equals IEC 60534-2-1's choked flow,
    evaluated separately at p1 = 7 bar and T1 = 300 K (not the conversion's own reference point), to 1e-12; b is
    1 - xT. By hand: C = (3.16/3600)(2/3) Kv sqrt(xT/(1000 R)) / (rho_ANR sqrt(T_ANR)). The same valve as Cv =
    1.156 Kv gives C within 0.2 % (the standard's constants 3.16 and 2.73 are rounded)."""
    from pneuforce.model.flow import conductance_from_flow_coefficient, iec60534_choked_mass_flow

    C, b = conductance_from_flow_coefficient(2.0, "Kv", 0.7, R=287.5, rho_ANR=1.2, T_ANR=293.15)
    assert b == pytest.approx(0.3, rel=1e-15)
    p1, T1 = 7e5, 300.0
    G_iso = float(iso6358_mass_flow(p1, 1e5, C, b, T1, m=0.5, rho_ANR=1.2, T_ANR=293.15))
    assert G_iso == pytest.approx(iec60534_choked_mass_flow(2.0, "Kv", 0.7, p1, T1, R=287.5), rel=1e-12)
    hand = (3.16 / 3600) * (2 / 3) * 2.0 * math.sqrt(0.7 / (1000 * 287.5)) / (1.2 * math.sqrt(293.15))
    assert C == pytest.approx(hand, rel=1e-12)
    Cc, _ = conductance_from_flow_coefficient(2.0 * 1.156, "Cv", 0.7)
    assert Cc == pytest.approx(C, rel=2e-3)


def test_a_bench_file_with_kv_or_cv(tmp_path):
    f = tmp_path / "kv.toml"
    f.write_text(bench_text('Kv = { value = "2 m^3/h", provenance = "catalogue", note = "data sheet" }'))
    b = pf.load_bench(f)
    assert b.provenance["C_max"] == "derived" and "Kv = 2 m^3/h" in b.notes["C_max"] and b.b == 0.2
    no_b = "\n".join(ln for ln in bench_text('Cv = "2.312 gal/min"').splitlines() if not ln.startswith("b "))
    f.write_text("xT = 0.78\n" + no_b)
    b = pf.load_bench(f)
    assert b.b == pytest.approx(0.22) and b.provenance["b"] == "derived" and "Cv = 2.312 gal/min" in b.notes["C_max"]
    for text, needle in (("xT = 0.7\n" + bench_text('Kv = "2 m^3/h"'), "xT and b are both given"),
                         ('Kv = "2 m^3/h"\n' + bench_text(None), "Kv and C_max are both given"),
                         ('Qn = "1500 Nl/min"\n' + bench_text('Kv = "2 m^3/h"'), "Qn and Kv are all given"),
                         ("xT = 0.7\n" + bench_text(None), "xT is given without Kv or Cv")):
        f.write_text(text)
        with pytest.raises(ParameterError, match=needle):
            pf.load_bench(f)
