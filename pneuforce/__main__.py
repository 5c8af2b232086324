"""``python -m pneuforce``: the command line."""

from .app.cli import console

console()
