"""Camera data nobody has seen, through the user's path: the node against the paper's baselines
and offline AIOC with validated settings, one table over several operator models.

For each operator model (``aioc_ros/data/operators.py``; by default the three written before
any method ran on them and never used to choose anything: ``zone_smooth``, ``press_overshoot``
and ``held_out``), this

1. simulates 23 + 23 sequences (``--n-sequences``, ``--seed``) and writes them as **one text
   file** in the layout a user's data comes in (``aioc_ros/data/text_import.py``);
2. imports it with ``aioc-bags import FILE OUT --split 23`` (a subprocess, as a user runs it)
   and checks that the bags hold the generated data (X exact, the pan to 1e-9 deg);
3. runs the main job on the pair: ``python -m aioc_ros.experiments.replay --train-bag ..
   --test-bag ..`` (what ``bash run.sh --train-bag .. --test-bag ..`` runs: the node through DDS
   with its defaults, ``--dds``) and the same with ``--offline``; each reports the node, LS_C
   and LS_MI on X_t and LS_C on the node's window;
4. runs offline ``aioc-camera``'s Adv_SL and MMP_SL (and LS_C) on the same bags, each with the
   settings ``aioc-camera`` chooses by validation on the training sequences (its defaults, or
   ``--camera-args``), same camera; the same code as ``aioc-camera --bag-dir OUT --variants
   same``, without the methods the table does not need.

Then one table, per model and node run (DDS, offline): the losses (deg^2 per test frame) and
the ratios against the bars: the node at least 10% below LS_C and LS_MI on X_t, and within 15%
of offline Adv_SL. Written to ``OUT/table.md`` and ``OUT/table.csv``; every step's files stay in
``OUT/MODEL/`` (``data/``, ``bags/``, ``offline/``, ``dds/``, ``camera.json``, logs). Nothing is
tuned: the node runs with its defaults (``-p NAME:=VALUE`` exists to measure something else).

Offline Adv_SL and MMP_SL are scored as in ``aioc-camera``: the expected loss under the
learner's state marginals, planned over each whole test sequence; the node and LS_C / LS_MI are
causal and scored on the pan they execute.

Run times on 2 shared cores: a DDS run about 4-5 min, an offline run 1-2 min, the validated
offline planners (three blocks, 60 LP rounds: 15 + 1 Adv_SL fits and as many MMP_SL fits)
about 15-30 min per model; ``--camera-args "--split forward --folds 1 --adv-iter 30
--mmp-iter 30"`` takes about a third of that.

    nice -n 10 python benchmarks/foreign_operators.py                   # everything, defaults
    python benchmarks/foreign_operators.py --models held_out --no-dds   # offline parts only
    python benchmarks/foreign_operators.py --reuse                      # keep finished steps
    python benchmarks/foreign_operators.py --table-only                 # reprint the table
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_MODELS = ('zone_smooth', 'press_overshoot', 'held_out')
NODE = 'Adv_SL (online node)'
CAMERA_METHODS = ('LS_C', 'MMP_SL', 'Adv_SL')
BAR_BASELINES = 0.10        # the node at least 10% below LS_C and LS_MI on X_t
BAR_ADV_SL = 0.15           # and within 15% of offline Adv_SL


def _load() -> str:
    try:
        return '/'.join(f'{x:.1f}' for x in os.getloadavg())
    except OSError:
        return '?'


def _log(*parts) -> None:
    print(*parts, flush=True)


# -- 1 + 2: the data, through the text layout ------------------------------------------------

def make_data(model: str, seed: int, n_sequences: int, split: int, folder: Path) -> dict:
    """Simulate, write one text file, import it with ``aioc-bags import FILE OUT --split N``,
    check the bags against what was simulated. Returns the record (also ``data.json``)."""
    from aioc_ros.data.bags import read_sequences
    from aioc_ros.data.operators import get_operator
    from aioc_ros.data.text_import import write_text
    m = get_operator(model)
    if not 1 <= split < n_sequences:
        raise ValueError(f'--split {split}: needs 1 <= N < --n-sequences ({n_sequences})')
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    sequences = m.simulate(n_sequences, seed)
    text = write_text(folder / f'{model}.txt', sequences)
    bags = folder / 'bags'
    cmd = [sys.executable, '-m', 'aioc_ros.data.cli', 'import', str(text), str(bags),
           '--split', str(split), '--force']
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    (folder / 'import.log').write_text(run.stdout + run.stderr)
    if run.returncode != 0:
        raise RuntimeError(f'aioc-bags import failed ({run.returncode}): {run.stderr.strip()}')
    got = read_sequences(bags / 'basketball_train') + read_sequences(bags / 'basketball_test')
    problems = []
    if len(got) != len(sequences):
        problems.append(f'{len(got)} sequences imported, {len(sequences)} simulated')
    for g, s in zip(got, sequences):
        if g.game_state.shape != s.game_state.shape or not np.array_equal(g.game_state,
                                                                         s.game_state):
            problems.append(f'{g.name}: X differs from the simulated {s.name}')
        elif np.max(np.abs(g.pan_deg - s.pan_deg)) > 1e-9:
            problems.append(f'{g.name}: pan differs from the simulated {s.name}')
    if problems:
        raise RuntimeError('imported bags do not hold the generated data: '
                           + '; '.join(problems[:3]))
    record = {'model': model, 'description': m.description, 'seed': seed,
              'sequences': len(sequences), 'train': split, 'test': len(sequences) - split,
              'frames': int(sum(len(s) for s in sequences)),
              'train_frames': int(sum(len(s) for s in sequences[:split])), 'text': str(text),
              'train_bag': str(bags / 'basketball_train'),
              'test_bag': str(bags / 'basketball_test'), 'wall_s': time.monotonic() - t0}
    (folder / 'data.json').write_text(json.dumps(record, indent=1))
    return record


# -- 3: the main job --------------------------------------------------------------------------

def run_main_job(data: dict, folder: Path, *, dds: bool, domain_id: int,
                 params: Sequence[str] = ()) -> dict:
    """``python -m aioc_ros.experiments.replay --train-bag .. --test-bag ..`` (``--offline``
    unless ``dds``) in a subprocess; its ``summary.json`` with the wall time and exit status."""
    folder.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, '-m', 'aioc_ros.experiments.replay', '--train-bag',
           data['train_bag'], '--test-bag', data['test_bag'], '--out', str(folder)]
    cmd += ['--domain-id', str(domain_id)] if dds else ['--offline']
    for p in params:
        cmd += ['-p', p]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    summary = folder / 'summary.json'
    summary.unlink(missing_ok=True)
    t0 = time.monotonic()
    with open(folder.with_suffix('.log'), 'w') as log:
        log.write(' '.join(shlex.quote(c) for c in cmd) + '\n')
        log.flush()
        rc = subprocess.call(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    wall = time.monotonic() - t0
    if rc != 0 or not summary.is_file():
        lines = folder.with_suffix('.log').read_text().strip().splitlines()
        return {'error': f'exit status {rc}: {failure_reason(lines[-1] if lines else "")}',
                'wall_s': wall, 'command': cmd}
    return {'summary': json.loads(summary.read_text()), 'wall_s': wall, 'command': cmd,
            'load_after': _load(),
            'training': training_received(folder.with_suffix('.log').read_text())}


def training_received(log: str) -> Optional[dict]:
    """What the node learned from, from the main job's log line ``[replay] training: N
    demonstrations, U updates, F frames``: through DDS, frames lost on the way show here."""
    import re
    m = re.search(r'training: (\d+) demonstrations, (?:one update|(\d+) updates)'
                  r'(?:, (\d+) frames)?', log)
    if m is None:
        return None
    return {'demonstrations': int(m.group(1)),
            'frames': int(m.group(3)) if m.group(3) else None}


def failure_reason(line: str) -> str:
    """The last line of a failed main job, shortened: for a training phase that did not
    finish, what the node had received and learned (from its ``/diagnostics``)."""
    import ast
    head, sep, rest = line.partition('training did not finish: ')
    if sep:
        try:
            d = ast.literal_eval(rest)
        except (ValueError, SyntaxError):
            d = None
        if isinstance(d, dict):
            keys = ('frames_accepted', 'demonstrations', 'demonstrations_used', 'updates',
                    'pending_updates', 'rejected_total')
            return 'training did not finish: ' + ', '.join(
                f'{k} {d[k]}' for k in keys if k in d)
    return line[:300]


# -- 4: offline aioc-camera with validated settings -------------------------------------------

def run_camera(data: dict, folder: Path, camera_args: Sequence[str] = (),
               methods: Sequence[str] = CAMERA_METHODS) -> dict:
    """``aioc-camera --bag-dir BAGS --variants same CAMERA_ARGS``'s selection and test of
    ``methods``: per method the chosen settings, their validation loss, the test loss (deg^2 per
    frame) and the seconds it took."""
    from aioc_ros.experiments import camera as cx
    from aioc_ros.online.validation import format_params
    bag_dir = Path(data['train_bag']).parent
    args = cx.build_parser().parse_args(['--bag-dir', str(bag_dir), '--out', str(folder),
                                         '--variants', 'same', '--no-progress',
                                         *camera_args])
    cfg = cx.config_from_args(args)
    cfg.log = lambda *a: None
    train, test = cx.load_sequences(cfg)
    emb = cx.get_embodiment('same', cfg)
    out = {'camera_args': list(camera_args), 'select': cfg.select,
           'protocol': f'{cfg.split}, {cfg.folds} folds, {cfg.rule} rule'
                       if cfg.select else 'fixed settings', 'methods': {}}
    for m in methods:
        t0 = time.monotonic()
        if cfg.select:
            sel = cx.select_params(m, train, emb, cfg)
            params, val = sel.chosen, float(sel.loss)
        else:
            params, val = cx.default_params(m, cfg), float('nan')
        r, _ = cx.run_method(m, train, test, emb, params, cfg)
        loss = cx.ratio_ci(r.squared, 0)[0]
        out['methods'][m] = {'squared': loss, 'params': format_params(params),
                             'validation': val, 'wall_s': time.monotonic() - t0}
        _log(f'    aioc-camera {m}: {format_params(params)}, test {loss:.2f} deg^2 '
             f'({time.monotonic() - t0:.0f} s, load {_load()})')
    return out


# -- the table ---------------------------------------------------------------------------------

def _number(value) -> Optional[float]:
    """A setting as a float (``/diagnostics`` carries strings, offline runs numbers)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def chosen(settings: dict) -> str:
    """The node's settings as K / C / forecast, and on how many demonstrations it chose."""
    f = settings.get('settings/forecast', '?')
    if f == 'ridge' and 'settings/forecast/lags' in settings:
        ridge = _number(settings.get('settings/forecast/ridge'))
        f = (f"ridge {str(settings['settings/forecast/lags']).split()[-1]}:"
             f"{settings.get('settings/forecast/advect', '?')}:"
             f"{'?' if ridge is None else format(ridge, 'g')}")
    n = settings.get('selection/demonstrations', '?')
    extra = ''
    losses = sorted(v for v in (_number(x) for k, x in settings.items()
                                if k.startswith('selection/loss/')) if v is not None)
    margin = _number(settings.get('selection/margin'))
    if margin is not None:
        # The node's own: the runner-up's validation loss / the chosen one's - 1.
        extra += (f", runner-up {settings.get('selection/runner_up', '?')} "
                  f"+{100 * margin:.1f}%")
    elif len(losses) > 1:
        # How far ahead of the runner-up the choice validated (a small margin is a coin flip).
        extra += f', runner-up +{100 * (losses[1] / losses[0] - 1):.1f}%'
    limited = _number(settings.get('selection/fits_time_limited'))
    if limited:
        extra += f', {limited:g} fits time-limited'
    window, bound = (_number(settings.get(k)) for k in ('settings/game_state_window',
                                                         'settings/lp_bound'))
    return (f"{'?' if window is None else format(window, 'g')} / "
            f"{'?' if bound is None else format(bound, 'g')} / {f} (on {n}{extra})")


