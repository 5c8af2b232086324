"""The application layer: the ``pneuforce`` command, the report and the figures."""
