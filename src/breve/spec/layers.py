"""Layered specs (``extends``): a document's parent files read and deep-merged under it, the
side table of locations following the values."""

from __future__ import annotations

from pathlib import Path

from breve.errors import SpecError
from breve.spec.deprecations import rename_deprecated
from breve.spec.marks import Marks, join, parse_document, read_text

#: Top-level key naming the parent file of a layered spec (path relative to the child file).
EXTENDS_KEY = "extends"


def deep_merge(base: dict, base_marks: Marks, over: dict, over_marks: Marks, prefix: str = "") -> None:
    """Merge ``over`` into ``base`` in place: mappings recursively; lists and scalars replace.

    The side table follows the values: a replaced subtree's locations are those of ``over``.
    """
    for key, value in over.items():
        path = join(prefix, key)
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            for table, theirs in ((base_marks.value, over_marks.value), (base_marks.key, over_marks.key)):
                if path in theirs:
                    table[path] = theirs[path]
            deep_merge(base[key], base_marks, value, over_marks, path)
        else:
            base_marks.drop(path)
            base_marks.copy_from(over_marks, path)
            base[key] = value


def resolve_extends(data: dict, marks: Marks, base_dir: Path, chain: list[Path]) -> tuple[dict, Marks]:
    """Apply ``extends`` (recursively): parent's values, then this document's over them."""
    rename_deprecated(data, marks)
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
    parent_data, parent_marks = load_layers(parent, chain)
    deep_merge(parent_data, parent_marks, data, marks)
    return parent_data, parent_marks


def load_layers(path: Path, chain: list[Path]) -> tuple[dict, Marks]:
    name = str(path)
    data, marks = parse_document(read_text(path, name), name)
    return resolve_extends(data, marks, path.parent, [*chain, path.resolve()])
