"""Bench recordings: the files a calibration reads, and synthetic ones made from a (perturbed) bench.

A recording is one experiment in one CSV or Parquet file (docs/calibration.md R1):

* a time column ``t`` (or ``time``), strictly increasing; the sampling may be non-uniform and have gaps;
* the input: ``F_set`` (the closed loop, the bench's PI in charge) or ``V_ref`` (the open loop);
* measured channels, any subset of ``F_m`` (load cell), ``F_e`` (rod force), ``P1``, ``P2``;
* optionally the rod's motion ``x_rod`` (and ``v_rod``; without it the speed and acceleration are taken by
  a Savitzky-Golay differentiator, as for load-simulation trajectories); without ``x_rod`` the rod is still;
* units in the header, ``P1 [bar]``, any unit of the right kind (pint); a column without one is SI.

NaN samples of a measured channel are left out of the fit (and counted); NaN or missing input samples are
an error (the model cannot be driven through them). Unknown columns are reported and ignored. A measured
closed-loop frequency response (``omega``, ``mag_db``, ``phase_deg``) is read by
:func:`read_frequency_response`; :func:`read_any` tells the two apart by their columns.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..budget import MAX_SAMPLES, check_count
from ..errors import InputError, why_not_a_file
from ..model.sampled import DEFAULT_INTERPOLATION, INTERPOLATIONS, check_interpolation
from ..model.signals import RodStill, Sampled, Scenario
from ..outputs import atomic_path
from ..units import column_to_si, header_columns

__all__ = ["Recording", "RecordingError", "read_recording", "recording_from_table", "make_recording", "noise_sigma",
           "CHANNELS",
           "FrequencyResponseData", "read_frequency_response", "read_any", "is_frequency_response", "RecordedSignal",
           "RecordedRod", "INTERPOLATION", "interpolation_spec", "write_recording", "file_interpolation"]

#: how a recording's inputs are rebuilt between their samples when neither the file nor the caller says
#: (docs/signals.md S2): the setpoint a digital controller held, the rod's motion a smooth physical one
INTERPOLATION = {"command": DEFAULT_INTERPOLATION["setpoint"], "rod": DEFAULT_INTERPOLATION["motion"]}
#: the column names of each input, as a recording's header line ``# interpolation: F_set=zoh, x_rod=spline`` names them
_INPUT_OF = {"F_set": "command", "V_ref": "command", "x_rod": "rod"}
#: the Parquet schema's metadata key for the same
PARQUET_KEY = b"pneuforce.interpolation"

#: measured channels and their SI units
CHANNELS = {"F_m": "N", "F_e": "N", "P1": "Pa", "P2": "Pa"}
INPUTS = {"F_set": "N", "V_ref": "V"}
ROD = {"x_rod": "m", "v_rod": "m/s"}
TIME = ("t", "time")
MIN_SAMPLES = 20


def interpolation_spec(text, where: str = "interpolation", continuous: bool = False) -> dict:
    """``{"command": ..., "rod": ...}`` (either may be missing) from ``"zoh"`` (the command's), ``"F_set=zoh,
    x_rod=spline"`` or a mapping with those names; errors name ``where``. ``continuous``: the kind ``continuous``
    (an ideal analogue input, for :func:`make_recording`) is allowed too."""
    if text is None:
        return {}
    if isinstance(text, dict):
        items = list(text.items())
    else:
        parts = [p.strip() for p in str(text).replace(";", ",").split(",") if p.strip()]
        if len(parts) == 1 and "=" not in parts[0]:
            items = [("command", parts[0])]
        else:
            items = []
            for part in parts:
                if "=" not in part:
                    raise InputError(f"{where} = {text!r}: expected NAME=KIND pairs (F_set=zoh, x_rod=spline) or "
                                     "one KIND for the command")
                k, v = (x.strip() for x in part.split("=", 1))
                items.append((k, v))
    out = {}
    for k, v in items:
        key = _INPUT_OF.get(k, k)
        if key not in ("command", "rod"):
            raise InputError(f"{where}: {k!r} is not an input; name F_set, V_ref or x_rod (or command, rod)")
        if continuous and v == "continuous":
            out[key] = v
        elif continuous and v not in INTERPOLATIONS:
            raise InputError(f"{where} for {k} = {v!r}: one of {', '.join(INTERPOLATIONS)}, continuous")
        else:
            out[key] = check_interpolation(v, f"{where} for {k}")
    return out


def interpolation_header(interp: dict, loop: str = "closed") -> str:
    """The header line a recording file states its inputs' reconstruction in."""
    cmd = "F_set" if loop == "closed" else "V_ref"
    names = {"command": cmd, "rod": "x_rod"}
    return "# interpolation: " + ", ".join(f"{names[k]}={v}" for k, v in interp.items() if k in names)


class RecordingError(InputError):
    """A recording that cannot be used; the message names the file, the column and what is wrong."""


@dataclass(frozen=True)
class Recording:
    """One experiment in SI: time [s], the input, the rod motion and the measured channels (NaN = missing), and how
    its inputs are rebuilt between samples (``interpolation``: ``command`` and ``rod``, docs/signals.md S2)."""

    path: str
    sha256: str
    t: np.ndarray
    loop: str                      # "closed" (F_set) or "open" (V_ref)
    command: np.ndarray            # F_set [N] or V_ref [V]
    channels: dict                 # name -> samples [SI], NaN where missing
    x_rod: np.ndarray | None = None
    v_rod: np.ndarray | None = None
    a_rod: np.ndarray | None = None
    notes: tuple = field(default_factory=tuple)  # what was found and handled (unknown columns, NaN, gaps)
    interpolation: dict = field(default_factory=lambda: dict(INTERPOLATION))

    @property
    def name(self) -> str:
        return Path(self.path).name

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def with_interpolation(self, interp) -> Recording:
        """The same recording rebuilt another way (``interp`` as :func:`interpolation_spec` takes it)."""
        import dataclasses

        return dataclasses.replace(self, interpolation={**self.interpolation, **interpolation_spec(interp)})

    def scenario(self) -> Scenario:
        """What drives the model (docs/calibration.md R2): the recorded input and rod motion on the recording's
        time from zero (the rod still where none is recorded), each rebuilt by its ``interpolation``."""
        from ..model.profiles import RodSampled

        t = tuple((self.t - self.t[0]).tolist())
        rod = (RodSampled(t, tuple(self.x_rod.tolist()), tuple(self.v_rod.tolist()), tuple(self.a_rod.tolist()),
                          self.interpolation["rod"])
               if self.x_rod is not None else RodStill(0.0))
        return Scenario(Sampled(t, tuple(self.command.tolist()), self.interpolation["command"]), rod)


def RecordedSignal(t, values, interpolation=INTERPOLATION["command"]):  # noqa: N802 - the old class's name
    """Deprecated: :class:`~pneuforce.model.signals.Sampled` with the recordings' default reconstruction."""
    import warnings

    warnings.warn("RecordedSignal is deprecated: use pneuforce.Sampled(t, values, interpolation)",
                  DeprecationWarning, stacklevel=2)
    return Sampled(t, values, "spline" if interpolation == "bspline" else interpolation)


def RecordedRod(t, x, v, a, interpolation=INTERPOLATION["rod"]):  # noqa: N802 - the old class's name
    """Deprecated: :class:`~pneuforce.model.profiles.RodSampled` with the recordings' default reconstruction."""
    import warnings

    from ..model.profiles import RodSampled

    warnings.warn("RecordedRod is deprecated: use pneuforce.RodSampled(t, x, v, a, interpolation)",
                  DeprecationWarning, stacklevel=2)
    return RodSampled(t, x, v, a, "spline" if interpolation == "bspline" else interpolation)


def _to_si(values: np.ndarray, unit: str | None, si: str, where: str) -> np.ndarray:
    try:
        return column_to_si(values, unit, si)
    except ValueError as exc:  # unknown unit, or one of another quantity: the message says which
        raise RecordingError(f"{where}: {exc}") from None


def _columns(df, path) -> dict:
    try:
        return header_columns(df.columns)
    except ValueError as exc:
        raise RecordingError(f"{path}: {exc}") from None


def _read_table(path: Path):
    import pandas as pd

    why = why_not_a_file(path)
    if why:
        raise RecordingError(f"recording {str(path)!r} {why}; give a .csv or .parquet file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            return pd.read_csv(path, comment="#")
        if suffix == ".parquet":
            return pd.read_parquet(path)
    except Exception as exc:  # pandas' and pyarrow's parse errors
        raise RecordingError(f"{path}: cannot be read as {suffix[1:]} ({exc})") from None
    raise RecordingError(f"{path}: a recording is a .csv or .parquet file, not {suffix or 'a file without suffix'!r}")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def file_interpolation(path) -> dict:
    """The reconstruction a recording file states (a CSV's ``# interpolation: ...`` header line, a Parquet file's
    schema metadata); empty when it states none."""
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        meta = pq.read_schema(path).metadata or {}
        text = meta.get(PARQUET_KEY)
        return interpolation_spec(text.decode(), f"{path}: interpolation") if text else {}
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if not line.startswith("#"):
                break
            body = line[1:].strip()
            if body.lower().startswith("interpolation:"):
                return interpolation_spec(body.split(":", 1)[1].strip(), f"{path}: interpolation")
    return {}


def read_recording(path, interpolation=None) -> Recording:
    """Read and check one recording (see the module's docstring for the format). The inputs' reconstruction:
    ``interpolation`` if given (as :func:`interpolation_spec` takes it), else what the file states, else
    :data:`INTERPOLATION`; a note says which."""
    import dataclasses

    path = Path(path)
    rec = recording_from_table(_read_table(path), path, _sha256(path))
    stated = file_interpolation(path)
    given = interpolation_spec(interpolation, "--interpolation")
    interp = {**INTERPOLATION, **stated, **given}
    origin = {k: ("given" if k in given else "stated in the file" if k in stated else "the default")
              for k in interp}
    used = [k for k in interp if k == "command" or rec.x_rod is not None]
    note = "inputs rebuilt as " + ", ".join(f"{k} {interp[k]} ({origin[k]})" for k in used)
    return dataclasses.replace(rec, interpolation=interp, notes=rec.notes + (note,))


def write_recording(df, path, interpolation: dict | None = None, loop: str | None = None, comment: str = "") -> None:
    """Write a recording table as CSV (a ``# comment`` line, then the interpolation line, then the table) or
    Parquet (the interpolation in the schema's metadata), so that :func:`read_recording` rebuilds the inputs as
    the data were made (``interpolation``: default the table's ``attrs``, as :func:`make_recording` sets it, else
    :data:`INTERPOLATION`; ``loop`` from the input column).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from pneuforce.model.benchfile import load_bench
    >>> from pneuforce.model.signals import Scenario, Sine
    >>> df = make_recording(load_bench("bertolino2025"), Scenario(Sine(amplitude=300.0, omega=30.0)), 0.1)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "r.csv"
    >>> write_recording(df, path)
    >>> rec = read_recording(path)
    >>> rec.loop, rec.t.size
    ('closed', 101)
    """
    path = Path(path)
    interpolation = interpolation or df.attrs.get("interpolation") or dict(INTERPOLATION)
    loop = loop or df.attrs.get("loop")
    if loop is None:
        loop = "open" if any(str(c).split("[")[0].strip() == "V_ref" for c in df.columns) else "closed"
    header = interpolation_header(interpolation, loop)
    if path.suffix.lower() == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[PARQUET_KEY] = header.split(":", 1)[1].strip().encode()
        with atomic_path(path) as tmp:  # written whole or not at all (docs/conventions.md U7)
            pq.write_table(table.replace_schema_metadata(meta), tmp)
        return
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        if comment:
            f.write("# " + comment.replace("\n", " ") + "\n")
        f.write(header + "\n")
        df.to_csv(f, index=False)


#: a controller log's columns (``name_unit``, as the MPC and load-simulation logs hold them in memory) under their
#: recording names and units; the rod's inputs of an MPC log (``u_x_rod``) are the recording's rod motion
LOG_COLUMNS = {"t_s": ("t", "s"), "F_set_N": ("F_set", "N"), "F_e_N": ("F_e", "N"), "F_m_N": ("F_m", "N"),
               "P1_Pa": ("P1", "Pa"), "P2_Pa": ("P2", "Pa"), "V_ref_V": ("V_ref", "V"), "V_ff_V": ("V_ff", "V"),
               "x_rod_m": ("x_rod", "m"), "v_rod_m_s": ("v_rod", "m/s"), "surplus_N": ("surplus", "N"),
               "controller_time_s": ("controller_time", "s"), "d_force_N": ("d_force", "N"),
               "u_x_rod": ("x_rod", "m"), "u_v_rod": ("v_rod", "m/s"), "u_a_rod": ("a_rod", "m/s^2")}


def log_recording(df, *, loop: str, interpolation: dict, rename: dict | None = None):
    """A controller's log as a recording table (docs/calibration.md R1), for :func:`write_recording`.

    The log's unit-suffixed columns (:data:`LOG_COLUMNS`) get their recording names and unit headers, every
    other column is kept as it is; ``rename`` changes a recording name for its role (a closed loop's valve
    command is ``V_valve``, not the open-loop input ``V_ref``; the reference an MPC tracked is ``F_ref``, not
    the closed-loop input ``F_set``). ``attrs`` hold the loop and the inputs' reconstruction.
    """
    import pandas as pd

    rename = rename or {}
    cols = {}
    for c in df.columns:
        if c in LOG_COLUMNS:
            name, unit = LOG_COLUMNS[c]
            name = rename.get(name, name)
            cols[f"{name} [{unit}]"] = df[c].to_numpy()
        else:
            cols[c] = df[c].to_numpy()
    out = pd.DataFrame(cols)
    out.attrs["interpolation"] = dict(interpolation)
    out.attrs["loop"] = loop
    return out


def _time_notes(t, path) -> list[str]:
    """``RecordingError`` for a time column a recording cannot have (too short, not finite, not increasing);
    else the notes on its sampling (gaps, non-uniform steps)."""
    if t.size < MIN_SAMPLES:
        raise RecordingError(f"{path}: {t.size} samples; a recording needs at least {MIN_SAMPLES}")
    if not np.all(np.isfinite(t)):
        raise RecordingError(f"{path}: the time column has {int(np.sum(~np.isfinite(t)))} missing or infinite values")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise RecordingError(f"{path}: time is not strictly increasing at row {k + 2} "
                             f"(t = {t[k]:.9g} s, then {t[k + 1]:.9g} s)")
    notes = []
    gaps = int(np.sum(dt > 5 * float(np.median(dt))))
    if gaps:
        notes.append(f"{gaps} gaps longer than 5 sample periods (the model runs through them)")
    if np.max(dt) > 1.5 * np.min(dt):
        notes.append(f"non-uniform sampling: steps from {np.min(dt):.3g} to {np.max(dt):.3g} s")
    return notes


def recording_from_table(df, path="<table>", sha256: str = "") -> Recording:
    """A recording from a table already in memory (a DataFrame with the columns of a recording file)."""
    path = Path(path)
    cols = _columns(df, path)
    notes = []
    tname = next((k for k in TIME if k in cols), None)
    if tname is None:
        raise RecordingError(f"{path}: no time column: expected 't' or 'time' (e.g. 't [s]'); "
                             f"found {', '.join(map(str, df.columns))}")

    def column(name, si):
        col, unit = cols[name]
        kind = getattr(df[col], "dtype", None)
        kind = getattr(kind, "kind", "")
        if kind in "bMm" and kind:  # booleans, datetimes, durations: numbers only by accident (0/1, nanoseconds)
            what = {"b": "true/false values", "M": "dates and times", "m": "durations"}[kind]
            raise RecordingError(f"{path}: column {col!r} holds {what}, not numbers in {si}; write it as numbers "
                                 f"(a time as seconds from the start)")
        try:
            v = np.asarray(df[col], dtype=float)
        except (TypeError, ValueError):
            raise RecordingError(f"{path}: column {col!r} holds values that are not numbers") from None
        return _to_si(v, unit, si, f"{path}: column {col!r}")

    check_count("rows", len(df), MAX_SAMPLES, f"the recording {path.name}",
                "decimate it, or cut it into experiments")
    t = column(tname, "s")
    notes += _time_notes(t, path)
    found = [k for k in INPUTS if k in cols]
    if len(found) != 1:
        raise RecordingError(f"{path}: needs one input column, F_set (closed loop) or V_ref (open loop); "
                             f"found {found or 'neither'}")
    loop = "closed" if found[0] == "F_set" else "open"
    command = column(found[0], INPUTS[found[0]])
    if not np.all(np.isfinite(command)):
        raise RecordingError(f"{path}: the input {found[0]} has {int(np.sum(~np.isfinite(command)))} missing "
                             "samples; the model cannot be driven through them")
    channels = {}
    for name, si in CHANNELS.items():
        if name in cols:
            v = column(name, si)
            bad = int(np.sum(~np.isfinite(v)))
            if bad == v.size:
                raise RecordingError(f"{path}: channel {name} has no valid sample")
            if bad:
                notes.append(f"{name}: {bad} missing samples left out of the fit")
                v = np.where(np.isfinite(v), v, np.nan)
            channels[name] = v
    if not channels:
        raise RecordingError(f"{path}: no measured channel; expected any of {', '.join(CHANNELS)}")
    x = v = a = None
    if "x_rod" in cols:
        x = column("x_rod", "m")
        if not np.all(np.isfinite(x)):
            raise RecordingError(f"{path}: x_rod has missing samples; the rod's motion drives the model")
        if "v_rod" in cols:
            v = column("v_rod", "m/s")
            a = _differentiate(t, v, 1)
        else:
            v, a = _differentiate(t, x, 1), _differentiate(t, x, 2)
            notes.append("v_rod and a_rod taken from x_rod (Savitzky-Golay)")
    elif "v_rod" in cols:
        raise RecordingError(f"{path}: v_rod without x_rod; give the rod's position too")
    unknown = [str(cols[k][0]) for k in cols if k not in (*TIME, *INPUTS, *CHANNELS, *ROD)]
    if unknown:
        notes.append(f"ignored columns: {', '.join(unknown)}")
    # a table made in memory by make_recording says how its inputs were played (its attrs): read back the same way
    interp = {**INTERPOLATION, **(getattr(df, "attrs", {}) or {}).get("interpolation", {})}
    return Recording(str(path), sha256, t, loop, command, channels, x, v, a, tuple(notes), interp)


def _differentiate(t: np.ndarray, y: np.ndarray, order: int, window: float = 0.02) -> np.ndarray:
    """A Savitzky-Golay derivative (cubic, ``window`` [s]) on a uniform resampling, back on the samples."""
    from scipy.signal import savgol_filter

    step = float(np.median(np.diff(t)))
    tu = np.arange(t[0], t[-1] + step / 2, step)
    n = max(5, int(round(window / step)) | 1)
    if n > tu.size:
        return np.zeros_like(y)
    du = savgol_filter(np.interp(tu, t, y), n, 3, deriv=order, delta=step)
    return np.interp(t, tu, du)


def noise_sigma(y: np.ndarray) -> float:
    """The standard deviation of white noise on a smooth signal, from its second differences.

    The second difference of white noise of variance s^2 has variance 6 s^2; the median absolute deviation
    (times 1.4826) makes the estimate robust to the signal's own steps and to outliers.
    """
    y = np.asarray(y, float)
    y = y[np.isfinite(y)]
    if y.size < 5:
        return 0.0
    d2 = np.diff(y, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def make_recording(bench, scenario, duration: float, *, rate: float = 1000.0, loop: str = "closed",
                   noise: dict | None = None, quantisation: dict | None = None, channels=("F_m", "P1", "P2"),
                   seed: int = 0, jitter: float = 0.0, interpolation=None):
    """A recording of ``bench`` (perhaps perturbed: the truth) under ``scenario``, as a DataFrame with units.

    ``noise``: channel -> standard deviation [SI] of white Gaussian noise; ``quantisation``: channel -> step
    [SI] of the A/D converter; ``rate`` [Hz]; ``jitter``: the sampling instants moved by up to this fraction
    of a period (non-uniform sampling). The time column starts at 0.

    ``interpolation`` says how the bench played its inputs between the samples (``command`` and ``rod``, a
    mapping or one kind for the command; default :data:`INTERPOLATION`): ``zoh``, ``linear`` or ``spline`` drive
    the model with the samples rebuilt that way, ``continuous`` with the scenario's own signal (an ideal
    analogue input). The table's ``attrs["interpolation"]`` says what to read it back with
    (:func:`write_recording` writes it into the file); a ``continuous`` input is stated as ``spline``, the
    nearest reconstruction.

    Examples
    --------
    >>> from pneuforce.model.benchfile import load_bench
    >>> from pneuforce.model.signals import Scenario, Sine
    >>> df = make_recording(load_bench("bertolino2025"), Scenario(Sine(amplitude=300.0, omega=30.0)), 0.1)
    >>> len(df), list(df.columns[:2])
    (101, ['t [s]', 'F_set [N]'])
    """
    import pandas as pd

    from .simulate import simulate

    if not (math.isfinite(rate) and 1.0 <= rate <= 1e6):
        raise InputError(f"rate = {rate!r} Hz: allowed [1, 1e6] Hz")
    if not (math.isfinite(duration) and 0.0 < duration <= 3600.0):
        raise InputError(f"duration = {duration!r} s: allowed (0, 3600] s")
    from ..model.signals import Scenario

    rng = np.random.default_rng(seed)
    n = int(round(duration * rate)) + 1
    check_count("samples", n, MAX_SAMPLES, f"duration {duration:g} s x rate {rate:g} Hz",
                f"a rate of {MAX_SAMPLES / duration:.3g} Hz or less fits this duration")
    t = np.arange(n) / rate
    if jitter:
        t[1:-1] += rng.uniform(-jitter, jitter, n - 2) / rate
    # the model is driven by the recorded input as the bench played it: the scenario sampled on the recording's
    # instants and rebuilt as stated (docs/signals.md S2), or the scenario itself for a continuous input
    from ..model.profiles import RodSampled

    interp = {**INTERPOLATION, **interpolation_spec(interpolation, continuous=True)}
    grid = scenario.evaluate(t)
    tt = tuple(t.tolist())
    cmd_rec = (scenario.command if interp["command"] == "continuous"
               else Sampled(tt, tuple(np.asarray(grid["command"], float).tolist()), interp["command"]))
    x, v, a = (np.asarray(grid[k], float) for k in ("x_rod", "v_rod", "a_rod"))
    moving = bool(np.any(x != x[0]) or x[0] != 0.0)
    rod_rec = (RodSampled(tt, tuple(x.tolist()), tuple(v.tolist()), tuple(a.tolist()), interp["rod"])
               if moving and interp["rod"] != "continuous" else scenario.rod)
    # integrated well below any sensor's noise (rtol 1e-10), so that a fit to noise-free data tests the estimator;
    # 1e-9 for a held input, whose jumps IDAS cannot step past at 1e-10 (its error test fails down to h = 4e-9 s)
    tol = 1e-9 if "zoh" in interp.values() else 1e-10
    res = simulate(bench, Scenario(cmd_rec, rod_rec), float(t[-1]), t=t, loop=loop, rtol=tol, atol=tol,
                   max_num_steps=10**6)
    cmd = "F_set" if loop == "closed" else "V_ref"
    data = {"t [s]": t, f"{cmd} [{INPUTS[cmd]}]": np.asarray(res[cmd], float)}
    for ch in channels:
        if ch not in CHANNELS:
            raise InputError(f"channel {ch!r}: known are {', '.join(CHANNELS)}")
        y = np.asarray(res[ch], float).copy()
        sd = (noise or {}).get(ch, 0.0)
        if sd:
            y = y + rng.normal(0.0, sd, y.size)
        q = (quantisation or {}).get(ch, 0.0)
        if q:
            y = q * np.round(y / q)
        data[f"{ch} [{CHANNELS[ch]}]"] = y
    x = np.asarray(res["x_rod"], float)
    if np.any(x != x[0]) or x[0] != 0.0:
        data["x_rod [m]"] = x
        data["v_rod [m/s]"] = np.asarray(res["v_rod"], float)
    df = pd.DataFrame(data)
    df.attrs["interpolation"] = {k: ("spline" if v == "continuous" else v) for k, v in interp.items()}
    df.attrs["made_with"] = dict(interp)
    return df


@dataclass(frozen=True)
class FrequencyResponseData:
    """A measured closed-loop frequency response ``F_m/F_set`` about the equilibrium holding ``force`` [N].

    Columns ``omega`` [rad/s] (or ``omega [Hz]``), ``mag_db``, ``phase_deg``; optional ``mag_std`` [dB] and
    ``phase_std`` [deg] (default 0.1 dB and 1 deg) and ``force`` [N] (the first value; default 0).
    """

    path: str
    sha256: str
    omega: np.ndarray
    mag_db: np.ndarray
    phase_deg: np.ndarray
    mag_std: np.ndarray
    phase_std: np.ndarray
    force: float = 0.0
    notes: tuple = field(default_factory=tuple)

    @property
    def name(self) -> str:
        return Path(self.path).name

    @property
    def channels(self) -> dict:
        return {"mag_db": self.mag_db, "phase_deg": self.phase_deg}


def is_frequency_response(path) -> bool:
    """Whether a table has the frequency-response columns (``omega``, ``mag_db``, ``phase_deg``)."""
    names = set(_columns(_read_table(Path(path)), path))
    return {"omega", "mag_db", "phase_deg"} <= names


def read_frequency_response(path) -> FrequencyResponseData:
    """Read and check a measured frequency response (see :class:`FrequencyResponseData`)."""
    path = Path(path)
    df = _read_table(path)
    cols = _columns(df, path)
    missing = [k for k in ("omega", "mag_db", "phase_deg") if k not in cols]
    if missing:
        raise RecordingError(f"{path}: a frequency response needs omega, mag_db, phase_deg; missing {missing}")

    def col(name, default=None):
        if name not in cols:
            return None if default is None else np.full(len(df), float(default))
        try:
            return np.asarray(df[cols[name][0]], dtype=float)
        except (TypeError, ValueError):
            raise RecordingError(f"{path}: column {cols[name][0]!r} holds values that are not numbers") from None

    # a frequency in Hz for an angular one is converted with 2 pi by the unit parser (docs/assumptions.md A9)
    w = _to_si(col("omega"), cols["omega"][1], "rad/s", f"{path}: column {cols['omega'][0]!r}")
    mag, ph = col("mag_db"), col("phase_deg")
    ms, ps = col("mag_std", 0.1), col("phase_std", 1.0)
    ok = np.isfinite(w) & np.isfinite(mag) & np.isfinite(ph)
    notes = [f"{int((~ok).sum())} frequency points with missing values left out"] if (~ok).any() else []
    if ok.sum() < 3:
        raise RecordingError(f"{path}: {int(ok.sum())} valid frequency points; at least 3 are needed")
    if np.any(w[ok] <= 0):
        raise RecordingError(f"{path}: omega must be positive")
    if np.any(ms[ok] <= 0) or np.any(ps[ok] <= 0):
        raise RecordingError(f"{path}: mag_std and phase_std must be positive")
    force = float(col("force")[0]) if "force" in cols else 0.0
    return FrequencyResponseData(str(path), _sha256(path), w[ok], mag[ok], ph[ok], ms[ok], ps[ok], force,
                                 tuple(notes))


def read_any(path, interpolation=None):
    """A recording (its inputs rebuilt by ``interpolation``, see :func:`read_recording`), or a frequency response
    when the file has its columns."""
    return read_frequency_response(path) if is_frequency_response(path) else read_recording(path, interpolation)
