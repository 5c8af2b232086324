"""What the bench may really be: an uncertainty set over its parameters, as data (docs/robustness.md RB1).

A TOML file names a bench and, per parameter, a distribution in the bench file's units:

- ``normal`` (``std``), ``lognormal`` (``std``: the standard deviation of the logarithm, e.g. ``"30 %"``; the
  nominal value is the median), ``uniform`` (``low``, ``high``), ``interval`` (``spread``, e.g. ``"20 %"`` or
  ``"2 K"``: the nominal value plus or minus it, sampled uniformly and taken as a box by the worst case);
- a ``[correlated]`` block (``names``, ``std``, ``correlation``): a joint normal, as a calibration's covariance
  gives it, correlations kept;
- ``[choices]``: parameters that change the plant's structure (``chamber``, ``L_line``...), each a list of the
  values allowed, drawn with equal probability.

Every value passes through the one units module and the bench's own parameter ranges; a sample whose values the
bench refuses (outside a range, or a cross-check such as ``P_d < P_s``) is kept as a failed sample with its reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, PneuforceError, suggest
from ..units import parse_quantity
from .benchfile import load_bench
from .params import CHOICE_KEYS, SPEC_BY_NAME, Bench

__all__ = ["Uncertain", "Correlated", "UncertaintySet", "load_uncertainty", "write_uncertainty", "DISTRIBUTIONS",
           "check_set"]

DISTRIBUTIONS = ("normal", "lognormal", "uniform", "interval")
#: the largest standard deviation of a lognormal's logarithm (its three-deviation box a factor exp(45) wide)
LOG_STD_MAX = 15.0


class UncertaintyError(InputError):
    """An uncertainty file that cannot be read: the message names the file, the key, the value and the rule."""


@dataclass(frozen=True)
class Uncertain:
    """One parameter's distribution, in SI: ``normal``/``lognormal`` use ``a`` (std; of the log for lognormal),
    ``uniform``/``interval`` the bounds ``a`` to ``b``."""

    name: str
    dist: str
    a: float
    b: float = 0.0
    note: str = ""

    def bounds(self, nominal: float, k: float = 3.0) -> tuple[float, float]:
        """The box the worst case searches: the bounds, or ``k`` standard deviations about the nominal value."""
        if self.dist in ("uniform", "interval"):
            return self.a, self.b
        if self.dist == "normal":
            return nominal - k * self.a, nominal + k * self.a
        return nominal * np.exp(-k * self.a), nominal * np.exp(k * self.a)

    def draw(self, nominal: float, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Samples from standard normals ``z`` (normal, lognormal) or uniforms ``u`` on [0, 1)."""
        if self.dist == "normal":
            return nominal + self.a * z
        if self.dist == "lognormal":
            return nominal * np.exp(self.a * z)
        return self.a + (self.b - self.a) * u


@dataclass(frozen=True)
class Correlated:
    """A joint normal over ``names`` with standard deviations ``std`` and correlation matrix ``corr`` (SI)."""

    names: tuple
    std: np.ndarray
    corr: np.ndarray

    @property
    def cov(self) -> np.ndarray:
        return self.corr * np.outer(self.std, self.std)


@dataclass
class UncertaintySet:
    """A bench and what is uncertain about it."""

    bench: Bench
    params: tuple = ()
    correlated: Correlated | None = None
    choices: dict = field(default_factory=dict)
    force: float = 1000.0
    source: str = ""

    @property
    def names(self) -> tuple:
        return tuple(p.name for p in self.params) + (self.correlated.names if self.correlated else ()) + \
            tuple(self.choices)

    def sample(self, n: int, seed: int = 0) -> list[dict]:
        """``n`` draws (a dict of SI values per sample), reproducible from ``seed``."""
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 10_000_000:
            raise UncertaintyError(f"samples = {n!r}: a whole number in [1, 1e7]")
        rng = np.random.default_rng(seed)
        cols: dict = {}
        for p in self.params:
            cols[p.name] = p.draw(float(getattr(self.bench, p.name)), rng.standard_normal(n), rng.random(n))
        if self.correlated is not None:
            c = self.correlated
            mean = np.array([float(getattr(self.bench, k)) for k in c.names])
            x = rng.multivariate_normal(mean, c.cov, size=n, method="cholesky")
            for j, k in enumerate(c.names):
                cols[k] = x[:, j]
        for k, values in self.choices.items():
            cols[k] = [values[i] for i in rng.integers(0, len(values), n)]
        return [{k: (v[i].item() if isinstance(v, np.ndarray) else v[i]) for k, v in cols.items()} for i in range(n)]

    def box(self) -> dict:
        """``{name: (low, high)}`` of the continuous parameters (three standard deviations for the normal ones)."""
        out = {p.name: p.bounds(float(getattr(self.bench, p.name))) for p in self.params}
        if self.correlated is not None:
            for k, s in zip(self.correlated.names, self.correlated.std, strict=True):
                v = float(getattr(self.bench, k))
                out[k] = (v - 3 * s, v + 3 * s)
        return out


