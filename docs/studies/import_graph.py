"""The picture of docs/architecture.md: the package's rooms in their layers and the imports between them.

Read from the source with ``ast``, as tests/test_architecture.py reads it (every import, those inside functions
too). Run: ``python docs/studies/import_graph.py`` (writes docs/figures/architecture.png).
"""

from __future__ import annotations

import ast
import collections
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "pneuforce"
#: the rooms in layer order, lowest first (tests/test_architecture.py LAYERS; the small utility modules as one)
ROOMS = ("base", "model", "analysis", "control", "design", "batch", "app")
BASE = {"errors", "outputs", "jsonio", "budget", "threads", "fastcall", "jit", "_jitcc", "units", "specfile"}


def room(module: str) -> str | None:
    parts = module.split(".")
    if len(parts) < 2:
        return None
    return "base" if parts[1] in BASE else (parts[1] if parts[1] in ROOMS else None)


def edges() -> tuple[collections.Counter, collections.Counter]:
    """``(imports between rooms, modules per room)``."""
    mods = {}
    for p in PKG.rglob("*.py"):
        if "vendor" in p.parts:
            continue
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods[".".join(parts)] = p
    out, sizes = collections.Counter(), collections.Counter()
    for m, p in mods.items():
        if room(m):
            sizes[room(m)] += 1
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
                a, b = room(m), room(target)
                if a and b and a != b:
                    out[(a, b)] += 1
    return out, sizes


def main(out: Path | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e, sizes = edges()
    fig, ax = plt.subplots(figsize=(7.5, 8))
    y = {r: i for i, r in enumerate(ROOMS)}
    for r in ROOMS:
        ax.add_patch(plt.Rectangle((-0.9, y[r] - 0.28), 1.8, 0.56, fc="#e8eef6", ec="#345"))
        ax.text(0, y[r], f"{r}\n{sizes[r]} modules", ha="center", va="center", fontsize=10)
    for (a, b), n in sorted(e.items()):
        dx = 0.25 * (ROOMS.index(a) - ROOMS.index(b))  # spread the arrows by how far they reach down
        ax.annotate("", xy=(1.0 + dx, y[b] + 0.1), xytext=(1.0 + dx, y[a] - 0.1),
                    arrowprops={"arrowstyle": "->", "color": "#567", "lw": 0.6 + 0.05 * n,
                                "connectionstyle": "arc3,rad=-0.25"})
        ax.text(1.15 + dx, 0.5 * (y[a] + y[b]), str(n), fontsize=7, color="#567")
    ax.set_xlim(-1.2, 4.0)
    ax.set_ylim(-0.7, len(ROOMS) - 0.3)
    ax.axis("off")
    ax.set_title("pneuforce: rooms by layer (imports point down; the numbers count them)")
    out = ROOT / "docs" / "figures" / "architecture.png" if out is None else Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(main())
