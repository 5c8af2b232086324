"""Property-based tests of the public API's doors and of the spec files (issue 46): any input either gives a result
that passes the toolkit's own sanity checks or one of the toolkit's typed errors, within 5 s (hypothesis's
deadline); never a dependency's traceback, a hang or a NaN in a result. Derandomised (tests/conftest.py), so each
run tries the same inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pneuforce as pf
from pneuforce.errors import PneuforceError

SETTINGS = settings(max_examples=60, deadline=5000, suppress_health_check=[HealthCheck.too_slow,
                                                                            HealthCheck.function_scoped_fixture])

#: numbers as a user may type them: ordinary, huge, tiny, signed zero, infinities and NaN
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**9, 10**9),
                    st.sampled_from([0.0, -0.0, 1e-300, 1e300, float("nan"), float("inf")]))
#: unit strings, well- and ill-formed
units = st.sampled_from(["", " N", " kN", " s", " ms", " bar", " kg", " %", " rad/s", " Hz", " m", " mm", "  ", " nan"])
quantities = st.one_of(numbers, st.builds(lambda x, u: f"{x}{u}", numbers, units), st.text(max_size=12))


@pytest.fixture(scope="module")
def b():
    return pf.load_bench("bertolino2025")


@SETTINGS
@given(force=quantities, x_rod=quantities)
def test_trim_gives_an_equilibrium_or_says_why(b, force, x_rod):
    try:
        op = pf.trim(b, force, x_rod)
    except PneuforceError:
        return
    assert op.is_equilibrium and np.all(np.isfinite(op.x)) and np.all(np.isfinite(op.z))


@SETTINGS
@given(kp=quantities, ki=quantities)
def test_with_gains_gives_finite_margins_or_says_why(b, kp, ki):
    try:
        lm = pf.loop_model(b).with_gains(kp, ki)
    except PneuforceError:
        return
    m = pf.loop_margins(lm.L).to_dict()
    assert not any(math.isnan(v) for k, v in m.items() if k in ("gain_margin_db", "phase_margin_deg")), m


@SETTINGS
@given(duration=quantities, dt=st.one_of(st.none(), quantities))
def test_the_output_grid_door(duration, dt):
    from pneuforce.analysis.simcheck import output_grid

    try:
        t = output_grid(None, duration, dt)
    except PneuforceError:
        return
    assert t.ndim == 1 and t.size >= 2 and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)


@SETTINGS
@given(command=st.one_of(numbers, st.text(max_size=5), st.none(), st.builds(pf.Constant, st.floats(-1e4, 1e4))),
       rod=st.one_of(numbers, st.none(), st.just(pf.RodStill())))
def test_a_scenario_is_made_of_signals_or_says_which_is_not(command, rod):
    try:
        sc = pf.Scenario(command, rod)
    except PneuforceError:
        return
    assert np.all(np.isfinite(sc.params()))


@SETTINGS
@given(omegas=st.lists(quantities, max_size=4))
def test_the_frequencies_door(omegas):
    from pneuforce.analysis.sinestream.response import _omegas

    try:
        w = _omegas(omegas)
    except PneuforceError:
        return
    assert w.size >= 1 and np.all(np.isfinite(w)) and np.all(w > 0)


def toml(v) -> str:
    """A generated value as TOML: a string quoted, a non-finite number as a string (TOML's own inf/nan would be
    taken as numbers), a number as it is."""
    return f"{v!r}".replace("'", '"') if isinstance(v, str) else (f'"{v}"' if not math.isfinite(v) else f"{v}")


spreads = st.one_of(quantities, st.builds(lambda x: f"{x} %", numbers))
dists = st.sampled_from(["interval", "normal", "lognormal", "uniform", "gaussian", ""])


@SETTINGS
@given(dist=dists, a=spreads, lo=quantities, hi=quantities, force=quantities,
       choice=st.lists(quantities, min_size=0, max_size=3))
def test_an_uncertainty_set_is_whole_or_refused_before_sampling(b, tmp_path_factory, dist, a, lo, hi, force, choice):
    from pneuforce.model.params import SPEC_BY_NAME
    from pneuforce.model.uncertainty import load_uncertainty

    key = {"interval": "spread", "normal": "std", "lognormal": "std"}.get(dist)
    entry = f"{key} = {toml(a)}" if key else f"low = {toml(lo)}, high = {toml(hi)}"
    text = f'force = {toml(force)}\n[parameters]\nC_max = {{ dist = "{dist}", {entry} }}\n'
    if choice:
        text += "[choices]\nL_line = [" + ", ".join(toml(c) for c in choice) + "]\n"
    p = tmp_path_factory.mktemp("u") / "u.toml"
    p.write_text(text)
    try:
        unc = load_uncertainty(p, b)
    except PneuforceError:
        return
    for name, (x0, x1) in unc.box().items():  # the set as taken: every box inside the bench's range
        assert SPEC_BY_NAME[name].contains(x0) and SPEC_BY_NAME[name].contains(x1)
    assert math.isfinite(unc.force)
    for s in unc.sample(5):
        b.replace(**s)  # every draw a bench the bench file would take


@SETTINGS
@given(duration=quantities, t_step=quantities, final=quantities)
def test_an_mpc_spec_is_read_whole_or_refused(tmp_path_factory, duration, t_step, final):
    from pneuforce.control.mpc_runner import load_mpc_spec

    p = tmp_path_factory.mktemp("m") / "m.toml"
    p.write_text(f'[mpc]\nbench = "bertolino2025"\n[scenario]\nduration = {toml(duration)}\n[scenario.setpoint]\n'
                 f'kind = "step"\nfinal = {toml(final)}\nt_step = {toml(t_step)}\n[scenario.rod]\nkind = "still"\n')
    try:
        sc = load_mpc_spec(p)
    except PneuforceError:
        return
    assert 0 < sc.duration and np.isfinite(sc.duration) and sc.setpoint.t_step < sc.duration or sc.setpoint.t_step == 0
    assert np.all(np.isfinite(sc.setpoint.params()))
