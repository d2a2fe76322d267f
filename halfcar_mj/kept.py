"""Values kept for work asked for again in the same process: a bounded, thread-safe
least-recently-used map.

``functools.lru_cache`` keys on the call's arguments, which here are arrays (a road's
heights, a plant's matrices) that do not hash; the callers key on a digest of their
bytes instead and keep the value here. Used by the road feeds
(:data:`halfcar_mj.sim._FEED_CACHE`, bounded by bytes) and the Kalman filter designs
(:data:`linear_design.kalman._DESIGNS`, bounded by count).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any

__all__ = ["Kept"]


class Kept:
    """Values by key, at most ``limit`` units of ``size`` in all, the least recently used
    going first.

    Parameters
    ----------
    limit : int
        The most the kept values may weigh together, in units of ``size``.
    size : callable(value) -> int, keyword-only
        A value's weight (default 1: ``limit`` counts values). A value heavier than
        ``limit`` is not kept (and nothing is evicted for it).

    Attributes
    ----------
    used : int
        The kept values' weight.
    """

    def __init__(self, limit: int, *, size: Callable[[Any], int] = lambda value: 1) -> None:
        self.limit = limit
        self.size = size
        self.used = 0
        self._items: "OrderedDict[Hashable, tuple[Any, int]]" = OrderedDict()
        self._lock = threading.Lock()  # runs on threads share one

    def __len__(self) -> int:
        return len(self._items)

    def values(self) -> list[Any]:
        """The kept values, least recently used first."""
        with self._lock:
            return [v for v, _ in self._items.values()]

    def get(self, key: Hashable) -> Any | None:
        """The value kept for ``key`` (now the most recently used), or None."""
        with self._lock:
            hit = self._items.get(key)
            if hit is None:
                return None
            self._items.move_to_end(key)
            return hit[0]

    def put(self, key: Hashable, value: Any) -> None:
        """Keep ``value`` for ``key`` (a key already kept keeps its first value), then
        let the least recently used go until the rest is within :attr:`limit`."""
        weight = self.size(value)
        if weight > self.limit:
            return
        with self._lock:
            if key in self._items:
                return
            self._items[key] = (value, weight)
            self.used += weight
            while self.used > self.limit:
                _, (_, old) = self._items.popitem(last=False)
                self.used -= old
