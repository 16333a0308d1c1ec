"""Figure 5: learning basketball camera control from demonstration (paper section 5.2).

Trains on the 23 training sequences and evaluates on the 23 test sequences:

* LS, LS_C, LS_MI -- least-squares regressions (:mod:`aioc_ros.baselines.regression`);
* MMP, MMP_SL     -- maximum margin planning without / with the human's start location;
* Adv, Adv_SL     -- adversarial IOC without / with the human's start location.

Loss: squared (deg^2) and absolute (deg) pan error per frame, eq. (6) of the paper: the sum over
test frames divided by the number of frames, with 95% confidence intervals from a bootstrap over
test *sequences* (frames within a sequence are strongly correlated, so a per-frame interval
would be far too narrow). For the planners the losses are exact expectations under their state
marginals, ``sum_pan m_t(pan) (pan - human_t)^2``, against the human's recorded (continuous) pan.

The embodiment variant gives the learner a slower camera (``--emb-max-speed``, default 1 deg per
frame): Adv and MMP plan under the learner's dynamics; the regressions can only be projected
onto them (LS is then LS_C).

Outputs (``--out``, default results/camera/): ``losses.csv`` (one row per method, variant and
test sequence), ``summary.csv``, ``table.md``, ``fit_history.csv``, ``trajectory.png`` (one test
sequence, human vs each method's expected pan), ``losses.png`` (the two loss panels).
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from ..baselines import regression as reg
from ..core import fit, fit_lp, predict
from ..data.sequences import CameraSequence
from ..tasks import camera as cam

METHODS = ['LS', 'LS_C', 'LS_MI', 'MMP', 'MMP_SL', 'Adv', 'Adv_SL']
COLORS = {'Human': 'black', 'LS': '#bbbbbb', 'LS_C': '#888888', 'LS_MI': '#8c564b',
          'MMP': '#ff7f0e', 'MMP_SL': '#d62728', 'Adv': '#1f77b4', 'Adv_SL': '#2ca02c'}


@dataclass
class MethodResult:
    """One method under one embodiment, evaluated on every test sequence."""

    method: str
    variant: str                              # 'same' (learner = human camera) or 'embodiment'
    squared: List[np.ndarray]                 # per test sequence: (T,) expected deg^2 per frame
    absolute: List[np.ndarray]                # per test sequence: (T,) expected deg per frame
    pan: List[np.ndarray]                     # per test sequence: (T,) expected pan in deg
    fit_time: float = 0.0                     # seconds to train
    predict_time: float = 0.0                 # seconds for all test sequences
    note: str = ''


@dataclass
class Summary:
    method: str
    variant: str
    squared: float
    squared_ci: tuple
    absolute: float
    absolute_ci: tuple
    fit_time: float
    predict_time: float
    note: str = ''


@dataclass
class ExperimentConfig:
    simulate: bool = False
    seed: int = 0
    bag_dir: Optional[str] = None
    out: str = 'results/camera'
    n_train: int = 23
    n_test: int = 23
    max_frames: Optional[int] = None          # truncate sequences (quick runs)
    fitter: str = 'lp'                        # 'lp' (core.fit_lp) or 'subgradient' (core.fit)
    adv_iter: int = 60
    adv_bound: float = 10.0                   # box |w_k| <= C of the LP fit
    adv_step: float = 1.0
    adv_l2: float = 0.0
    solve_tol: float = 1e-4
    max_strategies: int = 12
    mmp_iter: int = 60
    mmp_l2: float = 1e-2
    start_smoothing_deg: float = 3.0
    embodiment: bool = True
    emb_max_speed: int = 1
    emb_max_accel: Optional[int] = None
    emb_slip: float = 0.0
    plot_index: int = 0
    bootstrap: int = 2000
    progress: bool = True
    log: Callable[[str], None] = field(default=print, repr=False)


# -- data ------------------------------------------------------------------------------------

def default_bag_root() -> Path:
    """The bundled bags: the source tree's bags/ or the installed package's share/bags."""
    here = Path(__file__).resolve().parents[2] / 'bags'
    if (here / 'basketball_train').exists():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('aioc_ros')) / 'bags'
        if (share / 'basketball_train').exists():
            return share
    except Exception:       # no ament index (plain pip install): fall through to the error
        pass
    return here


def load_sequences(cfg: ExperimentConfig):
    """(train, test) CameraSequences: the bundled bags, or the simulator with ``simulate``."""
    if cfg.simulate:
        from ..data.basketball import simulate_dataset
        data = simulate_dataset(n_sequences=46, seed=cfg.seed)
        train, test = data[:23], data[23:]
    else:
        from ..data.bags import read_sequences
        root = Path(cfg.bag_dir) if cfg.bag_dir else default_bag_root()
        tr, te = root / 'basketball_train', root / 'basketball_test'
        if not tr.exists() or not te.exists():
            raise FileNotFoundError(f'bags not found under {root} (basketball_train/, '
                                    f'basketball_test/); pass --bag-dir or use --simulate')
        train, test = list(read_sequences(str(tr))), list(read_sequences(str(te)))
    if len(train) < cfg.n_train or len(test) < cfg.n_test:
        raise ValueError(f'need {cfg.n_train} training and {cfg.n_test} test sequences, got '
                         f'{len(train)} and {len(test)}')
    train, test = train[: cfg.n_train], test[: cfg.n_test]
    if cfg.max_frames:
        cut = lambda s: CameraSequence(s.game_state[: cfg.max_frames], s.pan_deg[: cfg.max_frames],
                                       s.rate_hz, s.name)
        train, test = [cut(s) for s in train], [cut(s) for s in test]
    return train, test


# -- evaluation helpers ----------------------------------------------------------------------

def point_losses(pred: np.ndarray, human: np.ndarray):
    d = np.asarray(pred, float) - np.asarray(human, float)
    return d ** 2, np.abs(d)


def ratio_ci(per_seq_loss: Sequence[np.ndarray], n_boot: int = 2000, seed: int = 0):
    """Eq. (6) (sum of frame losses over sum of frames) with a sequence-bootstrap 95% CI."""
    sums = np.array([np.sum(x) for x in per_seq_loss])
    lens = np.array([np.size(x) for x in per_seq_loss], float)
    mean = float(sums.sum() / lens.sum())
    if len(sums) < 2 or n_boot <= 0:
        return mean, (mean, mean)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(sums), (n_boot, len(sums)))
    boot = sums[idx].sum(axis=1) / lens[idx].sum(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return mean, (float(lo), float(hi))


def summarise(results: Sequence[MethodResult], n_boot: int = 2000) -> List[Summary]:
    out = []
    for r in results:
        sq, sq_ci = ratio_ci(r.squared, n_boot)
        ab, ab_ci = ratio_ci(r.absolute, n_boot)
        out.append(Summary(r.method, r.variant, sq, sq_ci, ab, ab_ci, r.fit_time, r.predict_time,
                           r.note))
    return out


# -- methods ---------------------------------------------------------------------------------

def run_regressions(train, test, limits: reg.CameraLimits, variant: str) -> List[MethodResult]:
    t0 = time.perf_counter()
    ls = reg.fit_ls(train)
    ls_mi = reg.fit_ls_mi(train)
    fit_time = time.perf_counter() - t0
    rows: Dict[str, MethodResult] = {}
    methods = ['LS', 'LS_C', 'LS_MI'] if variant == 'same' else ['LS_C', 'LS_MI']
    for m in methods:
        rows[m] = MethodResult(m, variant, [], [], [], fit_time=fit_time)
    t0 = time.perf_counter()
    for s in test:
        preds = {}
        if 'LS' in rows:
            preds['LS'] = reg.predict_ls(ls, s.game_state)
        preds['LS_C'] = reg.predict_ls_c(ls, s.game_state, limits)
        # LS_MI starts from the human's first angle (it is a Markov model: it needs one).
        preds['LS_MI'] = reg.predict_ls_mi(ls_mi, s.game_state, s.pan_deg[0],
                                           limits if variant != 'same' else None)
        for m, p in preds.items():
            sq, ab = point_losses(p, s.pan_deg)
            rows[m].squared.append(sq)
            rows[m].absolute.append(ab)
            rows[m].pan.append(p)
    dt = time.perf_counter() - t0
    for r in rows.values():
        r.predict_time = dt
    if variant != 'same':
        rows['LS_C'].note = 'projected (= LS projected)'
        rows['LS_MI'].note = 'projected'
    return list(rows.values())


def _demos(seqs, learner_options, with_start, initial):
    """``initial``: None (with_start) or (demonstrator distribution, learner home state)."""
    demo0, home = (None, None) if initial is None else initial
    return [cam.demonstration_from_sequence(s, learner_options, with_start=with_start,
                                            initial=demo0, learner_initial=home) for s in seqs]


def run_adv(train, test, learner_options: dict, with_start: bool, initial, cfg: ExperimentConfig,
            variant: str):
    """Fit w on the training demonstrations, then the learner's equilibrium on each test one."""
    name = 'Adv_SL' if with_start else 'Adv'
    demos = _demos(train, learner_options, with_start, initial)
    t0 = time.perf_counter()
    if cfg.fitter == 'lp':
        res = fit_lp(demos, bound=cfg.adv_bound, tol=cfg.solve_tol, max_iter=cfg.adv_iter,
                     progress=cfg.progress)
    elif cfg.fitter == 'subgradient':
        res = fit(demos, l2=cfg.adv_l2, step_size=cfg.adv_step, max_iter=cfg.adv_iter,
                  solve_tol=cfg.solve_tol, max_strategies=cfg.max_strategies, progress=cfg.progress)
    else:
        raise ValueError(f"fitter: 'lp' or 'subgradient', got {cfg.fitter!r}")
    fit_time = time.perf_counter() - t0
    out = MethodResult(name, variant, [], [], [], fit_time=fit_time,
                       note=f'{res.iterations} steps, {res.message}')
    t0 = time.perf_counter()
    solve_times, gaps = [], []
    for s, d in zip(test, _demos(test, learner_options, with_start, initial)):
        g = predict(res.weights, d.demonstrator, d.learner, d.loss, d.features, tol=cfg.solve_tol)
        solve_times.append(g.solve_time)
        gaps.append(g.gap)
        sq, ab = cam.expected_losses(g.learner_marginals, s.pan_deg)
        out.squared.append(sq)
        out.absolute.append(ab)
        out.pan.append(cam.expected_pan(g.learner_marginals))
    out.predict_time = time.perf_counter() - t0
    info = dict(fit=res, solve_times=np.asarray(solve_times), test_gaps=np.asarray(gaps))
    return out, info


