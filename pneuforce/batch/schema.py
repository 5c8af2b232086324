"""The sweep job spec's schema, in a module light enough for the command line to import (``pneuforce spec job``
answers without loading the tuner; issue 45). :mod:`pneuforce.batch.sweep` takes it from here."""

from __future__ import annotations

from ..control.schema import TARGET_FIELDS
from ..specfile import Field, SpecKind, Table

__all__ = ["SPEC", "TARGET_KEYS", "SPECIAL_CASE_KEYS", "TOP_KEYS"]

TARGET_KEYS = {"gm", "pm", "ms", "crossover"}
SPECIAL_CASE_KEYS = TARGET_KEYS | {"model", "force"}
TOP_KEYS = {"job", "targets", "verify", "grid", "cases", "overrides", "plot"}
#: the schema of a sweep job spec (docs/specs.md; ``pneuforce spec job``)
SPEC = SpecKind("job", "job spec", "A batch of PI designs over bench values, targets and operating forces "
                "(``pneuforce sweep SPEC --out DIR``); resumable, one Parquet part per chunk.", (), (
                    Table("job", (
                        Field("name", "string", doc="the job's name (default: the file's stem)"),
                        Field("kind", "choice", choices=("pi_tuning",), default="pi_tuning", doc="what each case does"),
                        Field("bench", "string", default="bertolino2025", doc="bench name or path"),
                        Field("model", "choice", choices=("secant", "jacobian"), default="secant",
                              doc="the linear model the PI is tuned on"),
                        Field("description", "string", doc="free text"),
                        Field("chunk_size", "integer", lo=1, hi=10**6, doc="cases per Parquet part (default: "
                              "from the case count and the workers)")), "The job."),
                    Table("targets", tuple(TARGET_FIELDS.values()), "The design targets of every case."),
                    Table("verify", (
                        Field("enabled", "bool", default=True, doc="check each design on the nonlinear plant"),
                        Field("step", unit="N", lo=-1e8, hi=1e8, lo_open=True, hi_open=True, default=1000.0,
                              doc="step of the nonlinear check (non-zero)"),
                        Field("sine_omega", unit="rad/s", lo=0.0, hi=1e5, lo_open=True, default=10.0,
                              doc="angular frequency of the sine check"),
                        Field("duration", unit="s", lo=0.0, hi=60.0, lo_open=True, default=1.5,
                              doc="length of each check"),
                        Field("t_end", unit="s", lo=0.0, hi=60.0, lo_open=True,
                              doc="the old name of duration (deprecated)")), "The nonlinear check of each design."),
                    Table("grid", (), "Lists of values, crossed: any bench key (with units), a target, model, "
                          "force [N].", free=True),
                    Table("cases", (), "Listed cases ([[cases]]), instead of a grid: the same keys.", free=True),
                    Table("overrides", (), "Bench values for every case (the bench file's keys and units).",
                          free=True),
                    Table("plot", (), "Axes of the sweep's plot: x, ys.", free=True)))
