import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from pneuforce.model.params import list_benches, load_bench  # noqa: E402

BENCHES = [pytest.param(name, id=name) for name in list_benches()]


@pytest.fixture(scope="session")
def bench():
    """The paper's bench."""
    return load_bench("bertolino2025")


@pytest.fixture(scope="session", params=BENCHES)
def any_bench(request):
    """Every shipped bench file."""
    return load_bench(request.param)
