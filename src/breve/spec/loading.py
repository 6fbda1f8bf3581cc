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

import difflib
import hashlib
import json
import re
import types
import typing
import warnings
from collections.abc import Iterable, Mapping
from os import PathLike
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from breve.errors import SpecError
from breve.spec.schema import MissionSpec

__all__ = ["load_spec", "load_spec_text", "dump_spec", "spec_hash", "EXTENDS_KEY", "OVERRIDE_LOCATION",
           "DEPRECATED_KEYS", "SpecDeprecationWarning"]

#: Top-level key naming the parent file of a layered spec (path relative to the child file).
EXTENDS_KEY = "extends"
#: Location shown for values that came from an override (the CLI's ``--set``).
OVERRIDE_LOCATION = "--set"


class SpecDeprecationWarning(UserWarning):
    """A spec used a deprecated key; the message names the key to write instead."""


_INTEGRATOR_TO_DAMPING = {"explicit_euler": "explicit", "imex_euler": "implicit", "implicit_pd": "implicit_pd",
                          "explicit_euler_substeps": "explicit_substeps"}

#: Deprecated keys, still read with a :class:`SpecDeprecationWarning`: old dotted path -> (new
#: dotted path, map of old values to new ones or None). ``integrator.name`` named the reduced
#: step that was at once the control law's discretisation and the robot; the controller's
#: discretisation is now ``controller.damping`` and the plant's integrator ``plant.integrator``.
DEPRECATED_KEYS: dict[str, tuple[str, dict | None]] = {
    "simulation.dt": ("controller.dt", None),
    "simulation.momentum_projection": ("plant.momentum_projection", None),
    "integrator.name": ("controller.damping", _INTEGRATOR_TO_DAMPING),
    "integrator.options": ("controller.damping_options", None),
}

_MAX_NODES = 200_000  # alias expansion bound ("billion laughs"); a real spec has a few hundred
_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MERGE_TAG = "tag:yaml.org,2002:merge"

# YAML 1.2 / JSON floats with an exponent but no dot (1e-3, 2E+5), which YAML 1.1 reads as strings.
_EXP_FLOAT = re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")
_FLOAT_FIRST = list("-+0123456789")


# --------------------------------------------------------------------------------------------
# Paths and locations
# --------------------------------------------------------------------------------------------

Segment = str | int


def _join(prefix: str, seg: Segment) -> str:
    """Dotted path of ``seg`` under ``prefix``: ``a.b``, list items as ``a.b[3]``."""
    if isinstance(seg, int):
        return f"{prefix}[{seg}]"
    return f"{prefix}.{seg}" if prefix else str(seg)


def _path_of(segments: Iterable[Segment]) -> str:
    path = ""
    for seg in segments:
        path = _join(path, seg)
    return path


def _is_under(path: str, prefix: str) -> bool:
    """Whether ``path`` is ``prefix`` or inside it (``prefix.x``, ``prefix[0]``)."""
    if not prefix:
        return True
    return path == prefix or path.startswith(prefix + ".") or path.startswith(prefix + "[")


def _parent(path: str) -> str | None:
    """Dotted path of the parent (``""`` is the document root; its parent is ``None``)."""
    if not path:
        return None
    dot, bracket = path.rfind("."), path.rfind("[")
    return path[: max(dot, bracket)] if max(dot, bracket) > 0 else ""


