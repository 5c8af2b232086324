"""The design file: its schema, reader, writer and content hash (docs/design.md).

A design is one TOML file, ``kind = "design"``, holding

* ``[requirements]``: the margins, the peak sensitivity, the bandwidth or crossover, the linear models the margins
  must hold on, an uncertainty set (every corner, or a probability) and a load-simulation profile with the surplus
  force allowed;
* ``[bench]``: the bench file's path (relative to the design file) and the SHA-256 of its content;
* ``[controller]``: the kind (``pi``, ``pi+ff_linear``, ``pi+ff_flow``, ``pi+ff_flow_preview``, ``smc``,
  ``smc_st``, ``mpc``) and every parameter, derived ones included and named in ``derived`` (the PI's tracking time
  is :func:`~pneuforce.model.pi.tracking_time` of its gains, computed here and nowhere else);
* ``[verification]``, written by the toolkit (:mod:`~pneuforce.design.verify`): each requirement's value on each
  model, pass or fail, the toolkit's version, the date and the design's hash.

A bench file is a design too (:func:`load_design`): its own PI gains at 1 ms, no requirements. The hash
(:func:`design_hash`) is over what the design *is* -- the bench's values, the controller, the requirements and the
content of the uncertainty set -- not over its name, dates or verification, so two fronts that hold the same design
name it alike.

Long because the schema of the three controller families (the PI's, the sliding-mode law's and the MPC's fields,
each with its unit and range) is declared here in full: it is the file format's one home.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, JobSpecError
from ..model.benchfile import bench_path, load_bench
from ..model.params import PROVENANCES as BENCH_PROVENANCES
from ..model.params import Bench
from ..model.pi import ANTI_WINDUP, DISCRETISATIONS, tracking_time
from ..specfile import REQUIRED, Field, SpecKind, Table, read_table

__all__ = ["Design", "DESIGN_SPEC", "CONTROLLER_KINDS", "DESIGN_PROVENANCES", "load_design", "design_from_bench",
           "write_design", "design_hash", "file_sha256", "pi_parameters", "is_design_file", "toolkit_version",
           "pi_design", "smc_design_record", "PI_KINDS", "SMC_KINDS", "bench_of", "pi_design_only", "mpc_design_record"]

#: where a design came from (the artefacts name it beside the hash)
DESIGN_PROVENANCES = ("paper", "bench", "tuned", "robust", "fitted", "edited", "sized")
#: the PI family: the PI alone and the PI with each feedforward of the load simulation (docs/controllers.md K5)
PI_KINDS = ("pi", "pi+ff_linear", "pi+ff_flow", "pi+ff_flow_preview")
SMC_KINDS = ("smc", "smc_st")
CONTROLLER_KINDS = PI_KINDS + SMC_KINDS + ("mpc",)
MODELS = ("secant", "jacobian")

_TS = Field("Ts", unit="s", lo=0.0, hi=0.1, lo_open=True, default=1e-3, doc="the sample period the law runs at")
_DERIVED = Field("derived", "choices", choices=("T_aw",), length=(0, None), default=(),
                 doc="the parameters computed from the others (by the toolkit, not chosen)")
_PI_FIELDS = (
    Field("K_p", unit="V/V", lo=0.0, hi=1e6, default=REQUIRED, doc="proportional gain"),
    Field("K_i", unit="1/s", lo=0.0, hi=1e8, default=REQUIRED, doc="integral gain"),
    Field("T_aw", unit="s", lo=0.0, hi=1e3, lo_open=True, default=None,
          doc="anti-windup tracking time (unset: K_p/K_i, derived)"),
    Field("anti_windup", "choice", choices=ANTI_WINDUP, default="back-calculation", doc="anti-windup scheme"),
    _TS,
    Field("method", "choice", choices=DISCRETISATIONS, default="zoh", doc="the PI's discretisation (docs K2)"),
    _DERIVED,
)
_SMC_FIELDS = (
    _TS,
    Field("lam", unit="1/s", lo=0.0, hi=1e6, lo_open=True, default=REQUIRED, doc="the integral's corner"),
    Field("k", unit="N/s", lo=0.0, hi=1e12, lo_open=True, default=REQUIRED, doc="the switching gain"),
    Field("phi", unit="N", lo=0.0, hi=1e9, lo_open=True, default=REQUIRED, doc="the boundary layer"),
    Field("alpha", unit="N^0.5/s", lo=0.0, hi=1e12, default=0.0, doc="super-twisting gain (smc_st)"),
    Field("alpha_max", unit="N^0.5/s", lo=0.0, hi=1e12, default=0.0, doc="adaptive gain's upper bound"),
    Field("beta_ratio", unit="1/s", lo=0.0, hi=1e12, default=0.0, doc="beta = beta_ratio alpha"),
    Field("mu", unit="N", lo=0.0, hi=1e9, default=0.0, doc="the adaptation's band"),
    Field("adapt_rate", unit="N^0.5/s^2", lo=0.0, hi=1e15, default=0.0, doc="adaptation rate (0: fixed gain)"),
    Field("friction", "bool", default=True, doc="the friction's rate in the equivalent control"),
    Field("lead", "integer", lo=0, hi=1000, default=0, doc="preview of the actuator's command [samples]"),
    Field("v_brk_ff", unit="m/s", lo=0.0, hi=10.0, default=0.0, doc="breakaway speed of the friction model"),
)
_MPC_FIELDS = (
    _TS,
    Field("N", "integer", lo=1, hi=500, default=20, doc="horizon [samples]"),
    Field("q_force", unit="-", lo=0.0, hi=1e9, lo_open=True, default=1.0, doc="weight on the force error (kN^2)"),
    Field("r_du", unit="-", lo=0.0, hi=1e9, lo_open=True, default=0.05, doc="weight on the command's moves"),
    Field("du_max", unit="-", lo=0.0, hi=2.0, lo_open=True, default=0.5, doc="largest move a step (V/V_max)"),
    Field("rho", unit="-", lo=0.0, hi=1e12, default=1e4, doc="weight on the pressure softening (bar^2)"),
    Field("rho1", unit="-", lo=0.0, hi=1e12, default=1e2, doc="exact penalty on the softening"),
    Field("model", "choice", choices=MODELS, default="jacobian", doc="the prediction model"),
    Field("point_force", unit="N", lo=-1e7, hi=1e7, default=None, doc="linearise at this force (unset: the paper's)"),
    Field("rod_preview", "bool", default=False, doc="the rod speed over the horizon as a known disturbance"),
)

REQUIREMENTS = Table("requirements", (
    Field("gm", unit="dB", lo=0.0, hi=60.0, lo_open=True, default=None, doc="least gain margin"),
    Field("pm", unit="deg", lo=0.0, hi=180.0, lo_open=True, hi_open=True, default=None, doc="least phase margin"),
    Field("ms", unit="-", lo=1.0, hi=100.0, lo_open=True, default=None, doc="largest peak sensitivity"),
    Field("bandwidth", unit="Hz", lo=0.0, hi=1e5, lo_open=True, default=None,
          doc="least -3 dB closed-loop bandwidth (a cycle frequency)"),
    Field("crossover", unit="rad/s", lo=0.0, hi=1e6, lo_open=True, default=None,
          doc="the gain crossover placed by the tuner (recorded; the margins are what is checked)"),
    Field("models", "choices", choices=MODELS, length=(1, 2), default=MODELS,
          doc="the linear models the margins must hold on"),
    Field("overshoot", unit="%", lo=0.0, hi=1000.0, default=None,
          doc="largest overshoot of the nonlinear plant's step"),
    Field("uncertainty", "path", default=None, doc="an uncertainty set whose worst plant must meet gm and pm"),
    Field("uncertainty_sha256", "string", default=None, doc="the set's content hash (written by the toolkit)"),
    Field("probability", unit="-", lo=0.5, hi=1.0, hi_open=True, default=None,
          doc="with uncertainty: hold gm and pm at this share of its draws (unset: at its worst plant)"),
    Field("samples", "integer", lo=100, hi=100000, default=400, doc="with probability: the draws counted on"),
    Field("loadsim", "path", default=None, doc="a load-simulation profile the surplus force is measured on"),
    Field("surplus_rms", unit="N", lo=0.0, hi=1e7, lo_open=True, default=None,
          doc="with loadsim: largest RMS surplus force"),
    Field("surplus_peak", unit="N", lo=0.0, hi=1e7, lo_open=True, default=None,
          doc="with loadsim: largest peak surplus force"),
), doc="What the design must meet; every key optional (a bench file as a design has none).")

DESIGN_SPEC = SpecKind(
    "design", "design file",
    "One design: a bench, a controller with every parameter, its requirements and how it was verified "
    "(docs/design.md). Written by `tune --out`, `mpc --save-design`, the studio's save and `check --in-place`; read "
    "by `check`, `export` and every command that takes a bench.",
    (Field("kind", "choice", choices=("design",), default=REQUIRED, doc="marks the file as a design"),
     Field("name", "string", default=None, doc="a name for people (not hashed)"),
     Field("provenance", "choice", choices=DESIGN_PROVENANCES, default="edited", doc="where the design came from"),
     Field("created", "string", default=None, doc="when it was written (ISO 8601, UTC)"),
     Field("toolkit", "string", default=None, doc="the pneuforce version that wrote it")),
    (Table("bench", (Field("path", "path", default=REQUIRED, doc="the bench file, relative to the design file"),
                     Field("sha256", "string", default=None,
                           doc="the bench file's content hash (written by the toolkit; check: stale if it differs)")),
           doc="The bench the design is for.", required=True),
     Table("controller", (), doc="The controller and every parameter (SI, or unit strings).",
           kinds={"pi": _PI_FIELDS, "pi+ff_linear": _PI_FIELDS, "pi+ff_flow": _PI_FIELDS,
                  "pi+ff_flow_preview": _PI_FIELDS, "smc": _SMC_FIELDS, "smc_st": _SMC_FIELDS, "mpc": _MPC_FIELDS},
           default_kind="pi", required=True),
     REQUIREMENTS,
     Table("verification", doc="Written by the toolkit (`check --in-place`, `tune --out`): each requirement on each "
           "model with pass or fail, the version, the date and the design's hash.", free=True)),
)


def toolkit_version() -> str:
    """The installed pneuforce's version (the package metadata; the package itself is above this layer)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pneuforce")
    except PackageNotFoundError:  # pragma: no cover - run from a source tree without installing
        return "unknown"


