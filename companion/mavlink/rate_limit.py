"""The same STATUSTEXT at most once a second: what the endpoint says about a stream (denied
writes, ignored position targets or RC overrides, log requests) must not become a stream."""

from __future__ import annotations

from typing import Callable, Hashable

SAY_EVERY_S = 1.0


class RateLimit:
    """``due(key)``: True at most once every ``every_s`` per key (the clock's seconds); past
    ``max_keys`` keys they are forgotten all at once (a flood of distinct keys stays bounded)."""

    def __init__(self, clock: Callable[[], float], every_s: float = SAY_EVERY_S, max_keys: int = 64) -> None:
        self.clock, self.every_s, self.max_keys = clock, every_s, max_keys
        self._last: dict[Hashable, float] = {}  # key -> when it was last due

    def due(self, key: Hashable, now: float | None = None) -> bool:
        """Whether ``key`` is due now (``now``: the clock's time, if the caller has it)."""
        now = self.clock() if now is None else now
        if now - self._last.get(key, -1e9) < self.every_s:
            return False
        if len(self._last) > self.max_keys:
            self._last.clear()
        self._last[key] = now
        return True