def _window_key(summary: dict) -> Optional[str]:
    keys = [k for k in summary if k.startswith('LS_C (window')]
    return keys[0] if keys else None


def table_rows(results: dict) -> list:
    """One row per model and node run: losses, ratios and whether each bar is met."""
    rows = []
    for model, r in results.items():
        cam = r.get('camera', {}).get('methods', {})
        adv = cam.get('Adv_SL', {}).get('squared', float('nan'))
        mmp = cam.get('MMP_SL', {}).get('squared', float('nan'))
        ls_cam = cam.get('LS_C', {}).get('squared', float('nan'))
        for run in ('dds', 'offline'):
            job = r.get(run)
            if job is None:
                continue
            row = {'model': model, 'run': 'DDS' if run == 'dds' else 'offline',
                   'wall_s': job.get('wall_s', float('nan')), 'adv_sl': adv, 'mmp_sl': mmp,
                   'ls_c_validated': ls_cam,
                   'adv_sl_settings': cam.get('Adv_SL', {}).get('params', ''),
                   'mmp_sl_settings': cam.get('MMP_SL', {}).get('params', ''),
                   'ls_c_validated_settings': cam.get('LS_C', {}).get('params', '')}
            if 'error' in job:
                row['error'] = job['error']
                rows.append(row)
                continue
            s = job['summary']
            w = _window_key(s)
            got, data = job.get('training') or {}, r.get('data', {})
            if got.get('frames') is not None:
                # Through DDS: the frames and demonstrations the node learned from.
                row['received'] = (f"{got['frames']} of {data.get('train_frames', '?')} frames, "
                                   f"{got['demonstrations']} of {data.get('train', '?')} "
                                   f"demonstrations")
            row.update(node=s[NODE]['squared'], ls_c=s['LS_C']['squared'],
                       ls_mi=s['LS_MI']['squared'],
                       ls_c_window=s[w]['squared'] if w else s['LS_C']['squared'],
                       chosen=chosen(s.get('_settings', {})))
            row['vs_ls_c'] = row['node'] / row['ls_c'] - 1
            row['vs_ls_mi'] = row['node'] / row['ls_mi'] - 1
            row['vs_adv_sl'] = row['node'] / adv - 1 if np.isfinite(adv) else float('nan')
            row['bar_baselines'] = bool(row['vs_ls_c'] <= -BAR_BASELINES
                                        and row['vs_ls_mi'] <= -BAR_BASELINES)
            row['bar_adv_sl'] = (bool(row['vs_adv_sl'] <= BAR_ADV_SL)
                                 if np.isfinite(row['vs_adv_sl']) else None)
            rows.append(row)
    return rows


