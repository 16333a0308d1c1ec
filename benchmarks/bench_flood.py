"""Flood benchmark of the learner node: prints figures (not a timed test).

Starts the learner node (``--task navigation`` or ``camera``) as its own process over DDS
(localhost, its own domain), puts it in a planning state (navigation: a valid terrain, map,
goal, one learned demonstration, the learner pose streamed at 10 Hz), then publishes
``--count`` malformed messages (default 100,000) on every input, round-robin, as fast as the
publishers go (pre-serialised CDR: the sender's cost is the publish alone). Prints the send
rate, what the node received and rejected per input and reason, the node's RSS before and
after, whether w changed, whether it still publishes after the flood, and its exit status on
SIGINT. The malformed messages are those of :mod:`aioc_ros.experiments.flood`.

    python benchmarks/bench_flood.py --task navigation [--count 100000] [--domain-id 61]
"""
from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aioc_ros.experiments.flood import TOPICS, Flooder, _pose, valid_setting  # noqa: E402
from aioc_ros.experiments.dds import cleanup, dds_env, wait_for_log, wait_until  # noqa: E402


def main(argv=None) -> int:
    import psutil
    from std_msgs.msg import String
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--task', choices=sorted(TOPICS), default='navigation')
    ap.add_argument('--count', type=int, default=100_000, help='malformed messages per input')
    ap.add_argument('--domain-id', type=int, default=61)
    ap.add_argument('--log', default='/tmp/bench_flood_learner.log')
    a = ap.parse_args(argv)
    log = Path(a.log)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'aioc_ros.nodes.learner', '--ros-args', '-p', f'task:={a.task}',
         '-p', 'diagnostics_period:=0.5'],
        env=dds_env(a.domain_id), stdout=open(log, 'w'), stderr=subprocess.STDOUT, cwd=str(ROOT))
    client = None
    try:
        if not wait_for_log(log, 'learner up', 60):
            raise RuntimeError(log.read_text())
        node = psutil.Process(proc.pid)
        client = Flooder(a.task, a.domain_id)
        wait_until(lambda: client.diag(), 60)
        for topic, msg in valid_setting(a.task):
            client.publish(topic, msg)
            time.sleep(0.05)
        client.stream_learner_pose()
        if a.task == 'navigation':
            client.publish('/demonstration/marker', String(data='begin demo'))
            for k in range(6):
                time.sleep(0.05)
                client.publish('/demonstrator/pose', _pose(0.5 + k, 0.5, 900.0 + 0.1 * k))
            client.publish('/demonstration/marker', String(data='end demo'))
            wait_until(lambda: int(client.diag().get('updates', 0)) >= 1, 120)
            wait_until(lambda: client.outputs > 0, 60)
        time.sleep(1.5)
        before = client.diag()
        w_before = client.weights[-1].copy() if client.weights else None
        rss_before = node.memory_info().rss
        print(f'{a.task}: flooding {a.count} malformed messages on each of '
              f'{len(TOPICS[a.task])} inputs ...', flush=True)
        result = client.flood(a.count)
        flood_end = time.monotonic()

        def settled():
            x = client.diag()
            time.sleep(1.5)
            y = client.diag()
            return all(x.get(f'received/{k}') == y.get(f'received/{k}')
                       for k in TOPICS[a.task] if k != 'learner_pose')
        wait_until(settled, 600, 0.1)
        after = client.diag()
        rss_after = node.memory_info().rss
        alive = proc.poll() is None
        outputs_at_end = client.outputs
        time.sleep(2.0)
        still_publishing = client.outputs > outputs_at_end if a.task == 'navigation' else \
            client.diag().get('stamp') != after.get('stamp')
        w_after = client.weights[-1] if client.weights else None
        total = sum(result['sent'].values())
        print(f'sent {total} messages in {result["seconds"]:.1f} s: {result["rate_per_s"]:.0f} '
              f'messages/s ({result["rate_per_s"] / len(TOPICS[a.task]):.0f} per input)')
        print(f'{"input":14s} {"sent":>8s} {"received":>9s} {"rejected":>9s}  reasons')
        for key, topic in TOPICS[a.task].items():
            prefix = f'rejected/{key}/'
            reasons = {k[len(prefix):]: int(v) for k, v in after.items() if k.startswith(prefix)}
            print(f'{key:14s} {result["sent"][topic]:8d} {int(after.get(f"received/{key}", 0)):9d} '
                  f'{sum(reasons.values()):9d}  {reasons}')
        print(f'node RSS {rss_before / 2**20:.0f} MiB before, {rss_after / 2**20:.0f} MiB after; '
              f'alive {alive}; still publishing after the flood {still_publishing}')
        changed = w_before is None or w_after is None or not np.array_equal(w_before, w_after)
        print(f'w changed: {changed}; updates {before.get("updates")} -> {after.get("updates")}')
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(60)
        print(f'exit status on SIGINT: {rc}; Traceback in the log: '
              f'{"Traceback" in log.read_text()}')
    finally:
        cleanup(proc, client)
    return 0


if __name__ == '__main__':
    sys.exit(main())
