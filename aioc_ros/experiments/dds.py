"""What the main jobs (the camera's, :mod:`.replay`, and navigation's, :mod:`.navigation_dds`)
share to run the learner node and the player as processes over DDS on localhost: start them
in a domain of their own, wait for them, stop them."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, Optional, Sequence

from ..nodes.background import local_dds_env

ROOT = Path(__file__).resolve().parents[2]


def parameter_overrides(items: Sequence[str], error) -> Dict[str, str]:
    """``-p NAME:=VALUE`` options (ROS's override syntax), repeated, as ``{NAME: VALUE}``.

    ``error`` is called with the message for an item without ``:=`` (an ArgumentParser's
    ``error``, which exits)."""
    params = {}
    for item in items:
        k, sep, v = item.partition(':=')
        if not sep:
            error(f'-p {item}: expected NAME:=VALUE')
        params[k] = v
    return params


dds_env = local_dds_env


def start_learner(domain_id: int, params: dict, log: Path) -> subprocess.Popen:
    args = [sys.executable, '-m', 'aioc_ros.nodes.learner', '--ros-args']
    for k, v in params.items():
        args += ['-p', f'{k}:={str(v).lower() if isinstance(v, bool) else v}']
    return subprocess.Popen(args, env=dds_env(domain_id), stdout=open(log, 'w'),
                            stderr=subprocess.STDOUT, cwd=str(ROOT))


def start_player(domain_id: int, bag: Path, rate: float, log: Path) -> subprocess.Popen:
    args = [sys.executable, '-m', 'aioc_ros.nodes.player', str(bag), '--rate', str(rate),
            '--clock', '--wait-for-subscribers', '--delay', '1.0', '--qos-depth', '1000']
    return subprocess.Popen(args, env=dds_env(domain_id), stdout=open(log, 'w'),
                            stderr=subprocess.STDOUT, cwd=str(ROOT))


def stop(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    """SIGINT, then wait (the learner saves on update, so SIGINT loses nothing)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def cleanup(proc: Optional[subprocess.Popen], *clients) -> None:
    """The cleanup of a run that may have failed half-way: close each client (anything with a
    ``close()``; None is skipped), then kill the process if it is still up. No SIGINT: a run
    that ends well stops its process with :func:`stop` first, and a failed one must not wait."""
    for client in clients:
        if client is not None:
            client.close()
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()


def wait_for_log(path: Path, text: str, timeout: float) -> bool:
    return wait_until(lambda: path.exists() and text in path.read_text(errors='replace'),
                      timeout, 0.1)


def wait_until(pred, timeout: float, period: float = 0.2) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(period)
    return pred()
