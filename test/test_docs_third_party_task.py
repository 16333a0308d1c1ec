"""docs/third-party-task.md: its task module and its driver, run as they stand, give a task
written against the protocol selection, the journal, plans and diagnostics from the online
path; a restart reloads what it learned."""
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from aioc_ros.online import OnlineTaskAIOC, TaskLearnerConfig
from aioc_ros.tasks import Task

DOC = Path(__file__).resolve().parent.parent / 'docs' / 'third-party-task.md'


@pytest.fixture()
def example(tmp_path, monkeypatch):
    module, driver = re.findall(r'```python\n(.*?)```', DOC.read_text(), re.S)
    (tmp_path / 'corner_task.py').write_text(module)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    sys.modules.pop('corner_task', None)
    namespace = {'__name__': 'driver'}
    exec(compile(driver, str(DOC), 'exec'), namespace)
    yield namespace, tmp_path
    sys.modules.pop('corner_task', None)


def test_the_documented_task_learns_selects_journals_and_plans(example, capsys):
    namespace, folder = example
    status = namespace['main']()
    import corner_task
    task = corner_task.CornerTask()
    assert isinstance(task, Task)
    assert status['task'] == 'corner'
    assert status['updates'] == 6 and status['journal_entries'] == 6
    assert status['settings/lp_bound/source'] == 'chosen'
    assert status['selection/demonstrations'] == 6
    assert np.isfinite(status['selection/loss'])
    assert status['plans'] == 1 and status['rejected_total'] == 0
    printed = capsys.readouterr().out
    assert 'settings/lp_bound/source     chosen' in printed
    # A restart from the model file and the journal: the same w, every entry back.
    again = OnlineTaskAIOC(task, TaskLearnerConfig(task='corner', learn=False),
                           state_file=str(folder / 'corner' / 'model.npz'))
    try:
        assert again.journal_counts['loaded'] == 6
        assert again.learner.settings['lp_bound'] == status['settings/lp_bound']
        assert np.any(again.learner.current_weights() != 0)
        assert np.all(np.abs(again.learner.current_weights()) <= status['settings/lp_bound']
                      + 1e-9)
    finally:
        again.close()


def test_a_task_with_a_horizon_context_and_a_body_gets_them_on_the_online_path(example):
    """A task whose frames carry context (here a scalar 'wind') plans with the horizon context
    it makes from the newest frames' context, and a task with a body has its state from the
    body, which sees the learner's poses and follows each plan."""
    import corner_task
    from aioc_ros.tasks import Body, DemonstrationFrame, TaskInputError

    class Recorder:
        def __init__(self):
            self.poses, self.plans = [], []

        def observe(self, recv, observation):
            self.poses.append(np.asarray(observation))

        def reset(self, stamp, observation):
            pass

        def current(self, stamp):
            return 5                      # the cell (1, 1), wherever the poses say

        def follow(self, plan):
            self.plans.append(plan)

    class WindyCorner(corner_task.CornerTask):
        def frame(self, stamp, observation, context, setting=None):
            f = super().frame(stamp, observation, None, setting)
            return DemonstrationFrame(f.stamp, f.observation, np.atleast_1d(context))

        def context_frames(self, model):
            return 3

        def horizon_context(self, setting, history, horizon, model):
            if history is None:
                raise TaskInputError('no_context', 'no wind yet')
            return np.full(horizon or self.horizon, history.mean())

        def body(self, previous=None):
            return previous or Recorder()

    task = WindyCorner()
    assert isinstance(task, Task) and isinstance(task.body(), Body)
    seen = []
    game = task.game
    task.game = lambda setting, state, context, horizon: (seen.append(context),
                                                          game(setting, state, context,
                                                               horizon))[1]
    on = OnlineTaskAIOC(task, TaskLearnerConfig(task='corner', learn=False))
    assert on.control(0.0) is None                        # nothing received yet
    on.on_marker('begin windy', 0.0)
    for k, wind in enumerate((0.1, 0.2, 0.3, 0.4)):
        assert on.on_frame(0.1 * (k + 1), np.array([0.0, 0.0]), 0.1 * (k + 1), [wind])
    cmd = on.control(0.45)
    assert cmd is not None and cmd.fresh
    np.testing.assert_allclose(seen[-1], np.full(task.horizon, 0.3))   # mean of the last 3
    assert int(cmd.plan.states[0]) == 5                   # the body's state, not the frame's
    assert on.body.plans == [on.last_plan]
    assert on.on_learner_pose(np.array([2.0, 1.0]), 0.5)
    np.testing.assert_array_equal(on.body.poses[-1], [2.0, 1.0])
    assert on.control(0.5).plan is cmd.plan               # same state, w and context: reused
    assert on.on_frame(0.6, np.array([0.0, 1.0]), 0.6, [1.0])
    again = on.control(0.6)
    assert again.plan is not cmd.plan and len(seen) == 2  # the context moved: planned anew
    np.testing.assert_allclose(seen[-1], np.full(task.horizon, (0.3 + 0.4 + 1.0) / 3))
    on.close()