class _Marks:
    """Side table: dotted path -> where its value (and its key) came from.

    ``value[p]`` is the location to blame for the value at ``p``: the scalar itself, or for a
    mapping/sequence the key that introduces it (the node's first line otherwise). ``key[p]`` is
    the location of the mapping key itself (unknown and duplicate keys point there).
    """

    def __init__(self) -> None:
        self.value: dict[str, str] = {}
        self.key: dict[str, str] = {}
        self.renamed: dict[str, str] = {}  # new dotted path -> the deprecated one it was written as

    def drop(self, prefix: str) -> None:
        for table in (self.value, self.key, self.renamed):
            for p in [p for p in table if _is_under(p, prefix)]:
                del table[p]

    def copy_from(self, other: _Marks, prefix: str) -> None:
        for mine, theirs in ((self.value, other.value), (self.key, other.key), (self.renamed, other.renamed)):
            mine.update({p: loc for p, loc in theirs.items() if _is_under(p, prefix)})

    def set_all(self, prefix: str, location: str, value: Any) -> None:
        """Blame ``location`` for ``value`` at ``prefix`` and everything inside it."""
        self.value[prefix] = location
        self.key[prefix] = location
        if isinstance(value, dict):
            for k, v in value.items():
                self.set_all(_join(prefix, str(k)), location, v)
        elif isinstance(value, list):
            for i, v in enumerate(value):
                self.set_all(_join(prefix, i), location, v)

    def for_value(self, path: str) -> str | None:
        """Location of the value at ``path``, else of the nearest parent that has one."""
        p: str | None = path
        while p is not None:
            if p in self.value:
                return self.value[p]
            p = _parent(p)
        return None

    def for_key(self, path: str) -> str | None:
        return self.key.get(path) or self.for_value(path)


def _loc(name: str, mark: yaml.Mark | None) -> str:
    return f"{name}:{mark.line + 1}:{mark.column + 1}" if mark is not None else name


def _line_col(text: str, index: int) -> tuple[int, int]:
    """1-based (line, column) of character ``index`` of ``text``."""
    line = text.count("\n", 0, index) + 1
    return line, index - (text.rfind("\n", 0, index) + 1) + 1


# --------------------------------------------------------------------------------------------
# YAML with marks
# --------------------------------------------------------------------------------------------