def run_mmp(train, test, learner_options: dict, with_start: bool, initial, cfg: ExperimentConfig,
            variant: str, weights: Optional[np.ndarray] = None):
    """MMP learns under the human's dynamics and plans under the learner's (``weights`` reuses
    a fit: MMP's w does not depend on the learner)."""
    from ..baselines.mmp import fit_mmp, mmp_policy
    name = 'MMP_SL' if with_start else 'MMP'
    fit_time = 0.0
    note = ''
    if weights is None:
        demos = _demos(train, None, with_start, initial)
        t0 = time.perf_counter()
        # Signed features (theta, thetadot): w >= 0 would force the cost's sign; with a fixed
        # horizon every policy visits T states, so negative costs are not degenerate here.
        res = fit_mmp([d.demonstrator for d in demos], [d.features for d in demos],
                      [cam.sequence_states(s.pan_deg) for s in train], demos[0].loss,
                      l2=cfg.mmp_l2, max_iter=cfg.mmp_iter, nonnegative=False,
                      progress=cfg.progress)
        fit_time = time.perf_counter() - t0
        weights = res.weights
        note = f'{res.iterations} steps, {res.message}'
    out = MethodResult(name, variant, [], [], [], fit_time=fit_time, note=note)
    t0 = time.perf_counter()
    for s, d in zip(test, _demos(test, learner_options, with_start, initial)):
        # Learner and human cameras share the 305 states, so the features carry over.
        br = mmp_policy(weights, d.learner, d.features)
        m = d.learner.marginals(br.policy)
        sq, ab = cam.expected_losses(m, s.pan_deg)
        out.squared.append(sq)
        out.absolute.append(ab)
        out.pan.append(cam.expected_pan(m))
    out.predict_time = time.perf_counter() - t0
    return out, weights


