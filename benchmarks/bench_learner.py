"""Learner node benchmark: prints figures (not a timed test).

Runs the learner node as its own process over DDS (localhost, its own domain) and drives it
from this process with demonstration frames, as a bag player would:

* command latency from the triggering input: each command is stamped with the frame it
  answers; latency = arrival of the command here - the moment that frame was published here
  (median, p99), at the configured control rate (default 10 Hz); and the part of it inside the
  node (the triggering input's callback to the command's publish, from /diagnostics);
* achieved control rate, plan solve time (the node's /diagnostics), CPU use of the node
  and of its w-update process (psutil, % of one core) while online learning runs in the
  background (each sequence's end triggers an update);
* dropped demonstration messages at 60 Hz and at 1 kHz input (frames keep 60 Hz stamps, as a
  bag replayed 16.7x faster): frames sent vs frames the node received and accepted.

    python benchmarks/bench_learner.py [--sequences 4] [--frames 376] [--domain-id 60]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aioc_ros.data.bags import read_sequences
from aioc_ros.experiments.replay import dds_env, stop, wait_for_log, wait_until
from aioc_ros.nodes.background import BackgroundNode


class Driver(BackgroundNode):
    """Publisher of frames + subscriber of commands and diagnostics, in this process."""

    def __init__(self, domain_id: int):
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String
        import msg_adapters as ma
        from aioc_ros.nodes.learner import QOS_INPUT, QOS_MARKER, QOS_OUTPUT
        super().__init__('bench_driver', domain_id)
        self.ma = ma
        self.game = self.node.create_publisher(Float64MultiArray, '/game/state', QOS_INPUT)
        self.operator = self.node.create_publisher(JointState, '/operator/joint_states', QOS_INPUT)
        self.marker = self.node.create_publisher(String, '/demonstration/marker', QOS_MARKER)
        self.String = String
        self.sent = {}                  # frame stamp -> wall time published
        self.latencies = []
        self.command_walls = []
        self.node.create_subscription(JointState, '/camera/pan_command', self._on_cmd, QOS_OUTPUT)
        self.watch_learner_diagnostics()
        self.start()

    def _on_cmd(self, msg):
        now = time.perf_counter()
        stamp = round(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, 4)
        with self._lock:
            self.command_walls.append(now)
            sent = self.sent.get(stamp)
            if sent is not None:
                self.latencies.append(now - sent)

    def play(self, seqs, rate_hz: float, t0: float) -> float:
        """Publish the sequences' frames at rate_hz wall (stamps 1/60 s apart); returns the
        stamp after the last frame."""
        ma = self.ma
        t = t0
        period = 1.0 / rate_hz
        next_wall = time.perf_counter()
        for seq in seqs:
            self.marker.publish(self.String(data=f'begin {seq.name}'))
            for k in range(len(seq)):
                stamp = round(t, 4)
                wall = time.perf_counter()
                with self._lock:
                    self.sent[stamp] = wall
                self.game.publish(ma.game_state_to_msg(seq.game_state[k]))
                self.operator.publish(ma.joint_state_from_pan(seq.pan_deg[k], 0.0, stamp))
                t += 1 / 60.0
                next_wall += period
                delay = next_wall - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            self.marker.publish(self.String(data=f'end {seq.name}'))
            t += 1.0            # a second of stamp time between sequences, like the bags
        return t


def run(args) -> None:
    import psutil
    import subprocess
    seqs = [s for s in read_sequences(ROOT / 'bags' / 'basketball_train')][: args.sequences]
    seqs = [type(s)(s.game_state[: args.frames], s.pan_deg[: args.frames], name=s.name)
            for s in seqs]
    log = Path(args.log)
    proc = subprocess.Popen([sys.executable, '-m', 'aioc_ros.nodes.learner', '--ros-args',
                             '-p', f'control_rate:={args.control_rate}']
                            + [a for kv in args.param for a in ('-p', kv)],
                            env=dds_env(args.domain_id), stdout=open(log, 'w'),
                            stderr=subprocess.STDOUT, cwd=str(ROOT))
    driver = None
    try:
        wait_for_log(log, 'learner up', 60)
        driver = Driver(args.domain_id)
        if not wait_until(lambda: driver.diag(), 60):
            raise RuntimeError('no diagnostics from the learner')
        time.sleep(2.0)      # let every endpoint match before the first frame
        ps = psutil.Process(proc.pid)

        def cpu_seconds():
            """(node, update process) CPU seconds so far."""
            def used(p):
                try:
                    t = p.cpu_times()
                    return t.user + t.system
                except psutil.Error:
                    return 0.0
            return used(ps), sum(used(c) for c in ps.children(recursive=True))
        cpu0 = cpu_seconds()
        # 60 Hz: latency, control rate, CPU, drops, with learning in the background.
        t_start = time.perf_counter()
        t = driver.play(seqs, 60.0, 1000.0)
        wall_60 = time.perf_counter() - t_start
        cpu1 = cpu_seconds()
        cpu_60 = [100 * (b - a) / wall_60 for a, b in zip(cpu0, cpu1)]
        n60 = sum(len(s) for s in seqs)
        with driver._lock:
            lat = np.asarray(driver.latencies)
            cmds = np.asarray(driver.command_walls)
        wait_until(lambda: int(driver.diag().get('received/operator', 0)) >= n60, 10)
        d60 = driver.diag()
        # 1 kHz: the same frames 16.7x faster.
        t_start = time.perf_counter()
        driver.play(seqs, 1000.0, t + 10.0)
        wall_1k = time.perf_counter() - t_start
        cpu2 = cpu_seconds()
        cpu_1k = [100 * (b - a) / wall_1k for a, b in zip(cpu1, cpu2)]
        wait_until(lambda: int(driver.diag().get('received/operator', 0)) >= 2 * n60, 20)
        time.sleep(1.5)
        d1k = driver.diag()
        # Learning caught up?
        wait_until(lambda: int(driver.diag().get('pending_updates', 1)) == 0
                   and int(driver.diag().get('updates', 0)) >= 2 * len(seqs), 120, 0.5)
        dend = driver.diag()
    finally:
        stop(proc)
        if driver is not None:
            driver.close()
    in_seq = cmds[(cmds >= cmds.min())] if cmds.size else cmds
    rate = (in_seq.size - 1) / (in_seq.max() - in_seq.min()) if in_seq.size > 1 else 0.0
    print(f'learner node benchmark: {len(seqs)} sequences x {args.frames} frames, control '
          f'{args.control_rate:g} Hz, learning in the background')
    print(f'  command latency from the triggering frame: median {1e3 * np.median(lat):.1f} ms, '
          f'p99 {1e3 * np.percentile(lat, 99):.1f} ms, max {1e3 * lat.max():.1f} ms '
          f'({lat.size} commands matched; target p99 <= 20 ms)')
    print(f'  of which in the node (input callback -> command published): median '
          f'{float(d60.get("command_latency_median_ms")):.1f} ms, p99 '
          f'{float(d60.get("command_latency_p99_ms")):.1f} ms; control_trigger '
          f'{dict(kv.split(":=", 1) for kv in args.param).get("control_trigger", "input")}')
    print(f'  achieved control rate {rate:.2f} Hz over {wall_60:.1f} s of 60 Hz input '
          f'(overruns {d60.get("control_overruns")})')
    print(f'  plan solve time (node): median {float(d60.get("solve_time_median_ms")):.1f} ms, '
          f'p99 {float(d60.get("solve_time_p99_ms")):.1f} ms')
    print(f'  CPU (psutil, % of one core): node {cpu_60[0]:.0f}% + its w-update process '
          f'{cpu_60[1]:.0f}% at 60 Hz, {cpu_1k[0]:.0f}% + {cpu_1k[1]:.0f}% at 1 kHz')
    for label, d, sent, wall in (('60 Hz', d60, n60, wall_60), ('1 kHz', d1k, 2 * n60, wall_1k)):
        got = int(d.get('received/operator', 0))
        acc = int(d.get('frames_accepted', 0))
        print(f'  {label}: frames sent {sent} (cumulative), received {got} operator / '
              f'{d.get("received/game_state")} game state, accepted {acc}, dropped '
              f'{sent - got}; rejected {d.get("rejected_total")} '
              f'({n60} frames in {wall:.1f} s)')
    reasons = {k: v for k, v in dend.items() if k.startswith('rejected/')}
    print(f'  rejections by reason: {reasons or "none"}')
    print(f'  updates {dend.get("updates")} (last {float(dend.get("update_seconds", 0)):.2f} s over '
          f'{dend.get("demonstrations_used")} demonstrations), pending {dend.get("pending_updates")}')


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--sequences', type=int, default=4)
    p.add_argument('--frames', type=int, default=376)
    p.add_argument('--control-rate', type=float, default=10.0)
    p.add_argument('--domain-id', type=int, default=60)
    p.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                   help='extra learner parameter (repeatable)')
    p.add_argument('--log', default='/tmp/bench_learner_node.log')
    run(p.parse_args(argv))
    return 0


if __name__ == '__main__':
    sys.exit(main())
