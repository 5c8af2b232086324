"""The result protocol: every result object answers the same five questions (docs/conventions.md U6).

``summary()``  a dict of the figures that matter (numbers, names, short lists);
``to_frame()`` a pandas DataFrame of the table behind it (one row per time, frequency, parameter or case);
``to_json()``  strict JSON text of ``summary()`` (the one JSON writer, :mod:`pneuforce.jsonio`);
``plot()``     a matplotlib figure;
``bench``      the :class:`~pneuforce.model.params.Bench` the result was computed on.
"""

from __future__ import annotations

from ..jsonio import dumps

__all__ = ["Result", "Summary", "ControllerRuns"]


class Summary(dict):
    """A result's summary kept as a dict attribute: call it, ``run.summary()``, as on every result.

    Reading it as a dict (``run.summary["steps"]``) still works: results that used to hold the summary as a
    plain dict attribute keep their old use for one release.
    """

    def __call__(self) -> dict:
        return dict(self)


class Result:
    """Mixin of the result protocol; a result defines ``summary``, ``to_frame``, ``plot`` and ``bench``."""

    def to_json(self) -> str:
        """Strict JSON text of :meth:`summary` (non-finite numbers as ``null``)."""
        return dumps(self.summary())


class ControllerRuns(Result):
    """A result of several controllers on one scenario (an MPC comparison, a load simulation): a subclass names
    its tables (``_tables``: controller -> DataFrame) and the setup that holds the bench (``_setup``)."""

    _tables = "logs"
    _setup = "scenario"

    def __post_init__(self):
        self.summary = Summary(self.summary)  # summary() as on every result; reading it as a dict still works

    @property
    def bench(self):
        """The bench of the run."""
        return getattr(self, self._setup).bench

    def to_frame(self):
        """Every controller's table in one, a ``controller`` column first."""
        import pandas as pd

        tables = getattr(self, self._tables)
        return pd.concat([df.assign(controller=name)[["controller", *df.columns]] for name, df in tables.items()],
                         ignore_index=True)