def _f(x, fmt='.2f') -> str:
    return '-' if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def _pct(x) -> str:
    return '-' if x is None or not np.isfinite(x) else f'{100 * x:+.1f}%'


def _yes(x) -> str:
    return '-' if x is None else ('yes' if x else '**no**')


def markdown(rows: Sequence[dict], header: str) -> str:
    lines = [header, '',
             '| model | node run | node | chosen K / C / forecast (on n demonstrations, validation '
             'margin to the runner-up) '
             '| LS_C on X_t | LS_MI on X_t | LS_C on the node\'s window '
             '| offline Adv_SL | offline MMP_SL '
             '| node vs LS_C | node vs LS_MI | node vs Adv_SL '
             '| >= 10% below both | within 15% of Adv_SL | training received (DDS) | wall s |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        if 'error' in r:
            lines.append(f"| {r['model']} | {r['run']} | failed | {r['error'][:200]} "
                         f"|  |  |  | {_f(r['adv_sl'])} | {_f(r['mmp_sl'])} |  |  |  |  |  |  "
                         f"| {_f(r['wall_s'], '.0f')} |")
            continue
        lines.append(
            f"| {r['model']} | {r['run']} | **{_f(r['node'])}** | {r['chosen']} "
            f"| {_f(r['ls_c'])} | {_f(r['ls_mi'])} | {_f(r['ls_c_window'])} "
            f"| {_f(r['adv_sl'])} | {_f(r['mmp_sl'])} "
            f"| {_pct(r['vs_ls_c'])} | {_pct(r['vs_ls_mi'])} | {_pct(r['vs_adv_sl'])} "
            f"| {_yes(r['bar_baselines'])} | {_yes(r['bar_adv_sl'])} "
            f"| {r.get('received', '-')} | {_f(r['wall_s'], '.0f')} |")
    settings = {r['model']: r for r in rows}
    if any(r['adv_sl_settings'] for r in settings.values()):
        lines += ['', '| model | offline Adv_SL settings | MMP_SL settings '
                      '| LS_C validated by aioc-camera (settings) |', '|---|---|---|---|']
        for m, r in settings.items():
            lines.append(f"| {m} | {r['adv_sl_settings']} | {r['mmp_sl_settings']} "
                         f"| {_f(r['ls_c_validated'])} ({r['ls_c_validated_settings']}) |")
    return '\n'.join(lines) + '\n'


COLUMNS = ('model', 'run', 'node', 'chosen', 'ls_c', 'ls_mi', 'ls_c_window', 'adv_sl',
           'adv_sl_settings', 'mmp_sl', 'mmp_sl_settings', 'ls_c_validated',
           'ls_c_validated_settings', 'vs_ls_c', 'vs_ls_mi', 'vs_adv_sl', 'bar_baselines',
           'bar_adv_sl', 'received', 'wall_s', 'error')


def write_csv(path: Path, rows: Sequence[dict]) -> None:
    with open(path, 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f'{v:.6g}' if isinstance(v, float) else v)
                        for k, v in r.items() if k in COLUMNS})