class _MarkedLoader(yaml.SafeLoader):
    """SafeLoader that builds plain dicts/lists itself, recording every node's start mark.

    PyYAML's constructor is used for scalars only; mappings and sequences are walked here so
    that each value's dotted path is known while it is built (for the side table) and duplicate
    keys can be caught (``SafeConstructor`` silently keeps the last).
    """

    def build(self, name: str) -> tuple[Any, _Marks, yaml.Node | None]:
        node = self.get_single_node()  # composer errors (two documents, bad alias) raise here
        marks = _Marks()
        if node is None:
            return None, marks, None
        self._name = name
        self._count = 0
        self._stack: set[int] = set()
        marks.value[""] = _loc(name, node.start_mark)
        return self._build(node, "", marks), marks, node

    def _error(self, message: str, path: str, mark: yaml.Mark) -> SpecError:
        return SpecError(message, key=path, location=_loc(self._name, mark))

    def _build(self, node: yaml.Node, path: str, marks: _Marks) -> Any:
        self._count += 1
        if self._count > _MAX_NODES:
            raise self._error(f"document too large (more than {_MAX_NODES} nodes after alias "
                              "expansion)", path, node.start_mark)
        if id(node) in self._stack:
            raise self._error("recursive alias: a node contains itself", path, node.start_mark)
        if isinstance(node, yaml.ScalarNode):
            return self._scalar(node, path)
        self._stack.add(id(node))
        try:
            if isinstance(node, yaml.SequenceNode):
                if node.tag != _SEQ_TAG:
                    raise self._error(f"unsupported tag {node.tag!r} on a sequence", path, node.start_mark)
                return [self._child(item, _join(path, i), None, marks) for i, item in enumerate(node.value)]
            if isinstance(node, yaml.MappingNode):
                if node.tag != _MAP_TAG:
                    raise self._error(f"unsupported tag {node.tag!r} on a mapping", path, node.start_mark)
                return self._mapping(node, path, marks)
            raise self._error(f"unsupported YAML node {type(node).__name__}", path, node.start_mark)
        finally:
            self._stack.discard(id(node))

    def _scalar(self, node: yaml.ScalarNode, path: str) -> Any:
        try:
            return self.construct_object(node, deep=True)
        except (ValueError, TypeError, OverflowError) as e:
            # e.g. `2024-13-45` matches the timestamp pattern but is no date; a 5000-digit int
            raise self._error(f"cannot read the value {_short(node.value)}: {e}", path, node.start_mark) from None

    def _child(self, node: yaml.Node, path: str, key_mark: yaml.Mark | None, marks: _Marks) -> Any:
        """Build a mapping value / sequence item, recording where it came from."""
        is_scalar = isinstance(node, yaml.ScalarNode)
        blame = node.start_mark if is_scalar or key_mark is None else key_mark
        marks.value[path] = _loc(self._name, blame)
        if key_mark is not None:
            marks.key[path] = _loc(self._name, key_mark)
        return self._build(node, path, marks)

    def _mapping(self, node: yaml.MappingNode, path: str, marks: _Marks) -> dict:
        out: dict[str, Any] = {}
        first_at: dict[str, yaml.Mark] = {}
        merges: list[yaml.Node] = []
        for key_node, value_node in node.value:
            if key_node.tag == _MERGE_TAG:
                merges.append(value_node)
                continue
            if not isinstance(key_node, yaml.ScalarNode):
                raise self._error("mapping keys must be plain strings, got a "
                                  f"{'sequence' if isinstance(key_node, yaml.SequenceNode) else 'mapping'}",
                                  path, key_node.start_mark)
            key = self._scalar(key_node, path)
            if not isinstance(key, str):
                # e.g. `on:`/`yes:` are booleans in YAML 1.1, `1:` is an int
                raise self._error(f"mapping keys must be strings, got {type(key).__name__} {key!r} "
                                  "(quote it)", _join(path, str(key)), key_node.start_mark)
            child = _join(path, key)
            if key in first_at:
                raise self._error(f"duplicate key {key!r} (first given at "
                                  f"{_loc(self._name, first_at[key])}); give each key once",
                                  child, key_node.start_mark)
            first_at[key] = key_node.start_mark
            out[key] = self._child(value_node, child, key_node.start_mark, marks)
        # Merge keys (`<<: *anchor`): keys given explicitly win, then earlier merge sources.
        for merge_node in merges:
            sources = merge_node.value if isinstance(merge_node, yaml.SequenceNode) else [merge_node]
            for src in sources:
                if not isinstance(src, yaml.MappingNode):
                    raise self._error("'<<' (merge key) needs a mapping or a list of mappings",
                                      path, src.start_mark)
                src_marks = _Marks()
                for k, v in self._build(src, path, src_marks).items():
                    if k not in out:
                        out[k] = v
                        marks.copy_from(src_marks, _join(path, k))
        return out


_MarkedLoader.add_implicit_resolver("tag:yaml.org,2002:float", _EXP_FLOAT, _FLOAT_FIRST)


#: libyaml's emitter where PyYAML was built with it: the same text as the pure-Python emitter on
#: the shipped specs and on awkward strings (quotes, breaks, unicode, YAML keywords; a test holds
#: it), 4x faster (2.4 against 10.4 ms for the reference spec; every run writes its spec.yaml).
_SafeDumperBase = yaml.CSafeDumper if getattr(yaml, "__with_libyaml__", False) else yaml.SafeDumper


class _SpecDumper(_SafeDumperBase):
    """SafeDumper that knows ``1e-3`` is a float, so such strings get quoted on output."""


_SpecDumper.add_implicit_resolver("tag:yaml.org,2002:float", _EXP_FLOAT, _FLOAT_FIRST)

#: YAML line breaks beyond \n and \r: PyYAML writes them raw in plain and single-quoted scalars,
#: where reading back folds them (``'\x85'`` comes back as a space); double quotes escape them.
_YAML_BREAKS = frozenset("\x85\u2028\u2029")


