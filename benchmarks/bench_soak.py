"""Soak: a day of demonstrations compressed into minutes through the node's maths, with the journal.

Streams simulated operator sequences (60 Hz frames, ``--sequence-s`` long, ``--gap-s`` apart)
through :class:`aioc_ros.online.OnlineAIOC` -- the calls the learner node makes, without DDS --
as fast as the machine goes: frames in, each closed sequence journaled (one fsynced file), one
w update per sequence, the model file saved after it (and the journal's retention policy,
budget ``--journal-mb``), a receding-horizon plan every ``--plan-every-s`` of simulated time.

The settings are the ones a selection gives on the operators (window 60, box 1, the ridge
forecast with its structure), fixed from the start: a selection's cost is its own
(docs/learner-node.md), and what this shows is whether an update grows with age.

Updates are the subgradient steps of online Algorithm 2 (``--steps``, ``--batch``): their cost
does not depend on the set size, which is what a soak of hours needs; the one-LP update
re-solves over the whole set, so its time grows with ``max_demonstrations`` by design and it
runs in a process of its own (docs/learner-node.md).

Prints, per simulated hour: sequences so far, learning set and journal sizes, the journal's
bytes on disk, the process's RSS, the time of a journal write (one sequence) and of a model
save, the update time (median, p99), and the start-up time (a second facade made from the
state file: model, journal index, learning set). Asserts nothing.

    python benchmarks/bench_soak.py --hours 24 --gap-s 174
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aioc_ros.tasks.camera.sequences import CameraSequence  # noqa: E402
from aioc_ros.online import LearnerConfig, OnlineAIOC  # noqa: E402

FR = 60.0
# The ridge forecast's structure and penalty as a selection records them (fixed here).
SETTINGS = {'forecast_ridge': 1e-3, 'forecast_lags': [1, 2, 4, 8, 16], 'forecast_advect': 16}


def _sequence(rng, frames, name):
    X = np.clip(0.5 + np.cumsum(rng.normal(0, 0.03, (frames, 14)), axis=0), 0, 1)
    pan = np.clip(np.cumsum(rng.normal(0, 0.6, frames)), -25, 25)
    return CameraSequence(X, pan, name=name)


def _folder_mb(folder):
    """MB on disk under ``folder`` (what du counts, not the journal's own index)."""
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(folder)
               for f in fs) / 1e6


def _start_up(config, state):
    """Seconds to make the facade from the state file (what a node restart does)."""
    start = time.perf_counter()
    again = OnlineAIOC(config, state_file=str(state))
    seconds = time.perf_counter() - start
    again.close()
    return seconds


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float('nan')


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--hours', type=float, default=3.0, help='simulated hours of demonstrations')
    p.add_argument('--sequence-s', type=float, default=6.0, help='length of a sequence (s)')
    p.add_argument('--gap-s', type=float, default=1.0, help='silence between sequences (s)')
    p.add_argument('--steps', type=int, default=1, help='steps_per_demonstration')
    p.add_argument('--batch', type=int, default=2, help='batch_size')
    p.add_argument('--max-demonstrations', type=int, default=200)
    p.add_argument('--journal-mb', type=float, default=256.0, help='journal_max_mb')
    p.add_argument('--plan-every-s', type=float, default=10.0, help='simulated s between plans')
    p.add_argument('--out', default='', help='folder of the state file (default: a temporary one)')
    p.add_argument('--seed', type=int, default=0)
    a = p.parse_args(argv)

    out = Path(a.out or tempfile.mkdtemp(prefix='aioc-soak-'))
    out.mkdir(parents=True, exist_ok=True)
    state = out / 'learner.npz'
    config = LearnerConfig(update_method='subgradient', steps_per_demonstration=a.steps,
                           batch_size=a.batch, max_demonstrations=a.max_demonstrations,
                           gap_s=0.5, game_state_window=60, lp_bound=1.0, game_forecast='ridge')
    on = OnlineAIOC(config, state_file=str(state), seed=a.seed)
    on.set_journal_budget(a.journal_mb)
    on.learner.settings = dict(SETTINGS)
    rng = np.random.default_rng(a.seed)
    me = psutil.Process()
    frames = int(round(a.sequence_s * FR))
    per_hour = 3600.0 / (a.sequence_s + a.gap_s)
    print(f'soak: {a.hours:g} simulated hours, sequences of {frames} frames every '
          f'{a.sequence_s + a.gap_s:g} s ({per_hour:.0f}/h), max_demonstrations '
          f'{a.max_demonstrations}, subgradient {a.steps} step(s) x batch {a.batch}, a plan '
          f'every {a.plan_every_s:g} s, journal budget {a.journal_mb:g} MB; state in {out}',
          flush=True)
    print(f'{"hour":>5} {"seqs":>6} {"set":>5} {"journal":>7} {"arch":>5} {"jMB":>6} '
          f'{"RSS MB":>7} {"write ms med/p99":>17} {"save ms med/p99":>16} '
          f'{"update s med/p99":>17} {"start s":>7} {"plans":>6} {"wall s":>7}', flush=True)
    t = 0.0              # simulated receive time
    hour_end = 3600.0
    next_plan = 0.0
    k = 0
    writes, saves, updates = [], [], []
    plans = 0
    wall0 = time.perf_counter()
    end = a.hours * 3600.0
    while t < end:
        seq = _sequence(rng, frames, f'soak_{k:06d}')
        on.on_marker(f'begin {seq.name}', t)
        for j in range(frames):
            on.on_game_state(seq.game_state[j], t)
            on.on_operator(t, seq.pan_deg[j], t)
            if t >= next_plan:
                next_plan += a.plan_every_s
                plans += on.control(t) is not None
            t += 1 / FR
        on.on_marker(f'end {seq.name}', t)
        t += a.gap_s
        start = time.perf_counter()
        done = on.finished_sequences(t)          # journals each closed sequence
        writes.append(time.perf_counter() - start)
        report = on.learn(done)
        saves.append(on.model_save_seconds)
        updates.append(report.seconds if report is not None else 0.0)
        k += len(done)
        if t >= hour_end or t >= end:
            st = on.status()
            start_s = _start_up(config, state)
            print(f'{min(t, hour_end) / 3600:5.2f} {k:6d} {st["demonstrations"]:5d} '
                  f'{st["journal_entries"]:7d} {st["journal_archived"]:5d} '
                  f'{_folder_mb(on.journal.folder):6.2f} '
                  f'{me.memory_info().rss / 1e6:7.1f} '
                  f'{1e3 * _pct(writes, 50):8.2f}/{1e3 * _pct(writes, 99):<8.2f} '
                  f'{1e3 * _pct(saves, 50):7.2f}/{1e3 * _pct(saves, 99):<8.2f} '
                  f'{_pct(updates, 50):8.3f}/{_pct(updates, 99):<8.3f} {start_s:7.3f} '
                  f'{plans:6d} {time.perf_counter() - wall0:7.0f}', flush=True)
            writes, saves, updates = [], [], []
            plans = 0
            hour_end += 3600.0
    on.close()
    st = on.status()
    print(f'model file {state.stat().st_size / 1e3:.1f} kB; journal {on.journal.entries} '
          f'entries ({st["journal_archived"]} archived, {st["journal_removed"]} removed by the '
          f'budget), {_folder_mb(on.journal.folder):.2f} MB on disk (budget {a.journal_mb:g}); '
          f'dropped from the learning set {on.learner.dropped}', flush=True)


if __name__ == '__main__':
    main()
