import os

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# property tests draw the same examples on every run (a fuzz test that finds a new failure one run in six is a
# broken test): hypothesis derandomised, its example database off
settings.register_profile("deterministic", derandomize=True, database=None)
settings.load_profile("deterministic")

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
