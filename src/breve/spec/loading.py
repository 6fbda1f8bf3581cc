"""Loading mission specs: YAML with ``file:line:col`` errors, ``extends`` layering, ``--set``.

The pipeline is::

    YAML text --(compose + walk, marks recorded)--> dict + side table of locations
              --(extends: parent files, deep-merged under the child)--> dict
              --(overrides: "dotted.key=value", checked against the schema; a mapping value
                 merges into the mapping it names, as under extends)--> dict
              --(MissionSpec.model_validate, errors mapped back to locations)--> MissionSpec

Every failure is a :class:`~breve.errors.SpecError` whose message names the dotted key path
(``controller.base.gains.K``, ``metrics.gates[2].limit``) and where the offending value came
from: ``file:line:col`` (1-based) for YAML, ``--set`` for an override.

Each stage has its module, and this one ties them together: :mod:`.marks` (YAML with marks, key
paths), :mod:`.deprecations` (old keys read in their new place), :mod:`.layers` (``extends``),
:mod:`.overrides` (``--set``), :mod:`.validation_errors` (pydantic's errors as ``SpecError``);
:mod:`.schema_lookup` says what the schema has at a key path, for the last two.

YAML details worth knowing:

* Duplicate keys in a mapping are errors (PyYAML would silently keep the last one).
* Tabs are not indentation in YAML; PyYAML's tab error is reported with a clearer hint.
* Besides YAML 1.1's floats (which need a dot: ``1.0e-3``), ``1e-3`` is read as a float, as in
  YAML 1.2 and JSON. Plain PyYAML reads it as the *string* ``"1e-3"``, which the strict schema
  would then reject with a puzzling "valid number" error.
* Only the core tags are accepted (mappings, sequences, plain scalars); merge keys ``<<`` work.

Defaults live in :mod:`breve.spec.schema` only: nothing here fills in a value, except that an
override indexing into a list the files do not mention (``metrics.gates[0].limit=...``) starts
from the schema's default list.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from os import PathLike
from pathlib import Path
from typing import Any

import yaml

from breve._kept import Kept
from breve.errors import SpecError
from breve.spec.deprecations import DEPRECATED_KEYS, SpecDeprecationWarning
from breve.spec.layers import EXTENDS_KEY, load_layers, resolve_extends
from breve.spec.marks import Marks, SpecDumper, parse_document, short
from breve.spec.overrides import OVERRIDE_LOCATION, apply_overrides
from breve.spec.schema import MissionSpec
from breve.spec.validation_errors import validate

__all__ = ["load_spec", "load_spec_text", "dump_spec", "spec_hash", "parse_document", "EXTENDS_KEY",
           "OVERRIDE_LOCATION", "DEPRECATED_KEYS", "SpecDeprecationWarning"]


def load_spec(
    source: str | PathLike[str] | Mapping[str, Any] | MissionSpec,
    overrides: Iterable[str] | None = None,
) -> MissionSpec:
    """Load and validate a mission spec.

    Args:
        source: path of a YAML file (``str`` or ``Path``; a ``str`` is always a path, use
            :func:`load_spec_text` for YAML text), a mapping of the same shape, or a
            ``MissionSpec`` (returned as is when there are no overrides). A top-level
            ``extends: parent.yaml`` layers the document over its parent (path relative to the
            file; for a mapping, to the current directory): mappings merge recursively, lists
            and scalars replace.
        overrides: ``"dotted.key=value"`` strings (the CLI's ``--set``), applied in order after
            layering; ``value`` is parsed as YAML (``0.01``, ``true``, ``[1, 2, 3]``,
            ``explicit_euler``); list items as ``metrics.gates[0].limit=0.3``. A mapping value
            merges into the mapping at that key exactly as ``extends`` merges a child file over
            its parent (``controller={dt: 0.01}`` changes ``dt`` and keeps the rest); lists and
            scalars replace.

    A relative ``robot.model`` or ``target.mesh`` in a spec *file* that names a file next to
    that spec resolves against the spec's folder (else against the working directory).

    Returns:
        The validated, frozen ``MissionSpec``.

    Raises:
        SpecError: naming the dotted key path and the ``file:line:col`` (or ``--set``) of every
            problem found.
    """
    if isinstance(source, MissionSpec):
        if not overrides:
            return source
        data, marks = source.model_dump(), Marks()
    elif isinstance(source, Mapping):
        data, marks = resolve_extends(_plain(source), Marks(), Path.cwd(), [])
    elif isinstance(source, (str, PathLike)):
        path = Path(source)
        if isinstance(source, str) and not path.exists() and ("\n" in source or ": " in source):
            raise SpecError(f"spec file not found: {short(source)}; a str is a path (to load "
                            "YAML text, use load_spec_text)", location="<path>")
        data, marks = load_layers(path, [])
        _refuse_campaign(data, str(path))
        _resolve_file_paths(data, path.parent)
    else:
        raise SpecError(f"cannot load a spec from {type(source).__name__}: pass a path, a mapping "
                        "or a MissionSpec (YAML text: load_spec_text)")
    apply_overrides(data, marks, overrides)
    return validate(data, marks)


#: Top-level keys of a campaign spec (:class:`breve.campaign.spec.CampaignSpec`) that a mission
#: spec does not have; ``base``, which every campaign names, marks a campaign file.
CAMPAIGN_KEYS = ("base", "overrides", "grid", "zip", "seeds", "entropy", "description")


def _refuse_campaign(data: dict, name: str) -> None:
    """A campaign file given where a mission spec is expected: say so, instead of listing its keys
    as unknown."""
    if "base" not in data:
        return
    keys = ", ".join(f"'{k}'" for k in CAMPAIGN_KEYS if k in data)
    raise SpecError(f"this is a campaign file (it has {keys}), not a mission spec: run it with "
                    f"`breve campaign {name}`; `breve run` and `breve check` take a mission spec, such as "
                    f"the campaign's base ({data['base']!r})", location=name)


#: Keys whose value may be a file, and the shipped names that are not files.
_FILE_KEYS = (("robot", "model", ("ur3_box", "ur3_7_box", "ur5_box", "ur10_box", "xarm7_box")),
              ("target", "mesh", ("sphere", "satellite")))


def _resolve_file_paths(data: dict, spec_dir: Path) -> None:
    """Make relative robot/mesh paths relative to the spec file, not the working directory.

    A relative ``robot.model`` or ``target.mesh`` that names an existing file next to the spec
    (``spec_dir / value``) is replaced by that file's absolute path; anything else is left as
    written (a shipped name, an absolute path, or a path relative to the working directory), so
    the loaders' own errors still name what the user wrote.
    """
    for section, key, names in _FILE_KEYS:
        value = data.get(section, {}).get(key) if isinstance(data.get(section), dict) else None
        if not isinstance(value, str) or value in names or Path(value).is_absolute():
            continue
        candidate = spec_dir / value
        if candidate.is_file():
            data[section][key] = str(candidate.resolve())


def load_spec_text(text: str, name: str = "<string>", overrides: Iterable[str] | None = None) -> MissionSpec:
    """Load and validate a mission spec from YAML text.

    Args:
        text: the YAML document.
        name: shown as the file in error locations (``name:line:col``). If it is a file path
            (not ``<...>``), ``extends`` is resolved relative to its directory, else relative to
            the current directory.
        overrides: as for :func:`load_spec`.
    """
    if not isinstance(text, str):
        raise SpecError(f"load_spec_text needs a str, got {type(text).__name__}", location=name)
    data, marks = parse_document(text, name)
    _refuse_campaign(data, name)
    base = Path.cwd() if name.startswith("<") else Path(name).parent
    chain = [] if name.startswith("<") else [Path(name).resolve()]
    data, marks = resolve_extends(data, marks, base, chain)
    apply_overrides(data, marks, overrides)
    return validate(data, marks)


def _plain(value: Any) -> Any:
    """Deep copy of a mapping source as plain dicts and lists (the merge edits in place)."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def dump_spec(spec: MissionSpec) -> str:
    """The spec as block-style YAML, keys in schema order; ``load_spec_text`` reads it back equal.

    A block mapping's YAML is its top-level entries' texts one after the other, so each top-level
    section is dumped on its own and its text kept per process by the section's canonical JSON: a
    campaign's cases, which differ in a few sections (the seed's, a swept key's), emit only those
    (PyYAML's representer is ~3 ms a reference spec; the text is the whole dump's, to the byte)."""
    return "".join(_SECTION_YAML.get(json.dumps(section, separators=(",", ":"), allow_nan=False),
                                     lambda: _dump_yaml(section))
                   for section in ({key: value} for key, value in spec.model_dump(mode="json").items()))


def _dump_yaml(document: Mapping[str, Any]) -> str:
    return yaml.dump(document, Dumper=SpecDumper, sort_keys=False, default_flow_style=False, allow_unicode=True)


#: :func:`dump_spec`'s text of a top-level section by its canonical JSON (a spec has 14 sections).
_SECTION_YAML: Kept[str] = Kept(64)


def spec_hash(spec: MissionSpec) -> str:
    """SHA-256 (hex) of the canonical JSON of the spec (sorted keys, no spaces), for provenance."""
    canonical = json.dumps(spec.model_dump(mode="json"), sort_keys=True, separators=(",", ":"),
                           ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()
