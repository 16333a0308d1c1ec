"""Choosing settings by validation over sequences (aioc_ros.online.validation): the protocol the
node and the camera experiment share."""
import numpy as np
import pytest

from aioc_ros.online.validation import (aggregate, block_folds, choose, choose_coordinatewise,
                                        forward_splits, grid, make_splits, validation_loss)


def test_forward_splits_fit_on_earlier_and_score_later():
    assert forward_splits(9) == [(tuple(range(6)), (6, 7, 8))]
    folds = forward_splits(9, n_folds=3)
    assert folds == [((0, 1, 2, 3, 4, 5), (6,)), (tuple(range(7)), (7,)), (tuple(range(8)), (8,))]
    for fit, val in folds:
        assert max(fit) < min(val)
    with pytest.raises(ValueError, match='at least 2 sequences'):
        forward_splits(1)
    with pytest.raises(ValueError):
        forward_splits(5, n_folds=0)


def test_block_folds_score_every_sequence_once_from_the_others():
    folds = block_folds(23)
    assert [len(v) for _, v in folds] == [8, 7, 8]
    assert sorted(i for _, v in folds for i in v) == list(range(23))
    for fit, val in folds:
        assert set(fit) == set(range(23)) - set(val)
        assert list(val) == list(range(val[0], val[-1] + 1))      # consecutive
    assert block_folds(2) == [((1,), (0,)), ((0,), (1,))]
    assert make_splits(9, 'forward', 1) == forward_splits(9)
    with pytest.raises(ValueError, match='at least 2 sequences'):
        block_folds(1)
    with pytest.raises(ValueError, match='scheme'):
        make_splits(9, 'shuffled')


def test_geometric_rule_counts_each_sequence_once_whatever_its_difficulty():
    # Candidate a: 1 deg^2 per frame on nine sequences, 100 on one; b: 4 everywhere.
    frames = [100] * 10
    a = [100.0] * 9 + [10000.0]
    b = [400.0] * 10
    assert aggregate(a, frames, 'frames') == pytest.approx(10.9)
    assert aggregate(b, frames, 'frames') == pytest.approx(4.0)
    assert aggregate(a, frames) == pytest.approx(100 ** 0.1)        # geometric by default
    assert aggregate(b, frames) == pytest.approx(4.0)
    # Scale-free: multiplying one sequence's loss for every candidate changes no comparison.
    a2, b2 = list(a), list(b)
    a2[0], b2[0] = a[0] * 50, b[0] * 50
    assert (aggregate(a2, frames) < aggregate(b2, frames)) == (aggregate(a, frames) < aggregate(b, frames))
    with pytest.raises(ValueError, match='rule'):
        aggregate(a, frames, 'median')
    with pytest.raises(ValueError):
        aggregate([1.0], [0])


def _shrinkage_score(params, fit, val):
    # "Fit" the mean of the fit sequences shrunk towards 0 by lam; score squared error per
    # held-out sequence.
    data = np.concatenate(fit)
    est = data.sum() / (data.size + params['lam'])
    return [float(np.sum((v - est) ** 2)) for v in val], [v.size for v in val]


@pytest.mark.parametrize('rule', ['geometric', 'frames'])
@pytest.mark.parametrize('scheme,n_folds', [('blocks', 3), ('forward', 1)])
def test_choose_finds_the_setting_that_generalises(rule, scheme, n_folds):
    rng = np.random.default_rng(0)
    seqs = [10.0 + rng.normal(0, 1, 20) for _ in range(9)]
    how = dict(rule=rule, scheme=scheme, n_folds=n_folds)
    sel = choose(grid(lam=[1e4, 100.0, 0.0]), seqs, _shrinkage_score, **how)
    assert sel.chosen == {'lam': 0.0}          # the mean is far from 0: no shrinkage
    assert sel.losses[0] > sel.losses[1] > sel.losses[2] == sel.loss
    assert sel.frame_losses[0] > sel.frame_losses[2] and sel.rule == rule
    assert '* lam=0' in sel.table()
    # Centred data: heavy shrinkage (estimate 0) is best (short noisy sequences, so that the
    # fitted mean is off by more than the noise of the comparison).
    rng = np.random.default_rng(1)
    centred = [rng.normal(0, 1, 2) for _ in range(30)]
    assert choose(grid(lam=[0.0, 1e6]), centred, _shrinkage_score, **how).chosen == {'lam': 1e6}


def test_validation_loss_is_frame_weighted_or_geometric_over_folds():
    seqs = [np.zeros(10), np.zeros(10), np.ones(30), np.zeros(10)]
    splits = [((0, 1), (2,)), ((0, 1, 2), (3,))]
    # fold 1: estimate 0, 30 frames of error 1; fold 2: estimate 0.6, 10 frames of 0.36.
    want = (30 * 1.0 + 10 * 0.36) / 40
    assert validation_loss({'lam': 0.0}, seqs, _shrinkage_score, splits, 'frames') == \
        pytest.approx(want)
    assert validation_loss({'lam': 0.0}, seqs, _shrinkage_score, splits) == \
        pytest.approx(np.sqrt(1.0 * 0.36))


def test_coordinatewise_scores_each_setting_once_and_improves():
    calls = []

    def score(params, fit, val):
        calls.append(dict(params))
        a, b = params['a'], params['b']
        return [(a - 2) ** 2 + (b - 5) ** 2 + 1.0] * len(val), [1] * len(val)

    axes = dict(a=[1, 2, 3], b=[4, 5, 6])
    sel = choose_coordinatewise(axes, dict(a=1, b=4), list(range(6)), score)
    assert sel.chosen == {'a': 2, 'b': 5} and sel.loss == pytest.approx(1.0)
    # start, a=2, a=3, then b=5, b=6 (b=4 with a=2 was scored already): sum, not product;
    # each candidate once per fold.
    assert len(sel.candidates) == 5 and len(calls) == 5 * len(sel.splits)
    assert grid(a=[1, 2], b=[3]) == [{'a': 1, 'b': 3}, {'a': 2, 'b': 3}]
    with pytest.raises(ValueError, match='no value'):
        choose_coordinatewise(axes, dict(a=1), list(range(6)), score)
    with pytest.raises(ValueError):
        choose([], list(range(6)), score)


def test_a_second_sweep_finds_what_the_first_misses_when_the_axes_interact():
    # The best a depends on b: along a at the start's b=0, a=0 wins; at b=1, a=1 wins by more.
    table = {(0, 0): 2.0, (1, 0): 3.0, (0, 1): 1.5, (1, 1): 0.5}

    def score(params, fit, val):
        return [table[params['a'], params['b']]] * len(val), [1] * len(val)

    axes = dict(a=[0, 1], b=[0, 1])
    one = choose_coordinatewise(axes, dict(a=0, b=0), list(range(6)), score)
    two = choose_coordinatewise(axes, dict(a=0, b=0), list(range(6)), score, sweeps=2)
    assert one.chosen == {'a': 0, 'b': 1} and one.loss == pytest.approx(1.5)
    assert two.chosen == {'a': 1, 'b': 1} and two.loss == pytest.approx(0.5)
    assert len(two.candidates) == 4                 # each pair once, however many sweeps
