"""Import camera demonstrations from the text layout used by public camera-planning code.

Layout: one header row, then one row per frame:

    frame  pan_deg  f1  f2 ... fF
    0      -12.5    0.1 0.0 ... 0.2

column 0 is the frame index, column 1 the human operator's pan angle in degrees (within
[-30, 30]) and the remaining columns the game-state features X_t. Columns are separated by
commas (if the header contains one) or by whitespace. A frame index that does not follow the
previous one (+1) starts a new sequence. Lines that are blank or start with '#' are skipped.

Everything is parsed and checked before anything is written, and bags are written atomically,
so malformed input leaves no output behind. Errors name the file and the line.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from aioc_ros.tasks.camera.sequences import FRAME_RATE_HZ, PAN_MAX_DEG, PAN_MIN_DEG, CameraSequence


class TextFormatError(ValueError):
    """Malformed demonstration text; `path` and `line` (1-based) locate the problem."""

    def __init__(self, path: os.PathLike | str, line: int | None, reason: str):
        self.path, self.line, self.reason = Path(path), line, reason
        where = f'{self.path}:{line}' if line is not None else f'{self.path}'
        super().__init__(f'{where}: {reason}')


def _split(line: str, delimiter: str | None) -> list[str]:
    return [c.strip() for c in line.split(delimiter)] if delimiter else line.split()


def _is_number(cell: str) -> bool:
    try:
        float(cell)
        return True
    except ValueError:
        return False


def read_text(path: os.PathLike | str, *, rate_hz: float = FRAME_RATE_HZ,
              name_prefix: str | None = None) -> list[CameraSequence]:
    """Parse a demonstration text file into CameraSequences named `<prefix>_000`, ...

    `name_prefix` defaults to the file's stem. Raises TextFormatError (a ValueError) with the
    file and line for: an empty file, a header that is missing or numeric, a row with too few or
    too many columns, a cell that is not a finite number, a non-integer frame index, a pan angle
    outside [-30, 30] deg; OSError if the file cannot be read.
    """
    path = Path(path)
    if not rate_hz > 0:
        raise ValueError(f'rate_hz must be > 0, got {rate_hz!r}')
    prefix = name_prefix if name_prefix is not None else path.stem
    if any(c.isspace() for c in prefix):
        raise ValueError(f'name_prefix must not contain spaces, got {prefix!r}')
    with open(path, encoding='utf-8', errors='strict') as f:
        try:
            lines = f.read().splitlines()
        except UnicodeDecodeError as exc:
            raise TextFormatError(path, None, f'not UTF-8 text ({exc.reason})') from None

    rows = [(i + 1, line) for i, line in enumerate(lines)
            if line.strip() and not line.lstrip().startswith('#')]
    if not rows:
        raise TextFormatError(path, None, 'empty file (expected a header row and frames)')
    header_no, header = rows[0]
    delimiter = ',' if ',' in header else None
    columns = _split(header, delimiter)
    if all(_is_number(c) for c in columns):
        raise TextFormatError(path, header_no, 'expected a header row (column names), found '
                                               'numbers')
    if len(columns) < 3:
        raise TextFormatError(path, header_no, f'expected at least 3 columns (frame, pan_deg, '
                                               f'features...), header has {len(columns)}')
    if len(rows) == 1:
        raise TextFormatError(path, None, 'no frames after the header row')
    n_cols = len(columns)

    values = np.empty((len(rows) - 1, n_cols))
    for k, (line_no, line) in enumerate(rows[1:]):
        cells = _split(line, delimiter)
        if len(cells) != n_cols:
            raise TextFormatError(path, line_no, f'expected {n_cols} columns like the header, '
                                                 f'got {len(cells)}')
        for j, cell in enumerate(cells):
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise TextFormatError(path, line_no, f'column {j + 1} ({columns[j]}): '
                                                     f'{cell!r} is not a finite number')
            values[k, j] = v

    line_nos = np.array([n for n, _ in rows[1:]])
    frames, pan, features = values[:, 0], values[:, 1], values[:, 2:]
    bad = np.flatnonzero(frames != np.round(frames))
    if bad.size:
        raise TextFormatError(path, int(line_nos[bad[0]]),
                              f'frame index {frames[bad[0]]!r} is not an integer')
    bad = np.flatnonzero((pan < PAN_MIN_DEG) | (pan > PAN_MAX_DEG))
    if bad.size:
        raise TextFormatError(path, int(line_nos[bad[0]]),
                              f'pan angle {pan[bad[0]]:g} deg outside '
                              f'[{PAN_MIN_DEG:g}, {PAN_MAX_DEG:g}]')
    # A frame index that does not continue the previous one starts a new sequence.
    starts = np.concatenate([[0], np.flatnonzero(np.diff(frames) != 1) + 1, [len(frames)]])
    return [CameraSequence(game_state=features[a:b], pan_deg=pan[a:b], rate_hz=rate_hz,
                           name=f'{prefix}_{k:03d}')
            for k, (a, b) in enumerate(zip(starts[:-1], starts[1:]))]


def write_text(path: os.PathLike | str, sequences: Sequence[CameraSequence]) -> Path:
    """Write sequences in the same text layout (frame indices restart at 0 per sequence, so
    read_text splits them again); written to a temporary file and renamed."""
    path = Path(path)
    sequences = list(sequences)
    if not sequences:
        raise ValueError('write_text: no sequences to write')
    n_features = sequences[0].game_state.shape[1]
    if any(s.game_state.shape[1] != n_features for s in sequences):
        raise ValueError('write_text: all sequences need the same number of features')
    header = ' '.join(['frame', 'pan_deg'] + [f'x{i}' for i in range(n_features)])
    tmp = path.with_name(f'.{path.name}.partial-{os.getpid()}')
    try:
        with open(tmp, 'w', encoding='utf-8') as f:
            f.write(header + '\n')
            for s in sequences:
                table = np.column_stack([np.arange(len(s)), s.pan_deg, s.game_state])
                # repr-precision floats: the text round trip is exact.
                np.savetxt(f, table, fmt=['%d'] + ['%.17g'] * (n_features + 1))
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def text_to_bag(text_path: os.PathLike | str, bag_path: os.PathLike | str, *,
                rate_hz: float = FRAME_RATE_HZ, overwrite: bool = False) -> list[CameraSequence]:
    """Convert a text file to a rosbag2 MCAP bag; returns the imported sequences.

    The text is fully parsed before the bag is written, and the bag is written atomically.
    """
    from aioc_ros.data.bags import write_sequences
    bag_path = Path(bag_path)
    if bag_path.exists() and not overwrite:
        # Fail before parsing a large file.
        raise FileExistsError(f'{bag_path}: exists already (use overwrite / --force)')
    sequences = read_text(text_path, rate_hz=rate_hz)
    write_sequences(bag_path, sequences, overwrite=overwrite)
    return sequences
