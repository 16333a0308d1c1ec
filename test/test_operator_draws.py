"""The statistics of benchmarks/operator_draws.py (one draw of an operator model against
several) on small synthetic numbers; no replay runs here."""
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

_PATH = Path(__file__).resolve().parents[1] / 'benchmarks' / 'operator_draws.py'
_spec = importlib.util.spec_from_file_location('operator_draws', _PATH)
od = importlib.util.module_from_spec(_spec)
sys.modules['operator_draws'] = od       # (dataclasses look their module up)
_spec.loader.exec_module(od)


def test_paired_difference_by_hand():
    # d = a - b = 1, 3, 5 over sequences of 1, 1, 2 frames.
    r = od.paired_difference([2.0, 4.0, 6.0], [1.0, 1.0, 1.0], [1, 1, 2])
    assert r.mean == pytest.approx((1 + 3 + 2 * 5) / 4)        # the bags' figures' difference
    assert r.relative == pytest.approx(3.5 / 1.0)
    assert r.sequence_mean == pytest.approx(3.0)
    half = stats.t.ppf(0.975, 2) * 2.0 / np.sqrt(3)               # sd of (1, 3, 5) is 2
    assert (r.t_low, r.t_high) == pytest.approx((3 - half, 3 + half))
    assert (r.wins, r.n) == (0, 3)
    # Resampling sequences: the interval lies within the range of the per-sequence differences.
    assert 1.0 <= r.ci_low <= r.mean <= r.ci_high <= 5.0


def test_paired_interval_excludes_zero_only_when_the_sequences_agree():
    rng = np.random.default_rng(1)
    frames = rng.integers(500, 1200, 23)
    b = rng.uniform(10, 30, 23)
    better = od.paired_difference(b - rng.uniform(0.5, 1.5, 23), b, frames)
    assert better.ci_high < 0 and better.t_high < 0 and better.wins == 23
    noise = rng.normal(0, 1, 23)
    mixed = od.paired_difference(b + noise - np.average(noise, weights=frames), b, frames)
    assert mixed.mean == pytest.approx(0, abs=1e-12)
    assert mixed.ci_low < 0 < mixed.ci_high and mixed.t_low < 0 < mixed.t_high
    same = od.paired_difference(b + 0.7, b, frames)                 # the same gap everywhere
    assert same.ci_low == pytest.approx(0.7) and same.ci_high == pytest.approx(0.7)


def test_bootstrap_interval_is_close_to_t_with_equal_sequences():
    # Equal frames: the weighted and unweighted means coincide; with 23 roughly normal
    # differences the percentile bootstrap is about as wide as the t interval (a bit narrower).
    rng = np.random.default_rng(2)
    d = rng.normal(0.3, 1.0, 23)
    r = od.paired_difference(10 + d, np.full(23, 10.0), np.full(23, 800))
    assert r.mean == pytest.approx(r.sequence_mean)
    width, t_width = r.ci_high - r.ci_low, r.t_high - r.t_low
    assert 0.75 * t_width < width < 1.05 * t_width
    # Deterministic given its seed.
    again = od.paired_difference(10 + d, np.full(23, 10.0), np.full(23, 800))
    assert (again.ci_low, again.ci_high) == (r.ci_low, r.ci_high)


def test_over_draws_by_hand():
    node, ls_c = [17.90, 17.0, 18.5, 16.0], [17.63, 18.0, 18.0, 17.0]
    o = od.over_draws(node, ls_c)
    rel = (np.asarray(node) - ls_c) / ls_c
    np.testing.assert_allclose(o.relative, rel)
    assert o.mean_relative == pytest.approx(rel.mean())
    assert o.median_relative == pytest.approx(np.median(rel))
    lo, hi = stats.t.interval(0.95, 3, loc=rel.mean(), scale=stats.sem(rel))
    assert (o.ci_low, o.ci_high) == pytest.approx((lo, hi))
    assert (o.wins, o.n) == (2, 4) and o.sign_p == pytest.approx(1.0)
    one = od.over_draws([17.90], [17.63])                           # one draw: no interval
    assert one.wins == 0 and np.isnan(one.ci_low) and np.isnan(one.ci_high)


def test_shapes_are_checked():
    with pytest.raises(ValueError):
        od.paired_difference([1.0, 2.0], [1.0], [1, 1])
    with pytest.raises(ValueError):
        od.paired_difference([1.0], [1.0], [1])
    with pytest.raises(ValueError):
        od.over_draws([1.0, 2.0], [1.0])


def _record(seed, node, ls_c, frames):
    names = [f's{i}' for i in range(len(frames))]
    per = {'names': names, 'frames': frames,
           'squared': {od.NODE: node, 'LS_C': ls_c, 'LS_MI': [2 * x for x in ls_c],
                       'LS_C (window 30)': ls_c},
           'absolute': {}}
    w = np.asarray(frames) / np.sum(frames)
    summary = {m: {'squared': float(np.dot(w, v)), 'absolute': 0.0}
               for m, v in per['squared'].items()}
    summary['_sequences'] = per
    summary['_settings'] = {'settings/game_state_window': 30, 'settings/lp_bound': 3.0,
                            'settings/forecast': 'ridge', 'settings/forecast/lags': '1 2 4 64',
                            'settings/forecast/advect': 64, 'settings/forecast/ridge': 0.01,
                            'selection/margin': 0.012}
    return {'operator': 'test', 'seed': seed, 'params': {}, 'wall_s': 1.0, 'summary': summary}


def test_tables_from_draw_records(capsys):
    records = [_record(0, [11.0, 12.0, 14.0], [10.0, 12.0, 13.0], [100, 200, 300]),
               _record(1, [9.0, 10.0, 11.0], [10.0, 11.0, 12.0], [300, 200, 100])]
    row = od.draw_row(records[0])
    assert row['node'] == pytest.approx((1100 + 2400 + 4200) / 600)
    assert row['paired'].mean == pytest.approx(row['node'] - row['ls_c'])
    assert row['chosen'] == '30 / 3.0 / 64:64:0.01'
    od.print_tables('test', records)
    out = capsys.readouterr().out
    assert 'node wins 1 of 2 draws' in out
    assert "against LS_C on the node's window: mean -1.9% ([" in out   # (= LS_C here)
    assert '| 1 | 9.67 | 10.67 | 21.33 | 10.67 | 30 / 3.0 / 64:64:0.01 | -1.00' in out
