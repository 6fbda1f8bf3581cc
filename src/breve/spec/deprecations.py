"""Deprecated spec keys: the table of old keys and their new names, and the renaming that reads
an old key in its new place with a :class:`SpecDeprecationWarning`."""

from __future__ import annotations

import warnings
from typing import Any

from breve.errors import SpecError
from breve.spec.marks import Marks, is_under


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


def renamed_path(path: str) -> tuple[str, str, dict | None] | None:
    """(new path, deprecated prefix, value map) when ``path`` is or lies under a deprecated key."""
    for old, (new, values) in DEPRECATED_KEYS.items():
        if is_under(path, old):
            return new + path[len(old):], old, (values if path == old else None)
    return None


def warn_deprecated(old: str, new: str, where: str | None, value: Any, mapped: Any) -> None:
    shown = f"{new}: {mapped}" if mapped is not value else new
    warnings.warn(f"{where + ': ' if where else ''}'{old}' is deprecated; write '{shown}' instead",
                  SpecDeprecationWarning, stacklevel=4)


def rename_deprecated(data: dict, marks: Marks) -> None:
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
            for p in [p for p in table if is_under(p, old)]:
                table[new + p[len(old):]] = table.pop(p)
        marks.renamed[new] = old
        if not section:
            del data[old_sec]
            marks.drop(old_sec)
        warn_deprecated(old, new, where, value, mapped)
