"""The Figure 4 command end to end (--quick), and the parallel backend layer."""
import csv
import os
from dataclasses import asdict, replace

import numpy as np
import pytest

from aioc_ros.experiments import grid
from aioc_ros.experiments.parallel import run_jobs


def _square(x):
    return x * x


def test_quick_run_writes_csv_png_md(tmp_path):
    out = tmp_path / 'grid'
    assert grid.main(['--quick', '--out', str(out), '--jobs', '2', '--no-progress']) == 0
    for name in ('runs.csv', 'test_losses.csv', 'grid.png', 'grid.md', 'config.json'):
        assert (out / name).stat().st_size > 0, name
    with open(out / 'runs.csv') as fh:
        rows = list(csv.DictReader(fh))
    sweeps = {r['sweep'] for r in rows}
    assert sweeps == set(grid.SWEEPS)
    methods = {r['method'] for r in rows}
    assert {'Adv', 'MMP', 'MaxEnt', 'MaxEnt-pkg', 'BC', 'Oracle'} <= methods
    for r in rows:
        assert float(r['loss_mean']) >= 0.0
        if r['method'] not in grid.REFERENCES:
            # No method beats the learner's best response to the true demonstrator.
            oracle = next(o for o in rows if o['method'] == 'Oracle' and o['sweep'] == r['sweep']
                          and o['value'] == r['value'] and o['seed'] == r['seed'])
            assert float(r['loss_mean']) >= float(oracle['loss_mean']) - 1e-9
    md = (out / 'grid.md').read_text()
    assert '| sweep | value |' in md and 'ratio to MMP' in md and 'Adv − MMP (paired)' in md
    (out / 'grid.md').unlink()
    assert grid.main(['--replot', '--out', str(out)]) == 0
    assert 'Adv − MMP (paired)' in (out / 'grid.md').read_text()
    with pytest.raises(SystemExit):
        grid.main(['--replot', '--out', str(tmp_path / 'missing')])


@pytest.mark.parametrize('backend', ['serial', 'joblib', 'dask'])
def test_backends_return_results_in_order(backend):
    jobs = [dict(x=i) for i in range(6)]
    assert run_jobs(_square, jobs, backend=backend, n_jobs=2, progress=False) == \
        [i * i for i in range(6)]


def test_backend_errors():
    with pytest.raises(ValueError):
        run_jobs(_square, [], backend='mpi')
    with pytest.raises(ValueError):
        run_jobs(_square, [], backend='joblib', scheduler='tcp://x:1')
    with pytest.raises(SystemExit):
        grid.main(['--seeds', '0'])


def _tiny_job(sweep, value):
    base = replace(grid.base_settings(True), n_train=4, n_test=4, adv_iter=3, mmp_iter=5,
                        maxent_iter=4, pkg_iter=3)
    return dict(sweep=sweep, value=value, seed=0,
                settings=asdict(grid.settings_for(base, sweep, value)))


def test_runs_do_not_depend_on_dispatch_order():
    a, b = _tiny_job('size', 5), _tiny_job('learner_p', 0.5)
    first = run_jobs(grid.run_point, [a, b], backend='serial', progress=False)
    second = run_jobs(grid.run_point, [b, a], backend='serial', progress=False)[::-1]
    for x, y in zip(first, second):
        assert x['methods'].keys() == y['methods'].keys()
        for name in x['methods']:
            mx, my = x['methods'][name], y['methods'][name]
            assert np.array_equal(mx['losses'], my['losses']), name
            assert mx.get('weights') == my.get('weights'), name


def test_dispatch_order_puts_the_big_grids_first():
    base = grid.base_settings(False)
    values = grid.sweep_values(False)
    jobs = [dict(sweep=s, value=v, seed=0, settings=asdict(grid.settings_for(base, s, v)))
            for s in grid.SWEEPS for v in values[s]]
    order = grid.dispatch_order(jobs)
    assert sorted(order) == list(range(len(jobs)))
    first = [(jobs[i]['sweep'], jobs[i]['value']) for i in order[:4]]
    assert first == [('size', 15), ('size', 13), ('n_tasks', 200), ('size', 11)]
    assert (jobs[order[-1]]['sweep'], jobs[order[-1]]['value']) == ('n_tasks', 10)
