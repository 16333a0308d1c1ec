"""`aioc-bags`: generate the bundled basketball bags, import text demonstrations, inspect bags.

    aioc-bags generate [--out bags/] [--seed 0]   bags/basketball_train/ and basketball_test/
    aioc-bags simulate OUT [--operator NAME] [--seed 0] [--n-sequences 46]
                                                  another operator model's train/test bags
    aioc-bags import FILE.txt OUT_BAG [--rate 60] [--force]
    aioc-bags import FILE.txt OUT --split N         OUT/basketball_train (first N sequences)
                                                  and OUT/basketball_test (the rest)
    aioc-bags export BAG [BAG ...] FILE.txt        the bags' sequences, in order, as one text file
    aioc-bags navigation OUT --tasks N --obstacles K --seed S   OUT/navigation_train/, _test/
    aioc-bags upgrade OLD_BAG NEW_BAG [--force]    unstamped /game/state -> stamped /game/presence
    aioc-bags info BAG

Errors (missing or malformed input) print one line and exit with status 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

N_TRAIN = 23  # the paper: first 23 sequences train, the remaining 23 test


def _write_split(out: Path, sequences, n_train: int) -> None:
    """OUT/basketball_train (first n_train sequences) and OUT/basketball_test (the rest): the
    layout `aioc-camera --bag-dir OUT` and the bundled bags use."""
    from aioc_ros.data.bags import write_sequences

    # Regenerating replaces the bags (deterministic given the seed), atomically.
    for name, part in (('basketball_train', sequences[:n_train]),
                       ('basketball_test', sequences[n_train:])):
        path = write_sequences(out / name, part, overwrite=True)
        frames = sum(len(s) for s in part)
        print(f'{path}: {len(part)} sequences, {frames} frames')


def _generate(args) -> int:
    from aioc_ros.data.basketball import simulate_dataset

    sequences = simulate_dataset(n_sequences=args.n_sequences, seed=args.seed)
    _write_split(Path(args.out), sequences, args.n_sequences // 2)
    return 0


def _simulate(args) -> int:
    from aioc_ros.data.operators import get_operator

    model = get_operator(args.operator)   # ValueError listing the names
    if args.n_sequences < 2:
        raise ValueError(f'--n-sequences: at least 2 (one to train, one to test), '
                         f'got {args.n_sequences}')
    print(f'operator {model.name}: {model.description}')
    _write_split(Path(args.out), model.simulate(args.n_sequences, args.seed),
                 args.n_sequences // 2)
    return 0


def _import(args) -> int:
    from aioc_ros.data.text_import import read_text, text_to_bag

    if args.split is not None:
        # One text file of a user's demonstrations -> the train/test pair every command reads.
        out = Path(args.bag)
        targets = [out / 'basketball_train', out / 'basketball_test']
        existing = [str(t) for t in targets if t.exists()]
        if existing and not args.force:
            raise FileExistsError(f'{", ".join(existing)}: exists already (use --force)')
        sequences = read_text(args.file, rate_hz=args.rate)
        n = args.split
        if not 1 <= n < len(sequences):
            raise ValueError(f'{args.file}: --split {n} needs 1 <= N < {len(sequences)} (the '
                             f'file has {len(sequences)} sequences; at least one must be left '
                             f'to test)')
        _write_split(out, sequences, n)
        return 0
    sequences = text_to_bag(args.file, args.bag, rate_hz=args.rate, overwrite=args.force)
    frames = sum(len(s) for s in sequences)
    print(f'{args.bag}: {len(sequences)} sequences, {frames} frames from {args.file}')
    return 0


def _export(args) -> int:
    from aioc_ros.data.bags import read_sequences
    from aioc_ros.data.text_import import write_text

    # The inverse of import: simulated or recorded bags in the text layout a user's data comes
    # in, so that a held-out data set can take the user's path (export, then import --split).
    out = Path(args.file)
    if out.exists() and not args.force:
        raise FileExistsError(f'{out}: exists already (use --force)')
    sequences = [s for bag in args.bags for s in read_sequences(bag)]
    write_text(out, sequences)
    print(f'{out}: {len(sequences)} sequences, {sum(len(s) for s in sequences)} frames from '
          f'{len(args.bags)} bag(s)')
    return 0


def _navigation(args) -> int:
    from aioc_ros.data.navigation_bags import generate_navigation_bags, read_navigation_bag
    from aioc_ros.tasks.navigation import map_geometry

    geometry = map_geometry(args.size, args.resolution, (args.origin_x, args.origin_y))
    paths = generate_navigation_bags(args.out, args.tasks, args.obstacles, args.seed,
                                     size=args.size, p_demonstrator=args.p_demonstrator,
                                     p_learner=args.p_learner, epsilon=args.epsilon,
                                     rate_hz=args.rate, geometry=geometry)
    for path in paths:
        bag = read_navigation_bag(path)       # what was written reads back, sidecar and all
        placed = sum(int(t.obstacles.sum()) for t in bag.tasks) / len(bag.tasks)
        print(f'{path}: {len(bag.sequences)} tasks, {sum(len(s) for s in bag.sequences)} poses, '
              f'{placed:.1f} learner-only obstacles per task')
    return 0


def _upgrade(args) -> int:
    from aioc_ros.data.bags import bag_info, upgrade_bag

    path = upgrade_bag(args.old, args.new, overwrite=args.force)
    counts = {t.topic: t.count for t in bag_info(path).topics}
    print(f'{path}: {counts.get("/game/presence", 0)} stamped game states, '
          f'{sum(counts.values())} messages')
    return 0


def _info(args) -> int:
    from aioc_ros.data.bags import bag_info, read_sequences

    info = bag_info(args.bag)
    print(f'path:      {info.path}')
    print(f'storage:   {info.storage}, {info.size_bytes / 1e6:.2f} MB')
    print(f'duration:  {info.duration_s:.3f} s  (start {info.start_ns} ns)')
    print(f'messages:  {info.message_count}')
    for t in info.topics:
        print(f'  {t.topic:<28} {t.msgtype:<34} {t.count}')
    if any(t.topic == '/demonstrator/pose' for t in info.topics):
        from aioc_ros.data.navigation_bags import read_navigation_bag
        bag = read_navigation_bag(args.bag)
        lengths = [len(s) for s in bag.sequences]
        print(f'tasks:     {len(lengths)}, poses {sum(lengths)}, {bag.task.size} x '
              f'{bag.task.size} grid, {bag.sequences[0].rate_hz:g} steps/s, sidecar '
              f'{"yes" if bag.tasks is not None else "no"}')
        return 0
    try:
        sequences = read_sequences(args.bag)
    except ValueError:
        return 0  # not a camera-demonstration bag: the summary above is all there is
    lengths = [len(s) for s in sequences]
    print(f'sequences: {len(sequences)}, frames {sum(lengths)} '
          f'(length mean {sum(lengths) / len(lengths):.1f}, min {min(lengths)}, '
          f'max {max(lengths)}), rate {sequences[0].rate_hz:g} Hz')
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='aioc-bags', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    g = sub.add_parser('generate', help='simulate the 46 basketball sequences and write the '
                                        'train/test bags (synthetic stand-in data)')
    g.add_argument('--out', default='bags', help='output directory (default: bags)')
    g.add_argument('--seed', type=int, default=0)
    g.add_argument('--n-sequences', type=int, default=2 * N_TRAIN,
                   help='first half train, second half test (default: 46)')
    g.set_defaults(func=_generate)
    from aioc_ros.data.operators import operator_names
    m = sub.add_parser('simulate', help='simulate another operator/game model (docs/bags.md) '
                                        'and write OUT/basketball_train and OUT/basketball_test')
    m.add_argument('out', help='output directory')
    m.add_argument('--operator', default='bundled',
                   help=f'operator model: {", ".join(operator_names())} (default: bundled)')
    m.add_argument('--seed', type=int, default=0)
    m.add_argument('--n-sequences', type=int, default=2 * N_TRAIN,
                   help='first half train, second half test (default: 46)')
    m.set_defaults(func=_simulate)
    i = sub.add_parser('import', help='convert a text demonstration file to a bag')
    i.add_argument('file', help='text file: header row, then frame, pan_deg, features...')
    i.add_argument('bag', help='output bag directory (must not exist unless --force); with '
                               '--split, the folder of basketball_train/ and basketball_test/')
    i.add_argument('--split', type=int, default=None, metavar='N',
                   help='the first N sequences of the file train, the rest test (in file '
                        'order: the later sequences judge what was learned on the earlier)')
    i.add_argument('--rate', type=float, default=60.0, help='frame rate in Hz (default: 60)')
    i.add_argument('--force', action='store_true', help='replace an existing output bag')
    i.set_defaults(func=_import)
    e = sub.add_parser('export', help='write camera-demonstration bags as one text file '
                                      '(the layout import reads)')
    e.add_argument('bags', nargs='+', metavar='BAG', help='bags to export, in this order')
    e.add_argument('file', help='output text file')
    e.add_argument('--force', action='store_true', help='replace an existing output file')
    e.set_defaults(func=_export)
    v = sub.add_parser('navigation', help='draw grid navigation tasks (Figure 4) and write '
                                          'the navigation train/test bags')
    v.add_argument('out', help='output directory (navigation_train/ and navigation_test/)')
    v.add_argument('--tasks', type=int, default=100, help='tasks per bag (default: 100)')
    v.add_argument('--obstacles', type=int, default=40,
                   help='learner-only obstacles per task (default: 40)')
    v.add_argument('--seed', type=int, default=0)
    v.add_argument('--size', type=int, default=9, help='N of the N x N grid (default: 9)')
    v.add_argument('--p-demonstrator', type=float, default=1.0,
                   help="demonstrator's matching probability p_m (default: 1)")
    v.add_argument('--p-learner', type=float, default=1.0,
                   help="learner's matching probability p_m (default: 1)")
    v.add_argument('--epsilon', type=float, default=1.0, help='cost noise (default: 1)')
    v.add_argument('--rate', type=float, default=10.0, help='steps per second (default: 10)')
    v.add_argument('--resolution', type=float, default=1.0, help='m per cell (default: 1)')
    v.add_argument('--origin-x', type=float, default=0.0)
    v.add_argument('--origin-y', type=float, default=0.0)
    v.set_defaults(func=_navigation)
    u = sub.add_parser('upgrade', help='copy a camera bag with its unstamped /game/state '
                                       'as stamped /game/presence (joined by stamp)')
    u.add_argument('old', help='bag with /game/state (std_msgs/Float64MultiArray)')
    u.add_argument('new', help='output bag directory')
    u.add_argument('--force', action='store_true', help='replace an existing output bag')
    u.set_defaults(func=_upgrade)
    n = sub.add_parser('info', help='summarise a bag')
    n.add_argument('bag')
    n.set_defaults(func=_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:  # BagError and TextFormatError are ValueErrors
        print(f'aioc-bags {args.command}: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
