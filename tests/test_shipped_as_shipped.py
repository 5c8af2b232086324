"""Every shipped load-simulation profile and MPC scenario runs as shipped: full length, every controller it names
(issue 43, item 6). The fast tier runs them shortened (tests/test_loadsim.py); this is the slow tier's whole run,
through the command line a user types, so a shipped file that fails as shipped fails here."""

from __future__ import annotations

import json

import pytest

from pneuforce.app.cli import main
from pneuforce.model.benchfile import models_dir, synthesis_dir

LOADSIM = sorted(p.name for p in synthesis_dir().glob("loadsim_*.toml"))
MPC = sorted(p.name for p in synthesis_dir().glob("mpc_*.toml"))


@pytest.mark.slow
@pytest.mark.parametrize("name", LOADSIM)
def test_each_loadsim_profile_runs_as_shipped(name, capsys):
    import tomllib

    from pneuforce.control.loadsim import CONTROLLERS

    path = synthesis_dir() / name
    spec = tomllib.loads(path.read_text())["loadsim"]
    assert main(["loadsim", str(path), "--json"]) == 0, capsys.readouterr().err
    s = json.loads(capsys.readouterr().out)
    ran = [c["name"] for c in s["controllers"]]
    assert ran == list(spec.get("controllers", CONTROLLERS))  # every controller it names, none left out
    for c in s["controllers"]:  # a finite surplus force for each, below the valve-saturated worst (5 kN)
        assert 0.0 < c["surplus_rms_N"] < 5e3, c


@pytest.mark.slow
@pytest.mark.parametrize("name", MPC)
def test_each_mpc_scenario_runs_as_shipped(name, capsys):
    path = synthesis_dir() / name
    assert main(["mpc", str(path), "--json"]) == 0, capsys.readouterr().err
    s = json.loads(capsys.readouterr().out)
    assert s["controllers"], s
    for c, m in s["controllers"].items():
        assert m["rms_error_N"] >= 0.0 and m["rms_error_N"] < 1e4, (c, m)


def test_the_sweep_is_left_continuous_where_its_chirp_ends():
    """At ``t = T`` the sweep's derivatives are the chirp's own (the closed form of its acceleration), so a sample
    period ending there does not meet a jump at its end; just after, the held frequency's."""
    import math

    import casadi as ca

    from pneuforce.model.profiles import RodSineSweep

    A, f0, f1, T = 0.005, 0.5, 8.0, 8.0
    m = RodSineSweep(A, f0, f1, T, 0.0, 0.2)
    t, th = ca.SX.sym("t"), ca.SX.sym("th", 6)
    f = ca.Function("f", [t, th], list(m.exprs(t, th)))
    p = [A, f0, f1, T, 0.0, 0.2]
    phi = 2 * math.pi * (f0 * T + 0.5 * (f1 - f0) * T)
    w1, ddphi = 2 * math.pi * f1, 2 * math.pi * (f1 - f0) / T
    a_left = A * (-w1**2 * math.sin(phi) + ddphi * math.cos(phi))
    a_right = A * (-w1**2 * math.sin(phi))
    assert float(f(T, p)[2]) == pytest.approx(a_left, rel=1e-9)
    assert float(f(T + 1e-9, p)[2]) == pytest.approx(a_right, abs=1e-6)
    assert float(f(T, p)[1]) == pytest.approx(A * w1 * math.cos(phi), rel=1e-9)


JOBS = sorted(p.name for p in synthesis_dir().glob("*.toml")
              if not p.name.startswith(("loadsim_", "mpc_")))


@pytest.mark.slow
@pytest.mark.parametrize("name", JOBS)
def test_each_sweep_job_runs_as_shipped(name, tmp_path, capsys):
    """Every case of the job, through the command a user types; a failed case is a bench the grid makes invalid
    (recorded with its ParameterError, the batch going on), never anything else."""
    import pandas as pd

    out = tmp_path / "out"
    assert main(["sweep", str(synthesis_dir() / name), "--out", str(out), "--workers", "2"]) == 0
    capsys.readouterr()
    df = pd.read_parquet(out / "results.parquet")
    from pneuforce.batch.sweep import load_job

    assert len(df) == load_job(synthesis_dir() / name).n_cases
    ok = df["status"] == "ok"
    assert ok.mean() > 0.5 and (df.loc[ok, "K_p"] > 0).all()
    assert df.loc[~ok, "error"].str.startswith("ParameterError").all(), df.loc[~ok, "error"].tolist()


BENCHES = sorted(p.stem for p in models_dir().glob("*.toml") if not p.stem.endswith("_uncertainty"))
SETS = sorted(p.name for p in models_dir().glob("*_uncertainty.toml"))


@pytest.mark.slow
@pytest.mark.parametrize("name", BENCHES)
def test_each_bench_checks_as_a_design(name, capsys):
    """A shipped bench is a design with its own gains: check verifies it on every model, the nonlinear step
    included, and its sampled loop at 1 ms is stable."""
    rc = main(["check", name, "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0, s
    assert s["figures"]["sampled"]["stable"] and s["figures"]["nonlinear"]["overshoot_pct"] >= 0.0


@pytest.mark.slow
@pytest.mark.parametrize("name", SETS)
def test_each_uncertainty_set_runs_as_shipped(name, capsys):
    """The set's own command line (its file's header), at the default sample count, with its worst case."""
    bench = name.removesuffix("_uncertainty.toml")
    assert main(["robust", bench, "--uncertainty", str(models_dir() / name), "--worst-case", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["failed"] == 0 and s["samples"] == 1000
    assert s["worst_case"]["gain_margin_db"]["value"] <= s["nominal"]["gain_margin_db"]
