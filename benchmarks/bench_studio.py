"""Benchmark: the design page's first paint and gain changes, by the browser's own clock (docs/studio.md D3).

1. The server's share of a gain change: ``Design.linear`` (the two models' margins, crossovers, bandwidth, Ms and
   200-point Bode data of L and T) against the same figures from python-control (``stability_margins``,
   ``bandwidth``, ``frequency_response``) on the same two loops, median of 21.
2. ``pneuforce studio`` in a subprocess and headless Chromium (Debian's chromium and chromedriver through
   Selenium): the page's numbers on screen after the request (``first paint``), seen by Selenium's poll from the
   moment it is asked to load the page, and by the page's own clock from the navigation's start to the first
   animation frame after the margins are on the page (a script put in the page before its own, checking every
   frame; how long after Selenium was asked the navigation began is printed too); once the page has settled (the
   linear views it asks for again once on screen are shown: docs/studio.md D3), six gain changes, each timed two
   ways from the input's ``change`` event (``performance.now()``): to the moment Selenium's poll (every 50 ms, a
   script walking the page) sees the new margins, and to the first animation frame after the margins show the new
   gain and all four Bode sources hold new data, checked every frame in the page itself. Three fresh servers and
   browsers.

Run: python benchmarks/bench_studio.py [--immediate]   (needs chromium and chromedriver on PATH; ``--immediate``: the
first change sent as soon as the numbers show, racing the page's second views)
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import machine, median_time

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))


def server_share() -> None:
    import control
    import numpy as np

    from pneuforce.analysis.loop import loop_model
    from pneuforce.app.studio_state import OMEGA, Design
    from pneuforce.model.benchfile import load_bench

    bench = load_bench("bertolino2025")
    d = Design.of(bench)
    gains = iter(np.linspace(5.0, 15.0, 10_000))

    def ours():
        d.set_value("K_p", float(next(gains)))
        return d.linear()

    def peer():
        out = {}
        for model in ("secant", "jacobian"):
            lm = loop_model(bench, model).with_gains(d.K_p, d.K_i)
            out[model] = (control.stability_margins(lm.L), control.bandwidth(lm.T),
                          control.frequency_response(lm.L, OMEGA), control.frequency_response(lm.T, OMEGA))
        return out

    t_ours, _ = median_time(ours, repeat=21)
    t_peer, _ = median_time(peer, repeat=21)
    print(f"a gain change on the server: Design.linear {t_ours * 1e3:.1f} ms, python-control on the same loops "
          f"{t_peer * 1e3:.1f} ms (ratio {t_peer / t_ours:.2f}x)")


#: the page's own clock: from the input's ``change`` event to the first animation frame after the margins show the
#: new K_p and each of the four Bode sources holds new data (the frame that paints them), checked every frame
#: (16.7 ms) in the page; no round trip to Selenium in the figure
WATCH = """
window.pfT = null; window.pfT0 = null;
const target = arguments[0], input = inner('pf-k_p', 'input'), pane = find(document.body, 'pf-margins');
const srcs = ['secant', 'jacobian'].flatMap(m => ['L', 'T'].map(p => Bokeh.documents[0].get_model_by_name(
  'bode-' + m + '-' + p)));
