"""The Dask cluster the batch commands run on, in one place: a running scheduler's address, or a LocalCluster of
worker processes made for the call and closed after it (the sweep, the robustness study's nonlinear checks)."""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["dask_client", "map_on_dask"]


@contextmanager
def dask_client(scheduler: str | None = None, workers: int = 2):
    """A ``dask.distributed.Client`` of ``scheduler`` or, without one, of a LocalCluster of ``workers`` single-
    threaded processes (CasADi's Functions and IDAS are not shared between threads), closed when the block ends."""
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        # ":0": the scheduler's HTTP server (dashboard, /metrics) on a free port, never a clash with another
        # cluster on the default 8787 (dask then warns and moves, and a warning-strict caller fails)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def map_on_dask(fn, args_list: list[tuple], *, scheduler: str | None = None, workers: int = 2,
                progress: bool = False, desc: str = "dask") -> list:
    """``[fn(*args) for args in args_list]`` as Dask tasks, the results in the order given. ``fn`` records its
    own failures in what it returns (a batch goes on); an exception that escapes it is re-raised here."""
    from dask.distributed import as_completed
    from tqdm.auto import tqdm

    with dask_client(scheduler, workers) as client:
        futs = [client.submit(fn, *args, pure=False) for args in args_list]
        with tqdm(total=len(futs), disable=not progress, desc=desc, unit="case") as bar:
            for _ in as_completed(futs):
                bar.update(1)
        return [f.result() for f in futs]
