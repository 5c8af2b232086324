"""``pneuforce studio``: the design page, a Panel application on the local machine (docs/studio.md).

Panel (on Bokeh) is the page's library: the scientific-Python stack's own way to put widgets and live plots on a
server-side Python session, so every view is a call of the toolkit's API in the same process (no second
implementation in JavaScript, nothing fetched from the internet: Panel and Bokeh serve their own scripts).
What the page computes is :class:`~pneuforce.app.studio_state.Design`'s; this module lays it out and wires it:

* the bench's parameters in the bench file's groups, each with its unit and provenance, and the PI's gains;
* a design panel (GM, PM, Ms, crossover targets) that calls the tuner;
* live: the Bode plots of the loop and the closed loop (secant and Jacobian) and their margins, redrawn on every
  change;
* on request, with a progress bar and a stop button: the nonlinear step on IDAS, Fig. 6 by sine-stream at a few
  frequencies, the 20 mm / 1 Hz load simulation with and without the flow feedforward;
* the bench file with the new gains, the exported C as a zip, and a permalink (the gains and targets in the URL);
* a value the bench refuses is answered in place with the command line's one-line message.
"""

from __future__ import annotations

import functools
import json
import threading

import numpy as np

from ..analysis.margins import PAPER_FIGURES
from ..errors import InputError, PneuforceError, Terminated
from ..model.params import SPEC_BY_NAME
from .studio_state import OMEGA, Design, page_groups

__all__ = ["make_app", "serve", "SINE_OMEGAS"]

#: the sine-stream's frequencies on request [rad/s]
SINE_OMEGAS = (5.0, 20.0, 50.0, 150.0)
_COLORS = {"secant": "#1f77b4", "jacobian": "#d62728"}


def _label(key: str, bench) -> str:
    spec = SPEC_BY_NAME.get(key)
    unit = f" [{spec.unit_text.strip()}]" if spec is not None and spec.unit_text.strip() else ""
    return f"{key}{unit} ({bench.provenance.get(key, 'unspecified')})"


def _bode_figure(title: str, y_label: str):
    from bokeh.plotting import figure

    f = figure(title=title, x_axis_type="log", height=260, sizing_mode="stretch_width", x_axis_label="omega [rad/s]",
               y_axis_label=y_label, tools="pan,wheel_zoom,box_zoom,reset,save")
    return f


@functools.cache
def _live_input_class(pn):
    """A number input whose edit reaches the server's handler at once. Panel holds a change that comes from the
    browser for 50 ms (``Reactive._debounce``) to gather the several properties one edit can send; an edited
    number sends one, its ``value``, and the 50 ms were a fifth of a gain change's round trip (docs/studio.md D3).
    Panel's own hook for that is the class's ``_priority_changes``, hence a subclass (made once, Panel imported
    lazily)."""

    class LiveFloatInput(pn.widgets.FloatInput):
        _priority_changes = ["value"]

    return LiveFloatInput


def _live_input(pn, **kw):
    return _live_input_class(pn)(**kw)


