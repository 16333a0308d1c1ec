"""colcon builds the package into a temporary workspace and its executables run from there.

This is what `ros2 run aioc_ros <exe>` executes on a full ROS install: the file
install/aioc_ros/lib/aioc_ros/<exe> found through the ament index.
"""
import contextlib
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.colcon
DEMO_ARGS = '--tasks 3 --size 5'
# Wall times in the demo's output ("in 0.21 s", "218.5ms"): the only figures that differ by run.
_TIMES = re.compile(r'in \d+\.\d+ s|\d+\.\dms')


def _figures(text: str) -> np.ndarray:
    """Every number the demo prints (F values, game values, bounds, gaps, iterations, losses),
    its wall times left out."""
    return np.array([float(x) for x in re.findall(r'-?\d+(?:\.\d+)?(?:e[-+]\d+)?',
                                                   _TIMES.sub('', text))])


def test_colcon_build_installs_runnable_ros_executables(tmp_path):
    colcon = shutil.which('colcon') or str(Path(sys.executable).with_name('colcon'))
    assert Path(colcon).exists(), 'colcon is in the dev extras; run through test.sh'
    src = tmp_path / 'src' / 'aioc_ros'
    src.mkdir(parents=True)
    for name in ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'aioc_ros', 'msg_adapters',
                 'config', 'launch', 'bags'):
        p = REPO / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns('__pycache__'))
        elif p.exists():
            shutil.copy2(p, src / name)
    env = dict(os.environ, ROS_DOMAIN_ID='70', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    build = subprocess.run([colcon, 'build', '--base-paths', 'src'], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    lib = tmp_path / 'install' / 'aioc_ros' / 'lib' / 'aioc_ros'
    for exe in ('learner', 'player', 'aioc-demo'):
        assert (lib / exe).is_file() and os.access(lib / exe, os.X_OK), exe
    index = tmp_path / 'install' / 'aioc_ros' / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'aioc_ros'
    assert index.is_file()
    assert (tmp_path / 'install' / 'aioc_ros' / 'share' / 'aioc_ros' / 'package.xml').is_file()
    # ros2 launch aioc_ros learner.launch.py finds the launch file here.
    assert (tmp_path / 'install' / 'aioc_ros' / 'share' / 'aioc_ros' / 'launch' / 'learner.launch.py').is_file()

    # Run the installed executable the way `ros2 run` does after sourcing the workspace, and
    # check it imports the installed copy, not the source tree.
    demo = subprocess.run(['bash', '-c', f'. install/setup.sh && {lib}/aioc-demo {DEMO_ARGS}'],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert demo.returncode == 0, demo.stdout[-3000:] + demo.stderr[-3000:]
    # The installed demo computes what the source tree's does, figure for figure.
    from aioc_ros.experiments.demo import main as demo_here
    here = io.StringIO()
    with contextlib.redirect_stdout(here):
        assert demo_here(DEMO_ARGS.split()) == 0
    installed, expected = _figures(demo.stdout), _figures(here.getvalue())
    assert len(expected) > 20 and len(installed) == len(expected), demo.stdout
    np.testing.assert_allclose(installed, expected, rtol=0, atol=2e-5, err_msg=demo.stdout)
    script = (f'. install/setup.sh && '
              f'python -c "import aioc_ros, ament_index_python as a; print(aioc_ros.__file__); '
              f'print(a.get_package_share_directory(\'aioc_ros\'))" && '
              f'{lib}/player --help')
    run = subprocess.run(['bash', '-c', script], cwd=tmp_path / 'src' / '..', env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert str(tmp_path / 'install') in run.stdout          # installed module and share dir
    assert '--rate' in run.stdout                           # the player's options

    # The learner as `ros2 run aioc_ros learner` starts it: it must find the installed
    # share/aioc_ros/config/learner.yaml, come up, and exit 0 on SIGINT.
    log = tmp_path / 'learner.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen(['bash', '-c', f'. install/setup.sh && exec {lib}/learner'],
                                cwd=tmp_path, env=env, stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and 'learner up' not in log.read_text(errors='replace'):
            assert proc.poll() is None, log.read_text()
            time.sleep(0.2)
        text = log.read_text(errors='replace')
        assert 'learner up' in text, text
        assert str(tmp_path / 'install' / 'aioc_ros' / 'share' / 'aioc_ros' / 'config') in text, text
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
    assert rc == 0, log.read_text()
