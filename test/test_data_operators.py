"""The operator/game models: the bundled one reproduces the bundled data, the others differ."""
import numpy as np
import pytest

from aioc_ros.data.basketball import GameParams, OperatorParams, simulate_dataset
from aioc_ros.data.bags import read_sequences
from aioc_ros.data.cli import main as cli_main
from aioc_ros.data.operators import OPERATORS, get_operator, operator_names


def test_bundled_is_the_default_simulator():
    m = get_operator('bundled')
    assert m.game == GameParams() and m.operator == OperatorParams()
    a, b = m.simulate(2, seed=3), simulate_dataset(2, seed=3)
    assert all(np.array_equal(x.pan_deg, y.pan_deg) for x, y in zip(a, b))


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match='known: bundled, ball_watcher, anticipator, held_out, zone_smooth, '
                                         'press_overshoot'):
        get_operator('nobody')
    assert operator_names()[0] == 'bundled' and len(operator_names()) >= 3


@pytest.mark.parametrize('name', [n for n in OPERATORS if n != 'bundled'])
def test_other_models_differ_in_operator_and_game(name):
    m = get_operator(name)
    base = get_operator('bundled')
    assert m.operator.lag_s != base.operator.lag_s
    # A different dead band, or none (a continuous operator).
    assert getattr(m.operator, 'dead_band_deg', None) != base.operator.dead_band_deg
    assert m.operator.ball_weight != base.operator.ball_weight      # what it follows
    assert m.game.false_positive_rate != base.game.false_positive_rate
    assert m.game.miss_start_prob != base.game.miss_start_prob
    seqs = m.simulate(3, seed=0)
    ref = base.simulate(3, seed=0)
    for s, r in zip(seqs, ref):
        assert len(s) == len(r) and s.game_state.shape == (len(s), 14)
        assert np.all(np.abs(s.pan_deg) <= 30) and np.all(np.isfinite(s.game_state))
        assert not np.allclose(s.pan_deg, r.pan_deg)


def _possession_changes(game, seconds: float, seed: int) -> tuple:
    """(possession changes, players) in `seconds` of `game` at 60 Hz."""
    sim = game.new_game(np.random.default_rng(seed), 1 / 60)
    changes, offence = 0, sim.offence
    for _ in range(int(seconds * 60)):
        sim.step()
        changes += sim.offence != offence
        offence = sim.offence
    return changes, sim.pos.shape[0]


def test_games_differ_in_kind():
    # The zone game keeps the ball at one end for long, the press swings it end to end, with
    # four players a side.
    zone, n_zone = _possession_changes(get_operator('zone_smooth').game, 240, 0)
    bundled, n_bundled = _possession_changes(GameParams(), 240, 0)
    press, n_press = _possession_changes(get_operator('press_overshoot').game, 240, 0)
    assert zone < bundled < press
    assert n_zone == n_bundled == 10 and n_press == 8
    x_sum = np.mean([s.game_state.sum(axis=1).mean()
                     for s in get_operator('press_overshoot').simulate(3)])
    assert 0.6 < x_sum < 0.9                      # 8 players (and false positives) / 10


def test_zone_defence_holds_its_end():
    # In the half court every defender stands within the zone's few metres of its basket.
    sim = get_operator('zone_smooth').game.new_game(np.random.default_rng(1), 1 / 60)
    seen = 0
    for _ in range(60 * 60):
        sim.step()
        if sim.phase == 'halfcourt' and sim.phase_time > 3.0:
            dfn = sim._team_idx(1 - sim.offence)
            basket = 28.0 - 1.6 if sim.offence == 0 else 1.6
            assert np.all(np.abs(sim.pos[dfn, 0] - basket) < 10.0)
            seen += 1
    assert seen > 600


def _step_response(operator) -> np.ndarray:
    """The operator's pan after the target jumps from 0 to 20 deg, without noise."""
    from dataclasses import replace
    quiet = replace(operator, offset_sd_deg=0.0, jitter_sd_deg=0.0)
    return quiet.pan(np.r_[np.zeros(30), np.full(270, 20.0)], np.random.default_rng(0))


def test_operator_styles():
    smooth = _step_response(get_operator('zone_smooth').operator)
    over = _step_response(get_operator('press_overshoot').operator)
    bundled = _step_response(OperatorParams())
    # Smooth: starts late, never overshoots, never stops short of the target for long.
    assert np.all(np.diff(smooth) >= -1e-12) and smooth.max() <= 20.0 + 1e-9
    assert smooth[30 + 25] < 0.5 and abs(smooth[-1] - 20.0) < 0.5
    # Overshoot: swings past the target (more than 20%) and comes back to it.
    assert over.max() > 24.0 and abs(over[-1] - 20.0) < 3.0
    # The bundled operator stops near the target (its braking rule): far less past it.
    assert bundled.max() - 20.0 < (over.max() - 20.0) / 4


def test_models_move_differently():
    # The ball watcher corrects often (fewer still frames), the anticipator rarely.
    still = {}
    for name in ('bundled', 'ball_watcher', 'anticipator'):
        v = np.concatenate([s.pan_velocity_deg[1:] for s in get_operator(name).simulate(6)])
        still[name] = np.mean(np.abs(v) < 0.5)
    assert still['ball_watcher'] < still['bundled'] < still['anticipator']


def test_cli_simulate(tmp_path, capsys):
    assert cli_main(['simulate', str(tmp_path), '--operator', 'anticipator',
                     '--n-sequences', '4', '--seed', '2']) == 0
    train = read_sequences(tmp_path / 'basketball_train')
    test = read_sequences(tmp_path / 'basketball_test')
    want = get_operator('anticipator').simulate(4, seed=2)
    assert [s.name for s in train + test] == [s.name for s in want]
    assert np.allclose(test[0].pan_deg, want[2].pan_deg)
    assert cli_main(['simulate', str(tmp_path / 'x'), '--operator', 'nobody']) == 2
    err = capsys.readouterr().err
    assert 'unknown operator model' in err and 'ball_watcher' in err
    assert not (tmp_path / 'x').exists()


def test_cli_export_import_round_trip(tmp_path, capsys):
    # simulate -> export (one text file) -> import --split: the path a user's data takes.
    assert cli_main(['simulate', str(tmp_path / 'sim'), '--operator', 'held_out',
                     '--n-sequences', '4', '--seed', '1']) == 0
    text = tmp_path / 'held_out.txt'
    assert cli_main(['export', str(tmp_path / 'sim' / 'basketball_train'),
                     str(tmp_path / 'sim' / 'basketball_test'), str(text)]) == 0
    assert cli_main(['export', str(tmp_path / 'sim' / 'basketball_train'), str(text)]) == 2
    assert 'exists already' in capsys.readouterr().err
    assert cli_main(['import', str(text), str(tmp_path / 'mine'), '--split', '3']) == 0
    want = get_operator('held_out').simulate(4, seed=1)
    got = (read_sequences(tmp_path / 'mine' / 'basketball_train')
           + read_sequences(tmp_path / 'mine' / 'basketball_test'))
    assert [len(s) for s in got] == [len(s) for s in want] and len(got[3:]) == 1
    for g, w in zip(got, want):
        # (bags store the pan in radians: equal to rounding)
        assert np.allclose(g.pan_deg, w.pan_deg, rtol=0, atol=1e-9)
        assert np.array_equal(g.game_state, w.game_state)
