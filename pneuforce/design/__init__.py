"""The design record: one bench, one controller with every parameter, the requirements it must meet and how it was
verified, in one file (docs/design.md).

What lives here: the design file's schema, reader, writer and content hash (:mod:`~pneuforce.design.record`), and the
verification of a design's requirements on every model the toolkit has -- the secant and Jacobian loops, the sampled
loop at the controller's ``Ts``, the nonlinear plant and the worst plant of an uncertainty set -- with ``check``'s
stale-file test (:mod:`~pneuforce.design.verify`). Every front that makes a design (``tune --out``, the studio's
save) writes one, and every front that uses one (``check``, ``export``, the studio) reads it, so they cannot disagree.

What it may import: the model, the analyses and the controllers below it; never the batch layer or the app.
"""
