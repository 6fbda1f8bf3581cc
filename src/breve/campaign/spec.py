"""Campaign specs: a base mission, common overrides, and the axes that make the cases.

A campaign file (YAML; unknown keys are errors, like mission specs)::

    name: omega_ripple                 # required; also the default entropy source
    description: free text             # optional
    base: ../legacy_explicit.yaml      # required; mission spec, relative to this file
    overrides:                         # applied to every case, before the axes
      - simulation.duration=150
    grid:                              # Cartesian product, first key outermost
      controller.dt: [0.03, 0.01]
      controller.damping: [explicit, implicit]
    zip:                               # zipped together (equal lengths), one axis
      controller.base.gains.K: [1, 2]
      controller.base.gains.D: [1, 2]
    seeds: {count: 3}                  # or a list of ints; the innermost axis
    entropy: 1234                      # optional; default from the name's SHA-256

A mission spec given where a campaign is expected (no ``base``, and mission sections such as
``simulation`` or ``controller``, or no campaign key at all) is refused with one error that says
so: run it with ``breve run``, or name it as a campaign's ``base``.

Cases are ``grid (product) x zip x seeds`` in that nesting order, numbered from 0. Each case id
is ``c<index>-<label>=<value>-...`` (e.g. ``c002-dt=0.01-damping=explicit``),
with the label the last segment of the dotted key unless that segment is generic (``name``,
``K``, ``D``, ...), then the last two, sanitized to ``[A-Za-z0-9._=,+-]`` so it is a file name.
Ids only change if the campaign's axes change.

Seeds (R11 of docs/reliability.md; docs/style.md habit 14). ``seeds: [3, 7]`` sets
``simulation.seed`` to exactly those values (the same seed for every variant: paired comparisons,
and a known run can be reproduced). Otherwise
(``seeds: {count: N}`` or no seed axis) case ``i`` gets its own stream,
``SeedSequence(entropy).spawn(n_cases)[i]``, whose first 63 bits become ``simulation.seed``;
``entropy`` defaults to the first 16 bytes of ``sha256(name)`` and is recorded in the campaign
manifest together with every case's seed, so any case can be replayed alone.

Value resolution, per case: base file <- ``overrides`` <- the caller's extra overrides <- the
axis values <- ``simulation.seed``. A case whose resolved spec is invalid (``gains.D = -1``) is
a *case* failure, recorded and not run; a campaign in which *every* case is invalid (a misspelt
axis key) is a campaign error, raised as :class:`~breve.errors.SpecError`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from breve.errors import SpecError
from breve.spec import MissionSpec, load_spec, spec_hash

# CAUTION: a private helper of the mission-spec loader, reused so that campaign files parse
# exactly like mission files (duplicate keys, 1e-3 as a float, file:line:col marks).
from breve.spec.loading import parse_document

__all__ = ["CampaignSpec", "SeedCount", "Case", "load_campaign", "plan_cases", "default_entropy",
           "override_string", "SEED_KEY"]

SEED_KEY = "simulation.seed"
_GENERIC_LEAVES = frozenset({"name", "mode", "enabled", "value", "limit", "options", "K", "D", "gain"})
_ID_UNSAFE = re.compile(r"[^A-Za-z0-9._=,+-]+")
_MAX_ID = 96
_KEY = re.compile(r"[^.\[\]=\s]+(?:\[\d+\])*(?:\.[^.\[\]=\s]+(?:\[\d+\])*)*")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, populate_by_name=True)


class SeedCount(_Strict):
    """``seeds: {count: N}``: N replicates, each case seeded from the campaign's entropy."""

    count: Annotated[int, Field(ge=1, le=1_000_000)]


AxisValues = Annotated[list[Any], Field(min_length=1)]


