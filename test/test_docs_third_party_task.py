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
