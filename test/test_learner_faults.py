"""The learner node's faults in-process (domain 90): an unwritable state folder refuses
configure with the reason; a full disk is an error on /diagnostics until space returns."""
import errno
import os

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)
from rclpy.lifecycle import TransitionCallbackReturn

from aioc_ros.online import store as store_module

pytestmark = pytest.mark.ros
DOMAIN = 90               # the in-process tests' context (conftest)


def test_an_unwritable_state_folder_refuses_configure_with_the_reason(learner_node, tmp_path):
    (tmp_path / 'a_file').write_text('')
    state = tmp_path / 'a_file' / 'learner.npz'          # its folder cannot be made
    node = learner_node(autostart=False, state_file=str(state))
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert node.online is None
    assert 'cannot write in' in str(node._configure_error)
    assert "state_file:=''" in str(node._configure_error)
    with pytest.raises(ValueError, match='cannot write in'):
        learner_node(state_file=str(state))


def test_a_full_disk_is_an_error_on_diagnostics_until_space_returns(
        learner_node, feed_camera_sequence, tmp_path, monkeypatch):
    state = tmp_path / 'learner.npz'
    node = learner_node(state_file=str(state), min_frames=20, update_method='subgradient',
                        game_state_window=1, lp_bound=10.0, game_forecast='hold')
    published = []
    monkeypatch.setattr(node, 'publish', lambda pub, msg: published.append(msg) or True)
    real, full = np.savez, [True]

    def savez(fh, **arrays):
        if full[0]:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fh, **arrays)
    monkeypatch.setattr(store_module.np, 'savez', savez)
    feed_camera_sequence(node.port, n=40, name='kept')
    node._queue_finished(1e12)                      # closes and journals (fails: disk full)
    node._on_diagnostics()
    status = published[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == b'\x02' and 'ENOSPC' in status.message
    assert values['journal_unwritten'] == '1'
    full[0] = False
    node._on_diagnostics()                          # space is back: written
    status = published[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == b'\x00' and values['journal_unwritten'] == '0'
    assert [f for f in os.listdir(tmp_path / 'learner.journal') if f.endswith('.npz')] == \
        ['00000001.npz']