class CampaignSpec(_Strict):
    """A campaign: ``base`` mission, common ``overrides``, ``grid``/``zip``/``seeds`` axes.

    ``base`` is kept as written; :attr:`base_path` is it resolved against the campaign file.
    """

    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    base: Annotated[str, Field(min_length=1)]
    overrides: list[str] = Field(default_factory=list)
    grid: dict[str, AxisValues] = Field(default_factory=dict)
    zip_: dict[str, AxisValues] = Field(default_factory=dict, alias="zip")
    seeds: list[Annotated[int, Field(ge=0)]] | SeedCount | None = None
    entropy: Annotated[int, Field(ge=0)] | None = None

    #: Directory the ``base`` path is relative to (the campaign file's folder); not a YAML key.
    root: Path = Field(default_factory=Path.cwd, exclude=True)
    #: Where the spec came from, for messages (``file`` or ``<mapping>``); not a YAML key.
    source: str = Field("<mapping>", exclude=True)

    # Field validators (not one model validator) so that each error carries its key's location.
    @field_validator("grid")
    @classmethod
    def _grid_keys(cls, grid):
        return _check_keys(grid, "grid")

    @field_validator("zip_")
    @classmethod
    def _zip_axis(cls, zipped, info):
        _check_keys(zipped, "zip")
        both = sorted(set(info.data.get("grid") or {}) & set(zipped))
        if both:
            raise ValueError(f"{both} appear in both grid and zip; give each key one axis")
        lengths = {k: len(v) for k, v in zipped.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"zip lists must have equal lengths, got {lengths}")
        return zipped

    @field_validator("seeds")
    @classmethod
    def _seed_axis(cls, seeds, info):
        if isinstance(seeds, list) and len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds must be distinct, got {seeds}")
        if not seeds and isinstance(seeds, list):
            raise ValueError("seeds must list at least one seed (or omit the key)")
        axes = {*(info.data.get("grid") or {}), *(info.data.get("zip_") or {})}
        if seeds is not None and SEED_KEY in axes:
            raise ValueError(f"'{SEED_KEY}' is both an axis and given by 'seeds'; keep one")
        return seeds

    @property
    def base_path(self) -> Path:
        path = Path(self.base)
        return path if path.is_absolute() else (self.root / path)

    @property
    def axis_keys(self) -> list[str]:
        """Varied dotted keys, in case-id order (grid, then zip)."""
        return [*self.grid, *self.zip_]

    @property
    def resolved_entropy(self) -> int:
        return self.entropy if self.entropy is not None else default_entropy(self.name)

    def to_json(self) -> dict:
        """The spec as written (``zip`` under its YAML name), plus the resolved base path."""
        out = self.model_dump(mode="json", by_alias=True)
        out["base_path"] = str(self.base_path.resolve())
        return out


def _check_keys(axis: dict, where: str) -> dict:
    for key in axis:
        if not _KEY.fullmatch(key):
            raise ValueError(f"{where} key {key!r} is not a dotted key (a.b.c, list items a.b[0])")
    return axis


def default_entropy(name: str) -> int:
    """128-bit entropy from ``sha256(name)``: a campaign's seeds change only with its name."""
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:16], "little")


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def _join(prefix: str, seg: Any) -> str:
    if isinstance(seg, int):
        return f"{prefix}[{seg}]"
    return f"{prefix}.{seg}" if prefix else str(seg)


def _document_path(loc: tuple, data: Any, kind: str) -> list:
    """Segments of a pydantic ``loc`` that are keys of ``data``: union-member tags pydantic adds
    (``'list[constrained-int]'``, ``'SeedCount'``) are dropped by walking the document."""
    out, node = [], data
    for i, seg in enumerate(loc):
        seg = "zip" if seg == "zip_" and isinstance(node, dict) and "zip" in node else seg
        if isinstance(seg, int) and isinstance(node, list) and 0 <= seg < len(node):
            node = node[seg]
        elif isinstance(seg, str) and isinstance(node, dict) and seg in node:
            node = node[seg]
        elif not (kind in ("missing", "extra_forbidden") and i == len(loc) - 1):
            continue
        out.append(seg)
    return out


def _valid_keys(parent: str) -> str:
    model = SeedCount if parent == "seeds" else CampaignSpec
    return ", ".join(("zip" if f == "zip_" else f) for f in model.model_fields if f not in ("root", "source"))


