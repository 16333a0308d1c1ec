"""Growable storage for the strategy sets: stacks of equally shaped arrays and the payoff
matrix grown in place."""

from __future__ import annotations

import numpy as np


# Large rows: the strategies' (T, S) policies, 129 kB each for the camera. Each growth copies
# the stack into fresh memory, whose first touch page-faults (ten growths of 3-4 ms each at
# 1.5x from four rows in the hardest camera game, 130 learner policies), so such stacks grow
# 2x. A game's own sets (solve_game) start with 16 MiB of them: numpy asks the kernel for
# 2 MB pages from 4 MiB on, and the more of a buffer they cover the cheaper its first
# touch (the hardest camera game's appends: 24 ms from 4 MiB, 12 ms from 8, 6 ms from 16;
# untouched room costs address space only, touched 2 MB pages round up to 2 MB). Not the
# sets of fits, which hold one pair per task: 800 stacks of five camera policies started
# at 4 MiB took 1.12 GB peak RSS, at four rows 0.68 GB.
LARGE_ROW = 1 << 16
HUGE_PAGE_BUFFER = 1 << 24


def solve_rows(shape: tuple, dtype) -> int:
    """Rows a policy stack of one solve starts with: 16 MiB of large rows, else 4."""
    row = int(np.prod(shape)) * np.dtype(dtype).itemsize
    return max(4, -(-HUGE_PAGE_BUFFER // row)) if row >= LARGE_ROW else 4


class _Stack:
    """A growable stack of equally shaped arrays (amortised O(1) append, O(1) view)."""

    def __init__(self, shape: tuple, dtype=float, rows: int = 4):
        self._large = int(np.prod(shape)) * np.dtype(dtype).itemsize >= LARGE_ROW
        self._data = np.empty((max(1, rows),) + tuple(shape), dtype=dtype)
        self.n = 0

    def append(self, x: np.ndarray) -> None:
        if self.n == self._data.shape[0]:
            self.reserve(self.n + 1)            # grows to _grown(n): one place for growth
        self._data[self.n] = x
        self.n += 1

    def _grown(self, n: int) -> int:
        # Small rows 1.5x, not 2x: a camera fit holds hundreds of these stacks, and the unused
        # half of doubled capacity was most of its memory (when they held full marginals).
        return 2 * n if self._large else n + max(4, n // 2)

    def reserve(self, n: int) -> np.ndarray:
        """Capacity for at least ``n`` entries (grown as by appends); returns the whole buffer,
        for a compiled loop that writes rows ``self.n ..`` in place and then sets ``n``."""
        if n > self._data.shape[0]:
            grown = np.empty((max(n, self._grown(self.n)),) + self._data.shape[1:],
                             dtype=self._data.dtype)
            grown[: self.n] = self._data[: self.n]
            self._data = grown
        return self._data

    @property
    def view(self) -> np.ndarray:
        return self._data[: self.n]

    @property
    def dtype(self) -> np.dtype:
        return self._data.dtype

    def keep(self, idx: np.ndarray, in_place: bool = False) -> None:
        """Keep the rows ``idx`` (ascending), in a new buffer or (``in_place``) moved to the
        front of this one, whose pages are touched already (views of it then change)."""
        k = len(idx)
        if in_place:
            for i, j in enumerate(idx):    # ascending: row j is read before anything writes it
                if i != j:
                    self._data[i] = self._data[j]
        else:
            data = np.empty((k + max(4, k // 2),) + self._data.shape[1:], dtype=self._data.dtype)
            np.take(self._data, idx, axis=0, out=data[:k])     # no temporary copy of the rows
            self._data = data
        self.n = k


class _Payoffs:
    """The growable (J, K) payoff matrix ``l[j, k]``: rows and columns are written in place
    into a buffer grown geometrically in each dimension, instead of a ``vstack``/``hstack``
    copy of the whole matrix per new strategy."""

    def __init__(self):
        self._data = np.zeros((8, 8))
        self.J = self.K = 0

    def _fit(self, J: int, K: int) -> None:
        cj, ck = self._data.shape
        if J > cj or K > ck:
            grown = np.zeros((max(J, cj + cj // 2), max(K, ck + ck // 2)))
            grown[: self.J, : self.K] = self._data[: self.J, : self.K]
            self._data = grown

    def reserve(self, J: int, K: int) -> np.ndarray:
        """Capacity for at least (J, K) entries; returns the whole buffer (see _Stack.reserve)."""
        self._fit(J, K)
        return self._data

    def add_row(self, row: np.ndarray) -> None:
        self._fit(self.J + 1, self.K)
        self._data[self.J, : self.K] = row
        self.J += 1

    def add_column(self, col: np.ndarray) -> None:
        self._fit(self.J, self.K + 1)
        self._data[: self.J, self.K] = col
        self.K += 1

    def keep(self, keep_j: np.ndarray, keep_k: np.ndarray) -> None:
        kept = self._data[np.ix_(keep_j, keep_k)]
        self._data = np.zeros((max(8, kept.shape[0] + kept.shape[0] // 2),
                               max(8, kept.shape[1] + kept.shape[1] // 2)))
        self.J, self.K = kept.shape
        self._data[: self.J, : self.K] = kept

    @property
    def view(self) -> np.ndarray:
        return self._data[: self.J, : self.K]
