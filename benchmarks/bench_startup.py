"""Start-up of the camera learner from its state file against the learning set's size: the
ridge forecast's sums restored from the model file, against the same file without them (as a
version before they were saved wrote it: the forecast is then summed over the learning set).
Prints figures, asserts nothing.

    python benchmarks/bench_startup.py --sizes 25 50 100 200

For each size n it writes a state (n soak-style sequences of ``--sequence-s`` at 60 Hz in the
journal, learned, the soak's settings: window 60, the ridge forecast with lags 1..16 and
advection 16, horizon 30) and a copy of it without the sums, then makes a facade from each
``--repeats`` times, alternating, in this one process (the two compared under the same load).
Columns: the median CPU seconds (``time.process_time``) and wall seconds of a start-up, the
sequences whose design the start-up summed, the model file's size and the median of a model
save. ``--pending k`` adds k journaled, unlearned sequences after the save (a node stopped
between journaling and its next update; the full set then loses k members, which are read back
from the journal and subtracted).
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aioc_ros.online import LearnerConfig, OnlineAIOC  # noqa: E402
from aioc_ros.online.store import ModelStore  # noqa: E402
from aioc_ros.tasks.camera.forecast import ForecastGrams  # noqa: E402
from bench_soak import FR, SETTINGS, soak_sequence  # noqa: E402  (the soak's demonstrations)

def _config(n):
    return LearnerConfig(game_state_window=60, lp_bound=1.0, game_forecast='ridge',
                         max_demonstrations=n)


def _write_state(folder: Path, n: int, frames: int, pending: int, seed: int):
    """A state file with ``n`` learned sequences and ``pending`` unlearned ones; returns the
    median seconds of a model save and the model file's bytes."""
    rng = np.random.default_rng(seed)
    state = folder / 'learner.npz'
    on = OnlineAIOC(_config(n), state_file=str(state))
    seqs = [soak_sequence(rng, frames, f's{k:04d}') for k in range(n)]
    ids = [on.journal_sequence(s) for s in seqs]
    K = len(on.learner.feature_names)
    w = np.random.default_rng(seed + 1).normal(0, 0.1, K)
    on.learner.set_state(w, np.ones(K), 1, seqs, entry_ids=ids,
                         settings={**SETTINGS, 'fitted_on': n})
    on.learned_through = max(ids)
    saves = []
    for _ in range(5):
        on.save()
        saves.append(on.model_save_seconds)
    for k in range(pending):
        on.journal_sequence(soak_sequence(rng, frames, f'late{k:04d}'))
    on.close()
    return float(np.median(saves)), state.stat().st_size


def _strip_sums(src: Path, dst: Path, n: int) -> None:
    shutil.copytree(src, dst)
    store = ModelStore(str(dst / 'learner.npz'))
    store.save(store.load(OnlineAIOC(_config(n)).learner.feature_names),
               OnlineAIOC(_config(n)).learner.feature_names)


def _start(folder: Path, n: int, count: list):
    count[0] = 0
    c0, w0 = time.process_time(), time.perf_counter()
    on = OnlineAIOC(_config(n), state_file=str(folder / 'learner.npz'))
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    assert on.learner.forecast.kind == 'ridge', on.learner.forecast.kind
    coef = on.learner.forecast.coef
    on.close()
    return cpu, wall, count[0], coef


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--sizes', type=int, nargs='+', default=[25, 50, 100, 200])
    p.add_argument('--sequence-s', type=float, default=6.0)
    p.add_argument('--repeats', type=int, default=3)
    p.add_argument('--pending', type=int, default=0)
    p.add_argument('--seed', type=int, default=0)
    a = p.parse_args(argv)
    frames = int(round(a.sequence_s * FR))
    count = [0]
    part = ForecastGrams._part

    def counted(self, X):
        count[0] += 1
        return part(self, X)

    ForecastGrams._part = counted
    print(f'start-up from the state file, sequences of {frames} frames, {a.pending} unlearned '
          f'after the save, median of {a.repeats}')
    print('| learning set | restored: CPU s / wall s / designs | summed (no sums in the file): '
          'CPU s / wall s / designs | forecast equal | model file | model save |')
    print('|---|---|---|---|---|---|')
    for n in a.sizes:
        with tempfile.TemporaryDirectory(prefix='aioc-startup-') as tmp:
            new, old = Path(tmp) / 'new', Path(tmp) / 'old'
            new.mkdir()
            save_s, size = _write_state(new, n, frames, a.pending, a.seed)
            _strip_sums(new, old, n)
            runs = {'new': [], 'old': []}
            for _ in range(a.repeats):
                for which, folder in (('new', new), ('old', old)):
                    shutil.copytree(folder, Path(tmp) / 'run')      # each start from the file
                    runs[which].append(_start(Path(tmp) / 'run', n, count))
                    shutil.rmtree(Path(tmp) / 'run')
            med = {k: [float(np.median([r[i] for r in v])) for i in range(2)] + [v[0][2]]
                   for k, v in runs.items()}
            same = np.array_equal(runs['new'][0][3], runs['old'][0][3])
            close = np.max(np.abs(runs['new'][0][3] - runs['old'][0][3]))
            print(f'| {n} | {med["new"][0]:.3f} / {med["new"][1]:.3f} / {med["new"][2]} | '
                  f'{med["old"][0]:.3f} / {med["old"][1]:.3f} / {med["old"][2]} | '
                  f'{"bitwise" if same else f"max diff {close:.1e}"} | {size / 1e6:.2f} MB | '
                  f'{1e3 * save_s:.0f} ms |', flush=True)


if __name__ == '__main__':
    main()