# -- the experiment --------------------------------------------------------------------------

def run(cfg: ExperimentConfig) -> dict:
    log = cfg.log
    train, test = load_sequences(cfg)
    log(f'[camera] {len(train)} training, {len(test)} test sequences '
        f'({"simulator" if cfg.simulate else "bags"}); mean length '
        f'{np.mean([len(s) for s in train + test]):.0f} frames')
    # Without the start location (Adv, MMP) the adversary starts from the training starts'
    # smoothed histogram and the learner's camera from a home position: the training starts'
    # mean angle at rest (an independent random learner start would charge it for not knowing
    # its own position).
    starts = np.array([s.pan_deg[0] for s in train])
    home_deg = float(np.rint(starts.mean()))
    initial = (cam.start_distribution(starts, smoothing_deg=cfg.start_smoothing_deg),
               int(cam.state_index(home_deg, 0)))
    log(f'[camera] learner home position without start location: {home_deg:+.0f} deg')
    variants = [('same', {}, reg.CameraLimits(max_speed=2.0))]
    if cfg.embodiment:
        emb = dict(max_speed=cfg.emb_max_speed, max_accel=cfg.emb_max_accel, slip=cfg.emb_slip)
        variants.append(('embodiment', emb,
                         reg.CameraLimits(max_speed=float(cfg.emb_max_speed),
                                          max_accel=cfg.emb_max_accel)))
    results: List[MethodResult] = []
    infos: Dict[str, dict] = {}
    mmp_weights: Dict[bool, np.ndarray] = {}
    for variant, opts, limits in variants:
        log(f'[camera] variant {variant}: learner {opts or "= human camera"}')
        results += run_regressions(train, test, limits, variant)
        for with_start in (False, True):
            r, w = run_mmp(train, test, opts, with_start, None if with_start else initial, cfg,
                           variant, mmp_weights.get(with_start))
            mmp_weights[with_start] = w
            results.append(r)
            log(f'[camera]   {r.method}: fit {r.fit_time:.1f} s')
        for with_start in (False, True):
            r, info = run_adv(train, test, opts, with_start, None if with_start else initial,
                              cfg, variant)
            results.append(r)
            infos[f'{variant}/{r.method}'] = info
            st = info['solve_times']
            log(f'[camera]   {r.method}: fit {r.fit_time:.1f} s ({r.note}); test solve '
                f'{st.mean():.3f} s per sequence (max {st.max():.3f})')
    summaries = summarise(results, cfg.bootstrap)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out, results, summaries, infos, test)
    table = markdown_table(summaries, infos, len(train))
    (out / 'table.md').write_text(table)
    plot_trajectory(out / 'trajectory.png', results, test, cfg.plot_index)
    plot_losses(out / 'losses.png', summaries)
    log(table)
    log(f'[camera] wrote {out}/')
    return dict(results=results, summaries=summaries, infos=infos, train=train, test=test)


