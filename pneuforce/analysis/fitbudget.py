"""A calibration's time estimated before its recordings are read whole (docs/conventions.md U8, issue 46).

A long recording used to be read, checked and built into its experiment before its first evaluation was timed for
the budget: 44.6 s and 1.77 GB for a 600 s recording refused under a 20 s budget. Here the estimate comes first:

* each file's rows from what costs nothing (a Parquet file's metadata; a CSV file's newlines, counted in blocks of
  1 MiB without parsing);
* when the files hold more than :data:`PILOT_ROWS` rows in all, the first :data:`PILOT_ROWS` rows of each are read
  as recordings of their own and one evaluation of the fit on them is timed, warm and compiled as the fit will be
  (:func:`~pneuforce.analysis.calibrate.evaluation_seconds`); a short recording's evaluation costs more per sample
  than a long one's, so the estimate errs long (46-52 min for a 600 s recording whose fit's own first evaluation
  said about 27);
* the estimate is that time scaled by the rows and by the fit's evaluations at most (``max_iter + 1``).

The evaluation's cost grows with the recording's samples, since each sample is a stop of the integrator's input
(docs/signals.md S1). The estimate is printed and held to the budget before anything else is read.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PILOT_ROWS", "file_rows", "head_recording", "estimate_fit"]

#: rows of each recording the pilot reads (2 s of a 1 kHz recording)
PILOT_ROWS = 2000


def file_rows(path) -> int:
    """The data rows of a recording file without reading its values: a Parquet file's metadata, a CSV file's
    newlines less its header and comment lines."""
    p = Path(path)
    if p.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        return int(pq.ParquetFile(p).metadata.num_rows)
    n, head = 0, 0
    with open(p, "rb") as f:
        first = f.read(1 << 16)
        head = sum(1 for line in first.split(b"\n")[:50] if line.startswith(b"#")) + 1  # comments, then the names
        n = first.count(b"\n")
        for block in iter(lambda: f.read(1 << 20), b""):
            n += block.count(b"\n")
    return max(n - head, 0)


def head_recording(path, rows: int, interpolation=None):
    """The first ``rows`` rows of a recording file as a recording of their own (its checks, its reconstruction)."""
    import dataclasses

    import pandas as pd

    from .recordings import INTERPOLATION as DEFAULT
    from .recordings import file_interpolation, interpolation_spec, recording_from_table

    p = Path(path)
    if p.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        batch = next(pq.ParquetFile(p).iter_batches(batch_size=rows))
        df = batch.to_pandas()
    else:
        df = pd.read_csv(p, comment="#", nrows=rows)
    rec = recording_from_table(df, p, "")
    interp = {**DEFAULT, **file_interpolation(p), **interpolation_spec(interpolation, "--interpolation")}
    return dataclasses.replace(rec, interpolation=interp)


def estimate_fit(bench, paths, fit, *, interpolation=None, max_iter: int = 50) -> dict | None:
    """``{rows, pilot_rows, evaluation_s, estimate_s}`` of a fit of ``fit`` to the recordings at ``paths``, from a
    pilot on their first :data:`PILOT_ROWS` rows; None when the files are that short (the fit's own first
    evaluation is then the budget's pilot, as before)."""
    from .calibrate import evaluation_seconds

    rows = [file_rows(p) for p in paths]
    if sum(rows) <= PILOT_ROWS * len(rows):
        return None
    heads = [head_recording(p, PILOT_ROWS, interpolation) for p in paths]
    from ..jit import jit_available

    t = evaluation_seconds(bench, heads, fit, jit=jit_available())  # as the fit will run: compiled where it can
    pilot = sum(len(h.t) for h in heads)
    est = t * sum(rows) / pilot * (max_iter + 1)
    return {"rows": int(sum(rows)), "pilot_rows": int(pilot), "evaluation_s": float(t), "estimate_s": float(est)}
