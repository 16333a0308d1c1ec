"""The navigation offline reference: AIOC, MMP and BC fitted on a navigation bag as the node cuts
it and scored exactly as the grid experiment scores (aioc_ros.experiments.navigation)."""
from dataclasses import asdict, replace

import numpy as np
import pytest

from aioc_ros.data import navigation_bags as nb
from aioc_ros.experiments import grid
from aioc_ros.experiments.navigation import markdown, offline_reference, score

SETTINGS = replace(grid.Settings(), size=5, n_train=4, n_test=4, p_demonstrator=1.0,
                   p_learner=1.0, n_obstacles=3, adv_iter=6, mmp_iter=15,
                   methods=('Adv', 'MMP', 'BC'))


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    out = tmp_path_factory.mktemp('navoff')
    train, test = nb.generate_navigation_bags(out, 4, 3, seed=2, size=5)
    return nb.read_navigation_bag(train), nb.read_navigation_bag(test)


def test_aioc_loss_is_finite_and_the_scoring_tells_good_from_random(bags):
    train, test = bags
    ref = offline_reference(train.sequences, test.tasks, train.task, SETTINGS)
    assert set(ref.losses) == {'Adv', 'MMP', 'BC', 'Oracle', 'TrueCost'}
    assert all(L.shape == (4,) for L in ref.losses.values())
    assert np.all(np.isfinite(ref.losses['Adv'])) and np.all(ref.losses['Adv'] >= 0)
    assert np.all(np.isfinite(ref.weights['Adv']))
    # Nothing the learner does beats the oracle (its best response to the true marginals).
    for m in ('Adv', 'MMP', 'BC', 'TrueCost'):
        assert np.all(ref.losses[m] >= ref.losses['Oracle'] - 1e-9)
    for x in test.tasks:
        own = score(x, x.demonstrator_marginals)             # the demonstrator against itself
        mask = x.learner.mask.astype(float)
        uniform = np.broadcast_to(mask / mask.sum(axis=1, keepdims=True),
                                  (x.horizon,) + mask.shape)
        random = score(x, x.learner.marginals(uniform))
        assert own < random
    table = markdown(ref, 3)
    assert '| Adv |' in table and 'Adv − MMP (paired over 4 test tasks)' in table


def test_offline_reference_is_aioc_grid(bags):
    """The bags hold aioc-grid's own tasks of the run (obstacles, 3, seed 2), and the reference
    scores them as it does: every method's per-task loss is the grid experiment's."""
    train, test = bags
    assert nb.GRID_OBSTACLES_SWEEP == grid.SWEEPS.index('obstacles')
    ours = offline_reference(train.sequences, test.tasks, train.task, SETTINGS)
    theirs = grid.run_point('obstacles', 3, 2, asdict(SETTINGS))['methods']
    for m in ('Adv', 'MMP', 'BC', 'Oracle', 'TrueCost'):
        np.testing.assert_allclose(ours.losses[m], theirs[m]['losses'], rtol=1e-9, atol=1e-12,
                                   err_msg=m)


def test_unknown_methods_and_empty_input_are_refused(bags):
    train, test = bags
    with pytest.raises(ValueError, match='unknown'):
        offline_reference(train.sequences, test.tasks, train.task, methods=['Adv', 'GAIL'])
    with pytest.raises(ValueError):
        offline_reference([], test.tasks, train.task)
