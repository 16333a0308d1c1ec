"""The Figure 4 command end to end (--quick), and the parallel backend layer."""
import csv
import os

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
