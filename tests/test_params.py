"""Bench files: loading, units, validation and the error messages."""

import math
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pneuforce import stall_force
from pneuforce.errors import ParameterError
from pneuforce.model.benchfile import bench_from_mapping, bench_path, list_benches, load_bench
from pneuforce.model.params import PARAM_NAMES, PARAM_SPECS
from pneuforce.units import parse_quantity


def test_shipped_benches_load(any_bench):
    d = any_bench.to_dict()
    assert set(d) == set(PARAM_NAMES)
    assert all(math.isfinite(v) for v in d.values())
    assert all(p in ("table-1", "paper", "derived", "assumed", "fitted") for p in any_bench.provenance.values())
    assert set(any_bench.provenance) == set(PARAM_NAMES) | {"anti_windup"}, "every parameter states its provenance"


def test_paper_values_in_si(bench):
    # Table I, converted by hand
    assert bench.P_s == 8e5 and bench.P_d == 1e5
    assert bench.D == pytest.approx(0.160, rel=1e-15) and bench.L == pytest.approx(0.350, rel=1e-15)
    assert bench.C_max == 9e-8 and bench.C_0 == pytest.approx(4.5e-8, rel=1e-15)
    assert bench.F_max == pytest.approx(14100.0, rel=1e-15)
    assert bench.sigma_n == 440.0 and bench.b == 0.2 and bench.b_a == 0.5 and bench.b_s == 0.24
    # K_tf = V_max / F_max (docs/assumptions.md A6: values the paper does not give)
    assert bench.K_tf == pytest.approx(10.0 / 14100.0, rel=1e-12)
    # the stall force 14.1 kN equals (P_s - P_d) pi D^2/4 within the paper's rounding (0.2 %)
    assert stall_force(bench) == pytest.approx(14.1e3, rel=2e-3)


def test_units():
    assert parse_quantity("8 bar", "Pa") == 8e5
    assert parse_quantity("160 mm", "m") == pytest.approx(0.16, rel=1e-15)
    assert parse_quantity("9 dm^3/(s bar)", "m^3/(s Pa)") == pytest.approx(9e-8, rel=1e-15)
    assert parse_quantity("1 Hz", "rad/s") == pytest.approx(2 * math.pi, rel=1e-15)
    with pytest.raises(ValueError, match="not a unit of Pa"):
        parse_quantity("8 mm", "Pa")
    with pytest.raises(TypeError):
        parse_quantity(True, "Pa")


def _raw():
    return tomllib.loads(bench_path("bertolino2025").read_text())


def test_out_of_range_message_names_everything():
    raw = _raw()
    raw["b"] = {"value": 1.5, "provenance": "table-1"}
    with pytest.raises(ParameterError) as ei:
        bench_from_mapping(raw, source="demo.toml")
    msg = str(ei.value)
    assert "demo.toml" in msg and "b = 1.5" in msg and "(0, 1)" in msg and ei.value.key == "b"


def test_unit_in_message_and_cross_rules():
    raw = _raw()
    raw["P_d"] = {"value": "9 bar"}
    with pytest.raises(ParameterError, match=r"P_s = 800000.0 Pa violates P_s > P_d"):
        bench_from_mapping(raw, source="x.toml")
    raw = _raw()
    raw["b_a"] = {"value": 0.1}
    with pytest.raises(ParameterError, match=r"b <= b_a < 1"):
        bench_from_mapping(raw)
    raw = _raw()
    raw["x_0"] = {"value": "100 mm"}
    with pytest.raises(ParameterError, match="chamber volume would vanish"):
        bench_from_mapping(raw)


def test_unknown_and_missing_keys():
    raw = _raw()
    raw["P_ss"] = 8e5
    with pytest.raises(ParameterError, match=r"unknown parameter 'P_ss'; did you mean 'P_s'"):
        bench_from_mapping(raw)
    raw = _raw()
    del raw["sigma_n"]
    with pytest.raises(ParameterError, match="missing parameter.*sigma_n"):
        bench_from_mapping(raw)


def test_load_by_name_errors():
    with pytest.raises(ParameterError, match="did you mean 'bertolino2025'"):
        load_bench("bertolino2024")
    assert "bertolino2025" in list_benches()


