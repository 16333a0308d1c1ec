"""Run the solver's matrix products on one BLAS thread.

The products here are small ((T, 305) by (305, 61) at most) and issued thousands of times per
solve. A multi-threaded OpenBLAS spends more on waking and syncing its threads than on the
arithmetic, and on a loaded 2-core machine it made the 305-state camera game 3x slower
(measured: 658 ms vs 202 ms median). threadpoolctl limits the threads for the duration of a
call only, whatever the environment variables, and restores them afterwards.

The limit is set through threadpoolctl's library controllers directly (get and set the thread
count of each BLAS it found), 4-8 us per call where ``ThreadpoolController.limit`` took 39 us:
a 9x9 grid game now solves in about 1 ms, so the context manager alone was 4% of it. A call
inside another limited call (BLAS already on one thread) changes nothing.
"""
from __future__ import annotations

import functools

from threadpoolctl import ThreadpoolController

_blas = None


def one_blas_thread(func):
    """Decorator: call ``func`` with BLAS limited to one thread."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        global _blas
        if _blas is None:                       # building it inspects the loaded libraries
            _blas = ThreadpoolController().select(user_api='blas').lib_controllers
        before = [lib.get_num_threads() for lib in _blas]
        if all(n == 1 for n in before):
            return func(*args, **kwargs)
        for lib in _blas:
            lib.set_num_threads(1)
        try:
            return func(*args, **kwargs)
        finally:
            for lib, n in zip(_blas, before):
                if n is not None:               # a library that does not report its count
                    lib.set_num_threads(n)

    return wrapper
