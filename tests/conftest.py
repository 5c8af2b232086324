import os

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# property tests draw the same examples on every run (a fuzz test that finds a new failure one run in six is a
# broken test): hypothesis derandomised, its example database off
settings.register_profile("deterministic", derandomize=True, database=None)
settings.load_profile("deterministic")

from pneuforce.model.benchfile import list_benches, load_bench  # noqa: E402

BENCHES = [pytest.param(name, id=name) for name in list_benches()]


@pytest.fixture(scope="session")
def bench():
    """The paper's bench."""
    return load_bench("bertolino2025")


@pytest.fixture(scope="session", params=BENCHES)
def any_bench(request):
    """Every shipped bench file."""
    return load_bench(request.param)


def _jacobian_matches_fd(plant, x, z, u, p, step=1e-6, tol=1e-5):
    """The plant's exact state Jacobian at ``(x, z, u, p)`` against central differences: each state moved by
    ``step`` of its scale, every column equal to ``tol`` of its largest entry."""
    import casadi as ca
    import numpy as np

    J = np.asarray(ca.Function("j", [plant.x, plant.z, plant.u, plant.p], [ca.jacobian(plant.ode, plant.x)])(
        x, z, u, p))
    for k, s in enumerate(plant.x_scale):
        e = np.zeros(plant.nx)
        e[k] = step * s
        fd = (plant.evaluate(x + e, z, u, p)["ode"] - plant.evaluate(x - e, z, u, p)["ode"]) / (2 * e[k])
        np.testing.assert_allclose(J[:, k], fd, rtol=tol, atol=tol * (np.max(np.abs(fd)) + 1e-30),
                                   err_msg=f"column {plant.state_names[k]}")


@pytest.fixture(scope="session")
def jacobian_matches_fd():
    """The exact-Jacobian-against-central-differences check of a plant (one home for the option tests)."""
    return _jacobian_matches_fd


def pytest_collection_modifyitems(config, items):
    """The notebooks (run by nbmake, 8-23 s each) belong to the full suite, not to the fast tier (-m "not slow")."""
    for item in items:
        if str(item.fspath).endswith(".ipynb"):
            item.add_marker(pytest.mark.slow)