def _unit(name: str) -> str:
    spec = SPEC_BY_NAME[name]
    return "" if spec.unit == "-" else spec.unit


def _q(src: str, where: str, value, unit: str, nominal: float | None = None) -> float:
    """A quantity in SI; ``"20 %"`` is relative to ``nominal``."""
    if isinstance(value, str) and value.strip().endswith("%"):
        if nominal is None:
            raise UncertaintyError(f"{src}: {where} = {value!r}: a percentage is allowed for a spread only")
        try:
            x = abs(nominal) * float(value.strip()[:-1]) / 100.0
        except ValueError:
            raise UncertaintyError(f"{src}: {where} = {value!r}: expected a number before '%'") from None
        if not np.isfinite(x):
            raise UncertaintyError(f"{src}: {where} = {value!r}: must be a finite percentage")
        return x
    try:
        x = float(parse_quantity(value, unit)) if unit else float(value)
    except (ValueError, TypeError) as exc:
        raise UncertaintyError(f"{src}: {where} = {value!r}: {exc}") from None
    if not np.isfinite(x):
        raise UncertaintyError(f"{src}: {where} = {value!r}: must be a finite number")
    return x


def _parameter(src: str, bench: Bench, name: str, entry) -> Uncertain:
    if name not in SPEC_BY_NAME:
        raise UncertaintyError(f"{src}: [parameters] {name!r} is not a bench parameter{suggest(name, SPEC_BY_NAME)}")
    if SPEC_BY_NAME[name].integer:
        raise UncertaintyError(f"{src}: [parameters] {name}: a whole number; give its values under [choices]")
    if not isinstance(entry, dict) or "dist" not in entry:
        raise UncertaintyError(f"{src}: [parameters] {name} needs a table with 'dist' (one of "
                               f"{', '.join(DISTRIBUTIONS)})")
    dist = entry["dist"]
    if dist not in DISTRIBUTIONS:
        raise UncertaintyError(f"{src}: [parameters] {name}.dist = {dist!r}{suggest(dist, DISTRIBUTIONS)}: one of "
                               f"{', '.join(DISTRIBUTIONS)}")
    need = {"normal": ("std",), "lognormal": ("std",), "uniform": ("low", "high"), "interval": ("spread",)}[dist]
    extra = set(entry) - {"dist", "note", *need}
    missing = [k for k in need if k not in entry]
    if extra or missing:
        raise UncertaintyError(f"{src}: [parameters] {name} ({dist}) takes {', '.join(need)} (and note); "
                               + (f"unknown {sorted(extra)}" if extra else f"missing {missing}"))
    nominal, unit = float(getattr(bench, name)), _unit(name)
    note = str(entry.get("note", ""))
    if dist in ("normal", "lognormal"):
        std = _q(src, f"{name}.std", entry["std"], "" if dist == "lognormal" else unit, nominal)
        if dist == "lognormal" and isinstance(entry["std"], str) and entry["std"].strip().endswith("%"):
            std = float(entry["std"].strip()[:-1]) / 100.0  # the log's standard deviation, as a fraction
        if not std > 0:
            raise UncertaintyError(f"{src}: [parameters] {name}.std = {entry['std']!r}: must be > 0")
        if dist == "lognormal" and not std <= LOG_STD_MAX:  # exp(3 std): a factor of 8e19 at most
            raise UncertaintyError(f"{src}: [parameters] {name}.std = {entry['std']!r}: the logarithm's standard "
                                   f"deviation, allowed (0, {LOG_STD_MAX:g}] (a factor of e^{3 * LOG_STD_MAX:g} "
                                   "at three of them); e.g. \"30 %\"")
        return Uncertain(name, dist, std, note=note)
    if dist == "interval":
        s = _q(src, f"{name}.spread", entry["spread"], unit, nominal)
        if not s > 0:
            raise UncertaintyError(f"{src}: [parameters] {name}.spread = {entry['spread']!r}: must be > 0")
        return Uncertain(name, dist, nominal - s, nominal + s, note)
    lo, hi = (_q(src, f"{name}.{k}", entry[k], unit) for k in ("low", "high"))
    if not lo < hi:
        raise UncertaintyError(f"{src}: [parameters] {name}: low = {entry['low']!r} must be below high = "
                               f"{entry['high']!r}")
    return Uncertain(name, dist, lo, hi, note)


