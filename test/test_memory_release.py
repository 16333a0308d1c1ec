"""The update process gives freed memory back after each job (online/memory.py)."""
import numpy as np
import psutil
import pytest

from aioc_ros.online.memory import release_freed_memory, run_released


def test_run_released_returns_and_raises():
    assert run_released(lambda a, b: a + b, 2, 3) == 5
    with pytest.raises(ZeroDivisionError):
        run_released(lambda: 1 / 0)


def test_freed_heap_goes_back_to_the_system():
    me = psutil.Process()
    # 64 kB arrays come from the heap (below glibc's mmap threshold); the last one stays
    # allocated, so that free() alone cannot give the heap's top back.
    chunks = [np.ones(8192) for _ in range(3000)]          # about 200 MB
    keep = np.ones(8192)
    full = me.memory_info().rss
    del chunks
    freed = me.memory_info().rss
    assert release_freed_memory()
    after = me.memory_info().rss
    assert full - freed < 50e6                 # free() kept most of it mapped
    assert freed - after > 150e6               # the release gave it back
    assert keep.sum() == 8192
