"""colcon builds the package into a temporary workspace and its executables run from there.

This is what `ros2 run aioc_ros <exe>` executes on a full ROS install: the file
install/aioc_ros/lib/aioc_ros/<exe> found through the ament index.
"""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.colcon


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
    script = (f'. install/setup.sh && {lib}/aioc-demo --tasks 3 --size 5 && '
              f'python -c "import aioc_ros, ament_index_python as a; print(aioc_ros.__file__); '
              f'print(a.get_package_share_directory(\'aioc_ros\'))" && '
              f'{lib}/player --help')
    run = subprocess.run(['bash', '-c', script], cwd=tmp_path / 'src' / '..', env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert 'certified' in run.stdout or 'gap' in run.stdout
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