def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def pi_parameters(K_p: float, K_i: float, *, T_aw: float | None = None, anti_windup: str = "back-calculation",
                  Ts: float = 1e-3, method: str = "zoh") -> dict:
    """The PI's parameters with the derived ones: ``T_aw`` (when not given) is the tracking time that follows the
    gains (:func:`~pneuforce.model.pi.tracking_time`; the bench's own when ``K_i = 0``, which has no integral time)
    and is listed in ``derived``. The one place a design's PI is completed: the tuner, the studio and the reader
    call it."""
    derived = ()
    if T_aw is None:
        if not K_i > 0:
            raise InputError(f"K_i = {K_i!r} 1/s: a PI without integral action needs its T_aw given")
        T_aw, derived = tracking_time(K_p, K_i), ("T_aw",)
    return {"K_p": float(K_p), "K_i": float(K_i), "T_aw": float(T_aw), "anti_windup": anti_windup, "Ts": float(Ts),
            "method": method, "derived": derived}


@dataclass(frozen=True)
class Design:
    """A design in memory (docs/design.md): the bench, the controller's kind and parameters (SI), the requirements
    (SI; absent keys left out), where it came from and, once verified, its verification.

    ``bench`` is the bench file's own parameters (its gains unchanged); :meth:`controlled_bench` is the bench with
    the design's PI in it, the one every run of the design takes."""

    bench: Bench
    controller: dict
    requirements: dict = field(default_factory=dict)
    provenance: str = "edited"
    name: str = ""
    bench_file: str | None = None
    bench_sha256: str | None = None
    verification: dict | None = None
    source: str = "<memory>"
    created: str | None = None

    @property
    def kind(self) -> str:
        return self.controller["kind"]

    @property
    def Ts(self) -> float:
        """The controller's sample period [s]."""
        return float(self.controller["Ts"])

    @property
    def hash(self) -> str:
        """:func:`design_hash` of this design."""
        return design_hash(self)

    def controlled_bench(self) -> Bench:
        """The bench with the design's PI (``K_p``, ``K_i``, ``T_aw``, anti-windup) in it, each with the design's
        provenance (``derived`` for the derived ones); the bench unchanged for a sliding-mode law or an MPC."""
        c = self.controller
        if self.kind not in PI_KINDS:
            return self.bench
        b = self.bench.replace(K_p=c["K_p"], K_i=c["K_i"], T_aw=c["T_aw"], anti_windup=c["anti_windup"])
        prov = "tuned" if self.provenance in ("tuned", "robust", "sized") else self.provenance
        if prov == "bench" or (c["K_p"], c["K_i"], c["T_aw"]) == (self.bench.K_p, self.bench.K_i, self.bench.T_aw):
            prov = None  # the bench's own gains: the bench file's provenance of them stands
        stamp = {k: ("derived" if k in c["derived"] else prov) for k in ("K_p", "K_i", "T_aw")}
        stamp = {k: v for k, v in stamp.items() if v is not None and v in BENCH_PROVENANCES}
        notes = {k: f"design {self.hash[:12]} ({self.provenance})" for k in stamp}
        return b.restated(stamp, notes)

    def smc_design(self):
        """The sliding-mode law of a ``smc``/``smc_st`` design as :class:`~pneuforce.control.smc.SMCDesign`."""
        from ..control.smc import SMCDesign

        if self.kind not in SMC_KINDS:
            raise InputError(f"design {self.source}: controller kind {self.kind!r} is not a sliding-mode law")
        c = {k: v for k, v in self.controller.items() if k != "kind"}
        return SMCDesign(variant=self.kind, derivation={"design": self.hash}, **c)

    def mpc_settings(self):
        """The MPC of a ``mpc`` design as :class:`~pneuforce.control.mpc.MPCSettings`."""
        from ..control.mpc import MPCSettings

        if self.kind != "mpc":
            raise InputError(f"design {self.source}: controller kind {self.kind!r} is not an MPC")
        return MPCSettings(**{k: v for k, v in self.controller.items() if k != "kind"})

    def stale_files(self) -> list[dict]:
        """The files the design names whose content no longer has the recorded SHA-256 (the bench file, the
        uncertainty set): ``{file, recorded, current}`` each; empty when the design is what was verified."""
        out = []
        checks = [(self.bench_file, self.bench_sha256)]
        if self.requirements.get("uncertainty"):
            checks.append((self.requirements["uncertainty"], self.requirements.get("uncertainty_sha256")))
        for f, recorded in checks:
            if f and recorded and Path(f).is_file():
                now = file_sha256(f)
                if now != recorded:
                    out.append({"file": str(f), "recorded": recorded, "current": now})
        return out

    def with_verification(self, verification: dict) -> Design:
        return dataclasses.replace(self, verification=verification)

    def stamp(self) -> dict:
        """What every artefact of the design names: its hash, its provenance and its bench."""
        return {"design_hash": self.hash, "design_provenance": self.provenance, "design_source": self.source,
                "controller": self.kind, "bench": self.bench.name}


