"""The design record (docs/design.md): tune writes it, check re-verifies it, export takes it as it is.

The independent numbers: the tracking time is the integral time ``K_p/K_i`` computed here; the exported header's
numbers are read back from the C text and compared with the design file's TOML (two writers, one reader each);
an exported sliding-mode law is checked to be the file's by making the designer raise during the export; the margins
a design records are recomputed here by python-control-independent means only where test_margins_refined does it.
"""

from __future__ import annotations

import re
import shutil
import tomllib

import pytest

from pneuforce.app.cli import main
from pneuforce.design.record import design_hash, load_design, pi_design, write_design
from pneuforce.design.verify import check_design, verify
from pneuforce.model.benchfile import load_bench, models_dir, synthesis_dir


def _header_value(text: str, macro: str) -> float:
    m = re.search(rf"#define {macro} (\S+)", text)
    assert m, macro
    return float(m.group(1))


@pytest.fixture()
def bench_copy(tmp_path):
    """The paper's bench and its uncertainty set copied into a folder of the test's own (they get edited)."""
    for name in ("bertolino2025.toml", "bertolino2025_uncertainty.toml"):
        shutil.copy(models_dir() / name, tmp_path / name)
    return tmp_path / "bertolino2025.toml"


def test_tune_check_export_round_trip(tmp_path, bench_copy, capsys):
    d0 = tmp_path / "d0.toml"
    assert main(["tune", str(bench_copy), "--out", str(d0), "--no-verify"]) == 0
    capsys.readouterr()
    raw = tomllib.loads(d0.read_text())
    c = raw["controller"]
    assert raw["kind"] == "design" and raw["provenance"] == "tuned" and c["kind"] == "pi"
    assert c["T_aw"] == pytest.approx(c["K_p"] / c["K_i"], rel=1e-12) and c["derived"] == ["T_aw"]
    assert raw["requirements"]["gm"] == 10.0 and raw["requirements"]["pm"] == 60.0
    # the design holds both targets on both models, recorded and re-verified alike
    rows = {(r["requirement"], r["model"]): r for r in raw["verification"]["rows"]}
    for model in ("secant", "jacobian"):
        assert rows[("gm", model)]["value"] >= 10.0 and rows[("pm", model)]["value"] >= 60.0
    assert main(["check", str(d0), "--no-nonlinear"]) == 0
    assert "all requirements hold" in capsys.readouterr().out
    d = load_design(d0)
    assert raw["verification"]["design_hash"] == d.hash  # the hash survives the file
    out = tmp_path / "c"
    assert main(["export", str(d0), "--out", str(out)]) == 0
    h = (out / "bench_params.h").read_text()
    assert _header_value(h, "PF_K_P") == c["K_p"] and _header_value(h, "PF_K_I") == c["K_i"]
    assert _header_value(h, "PF_T_AW") == c["T_aw"] and _header_value(h, "PF_TS") == c["Ts"]
    assert re.search(r"PF_K_P .*tuned", h) and re.search(r"PF_T_AW .*derived", h) and "fitted" not in h.split(
        "PF_V_MAX")[0].split("PF_K_P")[1]
    assert f'PF_DESIGN_HASH "{d.hash}"' in h


def test_export_of_a_design_refuses_the_flags_it_fixes(tmp_path, bench_copy, capsys):
    d0 = tmp_path / "d0.toml"
    write_design(pi_design(load_bench(bench_copy), 10.0, 300.0), d0)
    assert main(["export", str(d0), "--out", str(tmp_path / "c"), "--ts", "2 ms"]) == 2
    assert "leave out --ts" in capsys.readouterr().err


def test_check_says_stale_when_the_bench_changes(tmp_path, bench_copy, capsys):
    d0 = tmp_path / "d0.toml"
    write_design(pi_design(load_bench(bench_copy), 10.0, 300.0, requirements={"gm": 6.0}), d0)
    assert main(["check", str(d0), "--no-nonlinear"]) == 0
    text = bench_copy.read_text()
    bench_copy.write_text(re.sub(r"^(xi_n\s*=\s*\{\s*value\s*=\s*)[0-9.]+", r"\g<1>0.5", text, flags=re.M))
    capsys.readouterr()
    assert main(["check", str(d0)]) == 1
    out = capsys.readouterr().out
    assert "stale" in out and str(bench_copy.name) in out


