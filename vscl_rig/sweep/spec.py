"""Sweep files: the validated schema of ``config/sweeps/*.yaml`` and the design points they generate.

A sweep file names a base plate config, the parameters to vary (any config field by its path, e.g.
``laminate.plies[*].T0_deg``, ``planform.alpha_deg``, ``patches[0].region``, ``aero.mach``), how to
sample them (a grid, paired lists, a Latin hypercube or uniform random samples with a seed), what to
compute per point (``modes``, ``flutter``, ``control``), the constraints to record (fibre-curvature
limit, a mass limit) and the objectives. Everything that is the user's to fix is refused here, before
any work starts, with one line naming the field and the value (:class:`~vscl_rig.errors.ConfigError`).

Each point is a plain mapping (the base config's ``model_dump`` with the swept fields replaced): it is
hashable by its canonical JSON (:func:`point_key`), the same on every machine.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from vscl_rig.cli.common import parse_range
from vscl_rig.errors import ConfigError, InputError
from vscl_rig.model.aeroelastic.flutter import check_speeds
from vscl_rig.model.config import PlateConfig, config_sha256, load_plate_config, shipped_config_dir

# the per-point quantities a sweep can use as an objective (columns of the results table)
OBJECTIVES = {
    "flutter_speed_m_s": "flutter speed [m/s]",
    "divergence_speed_m_s": "divergence speed [m/s]",
    "critical_speed_m_s": "critical (flutter or divergence) speed [m/s]",
    "flutter_frequency_hz": "flutter frequency [Hz]",
    "f1_hz": "first natural frequency [Hz]",
    "mass_kg": "plate mass [kg]",
    "control_verified_max_m_s": "closed-loop verified airspeed [m/s]",
    "control_verified_ratio": "closed-loop verified airspeed / critical speed",
    "recoverable_disturbance_m": "largest recoverable disturbance at 1.1 x critical speed [m]",
}
COMPUTE = ("modes", "flutter", "control")
_PATH_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\*|\d+)\]|(\.)")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Range(_Strict):
    """Inclusive range: ``num`` values from ``start`` to ``stop`` (linspace) or steps of ``step``.
    For Latin-hypercube and random sampling, ``start`` and ``stop`` are the bounds."""

    start: Annotated[float, Field(allow_inf_nan=False)]
    stop: Annotated[float, Field(allow_inf_nan=False)]
    num: Annotated[int, Field(ge=1)] | None = None
    step: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None

    @model_validator(mode="after")
    def _one_spacing(self):
        if self.num is not None and self.step is not None:
            raise ValueError("give num or step, not both")
        if self.step is not None and self.stop < self.start:
            raise ValueError(f"empty range: stop {self.stop} < start {self.start} with step {self.step}")
        return self

    def values(self) -> list[float]:
        if self.step is not None:
            n = int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1
            raw = self.start + self.step * np.arange(n)
        elif self.num is not None:
            raw = np.linspace(self.start, self.stop, self.num)
        else:
            raise ValueError("a grid needs num or step")
        return [_tidy(v) for v in raw]


class Parameter(_Strict):
    """One swept config field: its path and its values (a list) or a range."""

    path: str
    values: list[Any] | None = None
    range: Range | None = None
    label: str | None = None  # short name for tables and plots (default: the path)

    @model_validator(mode="after")
    def _one_source(self):
        if (self.values is None) == (self.range is None):
            raise ValueError("give either values (a list) or range")
        if self.values is not None and len(self.values) == 0:
            raise ValueError("values: empty list")
        return self

    @property
    def name(self) -> str:
        return self.label or self.path


class Sampling(_Strict):
    """``grid``: every combination; ``zip``: the i-th value of every parameter together; ``lhs``: Latin
    hypercube (scipy.stats.qmc) over the ranges; ``random``: uniform samples. ``seed`` makes the last
    two reproducible."""

    method: Literal["grid", "zip", "lhs", "random"] = "grid"
    samples: Annotated[int, Field(ge=1)] | None = None
    seed: int = 0


class Analysis(_Strict):
    """How each point is computed (the defaults are those of ``vscl-rig flutter`` and ``build``)."""

    speeds: str = "50:300:5"  # p-k airspeeds of the flutter analysis, as --speeds of vscl-rig flutter
    control_speeds: str = "30:320:5"  # model range of the controller schedule, as --speeds of vscl-rig build
    sigma: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None  # pole shift [1/s] (build's)
    disturbance_speed_factor: Annotated[float, Field(gt=0, allow_inf_nan=False)] = 1.1


class Constraints(_Strict):
    """Recorded per point (a point that breaks one is computed and flagged, not dropped)."""

    curvature: bool = True  # the laminate's fibre-path curvature limit (laminate.curvature_limit_1_m)
    max_mass_kg: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None


class Objective(_Strict):
    name: str
    goal: Literal["max", "min"] = "max"

    @model_validator(mode="after")
    def _known(self):
        if self.name not in OBJECTIVES:
            raise ValueError(f"unknown objective {self.name!r} (one of {', '.join(OBJECTIVES)})")
        return self


class Mark(_Strict):
    """A design to mark on the maps (e.g. the paper's), by the swept parameters' values."""

    label: str
    at: dict[str, Any]


class SweepFile(_Strict):
    name: str
    description: str = ""
    base: str  # plate YAML (relative to the sweep file) or a shipped plate name
    parameters: Annotated[list[Parameter], Field(min_length=1)]
    sampling: Sampling = Sampling()
    compute: Annotated[list[Literal["modes", "flutter", "control"]], Field(min_length=1)] = ["flutter"]
    analysis: Analysis = Analysis()
    constraints: Constraints = Constraints()
    objectives: list[Objective] = [Objective(name="critical_speed_m_s")]
    marks: list[Mark] | None = None  # default: the base design
    plot: tuple[str, str] | None = None  # the two parameters of the maps (default: the first two)


# --------------------------------------------------------------------------- config paths
def parse_path(path: str) -> list[str | int]:
    """``laminate.plies[*].T0_deg`` -> ['laminate', 'plies', '*', 'T0_deg'] (indices as int)."""
    tokens: list[str | int] = []
    pos, expect_name = 0, True
    while pos < len(path):
        m = _PATH_TOKEN.match(path, pos)
        if m is None:
            raise ValueError(f"cannot parse {path[pos:]!r}")
        name, index, dot = m.groups()
        if name is not None:
            if not expect_name:
                raise ValueError(f"missing '.' before {name!r}")
            tokens.append(name)
            expect_name = False
        elif index is not None:
            if expect_name:
                raise ValueError("an index must follow a field name")
            tokens.append("*" if index == "*" else int(index))
        else:
            if expect_name:
                raise ValueError("empty field name")
            expect_name = True
        pos = m.end()
    if not tokens or expect_name:
        raise ValueError("the path is empty or ends with '.'")
    return tokens


def _locations(data, tokens: list, where: str = "") -> list[tuple[list, str]]:
    """All concrete (container path, text) locations a path matches in ``data``; KeyError naming the
    first token that is not there."""
    if not tokens:
        return [([], where)]
    head, rest = tokens[0], tokens[1:]
    if head == "*":
        if not isinstance(data, list) or not data:
            raise KeyError(f"{where or 'the config'} is not a non-empty list")
        out = []
        for i, item in enumerate(data):
            out += [([i] + p, t) for p, t in _locations(item, rest, f"{where}[{i}]")]
        return out
    if isinstance(head, int):
        if not isinstance(data, list) or not -len(data) <= head < len(data):
            size = len(data) if isinstance(data, list) else "no"
            raise KeyError(f"{where}[{head}] does not exist ({where} has {size} entries)")
        return [([head] + p, t) for p, t in _locations(data[head], rest, f"{where}[{head}]")]
    if not isinstance(data, dict) or head not in data:
        keys = sorted(data) if isinstance(data, dict) else []
        near = f" (fields there: {', '.join(keys)})" if keys else ""
        raise KeyError(f"{(where + '.' if where else '') + head} does not exist in the base config{near}")
    sub = f"{where}.{head}" if where else head
    return [([head] + p, t) for p, t in _locations(data[head], rest, sub)]


def _get(data, loc: list):
    for key in loc:
        data = data[key]
    return data


def _set(data, loc: list, value) -> None:
    for key in loc[:-1]:
        data = data[key]
    data[loc[-1]] = value


def _tidy(value):
    """Floats to 12 significant digits (0.30000000000000004 -> 0.3), so generated YAMLs read cleanly
    and equal values give equal hashes."""
    if isinstance(value, float) or isinstance(value, np.floating):
        return float(f"{float(value):.12g}")
    return value


def _kind(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        return "list"
    if isinstance(value, dict):
        return "mapping"
    return "none" if value is None else type(value).__name__


def _coerce(value, base, field: str, what: str):
    """A swept value in the type of the base config's value (int fields accept integral numbers)."""
    want, got = _kind(base), _kind(value)
    if want == "number" and got in ("int", "number"):
        return float(value)
    if want == "int" and got == "number" and float(value).is_integer():
        return int(value)
    if want == "none" and got in ("int", "number"):
        return float(value)
    if want == got:
        return value
    raise ConfigError(f"{what}: expected a {want} for {field} (like {base!r}), got {value!r}")


# --------------------------------------------------------------------------- the loaded sweep
@dataclass(frozen=True)
class SweptParameter:
    path: str
    name: str
    locations: tuple  # concrete locations in the config mapping
    values: tuple  # grid/zip: the values; lhs/random: the (lo, hi) bounds or the discrete choices
    continuous: bool  # lhs/random over [start, stop]
    base_value: Any


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the file's settings, the base config and the parameters resolved in it."""

    spec: SweepFile
    source: str
    base_config: PlateConfig
    base_path: Path
    parameters: tuple[SweptParameter, ...]

    @property
    def name(self) -> str:
        return self.spec.name

    def analysis_settings(self) -> dict:
        """What the per-point numbers depend on besides the config (part of each point's key)."""
        return {"compute": sorted(self.spec.compute), **self.spec.analysis.model_dump(),
                "constraints": self.spec.constraints.model_dump()}

    def marks(self) -> list[tuple[str, dict]]:
        if self.spec.marks is not None:
            return [(m.label, dict(m.at)) for m in self.spec.marks]
        base = {}
        for p in self.parameters:
            base[p.path] = p.base_value
        return [(f"{self.base_config.name} (base design)", base)]

    def plot_parameters(self) -> tuple[str, str] | None:
        if self.spec.plot is not None:
            return self.spec.plot
        numeric = [p.path for p in self.parameters if _kind(p.base_value) in ("int", "number")]
        return (numeric[0], numeric[1]) if len(numeric) >= 2 else None

    def points(self) -> list[dict]:
        """The swept values of every point, in order: list of {path: value}."""
        method = self.spec.sampling.method
        params = self.parameters
        if method == "grid":
            combos = itertools.product(*[p.values for p in params])
            return [dict(zip([p.path for p in params], c, strict=True)) for c in combos]
        if method == "zip":
            return [dict(zip([p.path for p in params], c, strict=True))
                    for c in zip(*[p.values for p in params], strict=True)]
        n = self.spec.sampling.samples
        if n is None:  # sweep_from_dict refuses this already; a Sweep built around a SweepFile may not
            raise ConfigError(f"{self.source}: sampling.samples: {method} sampling needs a sample count >= 1 "
                              "(value: None)")
        if method == "lhs":
            from scipy.stats import qmc

            unit = qmc.LatinHypercube(d=len(params), seed=self.spec.sampling.seed).random(n)
        else:
            unit = np.random.default_rng(self.spec.sampling.seed).uniform(size=(n, len(params)))
        out = []
        for row in unit:
            point = {}
            for u, p in zip(row, params, strict=True):
                if p.continuous:
                    lo, hi = p.values
                    value = _tidy(lo + u * (hi - lo))
                    point[p.path] = int(round(value)) if _kind(p.base_value) == "int" else value
                else:
                    point[p.path] = p.values[min(int(u * len(p.values)), len(p.values) - 1)]
            out.append(point)
        return out

    def point_config(self, values: dict) -> dict:
        """The base config's mapping with the swept values set (a plain, JSON-able mapping)."""
        data = self.base_config.model_dump(mode="json")
        by_path = {p.path: p for p in self.parameters}
        for path, value in values.items():
            for loc in by_path[path].locations:
                _set(data, list(loc), json.loads(json.dumps(value)))
        return data


def _check_type_by_validation(sweep_base: dict, loc: list, value, field: str, what: str) -> None:
    """Set one value in the base and validate: a type error (wrong kind of value, unknown or missing
    field) is the sweep file's mistake; a physical check that fails is the point's (recorded later)."""
    data = json.loads(json.dumps(sweep_base))
    _set(data, loc, json.loads(json.dumps(value)))
    data.setdefault("laminate", {})["allow_curvature_over_limit"] = True
    try:
        PlateConfig.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors():
            kind = err.get("type", "")
            if kind.endswith(("_type", "_parsing")) or kind in ("missing", "extra_forbidden", "literal_error",
                                                                  "union_tag_invalid", "too_short", "too_long"):
                sub = ".".join(str(x) for x in err.get("loc", ()))
                raise ConfigError(f"{what}: {value!r} is not a valid {field} ({sub}: {err.get('msg')})") from None


def _format_error(source: str, err: Mapping[str, Any]) -> str:
    loc = ".".join(str(p) for p in err.get("loc", ()))
    msg = err.get("msg", "invalid").removeprefix("Value error, ")
    value = err.get("input")
    shown = "" if isinstance(value, dict) or err.get("type") == "missing" else f" (value: {value!r})"
    return f"{source}: {loc}: {msg}{shown}"


def resolve_base(base: str, sweep_path: Path) -> Path:
    """Plate YAML relative to the sweep file (or the working directory), or a shipped plate name."""
    candidate = Path(base)
    if not candidate.is_absolute():
        beside = sweep_path.parent / candidate
        if beside.is_file():
            return beside
    if candidate.is_file():
        return candidate
    if candidate.suffix not in (".yaml", ".yml"):
        shipped = shipped_config_dir() / "plates" / f"{base}.yaml"
        if shipped.is_file():
            return shipped
    raise ConfigError(f"{sweep_path}: base: no plate config {base!r} (a YAML path relative to the sweep "
                      "file, or a shipped plate name such as bkwd1)")


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; ConfigError (one line: file, field, value) on any mistake."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read sweep file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return sweep_from_dict(data, path)


def sweep_from_dict(data, path: Path) -> Sweep:
    src = str(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{src}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
        raise ConfigError(_format_error(src, errors[0]) + more) from None
    base_path = resolve_base(spec.base, path)
    base_config = load_plate_config(base_path)
    base_data = base_config.model_dump(mode="json")
    method = spec.sampling.method
    if method in ("lhs", "random") and spec.sampling.samples is None:
        raise ConfigError(f"{src}: sampling.samples: {method} sampling needs a sample count >= 1 (value: None)")
    if method in ("grid", "zip") and spec.sampling.samples is not None:
        raise ConfigError(f"{src}: sampling.samples: only lhs and random sampling take a sample count "
                          f"(value: {spec.sampling.samples!r} with method {method})")
    params, seen = [], set()
    for i, p in enumerate(spec.parameters):
        if p.path in seen:
            raise ConfigError(f"{src}: parameters[{i}].path: {p.path!r} is swept twice")
        seen.add(p.path)
        params.append(_swept_parameter(p, base_data, method, f"{src}: parameters[{i}]"))
    if method == "zip":
        sizes = {len(p.values) for p in params}
        if len(sizes) > 1:
            raise ConfigError(f"{src}: parameters: zip sampling needs lists of one length, got "
                              + ", ".join(f"{p.path}: {len(p.values)}" for p in params))
    _check_references(spec, src, {p.path for p in params})
    return Sweep(spec, src, base_config, base_path, tuple(params))


def _swept_parameter(p, base_data: dict, method: str, where: str) -> SweptParameter:
    """One parameter entry of a sweep file, checked against the base config (``where`` names it)."""
    try:
        tokens = parse_path(p.path)
    except ValueError as exc:
        raise ConfigError(f"{where}.path: {p.path!r} is not a config path ({exc})") from None
    try:
        locations = _locations(base_data, tokens)
    except KeyError as exc:
        raise ConfigError(f"{where}.path: {p.path!r}: {exc.args[0]}") from None
    base_value = _get(base_data, locations[0][0])
    if _kind(base_value) in ("mapping", "list") and p.range is not None:
        raise ConfigError(f"{where}.range: {p.path} is a {_kind(base_value)}; give its values as a list")
    continuous = method in ("lhs", "random") and p.range is not None
    if p.values is not None:
        raw = list(p.values)
        values = [_coerce(v, base_value, p.path, f"{where}.values[{j}]") for j, v in enumerate(raw)]
    elif continuous:
        if p.range.stop <= p.range.start:
            raise ConfigError(f"{where}.range: empty range from {p.range.start} to {p.range.stop}")
        values = [_coerce(p.range.start, base_value, p.path, f"{where}.range.start"),
                  _coerce(p.range.stop, base_value, p.path, f"{where}.range.stop")]
    else:
        if p.range.num is None and p.range.step is None:
            raise ConfigError(f"{where}.range: a {method} needs num or step (value: {p.range.model_dump()})")
        values = [_coerce(v, base_value, p.path, f"{where}.range") for v in p.range.values()]
        if not values:
            raise ConfigError(f"{where}.range: empty range {p.range.model_dump()}")
    for v in values if not continuous else values[:1]:
        _check_type_by_validation(base_data, locations[0][0], v, p.path, f"{where} value {v!r}")
    return SweptParameter(p.path, p.name, tuple(tuple(loc) for loc, _ in locations), tuple(values), continuous,
                          base_value)


def _check_references(spec: SweepFile, src: str, paths: set[str]) -> None:
    """Marks and plot axes name swept parameters; objectives have what they need computed; the
    analysis airspeed lists are valid."""
    for j, mark in enumerate(spec.marks or []):
        for key in mark.at:
            if key not in paths:
                raise ConfigError(f"{src}: marks[{j}].at: {key!r} is not a swept parameter")
    if spec.plot is not None:
        for key in spec.plot:
            if key not in paths:
                raise ConfigError(f"{src}: plot: {key!r} is not a swept parameter")
    for j, obj in enumerate(spec.objectives):
        needs = "control" if obj.name.startswith(("control_", "recoverable")) else (
            "modes" if obj.name in ("f1_hz", "mass_kg") else "flutter")
        if needs != "modes" and needs not in spec.compute:
            raise ConfigError(f"{src}: objectives[{j}].name: {obj.name!r} needs '{needs}' in compute "
                              f"(value: {list(spec.compute)})")
    for key in ("speeds", "control_speeds"):
        text = getattr(spec.analysis, key)
        try:
            speeds = parse_range(text, f"analysis.{key}")
        except InputError as exc:
            raise ConfigError(f"{src}: {exc}") from None
        try:
            check_speeds(speeds, min_count=3, increasing=True)
        except InputError as exc:
            raise ConfigError(f"{src}: analysis.{key}: {exc} (value: {text!r})") from None


# --------------------------------------------------------------------------- keys
def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def point_key(config_data: dict, analysis: dict) -> str:
    """SHA-256 of the point's plate config and its analysis settings (canonical JSON)."""
    return hashlib.sha256(canonical_json({"config": config_data, "analysis": analysis}).encode()).hexdigest()


def validated_point(config_data: dict, source: str) -> tuple[PlateConfig | None, dict, str | None]:
    """Validate a point's config. A fibre path over the curvature limit is kept (its config then says
    ``allow_curvature_over_limit: true``, so it loads anywhere) and flagged by the constraint; any other
    physical check that fails makes the point a failure with that reason. Returns (config, data, reason)."""
    from vscl_rig.model.config import plate_config_from_dict

    try:
        cfg = plate_config_from_dict(config_data, source)
        return cfg, config_data, None
    except ConfigError as exc:
        first = str(exc)
    if "curvature" in first and not config_data["laminate"].get("allow_curvature_over_limit"):
        data = json.loads(json.dumps(config_data))
        data["laminate"]["allow_curvature_over_limit"] = True
        try:
            return plate_config_from_dict(data, source), data, None
        except ConfigError as exc:
            first = str(exc)
    return None, config_data, first.removeprefix(f"{source}: ")


def config_hash(config: PlateConfig) -> str:
    return config_sha256(config)