def _canonical(x):
    """Numbers rounded to 12 significant digits (a value read back from its TOML text hashes alike), tuples as
    lists, keys sorted by :func:`json.dumps`."""
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if isinstance(x, int):
        return x
    if isinstance(x, float):
        return float(f"{x:.12g}") if math.isfinite(x) else str(x)
    if isinstance(x, dict):
        return {str(k): _canonical(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_canonical(v) for v in x]
    return str(x)


def design_hash(d: Design) -> str:
    """SHA-256 (hex) of what the design is: every bench value and choice, the controller, the requirements (an
    uncertainty set by its content hash, a load-simulation profile by its name). Not hashed: names, paths, dates,
    the verification."""
    bench = {**d.bench.to_dict(), "anti_windup": d.bench.anti_windup, "chamber": d.bench.chamber}
    req = {k: v for k, v in d.requirements.items() if k not in ("uncertainty", "uncertainty_sha256", "loadsim")}
    if "loadsim" in d.requirements:
        req["loadsim"] = Path(d.requirements["loadsim"]).name
    if "uncertainty" in d.requirements:  # the set by its content (as it is now: a stale one hashes otherwise)
        u = Path(d.requirements["uncertainty"])
        req["uncertainty"] = file_sha256(u) if u.is_file() else d.requirements.get("uncertainty_sha256")
    body = {"bench": bench, "controller": d.controller, "requirements": req}
    return hashlib.sha256(json.dumps(_canonical(body), sort_keys=True).encode()).hexdigest()


def bench_of(name_or_path, what: str = "this command") -> Bench:
    """The bench a command runs on when given a bench or a design: a design's bench with its PI in it
    (:meth:`Design.controlled_bench`), a bench as it is. The one reader every PI command's bench argument goes
    through, so a PI design works wherever a bench does; a sliding-mode or MPC design is refused (``what`` runs the
    bench's PI), never run with the bench's own gains in its name."""
    d = load_design(name_or_path)
    return pi_design_only(d, what).controlled_bench()


def pi_design_only(d: Design, what: str = "this command") -> Design:
    """``d`` when it is a PI design (a bench is one); ``InputError`` naming the kind otherwise."""
    if d.kind not in PI_KINDS:
        where = "mpc --design" if d.kind == "mpc" else "mpc --design, loadsim --design and export"
        raise InputError(f"{d.source}: a design of kind {d.kind!r}; {what} runs the PI (give a PI design or a bench; "
                         f"the {d.kind} runs in {where})")
    return d


def is_design_file(path) -> bool:
    """Whether ``path`` is a TOML file whose top level says ``kind = "design"`` (a bench file has no ``kind``)."""
    p = Path(path)
    if p.suffix != ".toml" or not p.is_file():
        return False
    try:
        return tomllib.loads(p.read_text(encoding="utf-8-sig")).get("kind") == "design"
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError):
        return False