def _validation_error(exc: ValidationError, data: dict, marks, source: str) -> SpecError:
    errors = []
    for err in exc.errors():
        loc = _document_path(tuple(err["loc"]), data, err["type"]) or ["zip" if s == "zip_" else s
                                                                         for s in err["loc"][:1]]
        path = ""
        for seg in loc:
            path = _join(path, seg)
        errors.append((path, loc, err))
    # A value failing a union (seeds: list or {count}) fails every member; when one member got
    # further than its type check, the others' "should be a valid list" lines are noise.
    def noise(path: str, err: dict) -> bool:
        return err["type"].endswith("_type") and any(
            d.startswith((path + ".", path + "[")) or (d == path and not e["type"].endswith("_type"))
            for d, _, e in errors)

    errors = [(p, loc, e) for p, loc, e in errors if not noise(p, e)]
    # A misspelt key is the cause of a "missing" one: report it first.
    errors.sort(key=lambda x: x[2]["type"] != "extra_forbidden")
    problems: list[tuple[str, str, str]] = []
    for path, loc, err in errors:
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            parent = path.rpartition(".")[0] if "." in path else ""
            msg = f"unknown key '{loc[-1]}' in a campaign spec; valid keys here: {_valid_keys(parent)}"
            if not parent and loc[-1] in _mission_keys():
                msg += (f" ('{loc[-1]}' is a mission section: put it in the base file, or set its values "
                        f"with overrides, e.g. {loc[-1]}.<key>=<value>)")
            where = marks.for_key(path) if marks else None
        else:
            if err["type"] == "missing":
                msg = f"required key '{loc[-1]}' is missing"
            elif not isinstance(err.get("input"), dict):
                msg += f" (got {err.get('input')!r:.60})"
            where = marks.for_value(path) if marks else None
        if problems and problems[-1][0] == path and err["type"].endswith("_type"):
            prev = problems[-1][2].split(" (got ")[0]
            problems[-1] = (path, problems[-1][1], f"{prev}, or {msg.removeprefix('Input should be ')}")
            continue
        problems.append((path, where or source, msg))
    path, where, msg = problems[0]
    if len(problems) > 1:
        msg = f"{len(problems)} errors in the campaign spec:\n" + "\n".join(
            f"  - {w} [{p}]: {m}" for p, w, m in problems)
    return SpecError(msg, key=path, location=where)


def _mission_keys() -> frozenset[str]:
    """Top-level keys of a mission spec that a campaign spec does not have (``name`` is both)."""
    from breve.spec.loading import DEPRECATED_KEYS, EXTENDS_KEY

    return frozenset({*MissionSpec.model_fields, EXTENDS_KEY, *(k.split(".")[0] for k in DEPRECATED_KEYS)}
                     - {"name"})


#: Keys only a campaign spec has.
_CAMPAIGN_ONLY = frozenset({"base", "overrides", "grid", "zip", "seeds", "entropy"})


def _looks_like_mission(data: Mapping[str, Any]) -> bool:
    """A mission spec given where a campaign is expected: no ``base`` and either a mission section
    (``simulation``, ``controller``, ``extends``, ...) or no campaign key at all (``name: x``)."""
    if not data or "base" in data:
        return False
    return bool(set(data) & _mission_keys()) or not (set(data) & _CAMPAIGN_ONLY)


def load_campaign(source: str | PathLike[str] | Mapping[str, Any] | CampaignSpec) -> CampaignSpec:
    """Load and validate a campaign spec (a YAML path, a mapping, or a ``CampaignSpec``).

    A mapping's ``base`` is relative to the current directory. Raises :class:`SpecError` naming
    the dotted key and ``file:line:col`` (for files), also when the base file is missing.
    """
    if isinstance(source, CampaignSpec):
        return source
    marks = None
    if isinstance(source, Mapping):
        data, root, name = dict(source), Path.cwd(), "<mapping>"
    elif isinstance(source, (str, PathLike)):
        path = Path(source)
        name = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise SpecError(f"campaign file not found: {path}", location=name) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SpecError(f"cannot read the campaign file ({exc})", location=name) from None
        data, marks = parse_document(text, name)
        root = path.resolve().parent
    else:
        raise SpecError(f"cannot load a campaign from {type(source).__name__}: pass a path or a mapping")
    if _looks_like_mission(data):
        raise SpecError(f"this is a mission spec, not a campaign; run it with `breve run {name}`, or write a "
                        f"campaign with `base: {name}` (a path relative to the campaign file)",
                        location=name)
    for key in ("root", "source"):
        if key in data:
            raise SpecError(f"unknown key '{key}' in a campaign spec", key=key,
                            location=marks.for_key(key) if marks else name)
    try:
        spec = CampaignSpec.model_validate({**data, "root": root, "source": name})
    except ValidationError as exc:
        raise _validation_error(exc, data, marks, name) from None
    if not spec.base_path.is_file():
        raise SpecError(f"base mission spec not found: {spec.base_path} (relative to {root})", key="base",
                        location=marks.for_value("base") if marks else name)
    return spec