class Studio:
    """One page's widgets and its design state (one per browser session)."""

    def __init__(self, bench_name: str):
        import panel as pn
        from bokeh.models import ColumnDataSource

        self.pn = pn
        self.state = Design.open(bench_name)  # a bench, or a PI design file (docs/design.md)
        b = self.state.bench
        self.message = pn.pane.Alert("", alert_type="danger", visible=False, css_classes=["pf-message"])
        self.gains = {k: _live_input(pn, name=_label(k, b), value=float(getattr(self.state, k)), start=0.0,
                                     css_classes=[f"pf-{k.lower()}"]) for k in ("K_p", "K_i")}
        self.params = {}
        # the bench's parameters: each group's inputs built when its card is first opened (sixty inputs were most of
        # the page's first paint; docs/studio.md D3)
        self._groups = page_groups(b)
        for k, w in self.gains.items():
            w.param.watch(lambda ev, key=k: self._set(key, ev.new, ev), "value")
        t0 = self.state.targets  # a design's requirements, or the defaults
        self.targets = {"gm": pn.widgets.FloatInput(name="GM >= [dB]", value=t0.get("gm"), css_classes=["pf-gm"]),
                        "pm": pn.widgets.FloatInput(name="PM >= [deg]", value=t0.get("pm"), css_classes=["pf-pm"]),
                        "ms": pn.widgets.FloatInput(name="Ms <= (optional)", value=t0.get("ms"), css_classes=["pf-ms"]),
                        "crossover": pn.widgets.FloatInput(name="crossover [rad/s] (optional)",
                                                           value=t0.get("crossover"), css_classes=["pf-crossover"])}
        self.design_button = pn.widgets.Button(name="Design the PI", button_type="primary", css_classes=["pf-design"])
        self.design_button.on_click(self._design)
        self.margins = pn.pane.HTML("", css_classes=["pf-margins"], sizing_mode="stretch_width")
        self.sources = {(m, part): ColumnDataSource({"w": OMEGA, "mag": OMEGA * 0, "ph": OMEGA * 0},
                                                    name=f"bode-{m}-{part}")
                        for m in ("secant", "jacobian") for part in ("L", "T")}
        figs = []
        for part, title in (("L", "loop L = C D P"), ("T", "closed loop F_e/F_set")):
            fm, fp = _bode_figure(f"{title}: gain", "dB"), _bode_figure(f"{title}: phase", "deg")
            for m in ("secant", "jacobian"):
                src = self.sources[(m, part)]
                fm.line("w", "mag", source=src, color=_COLORS[m], legend_label=m)
                fp.line("w", "ph", source=src, color=_COLORS[m], legend_label=m)
            figs += [fm, fp]
        from bokeh.layouts import gridplot

        # one grid, one toolbar for the four: a toolbar a figure was a fifth of the page's first paint
        grid = gridplot([[f] for f in figs], merge_tools=True, toolbar_location="right", sizing_mode="stretch_width")
        self.bode = pn.Column(pn.pane.Bokeh(grid, sizing_mode="stretch_width"), sizing_mode="stretch_width")
        self._build_runs(ColumnDataSource)
        # one group's inputs at a time, chosen by name: a card per group (Panel's Accordion) was 41 of the page's
        # 254 Bokeh models, each built, sent and laid out in the first paint (docs/studio.md D3)
        self.group = pn.widgets.Select(name="group", options={"(choose a group)": -1, **{
            f"{g} ({len(keys)})": i for i, (g, keys) in enumerate(self._groups)}}, value=-1, css_classes=["pf-group"])
        self.group_inputs = pn.Column(sizing_mode="stretch_width", css_classes=["pf-group-inputs"])
        self.group.param.watch(self._open_group, "value")
        self.download_bench = pn.widgets.FileDownload(callback=self._bench_file, filename=f"{b.name}_tuned.toml",
                                                      label="Save bench (TOML)", css_classes=["pf-save"])
        self.download_c = pn.widgets.FileDownload(callback=self._c_zip, filename=f"{b.name}_pi_c.zip",
                                                  label="Export C (zip)", css_classes=["pf-export"])
        self.download_design = pn.widgets.FileDownload(callback=self._design_file, filename=f"{b.name}_design.toml",
                                                       label="Save design (TOML)", css_classes=["pf-save-design"])
        self.permalink = pn.pane.HTML("", css_classes=["pf-permalink"])
        self.sidebar = [pn.pane.Markdown(f"**{b.name}**: {b.title}" if getattr(b, "title", "") else f"**{b.name}**"),
                        pn.pane.Markdown("### PI gains"), *self.gains.values(),
                        pn.pane.Markdown("### Design to targets"), *self.targets.values(), self.design_button,
                        pn.pane.Markdown("### Bench parameters"), self.group, self.group_inputs,
                        self.download_bench, self.download_design, self.download_c, self.permalink]
        self.main = [self.message, self.margins, self.bode, self.runs]
        self.refresh()

    def _open_group(self, ev) -> None:
        """Show the inputs of the group just chosen, built the first time with the design's current values."""
        if ev.new is None or ev.new < 0:
            self.group_inputs.objects = []
            return
        pn, b = self.pn, self.state.bench
        ws = []
        for k in self._groups[ev.new][1]:
            if k not in self.params:
                w = _live_input(pn, name=_label(k, b), value=float(getattr(b, k)), css_classes=[f"pf-p-{k}"])
                w.param.watch(lambda e, key=k: self._set(key, e.new, e), "value")
                self.params[k] = w
            ws.append(self.params[k])
        self.group_inputs.objects = ws

    # ------------------------------------------------------------------------------------------ changes
    def _set(self, key, value, ev=None):
        if value is None or getattr(self, "_reverting", False):
            return
        try:
            self.state.set_value(key, float(value))
        except (PneuforceError, ValueError) as exc:
            self._say(f"{key}: {exc}")
            self._revert(key)
            return
        self.refresh()

    def _revert(self, key) -> None:
        """The input of ``key`` back to the value in force (a refused value is said, not shown as if taken)."""
        w = self.gains.get(key) or self.params.get(key)
        if w is None:
            return
        self._reverting = True
        try:
            w.value = float(getattr(self.state, key) if key in self.gains else getattr(self.state.bench, key))
        finally:
            self._reverting = False

    def _say(self, text: str) -> None:
        self.message.object = text
        self.message.visible = bool(text)

    def _design(self, _event=None):
        t = {k: w.value for k, w in self.targets.items()}
        try:
            self.state.design(**t)
        except (PneuforceError, ValueError) as exc:
            self._say(f"design: {exc}")
            return
        for k in ("K_p", "K_i"):  # the widgets follow without a second computation
            w = self.gains[k]
            w.param.update(value=float(getattr(self.state, k)))
        self.refresh()

    def refresh(self) -> None:
        """Every linear view from :meth:`Design.linear` (the API's margins and Bode data), sent to the browser as one
        batch of changes."""
        try:
            views = self.state.linear()
        except (PneuforceError, ValueError) as exc:
            self._say(str(exc))
            return
        with self.pn.io.hold():
            self._show(views)

    def rehearse(self) -> None:
        """Once the page is on screen, the margins' and the link's text sent again as they are (the same values, a
        new revision number): the first update of a pane's text in a session makes Bokeh walk every model of the
        document on the server (about 50 ms), which the user's first gain change then no longer pays. The plots'
        data are not sent again: their redraw in the browser was what a change made just after the page appeared
        waited for (docs/studio.md D3)."""
        if getattr(self, "_views", None) is not None:
            self._show(self._views, texts_only=True)

    def _show(self, views: dict, texts_only: bool = False) -> None:
        self._revision = getattr(self, "_revision", 0) + 1
        self._views = views
        if not texts_only:  # a message shown since (a bad gain in the link) stays through the rehearsal
            self._say("")
        for m, v in ({} if texts_only else views).items():
            self.sources[(m, "L")].data = {"w": OMEGA, "mag": v["L_mag_db"], "ph": v["L_phase_deg"]}
            self.sources[(m, "T")].data = {"w": OMEGA, "mag": v["T_mag_db"], "ph": v["T_phase_deg"]}
        figures = {m: {k: float(x) for k, x in v["figures"].items()} for m, v in views.items()}
        judged = self.state.judge(figures)  # the targets on both models, the worse named
        data = {**figures, "K_p": self.state.K_p, "K_i": self.state.K_i, "targets": judged}
        names = {"gm": ("GM", "dB", ">="), "pm": ("PM", "deg", ">="), "ms": ("Ms", "", "<=")}
        verdict = "; ".join(f"{names[j['target']][0]} {names[j['target']][2]} {j['limit']:g} {names[j['target']][1]}: "
                            f"{'met' if j['met'] else 'MISSED'} (worst {j['value']:.4g} on the {j['model']} model)"
                            for j in judged)
        rows = "".join(
            f"<tr><td>{m}</td><td>{f['gain_margin_db']:.3f}</td><td>{f['phase_margin_deg']:.3f}</td>"
            f"<td>{f['gain_crossover_rad_s']:.4g}</td><td>{f['phase_crossover_rad_s']:.4g}</td>"
            f"<td>{f['bandwidth_hz']:.3f}</td><td>{f['ms']:.3f}</td></tr>" for m, f in figures.items())
        P = PAPER_FIGURES  # the paper's own figures for its gains (Section V), beside the page's
        rows += (f"<tr><td>paper (its gains)</td><td>{P['gain_margin_db']:g}</td><td>{P['phase_margin_deg']:g}</td>"
                 f"<td>{P['gain_crossover_rad_s']:g}</td><td>{P['phase_crossover_rad_s']:g}</td>"
                 f"<td>{P['bandwidth_hz']:g}</td><td></td></tr>")
        self.margins.object = (
            f"<div id='pf-margins' data-revision='{self._revision}' data-design='{json.dumps(data)}'><table>"
            "<tr><th>model</th><th>GM [dB]</th>"
            "<th>PM [deg]</th><th>gain crossover [rad/s]</th><th>phase crossover [rad/s]</th><th>bandwidth [Hz]</th>"
            f"<th>Ms</th></tr>{rows}</table><p>K_p = {self.state.K_p:.6g} V/V, K_i = {self.state.K_i:.6g} 1/s</p>"
            f"<p class='pf-verdict'>targets: {verdict or 'none'}</p></div>")
        q = "&".join(f"{k}={getattr(self.state, k)!r}" for k in ("K_p", "K_i"))
        self.permalink.object = (f"<a class='pf-link' data-revision='{self._revision}' href='?{q}'>permalink of this "
                                 "design</a>")

    # ------------------------------------------------------------------------------------------ runs
    def _build_runs(self, ColumnDataSource):
        pn = self.pn
        self.step_source = ColumnDataSource({"t": [], "F_set": [], "F_e": []}, name="step")
        self.sine_source = ColumnDataSource({"w": [], "mag": [], "jac": []}, name="sine")
        self.ls_source = ColumnDataSource({"t": [], "pi": [], "ff": []}, name="loadsim")
        self.step_size = pn.widgets.FloatInput(name="step [N]", value=1000.0, css_classes=["pf-step-size"])
        self.run_step = pn.widgets.Button(name="Run the nonlinear step", css_classes=["pf-run-step"])
        self.run_sine = pn.widgets.Button(name="Run Fig. 6 (sine-stream)", css_classes=["pf-run-sine"])
        self.run_ls = pn.widgets.Button(name="Run the load simulation", css_classes=["pf-run-loadsim"])
        self.stop = pn.widgets.Button(name="Stop", button_type="warning", disabled=True, css_classes=["pf-stop"])
        self.progress = pn.indicators.Progress(value=0, max=100, visible=False, sizing_mode="stretch_width")
        self.run_status = pn.pane.HTML("", css_classes=["pf-run-status"])
        self._cancel = threading.Event()
        self.run_step.on_click(lambda e: self._start(self._do_step))
        self.run_sine.on_click(lambda e: self._start(self._do_sine))
        self.run_ls.on_click(lambda e: self._start(self._do_loadsim))
        self.stop.on_click(lambda e: self._cancel.set())
        self.run_plots = pn.Column(sizing_mode="stretch_width")  # each run's figure added at its first run
        self._plotted: set = set()
        self.runs = pn.Column(pn.Row(self.step_size, self.run_step, self.run_sine, self.run_ls, self.stop),
                              self.progress, self.run_status, self.run_plots, sizing_mode="stretch_width")

    def _plot(self, kind: str) -> None:
        """The figure of one kind of run, made and shown the first time that run has results (three figures
        the page does not need at first were a third of its first paint)."""
        if kind in self._plotted:
            return
        from bokeh.plotting import figure

        self._plotted.add(kind)
        if kind == "step":
            f = figure(title="nonlinear step (IDAS)", height=260, sizing_mode="stretch_width", x_axis_label="t [s]",
                       y_axis_label="force [N]")
            f.line("t", "F_set", source=self.step_source, color="black", line_dash="dashed", legend_label="F_set")
            f.line("t", "F_e", source=self.step_source, color="#d62728", legend_label="F_e")
        elif kind == "sine":
            f = figure(title="Fig. 6: sine-stream (dots) against the Jacobian (line)", x_axis_type="log", height=260,
                       sizing_mode="stretch_width", x_axis_label="omega [rad/s]", y_axis_label="dB")
            f.scatter("w", "mag", source=self.sine_source, size=8, color="black")
            f.line("w", "jac", source=self.sine_source, color="#d62728")
        else:
            f = figure(title="load simulation, 20 mm / 1 Hz: surplus force F_e - F_set", height=260,
                       sizing_mode="stretch_width", x_axis_label="t [s]", y_axis_label="N")
            f.line("t", "pi", source=self.ls_source, color="#7f7f7f", legend_label="PI")
            f.line("t", "ff", source=self.ls_source, color="#2ca02c", legend_label="PI + flow feedforward")
        self.run_plots.append(self.pn.pane.Bokeh(f, sizing_mode="stretch_width"))

    def _show_run(self, kind: str, source, data: dict) -> None:
        self._plot(kind)
        source.data = data

    def _start(self, job):
        self._cancel.clear()
        self.run_step.disabled = self.run_sine.disabled = self.run_ls.disabled = True
        self.stop.disabled = False
        self.progress.visible, self.progress.value = True, 0
        self._doc = self.pn.state.curdoc  # the session's document: the worker thread changes it through it

        def work():
            try:
                msg = job()
            except (PneuforceError, ValueError, RuntimeError) as exc:
                msg = f"stopped: {exc}"
            self._push(lambda: self._finish(msg))

        threading.Thread(target=work, daemon=True).start()

    def _finish(self, msg):
        self.run_status.object = f"<span id='pf-run-done'>{msg}</span>"
        self.run_step.disabled = self.run_sine.disabled = self.run_ls.disabled = False
        self.stop.disabled = True
        self.progress.visible = False

    def _do_step(self) -> str:
        import time

        tic = time.perf_counter()
        r = self.state.step(float(self.step_size.value or 1000.0))
        curves = {k: r[k].tolist() for k in ("t", "F_set", "F_e")}
        self._push(lambda: self._show_run("step", self.step_source, curves))
        return f"step of {self.step_size.value:g} N: overshoot {r['overshoot_pct']:.4g} %, settling " \
               f"{r['settling_time_s']:.3g} s, F_e at {r['t'][-1]:g} s {r['F_e'][-1]:.5g} N, computed in " \
               f"{time.perf_counter() - tic:.2f} s"

    def _do_sine(self) -> str:
        def progress(k, n):
            self._push(lambda: setattr(self.progress, "value", int(100 * k / n)))

        rows = self.state.sine_stream(SINE_OMEGAS, amplitude=1000.0, cancelled=self._cancel.is_set, progress=progress)
        a = np.array(rows) if rows else np.zeros((0, 5))
        self._push(lambda: self._show_run("sine", self.sine_source, {"w": a[:, 0].tolist(), "mag": a[:, 1].tolist(),
                                                                      "jac": a[:, 3].tolist()}))
        stopped = len(rows) < len(SINE_OMEGAS)
        return f"sine-stream: {len(rows)} of {len(SINE_OMEGAS)} frequencies" + (" (stopped)" if stopped else "")

    def _do_loadsim(self) -> str:
        def progress(k, n):
            self._push(lambda: setattr(self.progress, "value", int(100 * k / n)))

        r = self.state.loadsim(cancelled=self._cancel.is_set, progress=progress)
        if "pi" in r:
            data = {"t": r["pi"]["t"].tolist(), "pi": r["pi"]["surplus_N"].tolist(),
                    "ff": (r["pi+ff_flow"]["surplus_N"] if "pi+ff_flow" in r else np.full(len(r["pi"]["t"]),
                                                                                        np.nan)).tolist()}
            self._push(lambda: self._show_run("loadsim", self.ls_source, data))
        rms = ", ".join(f"{k} {v['rms_N']:.4g} N" for k, v in r.items())
        return f"load simulation: surplus RMS after 0.5 s {rms}" + ("" if len(r) == 2 else " (stopped)")

    def _push(self, fn):
        """``fn`` run on the session's document (from a worker thread: at its next tick, under its lock)."""
        doc = getattr(self, "_doc", None)
        if doc is not None and getattr(doc, "session_context", None) is not None:
            doc.add_next_tick_callback(fn)
        else:
            fn()

    # ------------------------------------------------------------------------------------------ files
    def _bench_file(self):
        import io

        return io.BytesIO(self.state.bench_toml())

    def _design_file(self):
        import io

        try:
            return io.BytesIO(self.state.design_toml())
        except PneuforceError as exc:  # a bench changed on the page: said on the page, nothing downloaded
            self._say(str(exc))
            return io.BytesIO(b"")

    def _c_zip(self):
        import io

        return io.BytesIO(self.state.export_zip())

    def layout(self):
        """A plain two-column page: no template, whose themes fetch web fonts (the page loads nothing from the
        internet)."""
        pn = self.pn
        head = pn.pane.HTML("<h2 id='pf-title'>pneuforce studio</h2>")
        return pn.Row(pn.Column(*self.sidebar, width=380), pn.Column(head, *self.main, sizing_mode="stretch_width"),
                      sizing_mode="stretch_width")