def design_from_bench(bench: Bench, *, Ts: float = 1e-3, method: str = "zoh", provenance: str | None = None) -> Design:
    """A bench as a design: its own PI (its ``T_aw`` as given, not derived) at ``Ts``, no requirements."""
    c = {"kind": "pi", **pi_parameters(bench.K_p, bench.K_i, T_aw=bench.T_aw, anti_windup=bench.anti_windup, Ts=Ts,
                                       method=method)}
    src = bench.source
    sha = file_sha256(src) if src and Path(src).is_file() else None
    prov = provenance or ("paper" if bench.name == "bertolino2025" else "bench")
    return Design(bench, c, {}, prov, bench.name, src if sha else None, sha, None, src)


def pi_design(bench: Bench, K_p: float, K_i: float, *, requirements: dict | None = None, provenance: str = "tuned",
              kind: str = "pi", Ts: float = 1e-3, method: str = "zoh", name: str = "") -> Design:
    """A PI design on ``bench`` (a bench read from its file): the gains, the tracking time derived from them
    (:func:`pi_parameters`), the bench's anti-windup scheme, ``Ts`` and ``method``; ``requirements`` in SI (keys of
    ``[requirements]``, absent or None ones left out)."""
    if kind not in PI_KINDS:
        raise InputError(f"kind = {kind!r}: a PI design is one of {', '.join(PI_KINDS)}")
    c = {"kind": kind, **pi_parameters(K_p, K_i, anti_windup=bench.anti_windup, Ts=Ts, method=method)}
    return _new(bench, c, requirements, provenance, name)


