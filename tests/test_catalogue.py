"""A valve given by its catalogue nominal flow Qn instead of its sonic conductance (docs/assumptions.md A12)."""

import math

import pytest

import pneuforce as pf
from pneuforce.errors import ParameterError
from pneuforce.model.flow import conductance_from_nominal_flow, iso6358_mass_flow
from pneuforce.model.params import models_dir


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