# -- main --------------------------------------------------------------------------------------

def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--models', default=','.join(DEFAULT_MODELS),
                   help=f'comma-separated operator models (default: {",".join(DEFAULT_MODELS)})')
    p.add_argument('--seed', type=int, default=0, help='simulator seed (default 0)')
    p.add_argument('--out', type=Path, default=ROOT / 'results' / 'foreign')
    p.add_argument('--n-sequences', type=int, default=46, help='simulated (default 46)')
    p.add_argument('--split', type=int, default=None,
                   help='aioc-bags import --split N (default: half of --n-sequences)')
    p.add_argument('--dds', action=argparse.BooleanOptionalAction, default=True,
                   help='run the main job through DDS (default: yes)')
    p.add_argument('--offline', action=argparse.BooleanOptionalAction, default=True,
                   help='run the main job offline (default: yes)')
    p.add_argument('--camera', action=argparse.BooleanOptionalAction, default=True,
                   help='offline aioc-camera Adv_SL / MMP_SL / LS_C, validated (default: yes)')
    p.add_argument('--camera-args', default='',
                   help='extra aioc-camera options, e.g. "--split forward --folds 1 '
                        '--adv-iter 30" (default: none, aioc-camera\'s defaults)')
    p.add_argument('--domain-id', type=int, default=95, help='ROS_DOMAIN_ID of the DDS runs')
    p.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                   help='learner parameter for both node runs (default: none, the defaults)')
    p.add_argument('--reuse', action='store_true',
                   help='keep the steps that finished in OUT under the same options instead '
                        'of re-running them (OUT/MODEL/STEP.json); two runs with disjoint '
                        'steps (e.g. --no-camera and --no-dds --no-offline) can share OUT')
    p.add_argument('--table-only', action='store_true',
                   help='run nothing: the table of the steps in OUT under these options, '
                        'failed ones included')
    a = p.parse_args(argv)
    from aioc_ros.data.operators import operator_names
    models = [m.strip() for m in a.models.split(',') if m.strip()]
    unknown = [m for m in models if m not in operator_names()]
    if unknown or not models:
        p.error(f'--models: unknown {", ".join(unknown) or "(none given)"}; known: '
                f'{", ".join(operator_names())}')
    split = a.split if a.split is not None else a.n_sequences // 2
    camera_args = shlex.split(a.camera_args)
    a.out.mkdir(parents=True, exist_ok=True)
    t_all = time.monotonic()
    _log(f'[foreign] models {", ".join(models)}, seed {a.seed}, {a.n_sequences} sequences '
         f'split {split} + {a.n_sequences - split}; steps: data'
         + (', offline' if a.offline else '') + (', DDS' if a.dds else '')
         + (f', aioc-camera {" ".join(camera_args) or "(defaults)"}' if a.camera else '')
         + f'; {os.cpu_count()} cores, load {_load()}')
    results = {}
    # What each step's result depends on: a kept result is reused only under the same options.
    depends = {'data': {'seed': a.seed, 'n_sequences': a.n_sequences, 'split': split},
               'offline': {'params': a.param}, 'dds': {'params': a.param},
               'camera': {'camera_args': camera_args}}
    for model in models:
        folder = a.out / model
        r = {}

        def kept(step: str) -> Optional[dict]:
            """The step's record from an earlier run with the same options (``--reuse``)."""
            path = folder / f'{step}.json'
            if not ((a.reuse or a.table_only) and path.is_file()):
                return None
            old = json.loads(path.read_text())
            same = old.get('depends') == {**depends['data'], **depends[step]}
            # (a failed step is run again, but shown as it failed by --table-only)
            return old if same and ('error' not in old or a.table_only) else None

        def keep(step: str, record: dict) -> dict:
            record = {**record, 'depends': {**depends['data'], **depends[step]}}
            (folder / f'{step}.json').write_text(json.dumps(record, indent=1))
            return record

        try:
            folder.mkdir(parents=True, exist_ok=True)
            d = kept('data')
            if a.table_only and d is None:
                raise RuntimeError(f'no data in {folder} under these options (--table-only)')
            if d is None or not Path(d['train_bag']).exists():
                _log(f'[foreign] {model}: simulating, writing the text file, aioc-bags import '
                     f'--split {split} ...')
                d = keep('data', make_data(model, a.seed, a.n_sequences, split,
                                           folder / 'data'))
            r['data'] = d
            _log(f"[foreign] {model}: {d['sequences']} sequences ({d['frames']} frames) "
                 f"imported from {d['text']}; the bags hold the generated data")
            for step, wanted in (('offline', a.offline), ('dds', a.dds)):
                if not wanted:
                    continue
                job = kept(step)
                if job is None and a.table_only:
                    continue
                if job is not None:
                    r[step] = job
                    _log(f'[foreign] {model}: {step} kept ({folder / step})')
                    continue
                _log(f'[foreign] {model}: the main job '
                     f'{"through DDS" if step == "dds" else "offline"} (load {_load()}) ...')
                job = r[step] = keep(step, run_main_job(d, folder / step, dds=step == 'dds',
                                                        domain_id=a.domain_id, params=a.param))
                if 'error' in job:
                    _log(f"[foreign] {model}: {step} FAILED after {job['wall_s']:.0f} s: "
                         f"{job['error']}")
                else:
                    s = job['summary']
                    _log(f"[foreign] {model}: {step}: node {s[NODE]['squared']:.2f}, LS_C "
                         f"{s['LS_C']['squared']:.2f}, LS_MI {s['LS_MI']['squared']:.2f}; "
                         f"chose {chosen(s.get('_settings', {}))} ({job['wall_s']:.0f} s, "
                         f"load {job['load_after']})")
            if a.camera:
                cam = kept('camera')
                if cam is None and a.table_only:
                    pass
                elif cam is not None:
                    _log(f'[foreign] {model}: aioc-camera kept')
                else:
                    _log(f'[foreign] {model}: offline aioc-camera, validated settings '
                         f'(load {_load()}) ...')
                    cam = keep('camera', run_camera(d, folder / 'camera', camera_args))
                if cam is not None:
                    r['camera'] = cam
        except Exception as exc:                       # report it, go on with the next model
            r['error'] = f'{type(exc).__name__}: {exc}'
            _log(f'[foreign] {model}: FAILED: {r["error"]}')
        results[model] = r

    rows = table_rows(results)
    protocols = sorted({r['camera']['protocol'] for r in results.values() if 'camera' in r})
    header = (f'Foreign operators (seed {a.seed}, {split} + {a.n_sequences - split} sequences '
              f'through the text layout; squared pan loss, deg^2 per test frame; node vs X: '
              f'node / X - 1; bars: >= 10% below LS_C and LS_MI on X_t, within 15% of offline '
              f'Adv_SL; offline planners: aioc-camera {" ".join(camera_args) or "defaults"}, '
              f'same camera, settings: {"; ".join(protocols) or "-"}; node: '
              f'{" ".join("-p " + x for x in a.param) or "defaults"}; load at the end '
              f'{_load()} on {os.cpu_count()} cores)')
    table = markdown(rows, header)
    (a.out / 'table.md').write_text(table)
    write_csv(a.out / 'table.csv', rows)
    _log('\n' + table)
    for model, r in results.items():
        if 'error' in r:
            _log(f'{model}: FAILED: {r["error"]}')
    _log(f'[foreign] wrote {a.out}/table.md, table.csv; total {time.monotonic() - t_all:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
