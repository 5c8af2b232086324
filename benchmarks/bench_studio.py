"""Benchmark: the design page's first paint and gain changes, by the browser's own clock (docs/studio.md D3).

1. The server's share of a gain change: ``Design.linear`` (the two models' margins, crossovers, bandwidth, Ms and
   200-point Bode data of L and T) against the same figures from python-control (``stability_margins``,
   ``bandwidth``, ``frequency_response``) on the same two loops, median of 21.
2. ``pneuforce studio`` in a subprocess and headless Chromium (Debian's chromium and chromedriver through
   Selenium): the page's numbers on screen after the request (``first paint``), then six gain changes, each from the
   input's ``change`` event to the redrawn margins (``performance.now()``); three fresh servers and browsers.

Run: python benchmarks/bench_studio.py   (needs chromium and chromedriver on PATH)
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


def page_once() -> tuple[float, list[float]]:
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
    try:
        t0 = time.perf_counter()
        d.get(f"http://127.0.0.1:{port}/")
        T._until(lambda: T._design(d))
        first = time.perf_counter() - t0
        changes = []
        for kp in (10.0, 11.0, 12.0, 13.0, 14.0, 15.0):
            d.execute_script(T.FIND + """window.pfT0 = null; const i = inner('pf-k_p', 'input');
                i.addEventListener('change', () => { window.pfT0 = performance.now(); }, {once: true});""")
            T._type(d, "pf-k_p", f"{kp:g}")
            T._until(lambda kp=kp: (q := T._design(d)) and q["K_p"] == kp and q)
            changes.append(d.execute_script("return performance.now() - window.pfT0;"))
        return first, changes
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
    first_change = [r[1][0] for r in runs]
    later = [c for r in runs for c in r[1][1:]]
    print(f"first paint (the page's numbers after the request): median {statistics.median(firsts):.2f} s "
          f"(runs {', '.join(f'{t:.2f}' for t in firsts)})")
    print(f"first gain change: median {statistics.median(first_change):.0f} ms (runs "
          f"{', '.join(f'{t:.0f}' for t in first_change)}); later changes: median {statistics.median(later):.0f} ms, "
          f"largest {max(later):.0f} ms ({len(later)} changes)")


if __name__ == "__main__":
    main()
