"""Give the memory a job freed back to the system (the node's update process runs for days)."""
from __future__ import annotations

import ctypes
import sys
from typing import Callable

_LIBC = None


def release_freed_memory() -> bool:
    """Return freed heap memory to the system (glibc ``malloc_trim``); False where there is
    none (not glibc). A fit frees hundreds of MB of strategy sets and LP arrays that glibc
    otherwise keeps mapped, so the process's RSS would show its largest fit so far, not what
    it holds (benchmarks/bench_soak.py)."""
    global _LIBC
    if not sys.platform.startswith('linux'):
        return False
    try:
        if _LIBC is None:
            _LIBC = ctypes.CDLL('libc.so.6')
        return bool(_LIBC.malloc_trim(0))
    except (OSError, AttributeError):
        return False


def run_released(fn: Callable, *args):
    """``fn(*args)``, then :func:`release_freed_memory` (also when ``fn`` raises)."""
    try:
        return fn(*args)
    finally:
        release_freed_memory()
