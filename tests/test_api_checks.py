"""The public API refuses bad input with a typed error that names it, never a NaN or a silent clamp."""

import dataclasses

import numpy as np
import pytest

import pneuforce as pf
from pneuforce.analysis.linearize import linearize
from pneuforce.errors import InputError, OperatingPointError, ParameterError


@pytest.mark.parametrize("args, needle", [
    ((float("nan"), 1e5, 9e-8, 0.2), "p_up = nan"),
    ((8e5, float("inf"), 9e-8, 0.2), "p_down = inf"),
    ((8e5, 1e5, 9e-8, 1.5), "b = 1.5"),
    ((8e5, 1e5, -1e-8, 0.2), "C = -1e-08"),
    ((-8e5, 1e5, 9e-8, 0.2), "p_up = -800000.0"),
    ((0.0, 0.0, 9e-8, 0.2), "p_up = p_down = 0 Pa"),
    ((8e5, np.array([1e5, -1.0]), 9e-8, 0.2), "p_down = -1.0"),
])
def test_flow_law_refuses_bad_numbers(args, needle):
    with pytest.raises(ValueError, match=needle.replace("(", r"\(")):
        pf.iso6358_mass_flow(*args)


def test_flow_law_opt_out_and_symbols_are_not_checked():
    import casadi as ca

    pf.iso6358_mass_flow(float("nan"), 1e5, 9e-8, 0.2, check=False)  # unchecked on request: no error
    p = ca.SX.sym("p")
    assert isinstance(pf.iso6358_mass_flow(p, 1e5, 9e-8, 0.2), ca.SX)  # the plant's inner loop


def test_trim_and_linearize_refuse_bad_points(bench):
    with pytest.raises(OperatingPointError, match="force = nan N"):
        pf.trim(bench, float("nan"))
    with pytest.raises(OperatingPointError, match="leaves the stroke"):
        pf.trim(bench, 0.0, x_rod=0.3)
    op = pf.trim(bench, 1000.0, loop="open")
    u = op.u.copy()
    u[op.plant.input_names.index("x_rod")] = 0.3
    with pytest.raises(ValueError, match="x_rod = 0.3 m leaves the stroke"):
        linearize(op.plant, dataclasses.replace(op, u=u))
    x = op.x.copy()
    x[0] = np.nan
    with pytest.raises(ValueError, match="non-finite x"):
        linearize(op.plant, dataclasses.replace(op, x=x))


def test_simulate_checks_before_integrating(bench):
    with pytest.raises(ValueError, match="x_rod = .* m at t = .* s leaves the stroke"):
        pf.simulate(bench, pf.Scenario(pf.Constant(0.0), pf.RodSine(amplitude=0.2, omega=5.0)), 1.0)
    with pytest.raises(ValueError, match="is beyond the 1,000,000 a run holds"):
        pf.simulate(bench, pf.Scenario(), 10.0, dt=1e-6)
    with pytest.raises(ValueError, match="duration = inf"):
        pf.simulate(bench, pf.Scenario(), float("inf"))
    with pytest.raises(ValueError, match="non-finite"):
        pf.simulate(bench, pf.Scenario(pf.Sine(amplitude=float("nan"))), 0.1)


def test_unreachable_setpoint_runs_with_a_warning(bench):
    res = pf.simulate(bench, pf.Scenario(pf.Step(final=50000.0, t_step=0.01)), 0.2)
    (w,) = res.meta["warnings"]
    assert "50000 N" in w and "cannot follow" in w
    assert res["F_e"].max() < pf.stall_force(bench)  # and indeed it does not


def test_bench_values_are_checked_on_replace(bench):
    with pytest.raises(ParameterError, match="P_s = nan"):
        bench.replace(P_s=float("nan"))
    with pytest.raises(ParameterError, match="anti_windup"):
        bench.replace(anti_windup="none")
    with pytest.raises(ParameterError, match="unknown parameter 'Ps'; did you mean 'P_s'"):
        bench.replace(Ps=7e5)


def test_rod_faster_than_the_valve_can_feed_runs_with_a_warning(bench):
    long = bench.replace(L=2.0, x_0=1.1)  # a long stroke, so the motion fits and only the valve limits it
    res = pf.simulate(long, pf.Scenario(pf.Constant(0.0), pf.RodConstantSpeed(speed=0.8, t_start=0.1)), 0.5)
    (w,) = res.meta["warnings"]
    assert "0.8 m/s" in w and "valve can feed" in w


# ---- issue 46: the Python API's doors are the command line's (the same ranges, units and words), each message exact
API_ROWS = [
    ("with_gains-negative", lambda b: pf.loop_model(b).with_gains(-1, 100), ParameterError,
     "K_p = -1.0 is out of range; allowed [0, 100000]"),
    ("with_gains-nan", lambda b: pf.loop_model(b).with_gains(float("nan"), 100), ParameterError,
     "K_p = nan is out of range; allowed [0, 100000]"),
    ("frequency_response-zero", lambda b: __import__("pneuforce.analysis.sinestream", fromlist=["x"])
     .frequency_response(b, omegas=[0, -5, 10], workers=1, progress=False), InputError,
     "omegas = 0.0 rad/s: allowed (0, 1e+06] rad/s"),
    ("Scenario-float-command", lambda b: pf.Scenario(command=1000.0), InputError,
     "Scenario(command=1000.0): a float, not a Signal; e.g. Scenario(command=Constant(1000.0))"),
    ("Scenario-rod-number", lambda b: pf.Scenario(rod=0.01), InputError,
     "Scenario(rod=0.01): a float, not a RodMotion"),
    ("load_bench-None", lambda b: pf.load_bench(None), ParameterError,
     "bench = None: a NoneType; give a shipped bench's name"),
    ("simulate-negative-duration-string", lambda b: pf.simulate(b, pf.Scenario(), "-1 s"), InputError,
     "duration = '-1 s': allowed (0, 3600] s"),
    ("simulate-negative-duration", lambda b: pf.simulate(b, pf.Scenario(), -1.0), InputError,
     "duration = -1.0 s: allowed (0, 3600] s"),
    ("simulate-wrong-unit", lambda b: pf.simulate(b, pf.Scenario(), "1 kg"), InputError,
     "duration = '1 kg': unit 'kg' is not a unit of s"),
    ("trim-wrong-unit", lambda b: pf.trim(b, "1 kg"), OperatingPointError,
     "force = '1 kg': unit 'kg' is not a unit of N"),
    ("trim-nan-string", lambda b: pf.trim(b, "nan N"), OperatingPointError, "force = 'nan N'"),
]


@pytest.mark.parametrize("name", [r[0] for r in API_ROWS])
def test_the_api_refuses_as_the_command_line_does(bench, name):
    _, call, kind, message = next(r for r in API_ROWS if r[0] == name)
    with pytest.raises(kind) as exc:
        call(bench)
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


def test_the_api_takes_the_unit_strings_the_command_line_takes(bench):
    """The same quantity as a number in its unit and as a unit string gives the same result."""
    a = pf.trim(bench, "1 kN")
    b = pf.trim(bench, 1000.0)
    np.testing.assert_array_equal(a.x, b.x)
    s1 = pf.simulate(bench, pf.Scenario(pf.Step(final=1000.0, t_step=0.01)), "50 ms")
    s2 = pf.simulate(bench, pf.Scenario(pf.Step(final=1000.0, t_step=0.01)), 0.05)
    np.testing.assert_array_equal(s1["F_e"], s2["F_e"])
    lm = pf.loop_model(bench).with_gains("12", "400 1/s")
    assert (lm.bench.K_p, lm.bench.K_i) == (12.0, 400.0)
