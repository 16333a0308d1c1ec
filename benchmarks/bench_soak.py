"""Soak: a day of demonstrations compressed into an hour through the node's maths, with the journal.

Streams simulated operator sequences (60 Hz frames, ``--sequence-s`` long, ``--gap-s`` of
silence after each) through :class:`aioc_ros.online.OnlineAIOC` -- the calls the learner node
makes, without DDS -- on a simulated clock that runs ``--speed`` times faster than the wall
clock (24 simulated hours in an hour at 24x). As in the node, the main thread receives the
frames, closes and journals each finished sequence and puts it on a queue; a learning thread
takes everything queued and makes one update of it (sequences that queued during an update are
learned in one update), then saves the model file (and applies the journal's retention
policy, budget ``--journal-mb``). A receding-horizon plan every ``--plan-every-s`` of
simulated time. Simulated time is what the frames say: a stream that falls behind the clock
(a slow machine) sends its frames late, as fast as it goes, until it has caught up.

The update is the node's default, ``update_method: lp`` (the schedule's cold one-LP fit of the
learning set, in the update process, ``lp_max_iter`` rounds of at most 32 priced
demonstrations, then one certifying pricing of all), or ``--update-method subgradient``
(``--steps`` AdaGrad steps on a batch of ``--batch``, in the learning thread). Every learner
parameter is the node's default except those a soak must fix so that no selection runs: the
settings a selection gives on the operators (window 60, box 1, the ridge forecast with its
structure). A selection's cost is its own (docs/learner-node.md); what this shows is whether
the node's work grows with age.

Prints, per simulated hour: sequences so far, updates and the sequences they learned, learning
set and journal sizes (entries, archived), the fits the updates made, journal bytes on disk against the budget, RSS of
the node's process and of the update process, update wall time and CPU seconds (median, p99;
CPU: of the process that ran it, by psutil), the work per update (lp: pricing rounds and the
certified gap; subgradient: double-oracle iterations), the time of a journal write (one
sequence) and of a model save (median, p99), the start-up time (a second facade made from the
state file: model, journal index, learning set, the forecast's sums; wall and CPU seconds;
the stream stands meanwhile and catches up after it, like a node whose executor stalled) and
the load average. Asserts nothing.

    python benchmarks/bench_soak.py --hours 24 --speed 25
"""
from __future__ import annotations

import argparse
import os
import queue
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aioc_ros.tasks.camera.sequences import CameraSequence  # noqa: E402
from aioc_ros.online import LearnerConfig, OnlineAIOC  # noqa: E402
from aioc_ros.online.persistence import JOURNAL_MAX_MB  # noqa: E402

FR = 60.0
# The ridge forecast's structure and penalty as a selection records them (fixed here).
SETTINGS = {'forecast_ridge': 1e-3, 'forecast_lags': [1, 2, 4, 8, 16], 'forecast_advect': 16}


def soak_sequence(rng, frames: int, name: str) -> CameraSequence:
    """One simulated demonstration: X a clipped random walk, the pan one too."""
    X = np.clip(0.5 + np.cumsum(rng.normal(0, 0.03, (frames, 14)), axis=0), 0, 1)
    pan = np.clip(np.cumsum(rng.normal(0, 0.6, frames)), -25, 25)
    return CameraSequence(X, pan, name=name)


def _folder_mb(folder):
    """MB on disk under ``folder`` (what du counts, not the journal's own index)."""
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(folder)
               for f in fs) / 1e6


def _start_up(config, state):
    """Wall and CPU seconds (of this thread: the learning thread runs meanwhile) to make the
    facade from the state file (what a node restart does)."""
    start, cpu = time.perf_counter(), time.thread_time()
    again = OnlineAIOC(config, state_file=str(state))
    seconds, cpu = time.perf_counter() - start, time.thread_time() - cpu
    again.close()
    return seconds, cpu


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float('nan')


def _rss_mb(pid):
    try:
        return psutil.Process(pid).memory_info().rss / 1e6
    except (psutil.Error, TypeError, ValueError):
        return float('nan')


def _cpu_s(proc):
    t = proc.cpu_times()
    return t.user + t.system


