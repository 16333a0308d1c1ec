"""The fixed schedule (online/schedule.py): the model after n demonstrations is a function of
those n demonstrations, whatever the batching, delays or quiet steps in between; the offline
replay and the node's learning code are the same; choices on the edge of the grid grow it; ties
within validation noise go to the more regularised candidate."""
import numpy as np
import pytest

from aioc_ros.tasks.camera.sequences import CameraSequence
from aioc_ros.online import LearnerConfig, OnlineAIOC, OnlineTaskAIOC, TaskLearnerConfig
from aioc_ros.online.schedule import choice_count, ladder
from aioc_ros.online.validation import (Selection, choose_coordinatewise, paired_difference)
from aioc_ros.tasks import camera

FR = 60.0
CENTRES = np.linspace(-1.0, 1.0, 14)


def _operator(n, T=120, seed=0, window=20):
    """Short sequences of an operator who pans to 25 deg x the mean of play over ``window``."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = np.arange(T) / FR
        b = np.clip(sum(rng.uniform(0.2, 0.5) * np.sin(2 * np.pi * rng.uniform(0.15, 0.5) * t
                                                       + rng.uniform(0, 2 * np.pi))
                        for _ in range(3)), -0.95, 0.95)
        d = np.abs(b[:, None] - CENTRES[None, :]) / (CENTRES[1] - CENTRES[0])
        X = np.clip(1.0 - d, 0.0, 1.0)
        pan = np.clip(25.0 * camera.window_mean(b[:, None], window)[:, 0], -30, 30)
        out.append(CameraSequence(X, pan, name=f'op{i}'))
    return out


def _config(**kw):
    base = dict(horizon=10, min_frames=10, lp_max_iter=8, selection_windows=(1, 20),
                selection_bounds=(3.0, 10.0), game_forecast='hold', selection_from=3,
                selection_growth=1)
    base.update(kw)
    return LearnerConfig(**base)


def _learn(config, seqs, batches, settle_at=()):
    """A learner fed ``seqs`` in ``batches`` (sizes), settling after the counts in
    ``settle_at`` and at the end; its w, settings and what each step reported."""
    on = OnlineAIOC(config)
    try:
        k = 0
        for size in batches:
            on.learn(seqs[k:k + size])
            k += size
            if k in settle_at:
                on.settle()
        assert k == len(seqs)
        on.settle()
        assert on.settled
        return on.learner.current_weights(), dict(on.learner.settings), on.status()
    finally:
        on.close()


def _chosen(settings):
    """The chosen settings without the seconds a choice took."""
    out = {k: v for k, v in settings.items() if k != 'validation'}
    v = dict(settings.get('validation', {}))
    v.pop('seconds', None)
    out['validation'] = v
    if 'scheduled' in out:
        out['scheduled'] = _chosen(out['scheduled'])
    return out


def test_the_ladder_is_first_then_doublings():
    assert ladder(30, 3) == [3, 6, 12, 24]
    assert [choice_count(n, 3) for n in (0, 2, 3, 5, 6, 11, 12, 23, 24)] == \
        [0, 0, 3, 3, 6, 6, 12, 12, 24]
    with pytest.raises(ValueError):
        choice_count(5, 0)


def test_the_settled_model_is_the_same_whatever_the_batching():
    """One at a time, all at once, or in uneven batches with a quiet step on the way (a side
    branch: a choice on 4 that the fits after it do not start from): bit for bit the same w
    and the same choice once settled on all 7."""
    seqs = _operator(7, seed=3)
    c = _config()
    one = _learn(c, seqs, [1] * 7)
    all_ = _learn(c, seqs, [7])
    uneven = _learn(c, seqs, [2, 2, 3], settle_at=(4,))
    assert np.array_equal(one[0], all_[0]) and np.array_equal(one[0], uneven[0])
    assert _chosen(one[1]) == _chosen(all_[1]) == _chosen(uneven[1])
    assert one[1]['selected_at'] == 7 and one[2]['learning/learned_demonstrations'] == 7
    assert one[2]['learning/settled'] and one[2]['selection/demonstrations'] == 7


def test_the_scheduled_model_after_n_does_not_depend_on_what_ran_before():
    """The scheduled fit at 5 with the choice made on 3: the same after fits at 1..4, a quiet
    choice on 4, or nothing before it."""
    seqs = _operator(5, seed=4)
    c = _config()
    a = OnlineAIOC(c)
    b = OnlineAIOC(c)
    try:
        for s in seqs[:4]:
            a.learn([s])
        a.settle()                          # chooses on 4: a side branch
        assert a.learner.settings['selected_at'] == 4 and a.settled
        a.learn([seqs[4]])
        assert a.learner.settings['selected_at'] == 3 and not a.settled
        b.learn(seqs)                       # behind: straight to 5, choosing on the prefix 3
        assert np.array_equal(a.learner.current_weights(), b.learner.current_weights())
        assert _chosen(a.learner.settings) == _chosen(b.learner.settings)
    finally:
        a.close()
        b.close()


def test_the_offline_replay_runs_the_node_learning_code():
    """run_offline's training is OnlineAIOC.learn then settle, the calls the node's learning
    thread makes: its model equals a learner fed the same sequences (the same objects the
    replay cuts from the bag)."""
    from aioc_ros.experiments import replay
    assert replay.train_offline.__module__ == replay.__name__
    seqs = _operator(4, seed=5)
    c = _config()
    on = replay.train_offline(c, seqs)
    try:
        w, settings, _ = _learn(c, seqs, [1, 3])
        assert np.array_equal(on.learner.current_weights(), w)
        assert _chosen(on.learner.settings) == _chosen(settings)
    finally:
        on.close()


def test_one_step_beyond_an_edge_is_the_grid_ratio():
    """The next candidate beyond the end a choice sits on: one grid step (the ratio of the
    two candidates at that end); none inside the grid."""
    seqs = list(range(6))

    def score(params, fit, val):
        C = params['C']
        # loss falls with C up to 100: every sequence the same, so no noise
        return [1.0 + 10.0 / min(C, 100.0) for _ in val], [10 for _ in val]

    from aioc_ros.online.selection import _beyond_edge
    assert _beyond_edge([1.0, 3.0, 10.0, 30.0], 30.0) == pytest.approx(90.0)
    assert _beyond_edge([1.0, 3.0, 10.0, 30.0], 1.0) == pytest.approx(1 / 3)
    assert _beyond_edge([1.0, 3.0, 10.0, 30.0], 10.0) is None
    sel = choose_coordinatewise({'C': [1.0, 3.0, 10.0, 30.0]}, {'C': 10.0}, seqs, score)
    assert sel.chosen['C'] == 30.0


def test_the_camera_selection_grows_the_box_at_its_edge():
    """A selection whose best bound is the largest tries one step further out and says so."""
    from aioc_ros.online.selection import select_settings
    seqs = _operator(6, seed=6)
    c = _config(selection_growth=1, selection_tie_se=0.0)
    res = select_settings(seqs, c, windows=(20,), bounds=(0.1, 0.3), forecasts=('hold',))
    bounds = {float(k.split()[1][2:]) for k in res.losses}
    extra = sorted(bounds - {0.1, 0.3})
    # a two-candidate grid: the choice is on an edge, and the grid grew there by one step
    assert len(extra) == 1 and len(res.grown) == 1
    assert extra[0] == pytest.approx(0.9) or extra[0] == pytest.approx(1 / 30)
    assert res.grown[0] == f'K=20 C={extra[0]:g} hold'
    assert res.runner_up in res.losses and res.runner_up != res.chosen_label


def test_ties_within_noise_go_to_the_preferred_candidate():
    """The smaller bound 1% worse on average, its per-sequence log ratio +-10%: within one
    standard error (0.1 / sqrt(30)), so tied; the preferred (the smaller bound) wins with
    tie_se=1, the lower loss without."""
    base = np.exp(np.random.default_rng(0).normal(0, 0.5, 30))
    ratio = np.exp(0.01 + 0.1 * (-1.0) ** np.arange(30))

    def score(params, fit, val):
        scale = ratio if params['C'] == 1.0 else 1.0
        return [base[i] * np.atleast_1d(scale)[i % np.size(scale)] * 10 for i in val], \
            [10] * len(val)

    seqs = list(range(30))
    plain = choose_coordinatewise({'C': [1.0, 10.0]}, {'C': 1.0}, seqs, score)
    ruled = choose_coordinatewise({'C': [1.0, 10.0]}, {'C': 10.0}, seqs, score, tie_se=1.0,
                                  prefer={'C': lambda c: c})
    assert plain.chosen == {'C': 10.0}
    assert ruled.chosen == {'C': 1.0}
    j, d, se = ruled.runner_up()
    assert ruled.candidates[j] == {'C': 10.0}
    assert d == pytest.approx(-0.01) and 0.01 < se < 0.03


def test_a_clear_winner_is_not_a_tie():
    """Far beyond the noise: the rule keeps the lower loss even against the preferred one."""
    def score(params, fit, val):
        return [(2.0 if params['C'] == 1.0 else 1.0) * 10 * (1 + 0.01 * i) for i in val], \
            [10] * len(val)

    sel = choose_coordinatewise({'C': [1.0, 10.0]}, {'C': 1.0}, list(range(9)), score,
                                tie_se=1.0, prefer={'C': lambda c: c})
    assert sel.chosen == {'C': 10.0}
    j, d, se = sel.runner_up()
    assert d == pytest.approx(np.log(2.0)) and d > se


def test_paired_difference_refuses_different_sequences():
    with pytest.raises(ValueError):
        paired_difference(([1.0, 2.0], [1, 1]), ([1.0], [1]))
    d, se = paired_difference(([2.0, 4.0, 8.0], [1, 1, 1]), ([1.0, 2.0, 4.0], [1, 1, 1]))
    assert d == pytest.approx(np.log(2.0)) and se == pytest.approx(0.0)


def test_the_task_learner_follows_the_same_schedule(tmp_path):
    """Navigation: one at a time or all at once, the same bound and bit for bit the same w."""
    from aioc_ros.data import navigation_bags as nb
    train, _ = nb.generate_navigation_bags(tmp_path, 7, 3, seed=2, size=5)
    seqs = nb.read_navigation_bag(train).sequences
    config = TaskLearnerConfig(task='navigation', task_parameters=dict(size=5), lp_max_iter=10)
    results = []
    for batches in ([1] * 7, [7], [3, 4]):
        on = OnlineTaskAIOC(None, config)
        try:
            k = 0
            for size in batches:
                on.learn(seqs[k:k + size])
                k += size
            on.settle()
            assert on.settled and on.learner.settings['selected_at'] == 7
            results.append((on.learner.current_weights(), _chosen(on.learner.settings)))
        finally:
            on.close()
    for w, s in results[1:]:
        assert np.array_equal(w, results[0][0]) and s == results[0][1]
