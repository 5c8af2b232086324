"""The design page in a real browser (headless Chromium through Selenium and the system's chromedriver): it shows
what the API gives for the same gains, answers a changed gain, runs the nonlinear step, saves a bench that loads
back, and answers a bad value in place with the command line's message (docs/studio.md)."""

import json
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pneuforce.analysis.freqresp import bode_data
from pneuforce.app.studio_state import OMEGA, Design, check_value
from pneuforce.model.benchfile import load_bench

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(CHROMIUM is None or DRIVER is None,
                                 reason="no chromium/chromedriver (Debian: apt-get install chromium chromium-driver)")]

#: finds an element by class through the page's shadow roots (Bokeh renders each component in one)
FIND = """
function find(root, cls) {
  const stack = [root];
  while (stack.length) {
    const n = stack.pop();
    if (n.classList && n.classList.contains(cls)) return n;
    if (n.shadowRoot) stack.push(n.shadowRoot);
    for (const c of (n.children || [])) stack.push(c);
  }
  return null;
}
function findAll(root, cls) {
  const out = [], stack = [root];
  while (stack.length) {
    const n = stack.pop();
    if (n.classList && n.classList.contains(cls)) out.push(n);
    if (n.shadowRoot) stack.push(n.shadowRoot);
    for (const c of Array.from(n.children || []).reverse()) stack.push(c);
  }
  return out;
}
function inner(cls, sel) { const e = find(document.body, cls); if (!e) return null;
  return (e.shadowRoot && e.shadowRoot.querySelector(sel)) || e.querySelector(sel); }
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    port = _free_port()
    p = subprocess.Popen([sys.executable, "-m", "pneuforce", "studio", "bertolino2025", "--port", str(port),
                          "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = p.stdout.readline()  # blocks until the server says it listens (or dies)
    assert "Launching server" in line, line
    yield f"http://127.0.0.1:{port}/"
    # stopped as a user stops it (SIGTERM), then killed if a loaded machine keeps it past the grace: how fast the
    # server stops is not what this module tests, and a server left behind would hold its port and its pipe
    p.terminate()
    try:
        p.wait(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    finally:
        p.stdout.close()


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    downloads = tmp_path_factory.mktemp("downloads")
    o = webdriver.ChromeOptions()
    o.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-dev-shm-usage", "--window-size=1400,1800",
              f"--user-data-dir={tmp_path_factory.mktemp('chromium')}"):
        o.add_argument(a)
    o.add_experimental_option("prefs", {"download.default_directory": str(downloads),
                                        "download.prompt_for_download": False})
    d = webdriver.Chrome(service=Service(DRIVER), options=o)
    d.execute_cdp_cmd("Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)})
    d.downloads = downloads
    yield d
    d.quit()


def _until(fn, timeout=60.0):
    """``fn()``'s first truthy value; the page is waited for up to ``timeout`` s (a condition, not a clock race)."""
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(None, timeout, poll_frequency=0.05).until(lambda _: fn())


def _design(d):
    txt = d.execute_script(FIND + "const x = inner('pf-margins', '#pf-margins'); "
                                  "return x ? x.getAttribute('data-design') : null;")
    return json.loads(txt) if txt else None


def _source(d, name, key):
    return d.execute_script(f"return Array.from(Bokeh.documents[0].get_model_by_name('{name}').data['{key}']);")


def _type(d, cls, text):
    """An edit of the input: its text replaced and the browser's ``change`` event fired, as when a user types and
    presses Enter (the spinner's key handling makes Selenium's simulated typing append to the old text)."""
    el = d.execute_script(FIND + f"return inner('{cls}', 'input');")
    d.execute_script("arguments[0].value = arguments[1]; "
                     "arguments[0].dispatchEvent(new Event('change', {bubbles: true}));", el, text)


def _figures_match(page: dict, api: dict, rel=1e-9):
    for model in ("secant", "jacobian"):
        for k, v in api[model]["figures"].items():
            assert page[model][k] == pytest.approx(v, rel=rel), (model, k)