CHOOSY = '''
from aioc_ros.tasks import LP_BOUND, ValidatedSetting
from corner_task import CornerTask


class ChoosyCorner(CornerTask):
    """The corner task offering its moves' reliability for validation besides the box."""
    validated_settings = (ValidatedSetting('p_match', 'p_match', (0.6, 0.95), 0.95), LP_BOUND)
'''


def _learn(on, task, n):
    import corner_task
    t = 0.0
    for k, cells in enumerate(corner_task.demonstrations(task, n, theta=[1, 0, 0, 0, 0, 0, 2])):
        on.on_marker(f'begin demo{k}', t)
        for xy in cells:
            t += 0.1
            on.on_frame(t, xy, t)
        on.on_marker(f'end demo{k}', t)
        t += 1.0
        on.learn(on.finished_sequences(t))
    return t


def test_a_setting_the_task_offers_is_chosen_by_validation_and_planned_with(example):
    _, folder = example
    (folder / 'choosy_task.py').write_text(CHOOSY)
    import choosy_task
    task = choosy_task.ChoosyCorner()
    on = OnlineTaskAIOC(task, TaskLearnerConfig(task='corner'))
    try:
        before = on.status()
        assert before['settings/p_match'] == 0.95                  # declared until a choice
        assert before['settings/p_match/source'] == 'not yet chosen'
        t = _learn(on, task, 6)
        st = on.status()
        assert st['settings/p_match/source'] == 'chosen' and st['selection/demonstrations'] == 6
        scored = {p: st[f'selection/loss/p_match={p:g} C=10'] for p in (0.6, 0.95)}
        assert st['settings/p_match'] == min(scored, key=scored.get)     # unordered: lowest
        assert st['settings/lp_bound/source'] == 'chosen'
        assert any(k.startswith('selection/loss/C=') for k in st)
        fitted = on.learner.task_in_force()
        assert fitted.parameters['p_match'] == st['settings/p_match'] and fitted is not task
        on.on_learner_pose(np.array([0.0, 0.0]), t)
        assert on.control(t) is not None and on.planner.task is fitted   # plans with it
    finally:
        on.close()
    # Fixed by the task's parameters: not chosen.
    fixed = OnlineTaskAIOC(choosy_task.ChoosyCorner({'p_match': 0.8}),
                           TaskLearnerConfig(task='corner', task_parameters={'p_match': 0.8}))
    try:
        _learn(fixed, task, 3)
        st = fixed.status()
        assert st['settings/p_match'] == 0.8 and st['settings/p_match/source'] == 'fixed'
        assert not any(k.startswith('selection/loss/p_match') for k in st)
        assert fixed.learner.task_in_force().parameters['p_match'] == 0.8
    finally:
        fixed.close()


WINDY = '''
import numpy as np

from aioc_ros.tasks import DemonstrationFrame, TaskInputError
from corner_task import CornerTask


class WindyCorner(CornerTask):
    """Frames carry the wind; the plan sees the wind its demonstrations saw on average."""

    def frame(self, stamp, observation, context, setting=None):
        f = super().frame(stamp, observation, None, setting)
        return DemonstrationFrame(f.stamp, f.observation, np.atleast_1d(context))

    def context_model(self, sequences, settings, horizon):
        return {'wind': float(np.mean(np.concatenate([s.context[:, 0] for s in sequences])))}

    def context_frames(self, model):
        return 1

    def horizon_context(self, setting, history, horizon, model):
        if 'wind' not in model:
            raise TaskInputError('no_context', 'nothing learned yet')
        return np.full(horizon or self.horizon, model['wind'])
'''


def test_a_context_model_fitted_on_the_demonstrations_reaches_the_plans(example):
    _, folder = example
    (folder / 'windy_task.py').write_text(WINDY)
    import corner_task
    import windy_task
    task = windy_task.WindyCorner()
    on = OnlineTaskAIOC(task, TaskLearnerConfig(task='corner', lp_bound=1.0))
    try:
        winds, t = [], 0.0
        for k, cells in enumerate(corner_task.demonstrations(task, 3, theta=[1, 0, 0, 0, 0, 0, 2])):
            on.on_marker(f'begin demo{k}', t)
            for j, xy in enumerate(cells):
                t += 0.1
                winds.append(0.1 * k + 0.01 * j)
                assert on.on_frame(t, xy, t, [winds[-1]])
            on.on_marker(f'end demo{k}', t)
            t += 1.0
            if k == 0:
                on.on_learner_pose(np.array([0.0, 0.0]), t - 1.0)
                assert on.control(t - 1.0) is None        # no fit yet: no context to plan with
            on.learn(on.finished_sequences(t))
        assert on.learner.context == {'wind': pytest.approx(np.mean(winds), rel=1e-12)}
        seen = []
        game = task.game
        task.game = lambda *a: (seen.append(a[2]), game(*a))[1]
        on.on_learner_pose(np.array([0.0, 0.0]), t)
        assert on.control(t) is not None
        np.testing.assert_allclose(seen[-1], np.full(task.horizon, np.mean(winds)), rtol=1e-12)
    finally:
        on.close()
