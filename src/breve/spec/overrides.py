"""Overrides (the CLI's ``--set dotted.key=value``): parsed, checked against the schema and applied
to the loaded document; a mapping value merges into the mapping it names, as under ``extends``."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from typing import Any

from breve.errors import SpecError
from breve.spec.deprecations import renamed_path, warn_deprecated
from breve.spec.layers import deep_merge
from breve.spec.marks import Marks, Segment, parse_yaml, path_of, short
from breve.spec.schema import MissionSpec
from breve.spec.schema_lookup import model_in, type_at, unknown_key_message

#: Location shown for values that came from an override (the CLI's ``--set``).
OVERRIDE_LOCATION = "--set"

_KEY_RE = re.compile(r"[^.\[\]=\s]+(?:\[\d+\])*(?:\.[^.\[\]=\s]+(?:\[\d+\])*)*")
_SEGMENT = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _split_key(key: str, override: str) -> list[Segment]:
    """``"metrics.gates[0].limit"`` -> ``["metrics", "gates", 0, "limit"]``."""
    if not _KEY_RE.fullmatch(key):
        raise SpecError(f"bad key in override {override!r}: expected dotted.key=value "
                        "(list items as key[0])", key=key, location=OVERRIDE_LOCATION)
    return [name if name else int(index) for name, index in _SEGMENT.findall(key)]


def _parse_override(override: str) -> tuple[list[Segment], str, Any]:
    if not isinstance(override, str):
        raise SpecError(f"an override must be a 'dotted.key=value' string, got {override!r}",
                        location=OVERRIDE_LOCATION)
    key, sep, raw = override.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SpecError(f"bad override {override!r}: expected dotted.key=value", key=key,
                        location=OVERRIDE_LOCATION)
    segments = _split_key(key, override)
    path = path_of(segments)
    try:
        value, _, _ = parse_yaml(raw.strip(), OVERRIDE_LOCATION)
    except SpecError as e:
        raise SpecError(f"value of override {override!r} is not valid YAML: {e}", key=path,
                        location=OVERRIDE_LOCATION) from None
    return segments, path, value


def _check_override_key(segments: list[Segment], override: str) -> None:
    """Every segment must exist in the schema (dict-typed fields take any key)."""
    for i, seg in enumerate(segments):
        if type_at(segments[: i + 1]) is not None:
            continue
        here = segments[:i]
        tp = type_at(here)
        model = model_in(tp)
        path = path_of(segments[: i + 1])
        level = f" under '{path_of(here)}'" if here else " at the top level"
        if isinstance(seg, int):
            msg = f"'{path_of(here)}' is not a list; cannot index it in override {override!r}"
        elif model is None:
            msg = (f"'{path_of(here)}' is a value, not a mapping; cannot set '{path}' in "
                   f"override {override!r}")
        else:
            msg = unknown_key_message(str(seg), model, f"{level} in override {override!r}")
        raise SpecError(msg, key=path, location=OVERRIDE_LOCATION)


def _apply_override(data: dict, marks: Marks, override: str, defaults: dict) -> None:
    segments, path, value = _parse_override(override)
    renamed = renamed_path(path) if all(isinstance(seg, str) for seg in segments) else None
    if renamed is not None:
        new_path, old, values = renamed
        mapped = values.get(value, value) if values is not None and isinstance(value, str) else value
        warn_deprecated(path, new_path, OVERRIDE_LOCATION, value, mapped)
        segments, path, value = new_path.split("."), new_path, mapped
    _check_override_key(segments, override)
    node: Any = data
    default: Any = defaults
    for i, seg in enumerate(segments[:-1]):
        nxt = segments[i + 1]
        default = _descend(default, seg)
        here = path_of(segments[: i + 1])
        if isinstance(node, dict):
            if seg not in node or (node[seg] is None and not isinstance(nxt, int)):
                # Not given in the files: a mapping starts empty (the schema fills it in); a list
                # being indexed starts as the schema's default list.
                node[seg] = json.loads(json.dumps(default)) if isinstance(nxt, int) else {}
                marks.set_all(here, OVERRIDE_LOCATION, node[seg])
            node = node[seg]
        else:  # a list
            node = node[seg]
        if isinstance(nxt, int):
            if not isinstance(node, list):
                raise SpecError(f"override {override!r}: '{here}' is {type(node).__name__} "
                                f"{short(node)} in the spec, not a list", key=path, location=OVERRIDE_LOCATION)
            if not 0 <= nxt < len(node):
                raise SpecError(f"override {override!r}: index [{nxt}] out of range ('{here}' has "
                                f"{len(node)} items)", key=path, location=OVERRIDE_LOCATION)
        elif not isinstance(node, dict):
            raise SpecError(f"override {override!r}: '{here}' is {type(node).__name__} {short(node)} "
                            "in the spec, not a mapping", key=path, location=OVERRIDE_LOCATION)
    last = segments[-1]
    current = node[last] if isinstance(node, list) else node.get(last)
    if isinstance(value, dict) and isinstance(current, dict):
        # A mapping merges into the mapping it names exactly as a child file's does over its
        # parent under `extends` (the same merge): keys it does not give keep their values.
        given = Marks()
        given.set_all(path, OVERRIDE_LOCATION, value)
        deep_merge(current, marks, value, given, path)
    else:
        node[last] = value
        marks.drop(path)  # also forgets a deprecated spelling the files used here
        marks.set_all(path, OVERRIDE_LOCATION, value)
    if renamed is not None:
        marks.renamed[path] = renamed[1] + _renamed_tail(renamed[1], override)


def _renamed_tail(old: str, override: str) -> str:
    key = override.partition("=")[0].strip()
    return key[len(old):]


def _descend(default: Any, seg: Segment) -> Any:
    if isinstance(seg, int):
        return default[seg] if isinstance(default, list) and seg < len(default) else None
    return default.get(seg) if isinstance(default, dict) else None


def apply_overrides(data: dict, marks: Marks, overrides: Iterable[str] | None) -> None:
    if overrides is None:
        return
    if isinstance(overrides, str):  # a single string would be iterated character by character
        overrides = [overrides]
    defaults: dict | None = None
    for override in overrides:
        if defaults is None:
            defaults = MissionSpec().model_dump(mode="json")
        _apply_override(data, marks, override, defaults)