def test_check_says_stale_when_the_uncertainty_set_changes(tmp_path, bench_copy):
    unc = tmp_path / "bertolino2025_uncertainty.toml"
    d = pi_design(load_bench(bench_copy), 3.9, 24.6, provenance="robust",
                  requirements={"gm": 10.0, "pm": 60.0, "uncertainty": unc})
    write_design(d, tmp_path / "d.toml")
    unc.write_text(unc.read_text().replace('spread = "50 %"', 'spread = "60 %"'))
    r = check_design(tmp_path / "d.toml")
    assert r.status == 1 and r.stale and r.stale[0]["file"].endswith("bertolino2025_uncertainty.toml")
    assert r.verification is None


def test_a_failing_requirement_is_named_with_its_model(tmp_path, bench_copy, capsys):
    d0 = tmp_path / "d0.toml"
    write_design(pi_design(load_bench(bench_copy), 17.78, 491.3, requirements={"gm": 10.5, "pm": 60.0}), d0)
    assert main(["check", str(d0), "--no-nonlinear", "--json"]) == 1
    import json

    s = json.loads(capsys.readouterr().out)
    fails = {(f["requirement"], f["model"]) for f in s["failures"]}
    assert ("gm", "secant") in fails and ("gm", "jacobian") not in fails  # 10.0 dB on the secant, 11.0 on the other
    assert s["status"] == "fail"


def test_a_bench_is_a_design_with_its_own_gains(capsys):
    b = load_bench("bertolino2025")
    d = load_design("bertolino2025")
    assert d.kind == "pi" and d.requirements == {} and d.provenance == "paper"
    assert (d.controller["K_p"], d.controller["K_i"], d.controller["T_aw"]) == (b.K_p, b.K_i, b.T_aw)
    assert d.controller["derived"] == ()  # the bench's T_aw is given, not derived
    assert main(["check", "bertolino2025", "--no-nonlinear"]) == 0


def test_the_hash_is_of_the_content_not_the_file(tmp_path, bench_copy):
    b = load_bench(bench_copy)
    a = pi_design(b, 10.0, 300.0, requirements={"gm": 10.0})
    write_design(a, tmp_path / "x.toml")
    (tmp_path / "sub").mkdir()
    write_design(a, tmp_path / "sub" / "y.toml")
    assert load_design(tmp_path / "x.toml").hash == load_design(tmp_path / "sub" / "y.toml").hash == design_hash(a)
    assert design_hash(pi_design(b, 10.0, 300.0000001, requirements={"gm": 10.0})) != a.hash


@pytest.mark.parametrize("edit, message", [
    ('kind = "design"\n', "no [bench] table"),
    ('kind = "design"\nbogus = 1\n', "unknown key 'bogus'"),
    ('kind = "design"\n[bench]\npath = "bertolino2025.toml"\n[controller]\nK_p = -1\nK_i = 10\n',
     "[controller] K_p = -1 V/V: allowed [0, 1e+06] V/V"),
    ('kind = "design"\n[bench]\npath = "bertolino2025.toml"\n[controller]\nkind = "pid"\n', "kind = 'pid'"),
    ('kind = "design"\n[bench]\npath = "bertolino2025.toml"\n[controller]\nK_p = 1\nK_i = 10\n[requirements]\n'
     'gm = "10 deg"\n', "[requirements] gm = '10 deg'"),
    ('kind = "design"\n[bench]\npath = "nope.toml"\n[controller]\nK_p = 1\nK_i = 10\n', "nope.toml"),
])
def test_bad_design_files_are_refused_in_one_line(tmp_path, bench_copy, capsys, edit, message):
    p = tmp_path / "bad.toml"
    p.write_text(edit)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_a_sliding_mode_design_is_exported_as_recorded(tmp_path, bench_copy, capsys, monkeypatch):
    s = tmp_path / "s.toml"
    assert main(["tune", str(bench_copy), "--controller", "smc", "--no-verify", "--out", str(s)]) == 0
    c = tomllib.loads(s.read_text())["controller"]
    import pneuforce.control.smc_design as smc_design

    def no_design(*a, **k):
        raise AssertionError("export designed the law again")

    monkeypatch.setattr(smc_design, "design_smc", no_design)
    assert main(["export", str(s), "--out", str(tmp_path / "c")]) == 0
    h = (tmp_path / "c" / "bench_params.h").read_text()
    for key in ("lam", "k", "phi", "Ts"):
        assert _header_value(h, f"PF_SMC_{key.upper()}") == c[key]
    assert load_design(s).hash in h


