"""Is the node worse than LS_C on an operator model, or on one draw of it?

An operator model (``aioc_ros/data/operators.py``) is a distribution over bags; the README's
figures are one draw of each (seed 0: 23 training + 23 test sequences). For each seed given,
this simulates the draw (what ``aioc-bags simulate OUT --operator NAME --seed S`` writes), runs
the node's maths offline with its defaults on it (``replay.run_offline``: the code path of
``bash run.sh --offline --train-bag ... --test-bag ...``), with LS_C and LS_MI on X_t and LS_C
on the node's chosen window, and prints per draw:

* each method's loss per test frame (deg^2) and the settings the node chose;
* the paired difference node - LS_C over the draw's test sequences: the frame-weighted mean
  (exactly node's figure minus LS_C's) with a 95% percentile bootstrap interval that resamples
  test sequences (each with its frames), and the unweighted mean of the per-sequence
  differences with a 95% t interval.

Then over draws: the mean of the per-draw relative differences (node - LS_C) / LS_C with a 95%
t interval over draws, and how many draws the node wins. Nothing is tuned: defaults only
(``-p NAME:=VALUE`` exists to measure something else, not to pass the bar). Each draw's result
is kept (``OUT/NAME/seedS/draw.json``, the replay's files beside it) and reused unless
``--force``; ``--summarise-only`` reprints the tables from them.

    nice -n 10 python benchmarks/operator_draws.py anticipator --seeds 0,1,2,3,4
    python benchmarks/operator_draws.py anticipator --seeds 0,1,2 --summarise-only
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NODE = 'Adv_SL (online node)'
BASELINE = 'LS_C'


# -- statistics (plain functions over arrays) --------------------------------------------------

@dataclass
class PairedDifference:
    """Paired difference a - b over the test sequences of one draw."""
    mean: float                 # frame-weighted: a's loss per frame minus b's
    ci_low: float               # 95% (``level``) percentile bootstrap over sequences
    ci_high: float
    relative: float             # mean / b's loss per frame
    sequence_mean: float        # unweighted mean of the per-sequence differences
    t_low: float                # its t interval
    t_high: float
    wins: int                   # sequences where a < b
    n: int                      # sequences


def paired_difference(a: np.ndarray, b: np.ndarray, frames: np.ndarray, *,
                      level: float = 0.95, n_boot: int = 10000,
                      seed: int = 0) -> PairedDifference:
    """a - b for per-sequence losses per frame ``a``, ``b`` of sequences of ``frames`` frames.

    The frame-weighted mean is the difference of the two methods' figures over the whole bag;
    its interval resamples whole sequences (the unit a draw is made of), so frames of one
    sequence are not taken as independent. The t interval is on the per-sequence differences,
    each sequence weighing the same.
    """
    a, b, n_frames = (np.asarray(v, dtype=float) for v in (a, b, frames))
    if not (a.shape == b.shape == n_frames.shape) or a.ndim != 1 or a.size < 2:
        raise ValueError('a, b, frames: equal 1-d arrays of at least two sequences')
    d = a - b
    total = float(np.sum(n_frames * d) / np.sum(n_frames))
    base = float(np.sum(n_frames * b) / np.sum(n_frames))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, d.size, size=(n_boot, d.size))
    boot = np.sum(n_frames[idx] * d[idx], axis=1) / np.sum(n_frames[idx], axis=1)
    q = (1 - level) / 2
    lo, hi = np.quantile(boot, [q, 1 - q])
    t_lo, t_hi = t_interval(d, level)
    return PairedDifference(total, float(lo), float(hi), total / base, float(np.mean(d)),
                            t_lo, t_hi, int(np.sum(d < 0)), int(d.size))


def t_interval(x: np.ndarray, level: float = 0.95) -> tuple:
    """Student t interval of the mean of ``x`` (nan, nan with fewer than two values)."""
    x = np.asarray(x, dtype=float)
    if x.size < 2:
        return float('nan'), float('nan')
    half = stats.t.ppf(0.5 + level / 2, x.size - 1) * np.std(x, ddof=1) / np.sqrt(x.size)
    return float(np.mean(x) - half), float(np.mean(x) + half)


@dataclass
class OverDraws:
    """Node against the baseline over several draws of one operator model."""
    relative: np.ndarray        # per draw: (node - baseline) / baseline
    mean_relative: float
    median_relative: float      # (one draw far off moves the mean, not this)
    ci_low: float               # 95% t interval over draws of the mean relative difference
    ci_high: float
    wins: int                   # draws where the node's loss is below the baseline's
    n: int
    sign_p: float               # two-sided sign test of wins against n / 2


def over_draws(node: Sequence[float], baseline: Sequence[float],
               level: float = 0.95) -> OverDraws:
    """Summary over draws of per-draw losses per frame of the node and of the baseline."""
    node, baseline = np.asarray(node, dtype=float), np.asarray(baseline, dtype=float)
    if node.shape != baseline.shape or node.ndim != 1 or node.size < 1:
        raise ValueError('node, baseline: equal 1-d arrays, one value per draw')
    rel = (node - baseline) / baseline
    lo, hi = t_interval(rel, level)
    wins = int(np.sum(node < baseline))
    p = float(stats.binomtest(wins, rel.size, 0.5).pvalue)
    return OverDraws(rel, float(np.mean(rel)), float(np.median(rel)), lo, hi, wins,
                     int(rel.size), p)


# -- one draw ----------------------------------------------------------------------------------

def simulate_draw(operator: str, seed: int, folder: Path, n_sequences: int = 46) -> tuple:
    """``aioc-bags simulate folder --operator NAME --seed S``: (train bag, test bag)."""
    from aioc_ros.data.bags import write_sequences
    from aioc_ros.data.operators import get_operator
    sequences = get_operator(operator).simulate(n_sequences, seed)
    n_train = n_sequences // 2
    train = write_sequences(folder / 'basketball_train', sequences[:n_train], overwrite=True)
    test = write_sequences(folder / 'basketball_test', sequences[n_train:], overwrite=True)
    return Path(train), Path(test)


def run_draw(operator: str, seed: int, folder: Path, params: Optional[dict] = None) -> dict:
    """Simulate the draw, run the node offline on it; the replay's summary (JSON-able) with
    the draw's name, seed and wall time, also written to ``folder/draw.json``."""
    from aioc_ros.experiments.replay import run_offline
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    train, test = simulate_draw(operator, seed, folder / 'bags')
    # The summary as written to summary.json (plain JSON types), not run_offline's own dict.
    run_offline(folder / 'replay', learner_params=dict(params or {}), train_bag=train,
                test_bag=test, log=lambda *a: print(f'  [{operator} seed {seed}]', *a, flush=True))
    record = {'operator': operator, 'seed': seed, 'params': dict(params or {}),
              'wall_s': time.monotonic() - t0,
              'summary': json.loads((folder / 'replay' / 'summary.json').read_text())}
    (folder / 'draw.json').write_text(json.dumps(record, indent=1))
    return record


