"""What the schema declares at a dotted key path: the annotation there, the model it names, and
the "unknown key" message listing the valid keys (for unknown keys in files and in overrides)."""

from __future__ import annotations

import difflib
import types
import typing
from typing import Any

from pydantic import BaseModel

from breve.spec.marks import Segment
from breve.spec.schema import MissionSpec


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


def model_in(tp: Any) -> type[BaseModel] | None:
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


def type_at(segments: list[Segment], root: Any = MissionSpec) -> Any | None:
    """Annotation of the value at ``segments`` of a MissionSpec (``None``: not in the schema)."""
    tp: Any = root
    for seg in segments:
        model = model_in(tp)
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


def unknown_key_message(key: str, model: type[BaseModel] | None, context: str = "") -> str:
    """``unknown key 'Kp'<context>; valid keys here: K, D (did you mean 'K'?)``."""
    if model is None:
        return f"unknown key '{key}'{context}"
    valid = list(model.model_fields)
    return f"unknown key '{key}'{context}; valid keys here: {', '.join(valid)}{_suggest(key, valid)}"