def test_replace_validates(bench):
    assert bench.replace(P_s="10 bar").P_s == 1e6
    with pytest.raises(ParameterError, match="n = 2.0"):
        bench.replace(n=2.0)
    with pytest.raises(ParameterError, match="unknown parameter 'Ps'"):
        bench.replace(Ps=1.0)


_junk = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**12, max_value=10**12),
    st.text(max_size=12),
    st.booleans(),
    st.lists(st.integers(), max_size=2),
    st.sampled_from(["8 bar", "-1 bar", "160 mm", "3 kN", "1e-8 m^3/(s Pa)", "nan Pa", "0.5", "7 parsecs"]),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    key=st.sampled_from(list(PARAM_NAMES) + ["bogus", "P_S", "sigma_m"]),
    value=_junk,
    action=st.sampled_from(["set", "set_table", "delete", "provenance"]),
)
def test_fuzzed_bench_files_accept_or_explain(key, value, action):
    """Every mutated bench is accepted (finite values) or rejected with ParameterError; nothing else."""
    raw = _raw()
    if action == "set":
        raw[key] = value
    elif action == "set_table":
        raw[key] = {"value": value, "provenance": "assumed"}
    elif action == "delete":
        raw.pop(key, None)
    else:
        raw[key] = {"value": raw.get(key, {"value": 1.0})["value"] if isinstance(raw.get(key), dict) else 1.0,
                    "provenance": value if isinstance(value, str) else "x"}
    try:
        b = bench_from_mapping(raw, source="fuzz.toml")
    except ParameterError as exc:
        msg = str(exc)
        assert msg.startswith("fuzz.toml: ")
        if exc.key in PARAM_NAMES and "missing" not in msg and "provenance" not in msg:
            spec = {s.name: s for s in PARAM_SPECS}[exc.key]
            # the key, and either its allowed range (with its unit) or the cross-rule it breaks
            assert exc.key in msg and (spec.range_text() in msg or "violates" in msg)
        return
    for k, v in b.to_dict().items():
        assert math.isfinite(v), k


@pytest.mark.parametrize("text", ["0)", "8 bar)", "8 ba(r", "8 (bar"])
def test_unbalanced_brackets_in_a_unit_are_a_clear_error(text):
    """Found by the fuzz test: pint's parser raised tokenize.TokenError on '0)'; now an unknown-unit error."""
    with pytest.raises(ValueError, match="unknown unit|cannot read"):
        parse_quantity(text, "Pa")


@pytest.mark.parametrize("text, si, expected", [
    ("116 psi", "Pa", 116 * 6894.757293168361),       # 1 psi = 0.45359237 kgf / (0.0254 m)^2
    ("20 degC", "K", 293.15),
    ("68 degF", "K", 293.15),
    ("6.3 in", "m", 6.3 * 0.0254),
    ("100 l/min", "m^3/s", 100e-3 / 60),
    ("100 Nl/min", "m^3/s", 100e-3 / 60),             # normal litres: volume at the ANR conditions
    ("60 rpm", "rad/s", 2 * math.pi),
    ("440 rad/s", "rad/s", 440.0),
    ("5 kN/mm", "N/m", 5e6),
    ("50 %", "-", 0.5),
])
def test_units_the_catalogues_use(text, si, expected):
    # the conversion factors above are the definitions (NIST SP 811), written out independently of pint
    assert parse_quantity(text, si) == pytest.approx(expected, rel=1e-12)


def test_unit_errors_say_what_would_work():
    with pytest.raises(ValueError, match=r"unknown unit 'barr'; did you mean 'bar'"):
        parse_quantity("8 barr", "Pa")
    with pytest.raises(ValueError, match=r"unit 'degC' is not a unit of Pa; e.g. 'Pa', 'kPa'"):
        parse_quantity("20 degC", "Pa")


def test_bench_file_in_catalogue_units(tmp_path):
    text = bench_path("bertolino2025").read_text()
    text = text.replace('value = "293.15 K"', 'value = "20 degC"')
    text = text.replace('value = "8 bar"', 'value = "116.030 psi"', 1)
    p = tmp_path / "catalogue.toml"
    p.write_text(text)
    b = load_bench(p)
    assert b.T == pytest.approx(293.15, rel=1e-12)
    assert b.P_s == pytest.approx(116.030 * 6894.757293168361, rel=1e-12)