def _represent_str(dumper: _SafeDumperBase, value: str) -> yaml.ScalarNode:
    style = '"' if _YAML_BREAKS.intersection(value) else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_SpecDumper.add_representer(str, _represent_str)


def _parse_yaml(text: str, name: str) -> tuple[Any, _Marks, yaml.Node | None]:
    """Parse one YAML document; YAML errors become SpecError at PyYAML's line:col."""
    loader = None
    try:
        loader = _MarkedLoader(text)  # the reader checks for unprintable characters here
        return loader.build(name)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        problem = e.problem or "invalid YAML"
        if "'\\t'" in problem:
            message = "invalid YAML: tab character; YAML indentation and separators must be spaces"
        else:
            context = f" ({e.context}" + (f" at {_loc(name, e.context_mark)})" if e.context_mark else ")")
            message = f"invalid YAML: {problem}" + (context if e.context else "")
        raise SpecError(message, location=_loc(name, mark)) from None
    except yaml.reader.ReaderError as e:
        line, col = _line_col(text, e.position)
        char = f"U+{e.character:04X}" if isinstance(e.character, int) else repr(e.character)
        raise SpecError(f"invalid YAML: unacceptable character {char} (control characters are not "
                        "allowed)", location=f"{name}:{line}:{col}") from None
    except RecursionError:
        raise SpecError("invalid YAML: nesting too deep", location=f"{name}:1:1") from None
    except yaml.YAMLError as e:  # pragma: no cover - every PyYAML error we know carries a mark
        raise SpecError(f"invalid YAML: {e}", location=name) from None
    finally:
        if loader is not None:
            loader.dispose()


def _read_text(path: Path, name: str) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SpecError(f"spec file not found: {path}", location=name) from None
    except IsADirectoryError:
        raise SpecError(f"spec path is a directory, not a file: {path}", location=name) from None
    except OSError as e:
        raise SpecError(f"cannot read spec file: {e.strerror or e}", location=name) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        head = raw[: e.start].decode("utf-8", errors="replace")
        line, col = _line_col(head, len(head))
        raise SpecError(f"spec file is not UTF-8 text (byte 0x{raw[e.start]:02x})",
                        location=f"{name}:{line}:{col}") from None


def parse_document(text: str, name: str) -> tuple[dict, _Marks]:
    """One YAML document as a top-level mapping plus its side table of locations (also used by
    campaign specs, so they parse and report errors exactly like mission specs)."""
    data, marks, node = _parse_yaml(text, name)
    if node is None:
        raise SpecError("empty spec: the document has no content (write `{}` for all defaults)",
                        location=f"{name}:1:1")
    if not isinstance(data, dict):
        kind = "a list" if isinstance(data, list) else f"a scalar ({type(data).__name__})"
        raise SpecError(f"the top level of a spec must be a mapping of keys, got {kind}",
                        location=_loc(name, node.start_mark))
    return data, marks


# --------------------------------------------------------------------------------------------
# Layering (extends)
# --------------------------------------------------------------------------------------------


def _deep_merge(base: dict, base_marks: _Marks, over: dict, over_marks: _Marks, prefix: str = "") -> None:
    """Merge ``over`` into ``base`` in place: mappings recursively; lists and scalars replace.

    The side table follows the values: a replaced subtree's locations are those of ``over``.
    """
    for key, value in over.items():
        path = _join(prefix, key)
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            for table, theirs in ((base_marks.value, over_marks.value), (base_marks.key, over_marks.key)):
                if path in theirs:
                    table[path] = theirs[path]
            _deep_merge(base[key], base_marks, value, over_marks, path)
        else:
            base_marks.drop(path)
            base_marks.copy_from(over_marks, path)
            base[key] = value


def _renamed_path(path: str) -> tuple[str, str, dict | None] | None:
    """(new path, deprecated prefix, value map) when ``path`` is or lies under a deprecated key."""
    for old, (new, values) in DEPRECATED_KEYS.items():
        if _is_under(path, old):
            return new + path[len(old):], old, (values if path == old else None)
    return None


