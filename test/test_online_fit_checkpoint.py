"""The node's one-LP fit saves its progress (update_process.FitCheckpoint) and a fit cut short
resumes from it with the rounds left, ending close to the uninterrupted fit; without DDS."""
import numpy as np
import pytest

from aioc_ros.online import update_process as up
from aioc_ros.online.config import LearnerConfig

from test_online_learner import _sequence

ROUNDS = 40
# As the node's scheduled fits call it (online/learner.py, _update_lp).
NODE = dict(stabilised=True, price_limit=up.NODE_PRICE_LIMIT, details=True)


class _Killed(Exception):
    pass


def _fit(seqs, checkpoint=None, rounds=ROUNDS):
    up._LIVE.update(key=None, state=None, demos={})     # a new update process
    opts = LearnerConfig(horizon=12).learner_options()
    return up.fit_lp_job(seqs, opts, 1, 10.0, rounds, checkpoint=checkpoint, **NODE)


def _fit_killed_after(seqs, checkpoint, cut, monkeypatch):
    """The fit, stopped right after the checkpoint of round ``cut`` (as a SIGKILL would)."""
    save = up.FitCheckpoint.__call__

    def call(self, state):
        save(self, state)
        if self.rounds >= cut:
            raise _Killed

    with monkeypatch.context() as m:
        m.setattr(up, 'CHECKPOINT_SPACING', 0.0)         # a checkpoint after every round
        m.setattr(up.FitCheckpoint, '__call__', call)
        with pytest.raises(_Killed):
            _fit(seqs, checkpoint)


@pytest.fixture(scope='module')
def seqs():
    return [_sequence(30, i, f's{i}') for i in range(6)]


@pytest.fixture(scope='module')
def whole(seqs):
    return _fit(seqs)


@pytest.mark.parametrize('cut', [ROUNDS // 4, 3 * ROUNDS // 4])
def test_a_fit_cut_short_resumes_with_the_rounds_left_and_ends_close(seqs, whole, cut,
                                                                     tmp_path, monkeypatch):
    path = str(tmp_path / 'learner.npz.fit-checkpoint.npz')
    _fit_killed_after(seqs, path, cut, monkeypatch)
    w, rounds, objective, _g, info = _fit(seqs, path)
    assert info['restored'] == cut and rounds == ROUNDS
    ref = whole[4]
    assert np.isfinite(info['gap']) and np.isfinite(ref['gap'])
    # The stated tolerance (docs/learner-node.md): F at the resumed w within the
    # uninterrupted fit's certified gap of F at its w, and a certified gap at most twice it.
    assert abs(info['upper'] - ref['upper']) <= ref['gap'], (info, ref)
    assert info['gap'] <= 2 * ref['gap'], (info['gap'], ref['gap'])
    assert info['lower'] <= info['upper']
    # A restart after the fit finished (killed before the model was saved) takes its result.
    again = _fit(seqs, path)
    np.testing.assert_array_equal(again[0], w)
    assert again[1:4] == (rounds, objective, _g) and again[4] == info


def test_a_checkpoint_of_another_fit_or_a_torn_one_is_not_taken(seqs, tmp_path, monkeypatch):
    path = str(tmp_path / 'learner.npz.fit-checkpoint.npz')
    _fit_killed_after(seqs, path, ROUNDS // 2, monkeypatch)
    # Another set of demonstrations (one more): a cold fit, which then saves its own.
    other = _fit(seqs + [_sequence(30, 99, 'new')], path, rounds=8)
    assert other[4]['restored'] == 0 and other[1] <= 8
    # Another round budget: another fit.
    _fit_killed_after(seqs, path, ROUNDS // 2, monkeypatch)
    assert _fit(seqs, path, rounds=ROUNDS + 1)[4]['restored'] == 0
    # A file cut short (not the atomic save's doing, but a disk can lose it): ignored.
    _fit_killed_after(seqs, path, ROUNDS // 2, monkeypatch)
    with open(path, 'r+b') as f:
        f.truncate(200)
    assert _fit(seqs, path)[4]['restored'] == 0


def test_fits_without_a_checkpoint_are_as_before(seqs, whole, tmp_path):
    """The callback only saves: an uninterrupted fit with a checkpoint is the fit without."""
    with_file = _fit(seqs, str(tmp_path / 'c.npz'))
    np.testing.assert_array_equal(with_file[0], whole[0])
    assert with_file[1:4] == whole[1:4] and with_file[4]['restored'] == 0
    with pytest.raises(ValueError, match='cold fits only'):
        up.fit_lp_job(seqs, LearnerConfig(horizon=12).learner_options(), 1, 10.0, 5,
                      resume=True, checkpoint=str(tmp_path / 'd.npz'))
