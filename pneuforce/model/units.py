"""Deprecated location of :mod:`pneuforce.units` (moved below the layers so that the spec reader can use it).

Every name imported from here keeps working for one release and warns.
"""

import warnings


def __getattr__(name: str):
    from .. import units

    if name.startswith("__") or not hasattr(units, name):
        raise AttributeError(f"module 'pneuforce.model.units' has no attribute {name!r}")
    warnings.warn("pneuforce.model.units moved to pneuforce.units; import it from there", DeprecationWarning,
                  stacklevel=2)
    return getattr(units, name)