const before = srcs.map(s => s.data['mag']);
input.addEventListener('change', () => {
  window.pfT0 = performance.now();
  const tick = () => {
    const x = (pane.shadowRoot && pane.shadowRoot.querySelector('#pf-margins')) || pane.querySelector('#pf-margins');
    const q = x && x.getAttribute('data-design');
    if (q && JSON.parse(q).K_p === target && srcs.every((s, k) => s.data['mag'] !== before[k]))
      requestAnimationFrame(() => { window.pfT = performance.now() - window.pfT0; });
    else requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
}, {once: true});
"""


#: put in the page before its own scripts: the page's clock (from the navigation's start) at the first animation frame
#: after the margins are on the page, checked every frame
PAINTED = """
window.pfPainted = null;
const pfTick = () => {
  const x = document.body && inner('pf-margins', '#pf-margins');
  if (x && x.getAttribute('data-design')) requestAnimationFrame(() => { window.pfPainted = performance.now(); });
  else requestAnimationFrame(pfTick);
};
requestAnimationFrame(pfTick);
"""

#: ``--immediate``: the first change sent as soon as the numbers show, while the page still takes its second views
IMMEDIATE = "--immediate" in sys.argv


def page_once() -> tuple[float, list[float], list[float], float, float, float]:
    import test_studio as T
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    port = T._free_port()
    p = subprocess.Popen([sys.executable, "-m", "pneuforce", "studio", "bertolino2025", "--port", str(port),
                          "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    p.stdout.readline()  # the server listens
    o = webdriver.ChromeOptions()
    o.binary_location = T.CHROMIUM
    profile = tempfile.mkdtemp()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-dev-shm-usage",
              "--window-size=1400,1800", f"--user-data-dir={profile}"):
        o.add_argument(a)
    d = webdriver.Chrome(service=Service(T.DRIVER), options=o)
    d.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": T.FIND + PAINTED})
    try:
        t0, epoch0 = time.perf_counter(), time.time()
        d.get(f"http://127.0.0.1:{port}/")
        T._until(lambda: T._design(d))
        first = time.perf_counter() - t0
        page_first = T._until(lambda: d.execute_script("return window.pfPainted;")) / 1e3
        driver = d.execute_script("return performance.timeOrigin;") / 1e3 - epoch0
        if not IMMEDIATE:
            # the page settled: the views it asks for again once on screen (revision 2, docs/studio.md D3) shown
            T._until(lambda: d.execute_script(T.FIND + "const x = inner('pf-margins', '#pf-margins'); "
                                              "return x && Number(x.getAttribute('data-revision')) >= 2;"))
        settled = time.perf_counter() - t0 - first
        changes, painted = [], []
        for kp in (10.0, 11.0, 12.0, 13.0, 14.0, 15.0):
            d.execute_script(T.FIND + WATCH, kp)
            T._type(d, "pf-k_p", f"{kp:g}")
            T._until(lambda kp=kp: (q := T._design(d)) and q["K_p"] == kp and q)
            changes.append(d.execute_script("return performance.now() - window.pfT0;"))
            painted.append(T._until(lambda: d.execute_script("return window.pfT;")))
        return first, changes, painted, settled, page_first, driver
    finally:
        d.quit()
        p.terminate()
        p.wait(timeout=30)
        shutil.rmtree(profile, ignore_errors=True)


def main() -> None:
    print(machine())
    server_share()
    runs = [page_once() for _ in range(3)]
    firsts = [r[0] for r in runs]
    for label, k in (("Selenium's poll (50 ms) sees the margins", 1), ("the page paints margins and Bode", 2)):
        first_change = [r[k][0] for r in runs]
        later = [c for r in runs for c in r[k][1:]]
        print(f"{label}: first gain change median {statistics.median(first_change):.0f} ms (runs "
              f"{', '.join(f'{t:.0f}' for t in first_change)}); later changes median {statistics.median(later):.0f} "
              f"ms, largest {max(later):.0f} ms ({len(later)} changes)")
    page_firsts, drivers = [r[4] for r in runs], [r[5] for r in runs]
    print(f"first paint by the page's own clock (the navigation's start to the frame after the margins are on the "
          f"page): median {statistics.median(page_firsts):.2f} s (runs {', '.join(f'{t:.2f}' for t in page_firsts)}); "
          f"the navigation began {', '.join(f'{t * 1e3:.0f}' for t in drivers)} ms after Selenium was asked for it")
    print(f"first paint (the page's numbers after the request): median {statistics.median(firsts):.2f} s "
          f"(runs {', '.join(f'{t:.2f}' for t in firsts)}); settled (its second views shown) "
          f"{', '.join(f'{r[3] * 1e3:.0f}' for r in runs)} ms later" + (" (not waited for: --immediate)" if IMMEDIATE
                                                                          else ""))


if __name__ == "__main__":
    main()