def _warn_deprecated(old: str, new: str, where: str | None, value: Any, mapped: Any) -> None:
    shown = f"{new}: {mapped}" if mapped is not value else new
    warnings.warn(f"{where + ': ' if where else ''}'{old}' is deprecated; write '{shown}' instead",
                  SpecDeprecationWarning, stacklevel=4)


def _rename_deprecated(data: dict, marks: _Marks) -> None:
    """Move every deprecated key of one document to its new place (warning once per key)."""
    for old, (new, values) in DEPRECATED_KEYS.items():
        (old_sec, old_key), (new_sec, new_key) = old.split("."), new.split(".")
        section = data.get(old_sec)
        if not isinstance(section, dict) or old_key not in section:
            continue
        where = marks.for_key(old)
        if not isinstance(data.get(new_sec), dict):
            if data.get(new_sec) is not None:
                continue  # a scalar section: let validation report it where it is
            data[new_sec] = {}
        if new_key in data[new_sec]:
            raise SpecError(f"both '{old}' (deprecated) and '{new}' are given; keep only '{new}'",
                            key=new, location=where)
        value = section.pop(old_key)
        mapped = values.get(value, value) if values is not None and isinstance(value, str) else value
        data[new_sec][new_key] = mapped
        for table in (marks.value, marks.key):
            for p in [p for p in table if _is_under(p, old)]:
                table[new + p[len(old):]] = table.pop(p)
        marks.renamed[new] = old
        if not section:
            del data[old_sec]
            marks.drop(old_sec)
        _warn_deprecated(old, new, where, value, mapped)


def _resolve_extends(data: dict, marks: _Marks, base_dir: Path, chain: list[Path]) -> tuple[dict, _Marks]:
    """Apply ``extends`` (recursively): parent's values, then this document's over them."""
    _rename_deprecated(data, marks)
    if EXTENDS_KEY not in data:
        return data, marks
    where = marks.value.get(EXTENDS_KEY)
    target = data.pop(EXTENDS_KEY)
    marks.drop(EXTENDS_KEY)
    if not isinstance(target, str) or not target.strip():
        raise SpecError(f"'{EXTENDS_KEY}' needs the path of a parent spec file (relative to this "
                        f"file), got {target!r}", key=EXTENDS_KEY, location=where)
    parent = base_dir / target
    resolved = parent.resolve()
    if resolved in chain:
        cycle = " -> ".join(str(p) for p in [*chain[chain.index(resolved):], resolved])
        raise SpecError(f"'{EXTENDS_KEY}' cycle: {cycle}", key=EXTENDS_KEY, location=where)
    if not parent.is_file():
        raise SpecError(f"'{EXTENDS_KEY}' names a file that does not exist: {parent}",
                        key=EXTENDS_KEY, location=where)
    parent_data, parent_marks = _load_layers(parent, chain)
    _deep_merge(parent_data, parent_marks, data, marks)
    return parent_data, parent_marks


def _load_layers(path: Path, chain: list[Path]) -> tuple[dict, _Marks]:
    name = str(path)
    data, marks = parse_document(_read_text(path, name), name)
    return _resolve_extends(data, marks, path.parent, [*chain, path.resolve()])


# --------------------------------------------------------------------------------------------
# Schema introspection (for unknown keys and overrides)
# --------------------------------------------------------------------------------------------


