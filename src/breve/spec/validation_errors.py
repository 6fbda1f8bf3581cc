"""Validation: ``MissionSpec.model_validate`` with pydantic's errors mapped back to
:class:`~breve.errors.SpecError` messages that name the dotted key and its ``file:line:col``."""

from __future__ import annotations

import re
import typing
from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from breve.errors import SpecError
from breve.spec.marks import Marks, Segment, is_under, path_of, short
from breve.spec.schema import MissionSpec
from breve.spec.schema_lookup import model_in, type_at, unknown_key_message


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


class _Problem(typing.NamedTuple):
    path: str
    where: str | None
    msg: str
    got: str  # " [written as the deprecated 'x']" and/or " (got ...)", or ""
    tagged: bool  # from one member of a union: merged with its siblings


def _problem(err: Mapping[str, Any], data: dict, marks: Marks) -> _Problem:
    kind = err["type"]
    segments, tagged = _data_path(tuple(err["loc"]), data, kind)
    path = path_of(segments)
    if kind == "extra_forbidden":
        model = model_in(type_at(segments[:-1]))
        return _Problem(path, marks.for_key(path), unknown_key_message(str(segments[-1]), model), "", False)
    msg = err["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        msg = msg.removeprefix(prefix)
    if not segments and kind == "value_error":
        path = _named_key(msg, data)  # a cross-section check of MissionSpec: blame the key it names
    got = ""
    if kind == "missing":
        msg = f"required key '{segments[-1]}' is missing" if segments else msg
    elif kind != "value_error" and not isinstance(err.get("input"), dict):
        got = f" (got {short(err.get('input'))})"
    for new, old in marks.renamed.items():
        if is_under(path, new):  # in the suffix, so that a union's failures show it once
            got = f" [written as the deprecated '{old + path[len(new):]}']{got}"
            break
    return _Problem(path, marks.for_value(path), msg, got, tagged)


_NAMED_KEY = re.compile(r"(?<![\w.])[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+")


def _named_key(msg: str, data: dict) -> str:
    """Key of a root-level check's error: the first dotted schema key its message names that the
    spec gives (``plant.dt`` in "plant.dt (0.007 s) must divide controller.dt ..."), else the
    first it names, else ``""`` (the whole document)."""
    named = [k for k in dict.fromkeys(_NAMED_KEY.findall(msg)) if type_at(k.split(".")) is not None]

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


def _spec_error(exc: ValidationError, data: dict, marks: Marks) -> SpecError:
    """One SpecError listing every validation error; ``key``/``location`` are the first's."""
    lines = _lines([_problem(err, data, marks) for err in exc.errors()])
    path, where, msg = lines[0]
    if len(lines) == 1:
        return SpecError(msg, key=path, location=where)
    body = "\n".join(f"  - {' '.join(x for x in (w, k) if x)}: {m}" for k, w, m in lines)
    return SpecError(f"{len(lines)} errors in the mission spec:\n{body}", key=path, location=where)


def validate(data: dict, marks: Marks) -> MissionSpec:
    try:
        return MissionSpec.model_validate(data)
    except ValidationError as e:
        raise _spec_error(e, data, marks) from None