def test_the_page_shows_what_the_api_gives_and_follows_a_gain(server, browser):
    """Load: the margins and the Bode data on the page are :meth:`Design.linear`'s for the bench's gains. Type
    ``K_p = 10``: the page shows the API's margins and Bode data for the new gains (1e-9), and the browser's own
    clock (``performance.now()`` from the change to the redrawn margins) says how long the redraw took."""
    d = browser
    d.get(server)
    page = _until(lambda: _design(d))
    bench = load_bench("bertolino2025")
    api = Design.of(bench).linear()
    _figures_match(page, api)
    assert page["K_p"] == bench.K_p
    d.execute_script(FIND + """window.pfT0 = null; const i = inner('pf-k_p', 'input');
        i.addEventListener('change', () => { window.pfT0 = performance.now(); }, {once: true});""")
    _type(d, "pf-k_p", "10")
    page = _until(lambda: (p := _design(d)) and p["K_p"] == 10.0 and p)
    dt = d.execute_script("return performance.now() - window.pfT0;")
    print(f"gain change to redrawn margins: {dt:.0f} ms (browser clock)")
    new = Design.of(bench)
    new.set_value("K_p", 10.0)
    api = new.linear()
    _figures_match(page, api)
    mag = np.array(_until(lambda: (m := _source(d, "bode-jacobian-L", "mag")) and m[0] != 0 and m))
    np.testing.assert_allclose(mag, api["jacobian"]["L_mag_db"], rtol=1e-9, atol=1e-9)
    from pneuforce.analysis.loop import loop_model

    ref, _ = bode_data(loop_model(bench, "jacobian").with_gains(10.0, bench.K_i).T, OMEGA)
    T = np.array(_source(d, "bode-jacobian-T", "mag"))
    np.testing.assert_allclose(T, ref, rtol=1e-9, atol=1e-9)
    # everything the page loaded came from this server: scripts, stylesheets, icons (nothing from the internet)
    loaded = d.execute_script("return performance.getEntriesByType('resource').map(r => r.name);")
    assert any(u.endswith(".css") or ".css?" in u for u in loaded), loaded
    assert [u for u in loaded if not u.startswith(server)] == []


def test_the_nonlinear_step_runs_from_the_page(server, browser):
    """The step button runs the IDAS step of :meth:`Design.step` with the page's gains: the same trace."""
    d = browser
    d.get(server)
    _until(lambda: _design(d))
    d.execute_script(FIND + "inner('pf-run-step', 'button').click();")
    _until(lambda: d.execute_script(FIND + "return inner('pf-run-status', '#pf-run-done');"))
    F = np.array(_until(lambda: (f := _source(d, "step", "F_e")) and len(f) > 10 and f))
    ref = Design.of(load_bench("bertolino2025")).step(1000.0)
    np.testing.assert_allclose(F, ref["F_e"], rtol=1e-9, atol=1e-6)
    # the overshoot the page states is tune's own figure for the same gains (tune's nonlinear check)
    from pneuforce.control.tuning import verify_nonlinear

    b = load_bench("bertolino2025")
    text = d.execute_script(FIND + "return inner('pf-run-status', '#pf-run-done').textContent;")
    shown = float(re.search(r"overshoot ([0-9.eE+-]+) %", text).group(1))
    assert shown == pytest.approx(verify_nonlinear(b, b.K_p, b.K_i).overshoot_pct, rel=1e-3)


def test_a_saved_bench_loads_back_and_a_bad_value_is_answered_in_place(server, browser, tmp_path):
    """Design to the targets, save the bench: the file loads, carries the page's gains with provenance ``tuned``;
    then a negative C_max shows the bench's own one-line message on the page, and the views stay as they were."""
    d = browser
    d.get(server)
    _until(lambda: _design(d))
    d.execute_script(FIND + "inner('pf-design', 'button').click();")
    api = Design.of(load_bench("bertolino2025"))
    api.design(gm=10.0, pm=60.0)
    page = _until(lambda: (p := _design(d)) and abs(p["K_p"] - api.K_p) < 1e-9 * api.K_p and p)
    d.execute_script(FIND + "inner('pf-save', 'a').click();")  # the link inside the button: callback, then download
    saved = _until(lambda: [p for p in Path(d.downloads).glob("*.toml")])
    out = tmp_path / "tuned.toml"
    shutil.copy(saved[0], out)
    b = load_bench(out)
    assert (b.K_p, b.K_i) == (page["K_p"], page["K_i"]) and b.provenance["K_p"] == "tuned"
    # the bench's parameters are built when their group is chosen: choose the one that holds C_max, as a user does
    # (the select's option picked and its change event fired)
    from pneuforce.app.studio_state import page_groups

    i = next(j for j, (_, keys) in enumerate(page_groups(load_bench("bertolino2025"))) if "C_max" in keys)
    sel = d.execute_script(FIND + "return inner('pf-group', 'select');")
    d.execute_script("arguments[0].selectedIndex = arguments[1]; "
                     "arguments[0].dispatchEvent(new Event('change', {bubbles: true}));", sel, i + 1)
    _until(lambda: d.execute_script(FIND + "return find(document.body, 'pf-p-C_max') !== null;"))
    d.execute_script(FIND + "const e = find(document.body, 'pf-p-C_max'); if (e) e.scrollIntoView();")
    _type(d, "pf-p-C_max", "-1")
    want = check_value(load_bench("bertolino2025"), "C_max", -1.0)
    msg = _until(lambda: d.execute_script(FIND + "const e = find(document.body, 'pf-message'); if (!e) return null; "
                                                 "const r = e.shadowRoot || e; return Array.from(r.children).filter("
                                                 "c => !['STYLE', 'LINK'].includes(c.tagName)).map(c => c.innerText)"
                                                 ".join(' ').trim() || null;"))
    assert want and want in msg.replace("\n", " ")
    assert _design(d)["K_p"] == page["K_p"]