def smc_design_record(bench: Bench, design, *, requirements: dict | None = None, provenance: str = "tuned",
                      name: str = "") -> Design:
    """A sliding-mode design (:class:`~pneuforce.control.smc.SMCDesign`) as a design record."""
    c = {"kind": design.variant, **{f.name: getattr(design, f.name) for f in dataclasses.fields(design)
                                    if f.name not in ("variant", "derivation")}}
    return _new(bench, c, requirements, provenance, name)


def mpc_design_record(bench: Bench, settings, *, requirements: dict | None = None, provenance: str = "edited",
                      name: str = "") -> Design:
    """An MPC's settings (:class:`~pneuforce.control.mpc.MPCSettings`) as a design record: the fields of the design
    file's MPC controller (the solver's tolerances and the Kalman filter's noises stay the settings' defaults)."""
    keep = [f.name for f in DESIGN_SPEC.table("controller").kinds["mpc"]]
    c = {"kind": "mpc", **{k: getattr(settings, k) for k in keep}}
    return _new(bench, c, requirements, provenance, name)


def _new(bench: Bench, controller: dict, requirements: dict | None, provenance: str, name: str) -> Design:
    if provenance not in DESIGN_PROVENANCES:
        raise InputError(f"provenance = {provenance!r}: one of {', '.join(DESIGN_PROVENANCES)}")
    req = {k: v for k, v in (requirements or {}).items() if v is not None}
    if any(k in req for k in ("gm", "pm", "ms", "bandwidth")):
        req.setdefault("models", MODELS)
    for k in ("uncertainty", "loadsim"):
        if k in req:
            req[k] = str(Path(req[k]).resolve())
    src = bench.source
    sha = file_sha256(src) if src and Path(src).is_file() else None
    return Design(bench, controller, req, provenance, name or bench.name, src if sha else None, sha, None)


