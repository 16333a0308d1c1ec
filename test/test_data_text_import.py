"""Text importer: happy path, each malformed case names file and line, nothing left behind."""
import numpy as np
import pytest

from aioc_ros.data.bags import read_sequences
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.data.cli import main as cli_main
from aioc_ros.data.text_import import TextFormatError, read_text, text_to_bag, write_text

GOOD = """frame pan_deg a b c
0 -10.5 0.1 0.2 0.3
1 -10.0 0.1 0.2 0.3
2 -9.0 0.0 0.3 0.3
10 5 1 0 0
11 6 1 0 0
"""


def test_happy_path_splits_on_frame_jumps(tmp_path):
    src = tmp_path / 'demo.txt'
    src.write_text(GOOD)
    seqs = read_text(src)
    assert [s.name for s in seqs] == ['demo_000', 'demo_001']
    assert [len(s) for s in seqs] == [3, 2]
    np.testing.assert_array_equal(seqs[0].pan_deg, [-10.5, -10.0, -9.0])
    np.testing.assert_array_equal(seqs[1].game_state, [[1, 0, 0], [1, 0, 0]])
    assert seqs[0].rate_hz == 60.0


def test_comma_separated_comments_and_blank_lines(tmp_path):
    src = tmp_path / 'c.csv'
    src.write_text('# exported\nframe,pan,x0\n\n0, 1.5, 0.25\n1,2,0.5\n')
    (s,) = read_text(src, rate_hz=30.0)
    np.testing.assert_array_equal(s.pan_deg, [1.5, 2.0])
    assert s.rate_hz == 30.0


def test_text_and_bag_round_trip(tmp_path):
    seqs = simulate_dataset(n_sequences=2, seed=3, mean_length=310, min_length=300,
                            max_length=320)
    txt = write_text(tmp_path / 'game.txt', seqs)
    back = read_text(txt, name_prefix='seq')
    for a, b in zip(seqs, back):
        np.testing.assert_array_equal(a.pan_deg, b.pan_deg)
        np.testing.assert_array_equal(a.game_state, b.game_state)
    imported = text_to_bag(txt, tmp_path / 'bag')
    from_bag = read_sequences(tmp_path / 'bag')
    assert [s.name for s in from_bag] == ['game_000', 'game_001'] == [s.name for s in imported]
    np.testing.assert_allclose(from_bag[1].pan_deg, seqs[1].pan_deg, atol=1e-12, rtol=0)


@pytest.mark.parametrize('text, line, message', [
    ('', None, 'empty file'),
    ('\n# only a comment\n', None, 'empty file'),
    ('frame pan a\n', None, 'no frames'),
    ('0 1.0 0.5\n1 2.0 0.5\n', 1, 'header'),
    ('frame pan\n0 1\n', 1, 'at least 3 columns'),
    ('frame pan a b\n0 1 0.1 0.2\n1 2 0.1\n', 3, 'expected 4 columns'),
    ('frame pan a\n0 1 0.1\n1 2 0.1 0.3\n', 3, 'expected 3 columns'),
    ('frame pan a\n0 1 0.1\n1 two 0.1\n', 3, "'two' is not a finite number"),
    ('frame pan a\n0 1 nan\n', 2, 'not a finite number'),
    ('frame pan a\n0 1 0\n1.5 1 0\n', 3, 'not an integer'),
    ('frame pan a\n0 1 0\n1 30.5 0\n', 3, 'outside'),
    ('frame pan a\n# c\n0 -31 0\n', 3, 'outside'),
])
def test_malformed_input_names_file_and_line(tmp_path, text, line, message):
    src = tmp_path / 'bad.txt'
    src.write_text(text)
    with pytest.raises(TextFormatError, match=message) as e:
        read_text(src)
    assert e.value.line == line
    assert str(e.value).startswith(f'{src}:{line}:' if line else f'{src}:')
    with pytest.raises(TextFormatError):
        text_to_bag(src, tmp_path / 'out')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bad.txt']  # no output left behind


def test_not_text_and_missing_file(tmp_path):
    src = tmp_path / 'bin.txt'
    src.write_bytes(b'frame pan a\n\xff\xfe\x00\n')
    with pytest.raises(TextFormatError, match='UTF-8'):
        read_text(src)
    with pytest.raises(FileNotFoundError):
        read_text(tmp_path / 'missing.txt')


def test_cli_import_and_info(tmp_path, capsys):
    src = tmp_path / 'demo.txt'
    src.write_text(GOOD)
    assert cli_main(['import', str(src), str(tmp_path / 'bag')]) == 0
    assert cli_main(['import', str(src), str(tmp_path / 'bag')]) == 2  # exists, no --force
    assert 'exists already' in capsys.readouterr().err
    assert cli_main(['import', str(src), str(tmp_path / 'bag'), '--force']) == 0
    assert cli_main(['info', str(tmp_path / 'bag')]) == 0
    out = capsys.readouterr().out
    assert 'sequences: 2, frames 5' in out and '/game/presence' in out
    (tmp_path / 'bad.txt').write_text('frame pan a\n0 x 1\n')
    assert cli_main(['import', str(tmp_path / 'bad.txt'), str(tmp_path / 'bag2')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and f'{tmp_path / "bad.txt"}:2:' in err
    assert not (tmp_path / 'bag2').exists()
    assert cli_main(['info', str(tmp_path / 'nope')]) == 2


def test_cli_generate(tmp_path, capsys):
    assert cli_main(['generate', '--out', str(tmp_path), '--n-sequences', '4', '--seed', '1']) == 0
    train = read_sequences(tmp_path / 'basketball_train')
    test = read_sequences(tmp_path / 'basketball_test')
    assert [s.name for s in train + test] == ['seq_000', 'seq_001', 'seq_002', 'seq_003']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['basketball_test', 'basketball_train']


def test_cli_import_split_writes_train_and_test_bags(tmp_path, capsys):
    from aioc_ros.data.basketball import simulate_dataset
    from aioc_ros.data.text_import import write_text
    seqs = simulate_dataset(5, seed=4, mean_length=60, min_length=50, max_length=70)
    src = write_text(tmp_path / 'games.txt', seqs)
    out = tmp_path / 'mine'
    assert cli_main(['import', str(src), str(out), '--split', '3']) == 0
    train = read_sequences(out / 'basketball_train')
    test = read_sequences(out / 'basketball_test')
    assert [s.name for s in train] == ['games_000', 'games_001', 'games_002']
    assert [s.name for s in test] == ['games_003', 'games_004']
    np.testing.assert_allclose(test[1].pan_deg, seqs[4].pan_deg, atol=1e-12)
    assert cli_main(['import', str(src), str(out), '--split', '3']) == 2     # exists
    assert 'exists already' in capsys.readouterr().err
    for bad in ('0', '5'):
        assert cli_main(['import', str(src), str(tmp_path / 'x'), '--split', bad]) == 2
        assert 'needs 1 <= N < 5 (the file has 5 sequences' in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()
    assert cli_main(['import', str(src), str(out), '--split', '4', '--force']) == 0
    assert len(read_sequences(out / 'basketball_test')) == 1
