"""The result protocol: every result object answers the same five questions (docs/conventions.md U6).

``summary()``  a dict of the figures that matter (numbers, names, short lists);
``to_frame()`` a pandas DataFrame of the table behind it (one row per time, frequency, parameter or case);
``to_json()``  strict JSON text of ``summary()`` (the one JSON writer, :mod:`pneuforce.jsonio`);
``plot()``     a matplotlib figure;
``bench``      the :class:`~pneuforce.model.params.Bench` the result was computed on.
"""

from __future__ import annotations

from ..jsonio import dumps

__all__ = ["Result", "Summary"]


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
