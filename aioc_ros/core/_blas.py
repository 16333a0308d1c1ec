"""Run the solver's matrix products on one BLAS thread.

The products here are small ((T, 305) by (305, 61) at most) and issued thousands of times per
solve. A multi-threaded OpenBLAS spends more on waking and syncing its threads than on the
arithmetic, and on a loaded 2-core machine it made the 305-state camera game 3x slower
(measured: 658 ms vs 202 ms median). threadpoolctl limits the threads for the duration of a
call only, whatever the environment variables, and restores them afterwards.
"""
from __future__ import annotations

import functools

from threadpoolctl import ThreadpoolController

_controller = None


def one_blas_thread(func):
    """Decorator: call ``func`` with BLAS limited to one thread (about 8 us per call)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        global _controller
        if _controller is None:                 # building it inspects the loaded libraries
            _controller = ThreadpoolController()
        with _controller.limit(limits=1, user_api='blas'):
            return func(*args, **kwargs)

    return wrapper