def write_csv(out: Path, results, summaries, infos, test) -> None:
    with open(out / 'losses.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['variant', 'method', 'sequence', 'frames', 'squared_deg2', 'absolute_deg'])
        for r in results:
            for s, sq, ab in zip(test, r.squared, r.absolute):
                w.writerow([r.variant, r.method, s.name, len(sq), f'{sq.mean():.6g}', f'{ab.mean():.6g}'])
    with open(out / 'summary.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['variant', 'method', 'squared_deg2', 'squared_lo', 'squared_hi', 'absolute_deg',
                    'absolute_lo', 'absolute_hi', 'fit_time_s', 'predict_time_s', 'note'])
        for s in summaries:
            w.writerow([s.variant, s.method, f'{s.squared:.6g}', f'{s.squared_ci[0]:.6g}',
                        f'{s.squared_ci[1]:.6g}', f'{s.absolute:.6g}', f'{s.absolute_ci[0]:.6g}',
                        f'{s.absolute_ci[1]:.6g}', f'{s.fit_time:.3f}', f'{s.predict_time:.3f}', s.note])
    with open(out / 'fit_history.csv', 'w', newline='') as fh:
        # LP fit: objective of the restricted master LP and how many policies priced out per
        # round (0 = optimal). Subgradient fit: F(w), |feature gap| and the equilibrium gaps.
        w = csv.writer(fh)
        w.writerow(['run', 'step', 'objective', 'feature_gap_norm', 'policies_added',
                    'max_solve_gap', 'double_oracle_iterations', 'elapsed_s'])
        for key, info in infos.items():
            h = info['fit'].history
            col = lambda name, k, fmt: (fmt.format(h[name][k]) if name in h else '')
            for k in range(len(h['objective'])):
                w.writerow([key, k + 1, f'{h["objective"][k]:.8g}', col('gradient_norm', k, '{:.6g}'),
                            col('added', k, '{:d}'), col('max_gap', k, '{:.3g}'),
                            col('iterations', k, '{:d}'), f'{h["time"][k]:.3f}'])


