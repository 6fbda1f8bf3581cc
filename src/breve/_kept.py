"""Per-process caches of what a campaign's cases share: built once by content, reused.

A campaign worker runs many cases of one target and one path; what depends only on those (the
path tables, the target's BVH, the path keep-out bound) is kept here by a key that names its
whole content, so a case with other inputs never gets another's values.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class Kept(Generic[V]):
    """The last ``size`` values by key, the oldest dropped first.

    Args:
        size: how many values are kept (a campaign's cases mostly share one key).
    """

    def __init__(self, size: int):
        self.size = int(size)
        self._values: dict[Hashable, V] = {}

    def get(self, key: Hashable | None, make: Callable[[], V]) -> V:
        """The value kept for ``key``, else ``make()`` (kept, unless ``key`` is None: not reusable)."""
        if key is not None and key in self._values:
            return self._values[key]
        value = make()
        if key is not None:
            if len(self._values) >= self.size:
                del self._values[next(iter(self._values))]  # the oldest
            self._values[key] = value
        return value

    def __len__(self) -> int:
        return len(self._values)
