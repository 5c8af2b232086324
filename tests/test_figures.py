"""The one place figures are written (pneuforce.app.figures.write_png): the same pixels as matplotlib's own savefig,
drawn once."""

import hashlib

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pneuforce.app.figures import DPI, save_figure, write_png  # noqa: E402


def _figure():
    """A small figure laid out by tight_layout, as the toolkit's plots are: a log axis, mathtext, a legend."""
    fig, (a, b) = plt.subplots(2, 1, figsize=(4, 3))
    w = np.logspace(-1, 3, 200)
    a.semilogx(w, -20 * np.log10(np.hypot(1, w / 30)), label=r"$|T|$")
    b.semilogx(w, -np.degrees(np.arctan(w / 30)))
    a.set_ylabel("dB")
    b.set_xlabel(r"$\omega$ [rad/s]")
    a.legend()
    fig.tight_layout()
    return fig


def _draws(monkeypatch):
    calls = []
    real = Figure.draw

    def counted(self, renderer):
        calls.append(renderer)
        return real(self, renderer)

    monkeypatch.setattr(Figure, "draw", counted)
    return calls


def test_write_png_is_savefig_drawn_once(tmp_path, monkeypatch):
    """Against matplotlib's savefig at the same resolution on the same figure: the same bytes. savefig draws a
    tight-laid-out figure twice (its placeholder layout engine asks for a draw before the real one); write_png once."""
    ref, ours = tmp_path / "savefig.png", tmp_path / "write_png.png"
    calls = _draws(monkeypatch)
    fig = _figure()
    fig.savefig(ref, dpi=DPI)
    assert len(calls) == 2  # matplotlib's behaviour that write_png avoids; if it changes, write_png may go
    plt.close(fig)
    calls.clear()
    fig = _figure()
    write_png(fig, ours)
    assert len(calls) == 1
    plt.close(fig)
    assert hashlib.sha256(ref.read_bytes()).digest() == hashlib.sha256(ours.read_bytes()).digest()


def test_a_figure_with_a_live_layout_engine_keeps_it(tmp_path):
    """Only the placeholder is removed: a constrained layout still lays the figure out when it is written."""
    fig, ax = plt.subplots(layout="constrained")
    ax.plot([0, 1], [0, 1])
    engine = fig.get_layout_engine()
    write_png(fig, tmp_path / "c.png")
    assert fig.get_layout_engine() is engine
    plt.close(fig)


def test_save_figure_writes_and_closes(tmp_path):
    fig = _figure()
    n = len(plt.get_fignums())
    save_figure(fig, tmp_path / "sub" / "f.png")
    assert (tmp_path / "sub" / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(plt.get_fignums()) == n - 1
