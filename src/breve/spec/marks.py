"""YAML with marks: the parser that records where every value came from, and dotted key paths.

A document is read into plain dicts and lists plus a side table (:class:`Marks`) mapping each
dotted key path (``controller.base.gains.K``, ``metrics.gates[2].limit``) to the ``file:line:col``
of its value and key; YAML errors become :class:`~breve.errors.SpecError` at PyYAML's line:col.
Also the YAML writer for specs (:class:`SpecDumper`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from breve.errors import SpecError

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


def join(prefix: str, seg: Segment) -> str:
    """Dotted path of ``seg`` under ``prefix``: ``a.b``, list items as ``a.b[3]``."""
    if isinstance(seg, int):
        return f"{prefix}[{seg}]"
    return f"{prefix}.{seg}" if prefix else str(seg)


def path_of(segments: Iterable[Segment]) -> str:
    path = ""
    for seg in segments:
        path = join(path, seg)
    return path


def is_under(path: str, prefix: str) -> bool:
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


class Marks:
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
            for p in [p for p in table if is_under(p, prefix)]:
                del table[p]

    def copy_from(self, other: Marks, prefix: str) -> None:
        for mine, theirs in ((self.value, other.value), (self.key, other.key), (self.renamed, other.renamed)):
            mine.update({p: loc for p, loc in theirs.items() if is_under(p, prefix)})

    def set_all(self, prefix: str, location: str, value: Any) -> None:
        """Blame ``location`` for ``value`` at ``prefix`` and everything inside it."""
        self.value[prefix] = location
        self.key[prefix] = location
        if isinstance(value, dict):
            for k, v in value.items():
                self.set_all(join(prefix, str(k)), location, v)
        elif isinstance(value, list):
            for i, v in enumerate(value):
                self.set_all(join(prefix, i), location, v)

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


def short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` for a message, cut to ``limit`` characters."""
    try:
        text = repr(value)
    except ValueError:  # an int too long to print
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --------------------------------------------------------------------------------------------
# YAML with marks
# --------------------------------------------------------------------------------------------


class _MarkedLoader(yaml.SafeLoader):
    """SafeLoader that builds plain dicts/lists itself, recording every node's start mark.

    PyYAML's constructor is used for scalars only; mappings and sequences are walked here so
    that each value's dotted path is known while it is built (for the side table) and duplicate
    keys can be caught (``SafeConstructor`` silently keeps the last).
    """

    def build(self, name: str) -> tuple[Any, Marks, yaml.Node | None]:
        node = self.get_single_node()  # composer errors (two documents, bad alias) raise here
        marks = Marks()
        if node is None:
            return None, marks, None
        self._name = name
        self._count = 0
        self._stack: set[int] = set()
        marks.value[""] = _loc(name, node.start_mark)
        return self._build(node, "", marks), marks, node

    def _error(self, message: str, path: str, mark: yaml.Mark) -> SpecError:
        return SpecError(message, key=path, location=_loc(self._name, mark))

    def _build(self, node: yaml.Node, path: str, marks: Marks) -> Any:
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
                return [self._child(item, join(path, i), None, marks) for i, item in enumerate(node.value)]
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
            raise self._error(f"cannot read the value {short(node.value)}: {e}", path, node.start_mark) from None

    def _child(self, node: yaml.Node, path: str, key_mark: yaml.Mark | None, marks: Marks) -> Any:
        """Build a mapping value / sequence item, recording where it came from."""
        is_scalar = isinstance(node, yaml.ScalarNode)
        blame = node.start_mark if is_scalar or key_mark is None else key_mark
        marks.value[path] = _loc(self._name, blame)
        if key_mark is not None:
            marks.key[path] = _loc(self._name, key_mark)
        return self._build(node, path, marks)

    def _mapping(self, node: yaml.MappingNode, path: str, marks: Marks) -> dict:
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
                                  "(quote it)", join(path, str(key)), key_node.start_mark)
            child = join(path, key)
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
                src_marks = Marks()
                for k, v in self._build(src, path, src_marks).items():
                    if k not in out:
                        out[k] = v
                        marks.copy_from(src_marks, join(path, k))
        return out


_MarkedLoader.add_implicit_resolver("tag:yaml.org,2002:float", _EXP_FLOAT, _FLOAT_FIRST)


#: libyaml's emitter where PyYAML was built with it: the same text as the pure-Python emitter on
#: the shipped specs and on awkward strings (quotes, breaks, unicode, YAML keywords; a test holds
#: it), 4x faster (2.4 against 10.4 ms for the reference spec; every run writes its spec.yaml).
_SafeDumperBase = yaml.CSafeDumper if getattr(yaml, "__with_libyaml__", False) else yaml.SafeDumper


class SpecDumper(_SafeDumperBase):
    """SafeDumper that knows ``1e-3`` is a float, so such strings get quoted on output."""


SpecDumper.add_implicit_resolver("tag:yaml.org,2002:float", _EXP_FLOAT, _FLOAT_FIRST)

#: YAML line breaks beyond \n and \r: PyYAML writes them raw in plain and single-quoted scalars,
#: where reading back folds them (``'\x85'`` comes back as a space); double quotes escape them.
_YAML_BREAKS = frozenset("\x85\u2028\u2029")


def _represent_str(dumper: _SafeDumperBase, value: str) -> yaml.ScalarNode:
    style = '"' if _YAML_BREAKS.intersection(value) else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


SpecDumper.add_representer(str, _represent_str)


def parse_yaml(text: str, name: str) -> tuple[Any, Marks, yaml.Node | None]:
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


def read_text(path: Path, name: str) -> str:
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


def parse_document(text: str, name: str) -> tuple[dict, Marks]:
    """One YAML document as a top-level mapping plus its side table of locations (also used by
    campaign specs, so they parse and report errors exactly like mission specs)."""
    data, marks, node = parse_yaml(text, name)
    if node is None:
        raise SpecError("empty spec: the document has no content (write `{}` for all defaults)",
                        location=f"{name}:1:1")
    if not isinstance(data, dict):
        kind = "a list" if isinstance(data, list) else f"a scalar ({type(data).__name__})"
        raise SpecError(f"the top level of a spec must be a mapping of keys, got {kind}",
                        location=_loc(name, node.start_mark))
    return data, marks