def _correlated(src: str, bench: Bench, block: dict) -> Correlated:
    names = tuple(block.get("names", ()))
    for k in names:
        if k not in SPEC_BY_NAME:
            raise UncertaintyError(f"{src}: [correlated] names: {k!r} is not a bench parameter"
                                   f"{suggest(k, SPEC_BY_NAME)}")
    std = np.array([_q(src, f"[correlated] std of {k}", v, _unit(k), float(getattr(bench, k)))
                    for k, v in zip(names, block.get("std", ()), strict=False)])
    corr = np.asarray(block.get("correlation", np.eye(len(names))), float)
    if len(names) < 2 or std.shape != (len(names),) or corr.shape != (len(names), len(names)):
        raise UncertaintyError(f"{src}: [correlated] needs names (two or more), a std for each and a "
                               f"{len(names)} x {len(names)} correlation matrix")
    if not np.allclose(corr, corr.T) or not np.allclose(np.diag(corr), 1.0) or np.any(std <= 0):
        raise UncertaintyError(f"{src}: [correlated] the correlation matrix must be symmetric with ones on its "
                               "diagonal, every std > 0")
    if np.min(np.linalg.eigvalsh(corr)) < -1e-12:
        raise UncertaintyError(f"{src}: [correlated] the correlation matrix is not positive semi-definite "
                               f"(smallest eigenvalue {np.min(np.linalg.eigvalsh(corr)):.3g})")
    return Correlated(names, std, corr)


def load_uncertainty(path, bench: Bench | str | None = None) -> UncertaintySet:
    """Read an uncertainty file (docs/robustness.md RB1); ``bench`` overrides the file's ``bench``."""
    from ..specfile import read_toml

    p, data = read_toml(path, "uncertainty file")
    src = str(p)
    known = {"bench", "force", "parameters", "correlated", "choices", "note"}
    extra = set(data) - known
    if extra:
        k = sorted(extra)[0]
        raise UncertaintyError(f"{src}: unknown key {k!r}{suggest(k, known)}; known: {', '.join(sorted(known))}")
    if isinstance(bench, Bench):
        b = bench
    else:
        ref = bench or data.get("bench", "bertolino2025")
        beside = p.parent / str(ref)  # a bench file named by a path is found beside the uncertainty file first
        b = load_bench(beside if bench is None and str(ref).endswith(".toml") and beside.is_file() else ref)
    force = _q(src, "force", data.get("force", 1000.0), "N")
    params = tuple(_parameter(src, b, k, v) for k, v in data.get("parameters", {}).items())
    corr = _correlated(src, b, data["correlated"]) if "correlated" in data else None
    twice = set(p.name for p in params) & set(corr.names if corr else ())
    if twice:
        raise UncertaintyError(f"{src}: {sorted(twice)[0]!r} is both in [parameters] and in [correlated]")
    choices = {}
    for k, values in data.get("choices", {}).items():
        if not isinstance(values, list) or not values:
            raise UncertaintyError(f"{src}: [choices] {k} = {values!r}: a non-empty list of allowed values")
        if k in CHOICE_KEYS:
            bad = [v for v in values if v not in CHOICE_KEYS[k]]
            if bad:
                raise UncertaintyError(f"{src}: [choices] {k}: {bad[0]!r} is not one of "
                                       f"{', '.join(map(repr, CHOICE_KEYS[k]))}")
            choices[k] = list(values)
        elif k in SPEC_BY_NAME:
            choices[k] = [_q(src, f"[choices] {k}", v, _unit(k)) for v in values]
        else:
            raise UncertaintyError(f"{src}: [choices] {k!r} is not a bench parameter or choice")
    unc = UncertaintySet(b, params, corr, choices, force, src)
    check_set(unc)
    return unc


