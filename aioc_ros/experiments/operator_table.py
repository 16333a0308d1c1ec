"""One markdown table of `aioc-camera` runs on several operators and learner cameras.

    python -m aioc_ros.experiments.operator_table bundled=results/ops/camera_bundled \\
        ball_watcher=results/ops/camera_ball_watcher ...

reads each run's ``summary.csv`` and prints, per operator, the squared loss (deg^2 per frame)
of every method under every learner camera, the best of each column in bold, and the settings
each method chose by validation.
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from .camera import METHODS


def read_summary(run_dir: Path) -> List[dict]:
    path = Path(run_dir) / 'summary.csv'
    if not path.exists():
        raise FileNotFoundError(f'{path}: no summary (run aioc-camera --out {run_dir} first)')
    with open(path, newline='') as fh:
        return list(csv.DictReader(fh))


def operator_tables(runs: Dict[str, Path]) -> str:
    lines: List[str] = []
    for name, run_dir in runs.items():
        rows = read_summary(run_dir)
        variants = list(dict.fromkeys(r['variant'] for r in rows))
        cell = {(r['variant'], r['method']): r for r in rows}
        best = {v: min(float(r['squared_deg2']) for r in rows if r['variant'] == v)
                for v in variants}
        lines += [f'**{name}** (squared loss, deg^2 per frame, test sequences; each learner '
                  f'camera chose its own settings, the last column shows those of `{variants[0]}`)', '',
                  '| method | ' + ' | '.join(variants) + ' | settings (same) |',
                  '|---' * (len(variants) + 2) + '|']
        for m in METHODS:
            if not any((v, m) in cell for v in variants):
                continue
            vals = []
            for v in variants:
                r = cell.get((v, m))
                if r is None:
                    vals.append('(= LS_C)' if m == 'LS' else '-')
                    continue
                x = float(r['squared_deg2'])
                vals.append(f'**{x:.2f}**' if x == best[v] else f'{x:.2f}')
            same = cell.get((variants[0], m), {})
            lines.append(f'| {m} | ' + ' | '.join(vals) + f' | {same.get("params", "")} |')
        lines.append('')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    runs = {}
    for a in args:
        name, sep, path = a.partition('=')
        if not sep or not name or not path:
            print(f'operator_table: expected NAME=RUN_DIR, got {a!r}', file=sys.stderr)
            return 2
        runs[name] = Path(path)
    if not runs:
        print('usage: python -m aioc_ros.experiments.operator_table NAME=RUN_DIR ...',
              file=sys.stderr)
        return 2
    try:
        print(operator_tables(runs))
    except FileNotFoundError as e:
        print(f'operator_table: error: {e}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
