"""The per-operator table of aioc-camera runs (aioc_ros.experiments.operator_table)."""
import csv

from aioc_ros.experiments.operator_table import main, operator_tables


def _summary(path, rows):
    path.mkdir()
    with open(path / 'summary.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=['variant', 'method', 'squared_deg2', 'params'])
        w.writeheader()
        w.writerows(rows)


def test_table_marks_the_best_per_camera_and_lists_settings(tmp_path, capsys):
    _summary(tmp_path / 'a', [
        dict(variant='same', method='LS', squared_deg2='30', params='window=1 ridge=0'),
        dict(variant='same', method='Adv_SL', squared_deg2='20', params='window=15 bound=10'),
        dict(variant='slow', method='Adv_SL', squared_deg2='25', params='window=1 bound=3'),
        dict(variant='slow', method='LS_C', squared_deg2='24', params='window=1 ridge=0')])
    text = operator_tables({'op': tmp_path / 'a'})
    assert '| method | same | slow | settings (same) |' in text
    assert '| LS | 30.00 | (= LS_C) | window=1 ridge=0 |' in text
    assert '| Adv_SL | **20.00** | 25.00 | window=15 bound=10 |' in text
    assert '| LS_C | - | **24.00** |  |' in text
    assert main([f'op={tmp_path / "a"}']) == 0 and '**op**' in capsys.readouterr().out
    assert main([f'op={tmp_path / "missing"}']) == 2
    assert 'no summary' in capsys.readouterr().err
    assert main(['nonsense']) == 2