def _strip(tp: Any) -> Any:
    """Remove ``Annotated[...]`` wrappers."""
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _members(tp: Any) -> list[Any]:
    """Members of a union (``X | Y | None``), Annotated stripped; ``[tp]`` for a non-union."""
    tp = _strip(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return [_strip(a) for a in typing.get_args(tp)]
    return [tp]


def _model_in(tp: Any) -> type[BaseModel] | None:
    for m in _members(tp):
        if isinstance(m, type) and issubclass(m, BaseModel):
            return m
    return None


def _container_in(tp: Any, origin: type) -> Any | None:
    """The (first) ``list[...]``/``dict[...]`` member of ``tp``, if any."""
    for m in _members(tp):
        if typing.get_origin(m) is origin or m is origin:
            return m
    return None


def _type_at(segments: list[Segment], root: Any = MissionSpec) -> Any | None:
    """Annotation of the value at ``segments`` of a MissionSpec (``None``: not in the schema)."""
    tp: Any = root
    for seg in segments:
        model = _model_in(tp)
        if isinstance(seg, int):
            lst = _container_in(tp, list)
            if lst is None:
                return None
            args = typing.get_args(lst)
            tp = args[0] if args else Any
        elif model is not None:
            if seg not in model.model_fields:
                return None
            tp = model.model_fields[seg].annotation
        else:
            dct = _container_in(tp, dict)
            if dct is None:
                return None
            args = typing.get_args(dct)
            tp = args[1] if len(args) == 2 else Any
    return tp


def _suggest(key: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    if not close:
        lowered = {v.lower(): v for v in valid}
        close = [lowered[key.lower()]] if key.lower() in lowered else []
    return f" (did you mean '{close[0]}'?)" if close else ""


def _unknown_key_message(key: str, model: type[BaseModel] | None, context: str = "") -> str:
    """``unknown key 'Kp'<context>; valid keys here: K, D (did you mean 'K'?)``."""
    if model is None:
        return f"unknown key '{key}'{context}"
    valid = list(model.model_fields)
    return f"unknown key '{key}'{context}; valid keys here: {', '.join(valid)}{_suggest(key, valid)}"


# --------------------------------------------------------------------------------------------
# Overrides (--set dotted.key=value)
# --------------------------------------------------------------------------------------------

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
    path = _path_of(segments)
    try:
        value, _, _ = _parse_yaml(raw.strip(), OVERRIDE_LOCATION)
    except SpecError as e:
        raise SpecError(f"value of override {override!r} is not valid YAML: {e}", key=path,
                        location=OVERRIDE_LOCATION) from None
    return segments, path, value


def _check_override_key(segments: list[Segment], override: str) -> None:
    """Every segment must exist in the schema (dict-typed fields take any key)."""
    for i, seg in enumerate(segments):
        if _type_at(segments[: i + 1]) is not None:
            continue
        here = segments[:i]
        tp = _type_at(here)
        model = _model_in(tp)
        path = _path_of(segments[: i + 1])
        level = f" under '{_path_of(here)}'" if here else " at the top level"
        if isinstance(seg, int):
            msg = f"'{_path_of(here)}' is not a list; cannot index it in override {override!r}"
        elif model is None:
            msg = (f"'{_path_of(here)}' is a value, not a mapping; cannot set '{path}' in "
                   f"override {override!r}")
        else:
            msg = _unknown_key_message(str(seg), model, f"{level} in override {override!r}")
        raise SpecError(msg, key=path, location=OVERRIDE_LOCATION)


def _apply_override(data: dict, marks: _Marks, override: str, defaults: dict) -> None:
    segments, path, value = _parse_override(override)
    renamed = _renamed_path(path) if all(isinstance(seg, str) for seg in segments) else None
    if renamed is not None:
        new_path, old, values = renamed
        mapped = values.get(value, value) if values is not None and isinstance(value, str) else value
        _warn_deprecated(path, new_path, OVERRIDE_LOCATION, value, mapped)
        segments, path, value = new_path.split("."), new_path, mapped
    _check_override_key(segments, override)
    node: Any = data
    default: Any = defaults
    for i, seg in enumerate(segments[:-1]):
        nxt = segments[i + 1]
        default = _descend(default, seg)
        here = _path_of(segments[: i + 1])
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
                                f"{_short(node)} in the spec, not a list", key=path, location=OVERRIDE_LOCATION)
            if not 0 <= nxt < len(node):
                raise SpecError(f"override {override!r}: index [{nxt}] out of range ('{here}' has "
                                f"{len(node)} items)", key=path, location=OVERRIDE_LOCATION)
        elif not isinstance(node, dict):
            raise SpecError(f"override {override!r}: '{here}' is {type(node).__name__} {_short(node)} "
                            "in the spec, not a mapping", key=path, location=OVERRIDE_LOCATION)
    last = segments[-1]
    current = node[last] if isinstance(node, list) else node.get(last)
    if isinstance(value, dict) and isinstance(current, dict):
        # A mapping merges into the mapping it names exactly as a child file's does over its
        # parent under `extends` (the same merge): keys it does not give keep their values.
        given = _Marks()
        given.set_all(path, OVERRIDE_LOCATION, value)
        _deep_merge(current, marks, value, given, path)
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


def _apply_overrides(data: dict, marks: _Marks, overrides: Iterable[str] | None) -> None:
    if overrides is None:
        return
    if isinstance(overrides, str):  # a single string would be iterated character by character
        overrides = [overrides]
    defaults: dict | None = None
    for override in overrides:
        if defaults is None:
            defaults = MissionSpec().model_dump(mode="json")
        _apply_override(data, marks, override, defaults)


# --------------------------------------------------------------------------------------------
# Validation errors -> SpecError
# --------------------------------------------------------------------------------------------


def _data_path(loc: tuple, data: Any, kind: str) -> tuple[list[Segment], bool]:
    """Dotted segments of a pydantic ``loc``, dropping union-member tags.

    When a value fails every member of a union, pydantic appends the member's name
    (``'float'``, ``'list[float]'``) to ``loc``; those are told apart from real keys by walking
    the data. Returns (segments, whether a union tag was dropped).
    """
    segments: list[Segment] = []
    node: Any = data
    tagged = False
    for i, seg in enumerate(loc):
        if isinstance(seg, int) and isinstance(node, list) and 0 <= seg < len(node):
            node = node[seg]
        elif isinstance(seg, str) and isinstance(node, dict) and seg in node:
            node = node[seg]
        elif kind == "missing" and i == len(loc) - 1:
            node = None
        else:
            tagged = True
            continue
        segments.append(seg)
    return segments, tagged


def _short(value: Any, limit: int = 60) -> str:
    try:
        text = repr(value)
    except ValueError:  # an int too long to print
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _Problem(typing.NamedTuple):
    path: str
    where: str | None
    msg: str
    got: str  # " [written as the deprecated 'x']" and/or " (got ...)", or ""
    tagged: bool  # from one member of a union: merged with its siblings


def _problem(err: Mapping[str, Any], data: dict, marks: _Marks) -> _Problem:
    kind = err["type"]
    segments, tagged = _data_path(tuple(err["loc"]), data, kind)
    path = _path_of(segments)
    if kind == "extra_forbidden":
        model = _model_in(_type_at(segments[:-1]))
        return _Problem(path, marks.for_key(path), _unknown_key_message(str(segments[-1]), model), "", False)
    msg = err["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        msg = msg.removeprefix(prefix)
    if not segments and kind == "value_error":
        path = _named_key(msg, data)  # a cross-section check of MissionSpec: blame the key it names
    got = ""
    if kind == "missing":
        msg = f"required key '{segments[-1]}' is missing" if segments else msg
    elif kind != "value_error" and not isinstance(err.get("input"), dict):
        got = f" (got {_short(err.get('input'))})"
    for new, old in marks.renamed.items():
        if _is_under(path, new):  # in the suffix, so that a union's failures show it once
            got = f" [written as the deprecated '{old + path[len(new):]}']{got}"
            break
    return _Problem(path, marks.for_value(path), msg, got, tagged)


_NAMED_KEY = re.compile(r"(?<![\w.])[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+")


def _named_key(msg: str, data: dict) -> str:
    """Key of a root-level check's error: the first dotted schema key its message names that the
    spec gives (``plant.dt`` in "plant.dt (0.007 s) must divide controller.dt ..."), else the
    first it names, else ``""`` (the whole document)."""
    named = [k for k in dict.fromkeys(_NAMED_KEY.findall(msg)) if _type_at(k.split(".")) is not None]

    def given(key: str) -> bool:
        node: Any = data
        for seg in key.split("."):
            if not isinstance(node, dict) or seg not in node:
                return False
            node = node[seg]
        return True

    return next((k for k in named if given(k)), named[0] if named else "")


def _lines(problems: list[_Problem]) -> list[tuple[str, str | None, str]]:
    """One (path, location, message) per problem; a union's failures become one line
    ("Input should be a valid number, or a valid list (got 'x')")."""
    groups: list[list[_Problem]] = []
    for p in problems:
        if p.tagged and groups and groups[-1][0].tagged and groups[-1][0].path == p.path:
            groups[-1].append(p)
        else:
            groups.append([p])
    out = []
    prefix = "Input should be "
    for group in groups:
        msgs = list(dict.fromkeys(p.msg for p in group))
        if len(msgs) > 1 and all(m.startswith(prefix) for m in msgs):
            text = prefix + ", or ".join(m.removeprefix(prefix) for m in msgs)
        else:
            text = "; or ".join(msgs)
        out.append((group[0].path, group[0].where, text + group[0].got))
    return out


def _spec_error(exc: ValidationError, data: dict, marks: _Marks) -> SpecError:
    """One SpecError listing every validation error; ``key``/``location`` are the first's."""
    lines = _lines([_problem(err, data, marks) for err in exc.errors()])
    path, where, msg = lines[0]
    if len(lines) == 1:
        return SpecError(msg, key=path, location=where)
    body = "\n".join(f"  - {' '.join(x for x in (w, k) if x)}: {m}" for k, w, m in lines)
    return SpecError(f"{len(lines)} errors in the mission spec:\n{body}", key=path, location=where)


def _validate(data: dict, marks: _Marks) -> MissionSpec:
    try:
        return MissionSpec.model_validate(data)
    except ValidationError as e:
        raise _spec_error(e, data, marks) from None


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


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
        data, marks = source.model_dump(), _Marks()
    elif isinstance(source, Mapping):
        data, marks = _resolve_extends(_plain(source), _Marks(), Path.cwd(), [])
    elif isinstance(source, (str, PathLike)):
        path = Path(source)
        if isinstance(source, str) and not path.exists() and ("\n" in source or ": " in source):
            raise SpecError(f"spec file not found: {_short(source)}; a str is a path (to load "
                            "YAML text, use load_spec_text)", location="<path>")
        data, marks = _load_layers(path, [])
        _refuse_campaign(data, str(path))
        _resolve_file_paths(data, path.parent)
    else:
        raise SpecError(f"cannot load a spec from {type(source).__name__}: pass a path, a mapping "
                        "or a MissionSpec (YAML text: load_spec_text)")
    _apply_overrides(data, marks, overrides)
    return _validate(data, marks)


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
    data, marks = _resolve_extends(data, marks, base, chain)
    _apply_overrides(data, marks, overrides)
    return _validate(data, marks)


def _plain(value: Any) -> Any:
    """Deep copy of a mapping source as plain dicts and lists (the merge edits in place)."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def dump_spec(spec: MissionSpec) -> str:
    """The spec as block-style YAML, keys in schema order; ``load_spec_text`` reads it back equal."""
    return yaml.dump(spec.model_dump(mode="json"), Dumper=_SpecDumper, sort_keys=False,
                     default_flow_style=False, allow_unicode=True)


def spec_hash(spec: MissionSpec) -> str:
    """SHA-256 (hex) of the canonical JSON of the spec (sorted keys, no spaces), for provenance."""
    canonical = json.dumps(spec.model_dump(mode="json"), sort_keys=True, separators=(",", ":"),
                           ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()