class Learning(threading.Thread):
    """The node's learning thread: everything queued, one update, the model saved."""

    def __init__(self, on: OnlineAIOC, lp: bool):
        super().__init__(name='soak-learning', daemon=True)
        self.on, self.lp = on, lp
        self.inbox: queue.Queue = queue.Queue()
        self.lock = threading.Lock()
        self.records: list = []        # one dict per update, taken per hour
        self.idle = threading.Event()
        self.idle.set()
        self.error = None

    def run(self):
        me = psutil.Process()
        while True:
            seqs = [self.inbox.get()]
            if seqs[0] is None:
                return
            self.idle.clear()
            while True:
                try:
                    more = self.inbox.get_nowait()
                except queue.Empty:
                    break
                if more is None:
                    self.inbox.put(None)
                    break
                seqs.append(more)
            pid = self._pid() if self.lp else None
            proc = psutil.Process(pid) if pid else me
            c0 = _cpu_s(proc) if pid else time.thread_time()
            w0 = time.perf_counter()
            u0 = self.on.learner.updates
            try:
                report = self.on.learn(seqs)
            except Exception as e:  # noqa: BLE001 (reported, the soak goes on)
                self.error = repr(e)
                report = None
            wall = time.perf_counter() - w0
            if self.lp:
                pid = self._pid()
                if proc is me and pid:      # the update process started with this update
                    proc, c0 = psutil.Process(pid), 0.0
                try:
                    cpu = _cpu_s(proc) - c0 if proc is not me else float('nan')
                except psutil.Error:        # it died (the next update starts another)
                    cpu = float('nan')
            else:
                cpu = time.thread_time() - c0
            if report is not None:
                with self.lock:
                    self.records.append(dict(
                        seqs=len(seqs), links=self.on.learner.updates - u0, wall=wall, cpu=cpu, work=report.iterations,
                        gap=report.max_gap, n=report.demonstrations_total,
                        save=self.on.model_save_seconds,
                        w=float(np.max(np.abs(self.on.learner.current_weights())))))
            if self.inbox.empty():
                self.idle.set()

    def _pid(self):
        try:
            return self.on.learner.update_process_pid()
        except Exception:  # noqa: BLE001 (died while starting)
            return None

    def take(self) -> list:
        with self.lock:
            out, self.records = self.records, []
        return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--hours', type=float, default=3.0, help='simulated hours of demonstrations')
    p.add_argument('--speed', type=float, default=24.0,
                   help='simulated seconds per wall second')
    p.add_argument('--sequence-s', type=float, default=6.0, help='length of a sequence (s)')
    p.add_argument('--gap-s', type=float, default=3.0, help='silence after each sequence (s)')
    p.add_argument('--update-method', choices=('lp', 'subgradient'), default='lp')
    p.add_argument('--steps', type=int, default=1, help='subgradient: steps_per_demonstration')
    p.add_argument('--batch', type=int, default=2, help='subgradient: batch_size')
    p.add_argument('--max-demonstrations', type=int, default=LearnerConfig.max_demonstrations)
    p.add_argument('--journal-mb', type=float, default=JOURNAL_MAX_MB, help='journal_max_mb')
    p.add_argument('--plan-every-s', type=float, default=10.0, help='simulated s between plans')
    p.add_argument('--out', default='', help='folder of the state file (default: a temporary one)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--drain-s', type=float, default=300.0,
                   help='wall s to wait for the learning to finish after the stream')
    a = p.parse_args(argv)

    out = Path(a.out or tempfile.mkdtemp(prefix='aioc-soak-'))
    out.mkdir(parents=True, exist_ok=True)
    state = out / 'learner.npz'
    lp = a.update_method == 'lp'
    fixed = dict(game_state_window=60, lp_bound=1.0, game_forecast='ridge')
    method = {} if lp else dict(update_method='subgradient', steps_per_demonstration=a.steps,
                                batch_size=a.batch)
    config = LearnerConfig(max_demonstrations=a.max_demonstrations, **fixed, **method)
    on = OnlineAIOC(config, state_file=str(state), seed=a.seed)
    on.set_journal_budget(a.journal_mb)
    on.learner.settings = dict(SETTINGS)
    rng = np.random.default_rng(a.seed)
    me = psutil.Process()
    frames = int(round(a.sequence_s * FR))
    per_hour = 3600.0 / (a.sequence_s + a.gap_s)
    how = (f'lp ({config.lp_max_iter} rounds)' if lp else
           f'subgradient {a.steps} step(s) x batch {a.batch}')
    print(f'soak: {a.hours:g} simulated hours at {a.speed:g}x, sequences of {frames} frames '
          f'every {a.sequence_s + a.gap_s:g} s ({per_hour:.0f}/h), max_demonstrations '
          f'{a.max_demonstrations}, update {how}, a plan every {a.plan_every_s:g} s, journal '
          f'budget {a.journal_mb:g} MB; state in {out}; {os.cpu_count()} CPUs', flush=True)
    work = 'rounds' if lp else 'DO iters'
    print(f'{"hour":>5} {"seqs":>6} {"upd":>4} {"seq/upd":>7} {"fits":>5} {"set":>4} {"journal":>7} '
          f'{"arch":>5} {"jMB":>6} {"RSS node":>8} {"RSS upd":>7} {"update s med/p99":>16} '
          f'{"CPU s med/p99":>14} {work + " med/p99":>15} {"gap med":>7} {"|w|max":>6} '
          f'{"write ms med/p99":>16} {"save ms med/p99":>15} {"start s":>7} {"CPU s":>6} {"load":>5} '
          f'{"lag s":>5} {"wall s":>6}', flush=True)
    learning = Learning(on, lp)
    learning.start()
    t = 0.0              # simulated receive time
    hour_end = 3600.0
    next_plan = 0.0
    k = 0
    updates_total = 0
    wall0 = time.perf_counter()
    end = a.hours * 3600.0
    writes = []
    lag = [0.0]          # the stream's largest lag behind the clock this hour (wall s)

    def wait_for_clock(t):
        ahead = t / a.speed - (time.perf_counter() - wall0)
        if ahead > 0:
            time.sleep(ahead)
        lag[0] = max(lag[0], -ahead)

    while t < end:
        seq = soak_sequence(rng, frames, f'soak_{k:06d}')
        on.on_marker(f'begin {seq.name}', t)
        for j in range(frames):
            if j % 30 == 0:
                wait_for_clock(t)
            on.on_game_state(seq.game_state[j], t)
            on.on_operator(t, seq.pan_deg[j], t)
            if t >= next_plan:
                next_plan += a.plan_every_s
                on.control(t)
            t += 1 / FR
        on.on_marker(f'end {seq.name}', t)
        t += a.gap_s
        wait_for_clock(t)
        start = time.perf_counter()
        done = on.finished_sequences(t)          # journals each closed sequence
        writes.append(time.perf_counter() - start)
        for s in done:
            learning.inbox.put(s)
        k += len(done)
        if t >= hour_end or t >= end:
            records = learning.take()
            updates_total += len(records)
            st = on.status()
            start_s, start_cpu = _start_up(config, state)
            col = lambda key: [r[key] for r in records]  # noqa: E731
            try:
                upd_pid = on.learner.update_process_pid() if lp else None
            except Exception:  # noqa: BLE001 (the process died: the next update starts one)
                upd_pid = None
            print(f'{min(t, hour_end) / 3600:5.2f} {k:6d} {len(records):4d} '
                  f'{np.mean(col("seqs")) if records else float("nan"):7.1f} '
                  f'{int(np.sum(col("links"))):5d} '
                  f'{st["demonstrations"]:4d} {st["journal_entries"]:7d} '
                  f'{st["journal_archived"]:5d} {_folder_mb(on.journal.folder):6.1f} '
                  f'{me.memory_info().rss / 1e6:8.1f} {_rss_mb(upd_pid):7.1f} '
                  f'{_pct(col("wall"), 50):7.2f}/{_pct(col("wall"), 99):<8.2f} '
                  f'{_pct(col("cpu"), 50):6.2f}/{_pct(col("cpu"), 99):<7.2f} '
                  f'{_pct(col("work"), 50):7.0f}/{_pct(col("work"), 99):<7.0f} '
                  f'{_pct(col("gap"), 50):7.3f} {_pct(col("w"), 50):6.3f} '
                  f'{1e3 * _pct(writes, 50):7.2f}/{1e3 * _pct(writes, 99):<8.2f} '
                  f'{1e3 * _pct(col("save"), 50):6.2f}/{1e3 * _pct(col("save"), 99):<8.2f} '
                  f'{start_s:7.3f} {start_cpu:6.3f} {os.getloadavg()[0]:5.1f} {lag[0]:5.1f} '
                  f'{time.perf_counter() - wall0:6.0f}', flush=True)
            if learning.error:
                print(f'update failed: {learning.error}', flush=True)
                learning.error = None
            writes = []
            lag[0] = 0.0
            hour_end += 3600.0
    learning.inbox.put(None)
    learning.join(a.drain_s)
    left = learning.inbox.qsize() - 1 if learning.is_alive() else 0
    on.close()          # (abandons an update still running)
    if learning.is_alive():
        print(f'still learning {a.drain_s:g} s after the stream ended: {max(left, 0)} '
              f'sequences queued behind the update in progress', flush=True)
    st = on.status()
    print(f'{updates_total} updates of {k} sequences; model file '
          f'{state.stat().st_size / 1e3:.1f} kB; journal {on.journal.entries} entries '
          f'({st["journal_archived"]} archived, {st["journal_removed"]} removed by the budget), '
          f'{_folder_mb(on.journal.folder):.2f} MB on disk (budget {a.journal_mb:g}); dropped '
          f'from the learning set {on.learner.dropped}; wall {time.perf_counter() - wall0:.0f} s',
          flush=True)


if __name__ == '__main__':
    main()