def load_design(name_or_path) -> Design:
    """A design file, or a bench (a shipped name or a bench file) as a design (:func:`design_from_bench`).

    Raises
    ------
    JobSpecError
        The design file is not valid: the message names the file, the table, the key, the value and what is
        allowed. A bench it names that cannot be read raises the bench reader's error.
    """
    if name_or_path is None or not str(name_or_path).strip():
        raise InputError(f"design = {name_or_path!r}: give a design file (.toml) or a bench name or file")
    if str(name_or_path).endswith(".toml"):
        from ..errors import why_not_a_file

        why = why_not_a_file(Path(name_or_path))
        if why:
            raise InputError(f"design or bench file {str(name_or_path)!r} {why}")
    if not is_design_file(name_or_path):
        return design_from_bench(load_bench(name_or_path))
    p = Path(name_or_path)
    data = tomllib.loads(p.read_text(encoding="utf-8-sig"))
    src = str(p)
    top_names = [f.name for f in DESIGN_SPEC.top]
    allowed = top_names + [t.name for t in DESIGN_SPEC.tables]
    for k in data:
        if k not in allowed:
            from ..errors import suggest

            raise JobSpecError(f"{src}: unknown key {k!r} at the top level{suggest(k, allowed)} (allowed: "
                               f"{', '.join(allowed)})")
    top = read_table({k: v for k, v in data.items() if k in top_names}, Table("top level", DESIGN_SPEC.top), src)
    for t in ("bench", "controller"):
        if t not in data:
            raise JobSpecError(f"{src}: no [{t}] table; a design file needs [bench] and [controller] (pneuforce spec "
                               "design lists every key)")
    bt = read_table(data["bench"], DESIGN_SPEC.table("bench"), src)
    bfile = p.parent / bt["path"]
    if not bfile.is_file():
        bfile = Path(bench_path(bt["path"]))  # a shipped name, or a path from the working folder
    bench = load_bench(bfile)
    ct = read_table(data["controller"], DESIGN_SPEC.table("controller"), src)
    ct = _complete_controller(ct, src)
    req = read_table(data.get("requirements", {}), REQUIREMENTS, src, fill=False)
    if "models" not in req and any(k in req for k in ("gm", "pm", "ms", "bandwidth")):
        req["models"] = MODELS
    for key in ("uncertainty", "loadsim"):
        if key in req:
            req[key] = str(_beside(p, req[key], key, src))
    if "uncertainty" in req:
        req["uncertainty_sha256"] = req.get("uncertainty_sha256") or None
        if req["uncertainty_sha256"] is None:
            req.pop("uncertainty_sha256")
    ver = data.get("verification")
    return Design(bench, ct, req, top.get("provenance", "edited"), top.get("name") or p.stem, str(bfile),
                  bt.get("sha256"), ver if isinstance(ver, dict) else None, src, top.get("created"))


