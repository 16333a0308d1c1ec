"""Counts of dropped inputs per topic and reason, for /diagnostics."""
from __future__ import annotations

import threading
from collections import Counter


class Rejections:
    """Counts of dropped inputs per ``topic/reason`` (thread-safe)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.counts: Counter = Counter()

    def add(self, topic: str, reason: str) -> None:
        with self._lock:
            self.counts[f'{topic}/{reason}'] += 1

    def snapshot(self) -> dict:
        with self._lock:
            return dict(self.counts)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())