def make_app(bench_name: str):
    """One session's page; the gains of a permalink (``?K_p=...&K_i=...``) are taken from the URL."""
    import panel as pn

    pn.extension(notifications=False)
    s = Studio(bench_name)
    args = pn.state.session_args or {}
    refused = []  # every bad value of the link said, not only the last
    for key in ("K_p", "K_i"):
        if key in args:
            text = args[key][0].decode()
            why = link_value_error(s.state, key, text)
            if why:
                refused.append(why)
            else:
                s.gains[key].value = float(text)
    if refused:
        s._say("; ".join(refused))
    pn.state.onload(s.rehearse)
    return s.layout()


def link_value_error(state: Design, key: str, text: str) -> str | None:
    """Why a permalink's ``key=text`` is refused (None when it is taken): not a number, or the bench's own
    message for the value."""
    try:
        v = float(text)
    except ValueError:
        return f"{key} in the link: {text!r} is not a number"
    trial = Design(state.bench, state.K_p, state.K_i)
    try:
        trial.set_value(key, v)
    except (PneuforceError, ValueError) as exc:
        return f"{key} in the link: {exc}"
    return None


def check_port(port: int) -> None:
    """``InputError`` naming the port when 127.0.0.1 cannot listen on it (another server has it): a mistake in the
    command, said in one line with status 2 before anything is built."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sk:
        sk.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds: a port in TIME_WAIT is free
        try:
            sk.bind(("127.0.0.1", int(port)))
        except OSError as exc:
            raise InputError(f"--port {port}: 127.0.0.1:{port} cannot be listened on ({exc.strerror or exc}); another "
                             "server has it: give another --port") from None


def serve(bench_name: str, port: int = 5006, show: bool = True, announce_json: bool = False):
    """Serve the page on 127.0.0.1 until stopped; ``announce_json``: say its address as one JSON line (``{"url":
    ...}``) once it listens, for a program that starts the page."""
    import panel as pn

    # one page built and thrown away before the server listens: a bad name is refused here, the bench's linear
    # models are built (and cached) so that the first page does not wait for them, and Panel's and Bokeh's
    # first-use work is done, with that of a gain change (a new bench's loops, margins and Bode data)
    check_port(port)
    pn.extension(notifications=False)
    page = Studio(bench_name)
    page.layout().get_root()
    page._set("K_p", page.state.K_p * 1.01)
    server = pn.serve({"/": lambda: make_app(bench_name)}, port=port, address="127.0.0.1", show=show, start=False,
                      threaded=False, websocket_origin=[f"127.0.0.1:{port}", f"localhost:{port}"],
                      title="pneuforce studio")  # Panel says the address (its verbose default)

    async def warm():
        # the page requested once through the server as soon as it listens, while the browser starts: a server's
        # first session took longer than the next (0.53 s against 0.36 s to the HTML, docs/studio.md D3), and the
        # first visitor now gets the next
        from tornado.httpclient import AsyncHTTPClient

        try:
            await AsyncHTTPClient().fetch(f"http://127.0.0.1:{port}/", request_timeout=120)
        except Exception as exc:  # noqa: BLE001 - a warm-up only: the visitor's own request reports what is wrong
            print(f"pneuforce studio: warming the page up failed ({exc}); serving anyway", flush=True)

    server.io_loop.add_callback(warm)
    server.start()
    if announce_json:
        import json

        print(json.dumps({"url": f"http://127.0.0.1:{port}/", "bench": page.state.bench.name}), flush=True)
    stopped = _SigtermStop(server.io_loop)
    try:
        server.io_loop.start()
    except RuntimeError:  # the loop stopped by Ctrl-C (Panel's handler)
        pass
    finally:
        _stop_executor(server.io_loop)
        stopped.restore()
    if stopped.signum is not None:  # said and answered as every command answers SIGTERM (docs/conventions.md U7)
        raise Terminated(stopped.signum)


class _SigtermStop:
    """SIGTERM as a request to the event loop to stop, not an exception raised wherever the server's thread stands:
    raised inside a session's callback, Bokeh's or Tornado's handlers could take it for the callback's error and go
    on serving (a test run once saw a server outlive its SIGTERM by minutes). The command line's own answer (status
    143, its one line) is given once the loop has stopped."""

    def __init__(self, io_loop):
        import signal
        import threading

        self.signum, self._previous = None, None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._stop)
        self._loop = io_loop

    def _stop(self, signum, frame):
        self.signum = signum
        self._loop.add_callback_from_signal(self._loop.stop)

    def restore(self) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)


def _stop_executor(io_loop) -> None:
    """The event loop's default thread pool shut down once the loop has stopped (the warm-up's name lookup made one):
    its idle thread is not a daemon, so the process would otherwise leave by the interpreter's full teardown, 3 s
    after a SIGTERM instead of at once (the command line's fast exit needs no thread left, app/cli.console)."""
    loop = getattr(io_loop, "asyncio_loop", None)
    if loop is None or loop.is_running() or loop.is_closed():
        return
    try:
        loop.run_until_complete(loop.shutdown_default_executor())
    except RuntimeError:  # the loop cannot run any more: nothing to wait for
        pass