# -- tables ------------------------------------------------------------------------------------

def chosen(settings: dict) -> str:
    """The node's settings as K / C / forecast (lags:advection:penalty for the ridge)."""
    f = settings.get('settings/forecast', '?')
    if f == 'ridge' and 'settings/forecast/lags' in settings:
        f = (f"{str(settings['settings/forecast/lags']).split()[-1]}:"
             f"{settings['settings/forecast/advect']}:{settings['settings/forecast/ridge']:g}")
    return (f"{settings.get('settings/game_state_window', '?')} / "
            f"{settings.get('settings/lp_bound', '?')} / {f}")


def draw_row(record: dict) -> dict:
    s = record['summary']
    seq = s['_sequences']
    frames = np.asarray(seq['frames'])
    d = paired_difference(seq['squared'][NODE], seq['squared'][BASELINE], frames,
                          seed=record['seed'])
    window = [k for k in s if k.startswith(f'{BASELINE} (window')]
    settings = s.get('_settings', {})
    return {'seed': record['seed'], 'node': s[NODE]['squared'], 'ls_c': s[BASELINE]['squared'],
            'ls_mi': s['LS_MI']['squared'],
            'ls_c_window': s[window[0]]['squared'] if window else s[BASELINE]['squared'],
            'chosen': chosen(settings), 'paired': d,
            'margin': settings.get('selection/margin', float('nan')),
            'wall_s': record['wall_s']}