def test_verification_rows_follow_the_requirements(bench_copy):
    d = pi_design(load_bench(bench_copy), 17.78, 491.3, requirements={"gm": 10.0, "ms": 1.6}, kind="pi+ff_flow")
    v = verify(d, nonlinear=False)
    got = {(r["requirement"], r["model"]) for r in v.rows}
    assert got == {("gm", "secant"), ("gm", "jacobian"), ("ms", "secant"), ("ms", "jacobian"), ("stable", "sampled"),
                   ("gm", "sampled")}
    assert set(v.figures) == {"secant", "jacobian", "sampled"}


@pytest.mark.slow
def test_readme_four_commands(tmp_path, capsys):
    """README "A design from requirements to C": tune to the requirements, check, export, build and run the C."""
    import subprocess

    d = tmp_path / "d.toml"
    assert main(["tune", "bertolino2025", "--gm", "10 dB", "--pm", "60 deg", "--uncertainty",
                 str(models_dir() / "bertolino2025_uncertainty.toml"), "--out", str(d)]) == 0
    assert main(["check", str(d)]) == 0
    out = capsys.readouterr().out
    assert "worst plant" in out and "all requirements hold" in out
    assert main(["export", str(d), "--out", str(tmp_path / "c")]) == 0
    subprocess.run(["make", "-s", "-C", str(tmp_path / "c"), "run"], check=True, capture_output=True, timeout=120)
    rows = {(r["requirement"], r["model"]): r["value"] for r in tomllib.loads(d.read_text())["verification"]["rows"]}
    assert rows[("gm", "worst plant")] >= 10.0 and rows[("pm", "worst plant")] >= 60.0
    # robust --worst-case on the design's gains: the same figure (the same call)
    import json

    capsys.readouterr()
    assert main(["robust", str(d), "--uncertainty", str(models_dir() / "bertolino2025_uncertainty.toml"),
                 "--samples", "100", "--worst-case", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["worst_case"]["gain_margin_db"]["value"] == pytest.approx(rows[("gm", "worst plant")], abs=0.01)


def _short_specs(tmp_path):
    """A shipped load-simulation profile and MPC scenario cut short for the fast tier (the shipped files run whole in
    tests/test_shipped_as_shipped.py)."""
    ls = (synthesis_dir() / "loadsim_sine_4mm_5Hz.toml").read_text()
    ls = ls.replace('duration = "2 s"', 'duration = "0.15 s"').replace('settle = "0.6 s"', 'settle = "0.05 s"')
    ls = ls.replace("[loadsim]\n", '[loadsim]\ncontrollers = ["pi", "smc"]\n')
    (tmp_path / "ls.toml").write_text(ls)
    mp = (synthesis_dir() / "mpc_sine.toml").read_text().replace("duration = 1.0", "duration = 0.05")
    mp = mp.replace("[scenario]\n", '[scenario]\ncontrollers = ["pi", "smc"]\n')
    (tmp_path / "mp.toml").write_text(mp)
    return tmp_path / "ls.toml", tmp_path / "mp.toml"


def test_loadsim_and_mpc_run_a_design_as_recorded(tmp_path, bench_copy, capsys, monkeypatch):
    """``--design``: the PI runs with the design's gains and tracking time (the same surplus force as the bench
    with those values, run here directly), the sliding-mode law as recorded (the designer made to raise), and the
    JSON names the design."""
    import dataclasses
    import json

    from pneuforce.control.loadsim import load_loadsim_spec, run_loadsim

    ls, mp = _short_specs(tmp_path)
    dpi, dsmc = tmp_path / "pi.toml", tmp_path / "smc.toml"
    write_design(pi_design(load_bench(bench_copy), 12.0, 400.0), dpi)
    assert main(["tune", str(bench_copy), "--controller", "smc", "--no-verify", "--out", str(dsmc)]) == 0
    capsys.readouterr()
    import pneuforce.control.smc_design as smc_design

    assert main(["loadsim", str(ls), "--design", str(dpi), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["design_hash"] == load_design(dpi).hash
    spec = load_loadsim_spec(ls)
    b = load_bench(bench_copy).replace(K_p=12.0, K_i=400.0, T_aw=12.0 / 400.0)
    ref = run_loadsim(dataclasses.replace(spec, bench=b, controllers=("pi",)), budget=None).summary()
    got = next(c for c in s["controllers"] if c["name"] == "pi")
    assert got["surplus_rms_N"] == pytest.approx(ref["controllers"][0]["surplus_rms_N"], rel=1e-9)

    def no_design(*a, **k):
        raise AssertionError("the law was designed again")

    monkeypatch.setattr(smc_design, "design_smc", no_design)
    assert main(["loadsim", str(ls), "--design", str(dsmc), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["design_hash"] == load_design(dsmc).hash and s["design_provenance"] == "tuned"
    assert main(["mpc", str(mp), "--design", str(dsmc), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["design_hash"] == load_design(dsmc).hash and "smc" in s["controllers"]
    assert s["loop_delay_s"] == load_bench(bench_copy).tau_d


def test_robust_takes_the_designs_uncertainty_set_and_commands_warn_of_a_stale_design(tmp_path, bench_copy, capsys):
    import json

    unc = tmp_path / "bertolino2025_uncertainty.toml"
    d = tmp_path / "d.toml"
    write_design(pi_design(load_bench(bench_copy), 3.9, 24.6, requirements={"gm": 10.0, "uncertainty": unc}), d)
    assert main(["robust", str(d), "--samples", "20", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["uncertainty"] == str(unc.resolve()) and s["design_hash"] == load_design(d).hash
    bench_copy.write_text(bench_copy.read_text() + "\n# edited\n")
    assert main(["export", str(d), "--out", str(tmp_path / "c")]) == 0
    err = capsys.readouterr().err
    assert "changed since the design" in err and bench_copy.name in err


def test_an_mpc_design_is_written_by_its_run_checked_and_exported(tmp_path, bench_copy, capsys):
    """``mpc SPEC --save-design``: the run's MPC as a design (its settings, linearised where the run was), which
    check verifies (the loop away from its limits stable at Ts) and export writes with the design's numbers and
    hash; the MPC the design exports is the one the spec's export gives (the same header values)."""
    import re as _re

    _, mp = _short_specs(tmp_path)
    d = tmp_path / "mpc.toml"
    assert main(["mpc", str(mp), "--controllers", "mpc", "--save-design", str(d)]) == 0
    capsys.readouterr()
    c = tomllib.loads(d.read_text())["controller"]
    assert c["kind"] == "mpc" and c["N"] == 20 and c["Ts"] == 1e-3
    assert main(["check", str(d), "--no-nonlinear"]) == 0
    assert main(["export", str(d), "--out", str(tmp_path / "a")]) == 0
    spec_export = ["export", "bertolino2025", "--controller", "mpc", "--spec", str(mp), "--out", str(tmp_path / "b")]
    assert main(spec_export) == 0
    ha, hb = ((tmp_path / x / "bench_params.h").read_text() for x in ("a", "b"))
    assert load_design(d).hash in ha
    for macro in ("PF_TS", "PF_MPC_N", "PF_K_P", "PF_V_MAX"):
        va = _re.search(rf"#define {macro} (\S+)", ha).group(1)
        assert va == _re.search(rf"#define {macro} (\S+)", hb).group(1), macro
    assert (tmp_path / "a" / "pf_mpc_data.c").read_text() == (tmp_path / "b" / "pf_mpc_data.c").read_text()