def check_set(unc: UncertaintySet) -> None:
    """The whole set against its bench before any sample is drawn: the force finite; every parameter's box (its
    bounds, or three standard deviations about the nominal value for a normal or lognormal one) inside the
    parameter's range; every choice a value the bench takes. ``UncertaintyError`` names the parameter, its box and
    the range (docs/robustness.md RB1)."""
    src, b = unc.source, unc.bench
    if not (np.isfinite(unc.force) and abs(unc.force) <= 1e8):
        raise UncertaintyError(f"{src}: force = {unc.force!r} N: a finite force within [-1e8, 1e8] N")
    for name, (lo, hi) in unc.box().items():
        spec = SPEC_BY_NAME[name]
        how = next((p.dist for p in unc.params if p.name == name), "correlated")
        which = "its bounds" if how in ("uniform", "interval") else "its three standard deviations"
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise UncertaintyError(f"{src}: {name}: the box [{lo:.4g}, {hi:.4g}]{spec.unit_text} is not finite")
        if not (spec.contains(lo) and spec.contains(hi)):
            raise UncertaintyError(f"{src}: {name}: {which} make the box [{lo:.4g}, {hi:.4g}]{spec.unit_text}, "
                                   f"which leaves the bench's range {spec.range_text()}; narrow it")
    for k, values in unc.choices.items():
        for v in values:
            try:
                b.replace(**{k: v})
            except PneuforceError as exc:
                raise UncertaintyError(f"{src}: [choices] {k} = {v!r}: the bench refuses it ({exc})") from None


def write_uncertainty(path, bench_ref: str, names, std, correlation, *, force: float = 1000.0, note: str = "") -> None:
    """Write an uncertainty file whose ``[correlated]`` block is a joint normal over ``names`` (SI standard
    deviations ``std``, ``correlation``), as a calibration's covariance gives it (one name: a normal entry under
    ``[parameters]``); ``bench_ref`` is written as the file's ``bench`` (a shipped name, or a bench file's path
    relative to this file). Read back and checked by :func:`load_uncertainty` before it replaces any old file."""
    import json
    from pathlib import Path

    from ..outputs import atomic_path

    # Written line by line: the project reads TOML with the standard library's tomllib and has no writer; the
    # file is a few fixed lines, and it is read back by load_uncertainty before it is published.
    names, std, corr = list(names), np.asarray(std, float), np.atleast_2d(np.asarray(correlation, float))
    head = " ".join(note.split()) or "an uncertainty set (docs/robustness.md RB1)"
    lines = [f"# {head}", f"bench = {json.dumps(str(bench_ref))}", f'force = "{float(force):g} N"', ""]
    if len(names) == 1:
        lines += ["[parameters]", f'{names[0]} = {{ dist = "normal", std = {float(std[0])!r} }}']
    else:
        rows = ",\n  ".join("[" + ", ".join(f"{c:.12g}" for c in row) + "]" for row in corr)
        lines += ["[correlated]", "names = [" + ", ".join(f'"{n}"' for n in names) + "]",
                  "std = [" + ", ".join(repr(float(v)) for v in std) + "]", f"correlation = [\n  {rows},\n]"]
    with atomic_path(Path(path)) as tmp:  # staged beside it, so a relative bench reference resolves the same
        tmp.write_text("\n".join(lines) + "\n")
        load_uncertainty(tmp)
