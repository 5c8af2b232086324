"""Batch work: tuning sweeps on dask.distributed, streamed to Parquet, resumable."""
