"""Argument handling shared by the baselines."""
from __future__ import annotations


def per_task(name: str, x, n: int) -> list:
    """One value per demonstration: a list of n, or one value shared by all."""
    if isinstance(x, (list, tuple)):
        if len(x) != n:
            raise ValueError(f'{name}: expected {n} entries (one per demonstration), got {len(x)}')
        return list(x)
    return [x] * n