def _beside(design_path: Path, rel: str, key: str, src: str) -> Path:
    """A file a design names: relative to the design's folder, else to the working folder, else shipped."""
    from ..model.benchfile import synthesis_dir

    for cand in (design_path.parent / rel, Path(rel), synthesis_dir() / rel, synthesis_dir() / f"{rel}.toml"):
        if cand.is_file():
            return cand.resolve()
    if key == "uncertainty":
        from ..model.benchfile import models_dir

        for cand in (models_dir() / rel, models_dir() / f"{rel}.toml"):
            if cand.is_file():
                return cand.resolve()
    raise JobSpecError(f"{src}: [requirements] {key} = {rel!r}: no such file (relative to the design's folder)")


def _complete_controller(ct: dict, src: str) -> dict:
    """The controller's table with its derived values (:func:`pi_parameters` for the PI family)."""
    kind = ct["kind"]
    if kind in PI_KINDS:
        given = ct.get("T_aw")
        derived = set(ct.get("derived", ()))
        if "T_aw" in derived or given is None:  # derived: computed from the gains, whatever the file says
            given = None
        try:
            return {"kind": kind, **pi_parameters(ct["K_p"], ct["K_i"], T_aw=given, anti_windup=ct["anti_windup"],
                                                  Ts=ct["Ts"], method=ct["method"])}
        except InputError as exc:
            raise JobSpecError(f"{src}: [controller] {exc}") from None
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in ct.items()}


def _toml_value(v):
    if isinstance(v, tuple):
        return [_toml_value(x) for x in v]
    if isinstance(v, dict):
        return {k: _toml_value(x) for k, x in v.items() if x is not None}
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def write_design(d: Design, path, *, absolute: bool = False) -> Path:
    """Write ``d`` to ``path`` (atomically), the bench and the files it names relative to the file's folder (with
    ``absolute``: by their full paths, for a file that will be moved), the bench's and the uncertainty set's content
    hashes recorded; returns the path. TOML by ``tomli_w`` (the standard library reads TOML but does not write
    it)."""
    import tomli_w

    from ..outputs import write_text

    p = Path(path)
    if p.suffix != ".toml":
        raise InputError(f"design file {str(p)!r}: must end in .toml")
    folder = p.parent.resolve()
    bench_file = d.bench_file or d.bench.source
    if not bench_file or not Path(bench_file).is_file():
        raise InputError(f"design: its bench {d.bench.name!r} has no file to name ({bench_file!r}); save the bench "
                         "first")

    def rel(f):
        return str(Path(f).resolve()) if absolute else os.path.relpath(Path(f).resolve(), folder)

    req = dict(d.requirements)
    for key in ("uncertainty", "loadsim"):
        if key in req:
            req[key] = rel(req[key])
    if "uncertainty" in d.requirements:
        req["uncertainty_sha256"] = file_sha256(d.requirements["uncertainty"])
    data = {"kind": "design", "name": d.name or p.stem, "provenance": d.provenance,
            "created": d.created or _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "toolkit": toolkit_version(),
            "bench": {"path": rel(bench_file), "sha256": d.bench_sha256 or file_sha256(bench_file)},
            "controller": _toml_value(d.controller), "requirements": _toml_value(req)}
    if d.verification:
        data["verification"] = _toml_value(d.verification)
    head = (f"# pneuforce design (docs/design.md): {d.kind} on {d.bench.name}, {d.provenance}; hash {d.hash}\n"
            "# check it with: pneuforce check " + p.name + "\n")
    write_text(p, head + tomli_w.dumps(data))
    return p