# --------------------------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One planned case.

    Attributes:
        case_id: stable, path-safe id (``c003-dt=0.01-...``).
        index: position in the campaign (0-based).
        values: dotted key -> value of every axis (not the seed).
        seed: ``simulation.seed`` of the case.
        replicate: index on the seed axis (0 without one).
        spawn_key: ``SeedSequence`` spawn key of a spawned seed (``None`` for a listed seed).
        overrides: every override of the case, in application order (the last sets the seed).
        spec: the resolved mission spec, or ``None`` if it is invalid.
        spec_sha256: :func:`breve.spec.spec_hash` of ``spec`` (``None`` if invalid).
        error: why the spec is invalid (a :class:`SpecError` message), else ``None``.
    """

    case_id: str
    index: int
    values: dict[str, Any]
    seed: int
    replicate: int
    spawn_key: tuple[int, ...] | None
    overrides: tuple[str, ...]
    spec: MissionSpec | None = field(repr=False, compare=False)
    spec_sha256: str | None
    error: str | None = None

    def to_json(self) -> dict:
        return {"case_id": self.case_id, "index": self.index, "values": self.values, "seed": self.seed,
                "replicate": self.replicate, "spawn_key": None if self.spawn_key is None else list(self.spawn_key),
                "overrides": list(self.overrides), "spec_sha256": self.spec_sha256, "error": self.error}


def override_string(key: str, value: Any) -> str:
    """``key=value`` with the value in JSON, which the override parser reads back exactly."""
    try:
        text = json.dumps(value, allow_nan=False, ensure_ascii=False)
    except (TypeError, ValueError):
        raise SpecError(f"value {value!r} of '{key}' cannot be written as an override", key=key) from None
    return f"{key}={text}"


def _format_value(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple)):
        return ",".join(_format_value(v) for v in value)
    if isinstance(value, dict):
        return ",".join(f"{k}:{_format_value(v)}" for k, v in value.items())
    return str(value)


def key_labels(keys: list[str]) -> dict[str, str]:
    """Short, unambiguous label of each dotted key for case ids."""
    out = {}
    for key in keys:
        parts = key.split(".")
        n = 2 if parts[-1] in _GENERIC_LEAVES and len(parts) > 1 else 1
        while n < len(parts) and sum(k.split(".")[-n:] == parts[-n:] for k in keys) > 1:
            n += 1
        out[key] = ".".join(parts[-n:])
    return out


def _case_id(index: int, width: int, labelled: list[tuple[str, Any]]) -> str:
    text = "-".join([f"c{index:0{width}d}", *(f"{label}={_format_value(v)}" for label, v in labelled)])
    text = _ID_UNSAFE.sub("_", text)
    if len(text) > _MAX_ID:   # keep ids short enough for file systems and tables, still unique
        digest = hashlib.sha1(text.encode()).hexdigest()[:8]
        text = f"{text[:_MAX_ID - 9]}-{digest}"
    return text


def _axes(spec: CampaignSpec) -> list[dict[str, Any]]:
    """Variant values of every case (seeds excluded), in case order."""
    grid_keys = list(spec.grid)
    combos = [dict(zip(grid_keys, values)) for values in itertools.product(*spec.grid.values())]
    zipped = [dict(zip(spec.zip_, values)) for values in zip(*spec.zip_.values())] or [{}]
    return [{**g, **z} for g in combos for z in zipped]


def plan_cases(spec: CampaignSpec, extra_overrides: Iterable[str] | None = None) -> list[Case]:
    """Every case of ``spec``, resolved against its base mission.

    Args:
        spec: the campaign.
        extra_overrides: applied after the campaign's own ``overrides`` (e.g. a shorter duration
            for a quick look); they may not set an axis key.

    Raises:
        SpecError: the base with the common overrides is invalid, an extra override sets an axis
            key, or every case is invalid.
    """
    extra = [extra_overrides] if isinstance(extra_overrides, str) else list(extra_overrides or [])
    for ov in extra:
        key = ov.partition("=")[0].strip()
        if key in spec.axis_keys or (key == SEED_KEY and spec.seeds is not None):
            raise SpecError(f"extra override {ov!r} sets '{key}', which the campaign varies", key=key,
                            location="--set")
    common = [*spec.overrides, *extra]
    base = _resolve_base(spec, common)

    variants = _axes(spec)
    if isinstance(spec.seeds, list):
        replicates = [(i, s) for i, s in enumerate(spec.seeds)]
    else:
        count = spec.seeds.count if isinstance(spec.seeds, SeedCount) else 1
        replicates = [(i, None) for i in range(count)]
    n_cases = len(variants) * len(replicates)
    children = np.random.SeedSequence(spec.resolved_entropy).spawn(n_cases)
    labels = key_labels(spec.axis_keys)
    width = max(3, len(str(n_cases - 1)))

    cases = []
    for index, (values, (rep, listed)) in enumerate(itertools.product(variants, replicates)):
        labelled = [(labels[k], v) for k, v in values.items()]
        if isinstance(spec.seeds, list):
            labelled.append(("seed", listed))
        elif isinstance(spec.seeds, SeedCount):
            labelled.append(("rep", rep))
        case_id = _case_id(index, width, labelled)
        overrides = [override_string(k, v) for k, v in values.items()]
        spawn_key = None
        if SEED_KEY in values:        # the user varies the seed as an ordinary axis
            seed = values[SEED_KEY]
        else:
            if listed is not None:
                seed = listed
            else:
                child = children[index]
                # 63 bits: distinct across large campaigns, and fits a signed int64 column.
                seed, spawn_key = int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)), child.spawn_key
            overrides.append(f"{SEED_KEY}={seed}")
        try:
            resolved = load_spec(base, overrides)
            cases.append(Case(case_id, index, values, seed, rep, spawn_key, tuple([*common, *overrides]),
                              resolved, spec_hash(resolved)))
        except SpecError as exc:
            where = _axis_location(spec, values)
            cases.append(Case(case_id, index, values, seed, rep, spawn_key, tuple([*common, *overrides]),
                              None, None, f"{where}: {exc}" if where else str(exc)))
    if cases and all(c.error for c in cases):
        first = cases[0].error
        raise SpecError(f"every case of campaign '{spec.name}' is invalid, e.g. {cases[0].case_id}: {first}",
                        location=spec.source)
    return cases


def _resolve_base(spec: CampaignSpec, common: list[str]) -> MissionSpec:
    """The base mission with the common overrides; an error names the override at fault."""
    try:
        return load_spec(spec.base_path, common)
    except SpecError as exc:
        for i in range(len(common)):   # find the first override that breaks it
            try:
                load_spec(spec.base_path, common[: i + 1])
            except SpecError:
                where = f"overrides[{i}]" if i < len(spec.overrides) else "extra overrides"
                raise SpecError(f"{where} {common[i]!r} of campaign '{spec.name}': {exc}",
                                key=exc.key, location=spec.source) from None
        raise SpecError(f"base mission of campaign '{spec.name}' is invalid: {exc}", key="base",
                        location=spec.source) from None


def _axis_location(spec: CampaignSpec, values: Mapping[str, Any]) -> str:
    return f"{spec.source} [{', '.join(f'{k}={_format_value(v)}' for k, v in values.items())}]" if values else ""