def markdown_table(summaries: Sequence[Summary], infos: dict, n_train: int) -> str:
    lines = []
    for variant in dict.fromkeys(s.variant for s in summaries):
        title = ('Same camera (learner = human camera)' if variant == 'same'
                 else 'Embodiment transfer (slower learner camera)')
        lines += [f'**{title}**', '',
                  '| method | squared loss (deg^2) [95% CI] | absolute loss (deg) [95% CI] | fit time (s) | note |',
                  '|---|---|---|---|---|']
        for s in summaries:
            if s.variant != variant:
                continue
            lines.append(f'| {s.method} | {s.squared:.2f} [{s.squared_ci[0]:.2f}, {s.squared_ci[1]:.2f}] '
                         f'| {s.absolute:.2f} [{s.absolute_ci[0]:.2f}, {s.absolute_ci[1]:.2f}] '
                         f'| {s.fit_time:.1f} | {s.note} |')
        lines.append('')
    if infos:
        lines += ['**AIOC fits**', '',
                  '| run | fitter steps | fit time (s) | s per step | per sequence per step (s) '
                  '| progress first -> last | final feature gap | test solve per sequence (s) |',
                  '|---|---|---|---|---|---|---|---|']
        for key, info in infos.items():
            f = info['fit']
            h = f.history
            per_step = f.fit_time / max(f.iterations, 1)
            if 'added' in h:        # LP: policies priced out per round
                prog = f'{int(h["added"][0])} -> {int(h["added"][-1])} added'
            else:                   # subgradient: feature-matching gap |g|
                prog = f'gap norm {h["gradient_norm"][0]:.3g} -> {h["gradient_norm"][-1]:.3g}'
            lines.append(f'| {key} | {f.iterations} | {f.fit_time:.1f} | {per_step:.2f} | '
                         f'{per_step / n_train:.3f} | {prog} | {np.linalg.norm(f.feature_gap):.3g} | '
                         f'{info["solve_times"].mean():.3f} |')
        lines.append('')
    return '\n'.join(lines)