def test_after_a_gain_change_the_step_is_tunes_and_the_export_takes_the_derived_tracking_time(server, browser):
    """Issue 43: type new gains, run the step, export the C. The step's overshoot on the page is tune's figure for
    those gains (verify_nonlinear, its tracking time K_p/K_i) within 0.1 %, and the exported header's T_aw is
    K_p/K_i (computed here), labelled derived, the gains labelled edited."""
    import io
    import zipfile

    from pneuforce.control.tuning import verify_nonlinear

    d = browser
    d.get(server)
    _until(lambda: _design(d))
    _type(d, "pf-k_p", "12")
    _until(lambda: (p := _design(d)) and p["K_p"] == 12.0)
    _type(d, "pf-k_i", "400")
    _until(lambda: (p := _design(d)) and p["K_i"] == 400.0)
    d.execute_script(FIND + "inner('pf-run-step', 'button').click();")
    text = _until(lambda: (t := d.execute_script(
        FIND + "const e = inner('pf-run-status', '#pf-run-done'); return e ? e.textContent : null;")) and
        "overshoot" in t and t)
    shown = float(re.search(r"overshoot ([0-9.eE+-]+) %", text).group(1))
    want = verify_nonlinear(load_bench("bertolino2025"), 12.0, 400.0).overshoot_pct
    assert shown == pytest.approx(want, rel=1e-3)
    for old in Path(d.downloads).glob("*.zip"):
        old.unlink()
    d.execute_script(FIND + "inner('pf-export', 'a').click();")
    z = _until(lambda: [p for p in Path(d.downloads).glob("*.zip") if p.stat().st_size > 0])
    with zipfile.ZipFile(io.BytesIO(z[0].read_bytes())) as f:
        h = f.read("pi/bench_params.h").decode()
    taw = float(re.search(r"#define PF_T_AW (\S+) /\* T_aw \[s\], derived", h).group(1))
    assert taw == pytest.approx(12.0 / 400.0, rel=1e-12)
    assert re.search(r"#define PF_K_P 12\.0 .*edited", h)


def test_a_link_with_two_bad_values_says_both_and_a_refused_value_is_not_shown(server, browser):
    """Issue 46: a permalink with two bad gains reported one; an input kept showing the value it refused."""
    d = browser
    d.get(server + "?K_p=-1&K_i=abc")
    _until(lambda: _design(d))
    msg = _until(lambda: _message(d))
    assert "K_p in the link" in msg and "K_i in the link: 'abc' is not a number" in msg
    page = _design(d)
    bench = load_bench("bertolino2025")
    assert (page["K_p"], page["K_i"]) == (bench.K_p, bench.K_i)  # neither taken
    _type(d, "pf-k_i", "1e12")  # beyond the bench's range for K_i (the input's own bound is only its start, 0)
    _until(lambda: "K_i: " in (_message(d) or ""))
    shown = _until(lambda: (v := d.execute_script(FIND + "return inner('pf-k_i', 'input').value;")) and
                   float(v) != 1e12 and v)
    assert float(shown) == pytest.approx(bench.K_i)


def test_a_port_in_use_is_refused_in_one_line_naming_it():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sk:
        sk.bind(("127.0.0.1", 0))
        sk.listen()
        port = sk.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "pneuforce", "studio", "bertolino2025", "--port", str(port),
                            "--no-browser"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert f"--port {port}: 127.0.0.1:{port} cannot be listened on" in r.stderr and r.stderr.count("\n") == 1


def _message(d):
    """The page's message text (None while there is none)."""
    return d.execute_script(FIND + "const e = find(document.body, 'pf-message'); if (!e) return null; "
                                   "const r = e.shadowRoot || e; return Array.from(r.children).filter("
                                   "c => !['STYLE', 'LINK'].includes(c.tagName)).map(c => c.innerText)"
                                   ".join(' ').trim() || null;")


def test_the_server_stops_on_sigterm_with_a_page_open_and_a_run_going(browser):
    """SIGTERM is a request to the server's event loop to stop, answered as every command answers it (status 143,
    its one line): never an exception raised inside a session's callback, where Bokeh's or Tornado's handlers took it
    for the callback's error and the server went on serving (a test run once saw one outlive its SIGTERM)."""
    port = _free_port()
    p = subprocess.Popen([sys.executable, "-m", "pneuforce", "studio", "bertolino2025", "--port", str(port),
                          "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "Launching server" in p.stdout.readline()
        d = browser
        d.get(f"http://127.0.0.1:{port}/")
        _until(lambda: _design(d))
        d.execute_script(FIND + "inner('pf-run-step', 'button').click();")  # a nonlinear run on its thread
        p.terminate()
        rc = p.wait(timeout=60)
        out = p.stdout.read()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stdout.close()
    assert rc == 143 and "pneuforce studio: stopped (SIGTERM)" in out
