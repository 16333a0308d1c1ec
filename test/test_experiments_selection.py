"""Choosing settings by validation over sequences (aioc_ros.experiments.selection)."""
import numpy as np
import pytest

from aioc_ros.experiments.selection import (choose, choose_coordinatewise, forward_splits, grid,
                                            validation_loss)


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


def _shrinkage_score(params, fit, val):
    # "Fit" the mean of the fit sequences shrunk towards 0 by lam; score squared error on val.
    data = np.concatenate(fit)
    est = data.sum() / (data.size + params['lam'])
    v = np.concatenate(val)
    return float(np.sum((v - est) ** 2)), v.size


def test_choose_finds_the_setting_that_generalises():
    rng = np.random.default_rng(0)
    seqs = [10.0 + rng.normal(0, 1, 20) for _ in range(9)]
    sel = choose(grid(lam=[1e4, 100.0, 0.0]), seqs, _shrinkage_score)
    assert sel.chosen == {'lam': 0.0}          # the mean is far from 0: no shrinkage
    assert sel.losses[0] > sel.losses[1] > sel.losses[2] == sel.loss
    assert '* lam=0' in sel.table()
    # Centred data: heavy shrinkage (estimate 0) is best.
    centred = [rng.normal(0, 1, 20) for _ in range(9)]
    assert choose(grid(lam=[0.0, 1e6]), centred, _shrinkage_score).chosen == {'lam': 1e6}


def test_validation_loss_is_frame_weighted_over_folds():
    seqs = [np.zeros(10), np.zeros(10), np.ones(30), np.zeros(10)]
    splits = [((0, 1), (2,)), ((0, 1, 2), (3,))]
    # fold 1: estimate 0, 30 frames of error 1; fold 2: estimate 0.6, 10 frames of 0.36.
    want = (30 * 1.0 + 10 * 0.36) / 40
    assert validation_loss({'lam': 0.0}, seqs, _shrinkage_score, splits) == pytest.approx(want)


def test_coordinatewise_scores_each_setting_once_and_improves():
    calls = []

    def score(params, fit, val):
        calls.append(dict(params))
        a, b = params['a'], params['b']
        return (a - 2) ** 2 + (b - 5) ** 2, 1

    axes = dict(a=[1, 2, 3], b=[4, 5, 6])
    sel = choose_coordinatewise(axes, dict(a=1, b=4), list(range(6)), score)
    assert sel.chosen == {'a': 2, 'b': 5} and sel.loss == 0
    # start, a=2, a=3, then b=5, b=6 (b=4 with a=2 was scored already): sum, not product.
    assert len(sel.candidates) == 5 == len(calls)
    assert grid(a=[1, 2], b=[3]) == [{'a': 1, 'b': 3}, {'a': 2, 'b': 3}]
    with pytest.raises(ValueError, match='no value'):
        choose_coordinatewise(axes, dict(a=1), list(range(6)), score)
    with pytest.raises(ValueError):
        choose([], list(range(6)), score)
