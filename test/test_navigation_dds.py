"""The navigation main job through DDS (``run.sh --task navigation``): the learner node learns
online from a training bag and plans the test tasks it is sent. Domain 69."""
import json

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros/dev extras: missing, it fails, not skips)

from aioc_ros.experiments import replay

pytestmark = pytest.mark.ros


def test_small_navigation_job_learns_online_and_scores_every_test_task(tmp_path):
    out = tmp_path / 'nav'
    rc = replay.main(['--task', 'navigation', '--tasks', '4', '--out', str(out),
                      '--domain-id', '69'])
    assert rc == 0
    s = json.loads((out / 'summary.json').read_text())
    assert s['command'].startswith('bash run.sh --task navigation')
    assert s['accepted'] == s['bag_demonstrations'] == 4          # every demonstration arrived
    assert s['updates'] >= 1 and s['learner_exit_status'] == 0
    assert s['weights_match_journal_model']
    assert np.any(np.asarray(s['weights']) != 0)                 # w was learned, online
    node = np.asarray(s['losses']['Node'])
    assert node.shape == (4,) and np.all(np.isfinite(node))
    # No plan beats the oracle (the learner's best response to the true marginals).
    assert np.all(node >= np.asarray(s['losses']['Oracle']) - 1e-9)
    assert (out / 'navigation_replay.png').stat().st_size > 0
    assert 'Node' in (out / 'table.md').read_text()


def test_unknown_task_of_the_main_job_is_an_error(capsys):
    assert replay.main(['--task', 'arm']) == 2
    assert "'camera' or 'navigation'" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(1800)    # a whole main job on the learning schedule
def test_navigation_job_meets_the_bar(tmp_path):
    """The issue's bar on the full job: 100 test tasks, 40 learner-only obstacles."""
    out = tmp_path / 'nav'
    assert replay.main(['--task', 'navigation', '--out', str(out), '--domain-id', '69']) == 0
    s = json.loads((out / 'summary.json').read_text())
    assert s['bar'] == {'beats MMP': True, 'beats BC': True, 'within 10% of Adv': True}