def plot_trajectory(path: Path, results, test, index: int = 0) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    index = min(max(index, 0), len(test) - 1)
    variants = list(dict.fromkeys(r.variant for r in results))
    fig, axes = plt.subplots(1, len(variants), figsize=(7 * len(variants), 4), squeeze=False,
                             sharey=True)
    s = test[index]
    t = np.arange(len(s)) / s.rate_hz
    for ax, variant in zip(axes[0], variants):
        ax.plot(t, s.pan_deg, color='black', lw=2.2, label='Human')
        for r in results:
            if r.variant == variant:
                ax.plot(t, r.pan[index], color=COLORS.get(r.method), lw=1.1, label=r.method)
        ax.set_title(f'{s.name or f"test {index}"}: {variant}')
        ax.set_xlabel('time (s)')
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel('pan angle (deg)')
    axes[0, 0].legend(fontsize=8, ncol=2)      # the first panel has every method (LS too)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_losses(path: Path, summaries: Sequence[Summary]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    variants = list(dict.fromkeys(s.variant for s in summaries))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    width = 0.8 / len(variants)
    for panel, (ax, key, label) in enumerate(zip(axes, ('squared', 'absolute'),
                                                 ('average squared loss (deg$^2$)',
                                                  'average absolute loss (deg)'))):
        for v_i, variant in enumerate(variants):
            rows = {s.method: s for s in summaries if s.variant == variant}
            xs, ys, err = [], [], [[], []]
            for m_i, m in enumerate(METHODS):
                if m not in rows:
                    continue
                s = rows[m]
                val, (lo, hi) = getattr(s, key), getattr(s, key + '_ci')
                xs.append(m_i + (v_i - (len(variants) - 1) / 2) * width)
                ys.append(val)
                err[0].append(val - lo)
                err[1].append(hi - val)
            ax.bar(xs, ys, width, yerr=err, capsize=3, label=variant,
                   color=['#4c72b0', '#dd8452'][v_i % 2], alpha=0.85)
        ax.set_xticks(range(len(METHODS)))
        ax.set_xticklabels(METHODS, rotation=20)
        ax.set_ylabel(label)
        ax.grid(axis='y', alpha=0.3)
        if len(variants) > 1:
            ax.legend(fontsize=8)
    fig.suptitle('Test loss per frame with 95% CIs (bootstrap over test sequences)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- command line ----------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='aioc-camera', description=__doc__.split('\n\n')[0])
    d = ExperimentConfig()
    p.add_argument('--simulate', action='store_true', help='use the simulator instead of the bags')
    p.add_argument('--seed', type=int, default=d.seed, help='simulator seed')
    p.add_argument('--bag-dir', default=None,
                   help='folder holding basketball_train/ and basketball_test/ (default: bundled)')
    p.add_argument('--out', default=d.out)
    p.add_argument('--quick', action='store_true',
                   help='a few short sequences and few iterations (for tests, about a minute)')
    p.add_argument('--fitter', choices=('lp', 'subgradient'), default=d.fitter,
                   help='AIOC weight fit: one LP by column/row generation, or Algorithm 2')
    p.add_argument('--adv-iter', type=int, default=d.adv_iter,
                   help='LP pricing rounds or Algorithm 2 steps')
    p.add_argument('--adv-bound', type=float, default=d.adv_bound, help='LP box bound on w')
    p.add_argument('--adv-step', type=float, default=d.adv_step, help='AdaGrad base step')
    p.add_argument('--adv-l2', type=float, default=d.adv_l2)
    p.add_argument('--solve-tol', type=float, default=d.solve_tol,
                   help='relative certified gap of each equilibrium during fitting')
    p.add_argument('--max-strategies', type=int, default=d.max_strategies,
                   help='prune warm-started strategy sets beyond this size')
    p.add_argument('--mmp-iter', type=int, default=d.mmp_iter)
    p.add_argument('--mmp-l2', type=float, default=d.mmp_l2)
    p.add_argument('--no-embodiment', action='store_true', help='skip the embodiment variant')
    p.add_argument('--emb-max-speed', type=int, default=d.emb_max_speed,
                   help='learner camera speed limit (velocity level) in the embodiment variant')
    p.add_argument('--emb-max-accel', type=int, default=None)
    p.add_argument('--emb-slip', type=float, default=d.emb_slip)
    p.add_argument('--plot-index', type=int, default=d.plot_index, help='test sequence to plot')
    p.add_argument('--no-progress', action='store_true')
    return p


def config_from_args(args) -> ExperimentConfig:
    cfg = ExperimentConfig(simulate=args.simulate, seed=args.seed, bag_dir=args.bag_dir,
                           out=args.out, fitter=args.fitter, adv_iter=args.adv_iter,
                           adv_bound=args.adv_bound, adv_step=args.adv_step,
                           adv_l2=args.adv_l2, solve_tol=args.solve_tol,
                           max_strategies=args.max_strategies, mmp_iter=args.mmp_iter,
                           mmp_l2=args.mmp_l2, embodiment=not args.no_embodiment,
                           emb_max_speed=args.emb_max_speed, emb_max_accel=args.emb_max_accel,
                           emb_slip=args.emb_slip, plot_index=args.plot_index,
                           progress=not args.no_progress)
    if args.quick:
        cfg.n_train, cfg.n_test, cfg.max_frames = 4, 3, 120
        cfg.adv_iter, cfg.mmp_iter, cfg.bootstrap = min(cfg.adv_iter, 20), min(cfg.mmp_iter, 10), 200
    if cfg.emb_slip > 0:
        cfg.log('[camera] note: the regression baselines are projected open loop; slip is not '
                'modelled for them')
    return cfg


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
        run(cfg)
    except (FileNotFoundError, ValueError) as e:
        print(f'aioc-camera: error: {e}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