def print_tables(operator: str, records: Sequence[dict]) -> None:
    rows = [draw_row(r) for r in records]
    print(f'\n{operator}: loss per test frame (deg^2); node - LS_C paired over the test '
          f'sequences (mean: frame-weighted, 95% bootstrap over sequences; per-sequence mean, '
          f'95% t)')
    print('| seed | node | LS_C | LS_MI | LS_C, node\'s window | chosen K / C / forecast '
          '| node - LS_C [95% bootstrap] | relative | per-sequence mean [95% t] '
          '| sequences won | margin to runner-up | wall s |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        d = r['paired']
        print(f"| {r['seed']} | {r['node']:.2f} | {r['ls_c']:.2f} | {r['ls_mi']:.2f} "
              f"| {r['ls_c_window']:.2f} | {r['chosen']} "
              f"| {d.mean:+.2f} [{d.ci_low:+.2f}, {d.ci_high:+.2f}] | {100 * d.relative:+.1f}% "
              f"| {d.sequence_mean:+.2f} [{d.t_low:+.2f}, {d.t_high:+.2f}] "
              f"| {d.wins} / {d.n} | {100 * float(r['margin']):+.1f}% | {r['wall_s']:.0f} |")
    o = over_draws([r['node'] for r in rows], [r['ls_c'] for r in rows])
    print(f'\nover {o.n} draws: node - LS_C relative, mean {100 * o.mean_relative:+.1f}% '
          f'(95% t interval over draws [{100 * o.ci_low:+.1f}%, {100 * o.ci_high:+.1f}%]), '
          f'median {100 * o.median_relative:+.1f}%; '
          f'node wins {o.wins} of {o.n} draws (two-sided sign test p = {o.sign_p:.2f}); '
          f'draws whose bootstrap interval excludes 0: '
          f'{sum(r["paired"].ci_high < 0 for r in rows)} node better, '
          f'{sum(r["paired"].ci_low > 0 for r in rows)} LS_C better')
    # On equal input: LS_C on the window the node chose on that draw (X_t when it chose 1).
    w = over_draws([r['node'] for r in rows], [r['ls_c_window'] for r in rows])
    print(f'against LS_C on the node\'s window: mean {100 * w.mean_relative:+.1f}% '
          f'([{100 * w.ci_low:+.1f}%, {100 * w.ci_high:+.1f}%]), median '
          f'{100 * w.median_relative:+.1f}%; node wins {w.wins} of {w.n} draws')


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('operator', help='an operator model of aioc_ros/data/operators.py')
    p.add_argument('--seeds', default='0', help='comma-separated seeds (default 0)')
    p.add_argument('--out', type=Path, default=ROOT / 'results' / 'draws')
    p.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                   help='learner parameter (default: none, the node\'s defaults)')
    p.add_argument('--force', action='store_true', help='re-run draws that have a draw.json')
    p.add_argument('--summarise-only', action='store_true',
                   help='only reprint the tables from the draws already run')
    a = p.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(',') if s.strip()]
    from aioc_ros.experiments.replay import parameter_overrides
    params = parameter_overrides(a.param, p.error)
    tag = a.operator + ''.join(f'_{k}={v}' for k, v in sorted(params.items()))
    records = []
    for i, seed in enumerate(seeds):
        folder = a.out / tag / f'seed{seed}'
        path = folder / 'draw.json'
        if path.is_file() and not a.force:
            records.append(json.loads(path.read_text()))
            print(f'[{i + 1}/{len(seeds)}] {a.operator} seed {seed}: kept {path}', flush=True)
            continue
        if a.summarise_only:
            print(f'[{i + 1}/{len(seeds)}] {a.operator} seed {seed}: not run yet, left out',
                  flush=True)
            continue
        print(f'[{i + 1}/{len(seeds)}] {a.operator} seed {seed}: simulating and running the '
              f'node offline ...', flush=True)
        r = run_draw(a.operator, seed, folder, params)
        s = r['summary']
        print(f'[{i + 1}/{len(seeds)}] {a.operator} seed {seed}: node {s[NODE]["squared"]:.2f}, '
              f'LS_C {s[BASELINE]["squared"]:.2f} ({r["wall_s"]:.0f} s)', flush=True)
        records.append(r)
    if records:
        print_tables(a.operator, records)
    return 0


if __name__ == '__main__':
    sys.exit(main())
