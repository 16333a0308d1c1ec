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

Settings are chosen by validation on the training sequences only, by the learner node's protocol
(:mod:`aioc_ros.online.validation`: three blocks of consecutive training sequences, each scored
by a fit on the other two, the executed pan's squared loss per sequence, the geometric mean over
sequences; ``--split forward --folds 1 --rule frames`` is the earlier protocol: fit on the
first two thirds, score the last third per frame): ridge for LS/LS_C/LS_MI, l2 for MMP, the box bound of ``fit_lp`` (or l2 of
Algorithm 2) for Adv, and ``window`` (the causal mean of X over that many frames, a grid that
includes 1) for all; then each method is fitted on all training sequences with its choice.
``--no-select`` keeps fixed settings.

Learner cameras (``--variants``, :data:`EMBODIMENTS`): ``same``; ``slow`` (1 deg per frame,
acceleration 1 level per frame), ``narrow`` (pan range -15..15), ``lowrate`` (commanded at 15
Hz, holds in between), ``delay`` (commands act 15 frames late), and ``embodiment`` (the
``--emb-*`` options). Adv plans under the learner's dynamics, MMP re-plans its learned cost
under them, the regressions are projected onto them (LS is then LS_C).

Outputs (``--out``, default results/camera/): ``losses.csv`` (one row per method, variant and
test sequence), ``summary.csv`` (with the chosen settings), ``selection.csv`` (every candidate and
its validation loss), ``table.md``, ``fit_history.csv``, ``trajectory.png`` (one test
sequence, human vs each method's expected pan), ``losses.png`` (the two loss panels).
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..baselines import regression as reg
from ..core import fit, fit_lp, predict
from ..tasks.camera.sequences import CameraSequence
from ..tasks import camera as cam
from ..online.config import LearnerConfig
from ..online.validation import (RULES, SCHEMES, Selection, choose, choose_coordinatewise,
                                 format_params, grid)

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
    params: dict = field(default_factory=dict)   # the settings it ran with
    validation_loss: float = float('nan')     # deg^2 per frame of those settings (nan: fixed)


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
    params: dict = field(default_factory=dict)
    validation_loss: float = float('nan')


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
    variants: Tuple[str, ...] = ('same', 'embodiment')   # EMBODIMENTS names or 'embodiment'
    select: bool = True                       # choose settings by validation on train
    split: str = 'blocks'                     # validation splits (online/validation.py)
    folds: int = 3                            # blocks (or forward folds)
    rule: str = 'geometric'                   # per-sequence losses -> one (validation.py)
    # The node's candidate grids (one place): a validated Adv_SL here chooses as the node does.
    windows: Tuple[int, ...] = LearnerConfig.selection_windows   # game_state_window (frames)
    ridges: Tuple[float, ...] = (0.0, 1e-3, 1e-2, 1e-1)   # LS* ridge per frame
    mmp_l2s: Tuple[float, ...] = (1e-3, 1e-2, 1e-1)
    adv_bounds: Tuple[float, ...] = LearnerConfig.selection_bounds   # fit_lp box
    adv_l2s: Tuple[float, ...] = (0.0, 1e-3, 1e-2)      # subgradient fit
    jobs: int = 1                             # variants in parallel (joblib)
    planners_select_on_same: bool = False     # MMP/Adv settings chosen on `same`, reused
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
    """(train, test) CameraSequences: the bags under ``bag_dir`` (default: the bundled ones),
    or the simulator with ``simulate``. Uses the first ``n_train`` / ``n_test`` sequences, or
    all there are when a bag has fewer (at least 2 to train, for validation, and 1 to test)."""
    if cfg.simulate:
        from ..data.basketball import simulate_dataset
        data = simulate_dataset(n_sequences=46, seed=cfg.seed)
        train, test = data[:23], data[23:]
    else:
        from ..data.bags import read_demonstrations
        root = Path(cfg.bag_dir) if cfg.bag_dir else default_bag_root()
        tr, te = root / 'basketball_train', root / 'basketball_test'
        if not tr.exists() or not te.exists():
            raise FileNotFoundError(f'bags not found under {root} (basketball_train/, '
                                    f'basketball_test/); pass --bag-dir or use --simulate')
        # BagError (a ValueError) says what is wrong with a bag that cannot be used.
        train = read_demonstrations(tr, min_sequences=2, role='the camera experiment (fit '
                                                          'and validate) training bag')
        test = read_demonstrations(te, min_sequences=1, role='the test bag')
    if len(train) < cfg.n_train or len(test) < cfg.n_test:
        cfg.log(f'[camera] note: using all {min(len(train), cfg.n_train)} training and '
                f'{min(len(test), cfg.n_test)} test sequences (asked for {cfg.n_train} and '
                f'{cfg.n_test})')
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
                           r.note, dict(r.params), r.validation_loss))
    return out


# -- embodiments -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Embodiment:
    """The learner's camera. Speed, acceleration, slip and range restrict its decision process
    (:func:`aioc_ros.tasks.camera.camera_process`); ``control_every`` = k: it is commanded on
    every k-th frame only and holds its pan in between (every method then works on the
    sequences at the lower rate and is scored on every frame); ``delay_frames`` = d: its
    commands act d frames late, so every method's input at frame t is X_{t-d}."""

    name: str
    max_speed: int = 2
    max_accel: Optional[int] = None
    slip: float = 0.0
    pan_limits: Tuple[int, int] = (-30, 30)
    control_every: int = 1
    delay_frames: int = 0
    description: str = ''

    @property
    def options(self) -> dict:
        """Keywords of camera_process for the learner ({}: the human's camera)."""
        opts = dict(max_speed=self.max_speed, max_accel=self.max_accel, slip=self.slip,
                    pan_limits=tuple(self.pan_limits))
        return {} if opts == {**cam.HUMAN_OPTIONS, 'pan_limits': (-30, 30)} else opts

    @property
    def limits(self) -> reg.CameraLimits:
        """The same limits for the regressions' projection (per control step)."""
        return reg.CameraLimits(max_speed=float(self.max_speed),
                                max_accel=None if self.max_accel is None else float(self.max_accel),
                                pan_limits=tuple(float(p) for p in self.pan_limits))


EMBODIMENTS: Dict[str, Embodiment] = {e.name: e for e in (
    Embodiment('same', description='learner camera = human camera'),
    Embodiment('slow', max_speed=1, max_accel=1,
               description='at most 1 deg/frame, speed changes by at most 1 level per frame'),
    Embodiment('narrow', pan_limits=(-15, 15), description='pan range -15..15 deg'),
    Embodiment('lowrate', control_every=4,
               description='commanded at 15 Hz (every 4th frame), holds in between: at most '
                           '2 deg per 1/15 s'),
    Embodiment('delay', delay_frames=15, description='commands act 15 frames (0.25 s) late'),
)}


def custom_embodiment(cfg: 'ExperimentConfig') -> Embodiment:
    """The ``embodiment`` variant of the --emb-* options."""
    return Embodiment('embodiment', max_speed=cfg.emb_max_speed, max_accel=cfg.emb_max_accel,
                      slip=cfg.emb_slip,
                      description=f'max speed {cfg.emb_max_speed}, accel {cfg.emb_max_accel}, '
                                  f'slip {cfg.emb_slip:g}')


def get_embodiment(name: str, cfg: 'ExperimentConfig') -> Embodiment:
    if name == 'embodiment':
        return custom_embodiment(cfg)
    try:
        return EMBODIMENTS[name]
    except KeyError:
        raise ValueError(f'unknown embodiment variant {name!r}; known: embodiment (the '
                         f'--emb-* options), {", ".join(EMBODIMENTS)}') from None


def prepare(seqs: Sequence[CameraSequence], emb: Embodiment, window: int) -> List[CameraSequence]:
    """What a method works on: X averaged over ``window`` frames, delayed by the learner's
    delay, both X and the human's pan at the learner's control rate."""
    out = []
    for s in seqs:
        X = cam.window_mean(s.game_state, int(window))
        d = emb.delay_frames
        if d:
            X = np.vstack([np.repeat(X[:1], min(d, len(X)), axis=0), X[:-d]])[:len(X)]
        k = emb.control_every
        out.append(CameraSequence(X[::k], s.pan_deg[::k], s.rate_hz / k, s.name))
    return out


def hold(per_step: np.ndarray, k: int, n_frames: int) -> np.ndarray:
    """Per control step values -> per frame, each held for k frames."""
    return np.repeat(np.asarray(per_step), k, axis=0)[:n_frames]


def _home(train: Sequence[CameraSequence], emb: Embodiment, smoothing_deg: float = 3.0):
    """Without the start location (Adv, MMP) the adversary starts from the training starts'
    smoothed histogram and the learner's camera from a home position: the training starts'
    mean angle at rest, inside its range (an independent random learner start would charge it
    for not knowing its own position)."""
    starts = np.array([s.pan_deg[0] for s in train])
    home_deg = float(np.clip(np.rint(starts.mean()), *emb.pan_limits))
    return home_deg, (cam.start_distribution(starts, smoothing_deg=smoothing_deg),
                      int(cam.state_index(home_deg, 0)))


# -- methods ---------------------------------------------------------------------------------

PLANNERS = ('MMP', 'MMP_SL', 'Adv', 'Adv_SL')
REGRESSIONS = ('LS', 'LS_C', 'LS_MI')


def default_params(method: str, cfg: 'ExperimentConfig') -> dict:
    """Each method's settings when they are not chosen by validation."""
    if method in REGRESSIONS:
        return dict(window=1, ridge=0.0)
    if method.startswith('MMP'):
        return dict(window=1, l2=cfg.mmp_l2)
    if cfg.fitter == 'lp':
        return dict(window=1, bound=cfg.adv_bound)
    return dict(window=1, l2=cfg.adv_l2)


def search_axes(method: str, cfg: 'ExperimentConfig') -> dict:
    """The validation grid of each method (``window`` in frames, always including 1)."""
    windows = tuple(cfg.windows)
    if method in REGRESSIONS:
        return dict(window=windows, ridge=tuple(cfg.ridges))
    if method.startswith('MMP'):
        return dict(window=windows, l2=tuple(cfg.mmp_l2s))
    if cfg.fitter == 'lp':
        return dict(window=windows, bound=tuple(cfg.adv_bounds))
    return dict(window=windows, l2=tuple(cfg.adv_l2s))


def run_method(method: str, train: Sequence[CameraSequence], test: Sequence[CameraSequence],
               emb: Embodiment, params: dict, cfg: 'ExperimentConfig'):
    """Fit ``method`` with ``params`` on ``train`` and evaluate it on every frame of ``test``
    under the learner camera ``emb``; returns (MethodResult, info or None)."""
    tr, te = prepare(train, emb, params['window']), prepare(test, emb, params['window'])
    k = emb.control_every
    out = MethodResult(method, emb.name, [], [], [])
    info = None
    t0 = time.perf_counter()
    if method in REGRESSIONS:
        model = (reg.fit_ls_mi if method == 'LS_MI' else reg.fit_ls)(tr, ridge=params['ridge'])
        out.fit_time = time.perf_counter() - t0
        projected = emb.name != 'same'
        t0 = time.perf_counter()
        per_step = []
        for s in te:
            if method == 'LS':
                per_step.append(reg.predict_ls(model, s.game_state))
            elif method == 'LS_C':
                per_step.append(reg.predict_ls_c(model, s.game_state, emb.limits))
            else:
                # LS_MI starts from the human's first angle (a Markov model needs one).
                per_step.append(reg.predict_ls_mi(model, s.game_state, s.pan_deg[0],
                                                  emb.limits if projected else None))
        marginals = None
        if projected and method != 'LS':
            out.note = 'projected'
    else:
        with_start = method.endswith('_SL')
        home_deg, initial = _home(tr, emb, cfg.start_smoothing_deg)
        init = None if with_start else initial
        if method.startswith('MMP'):
            from ..baselines.mmp import fit_mmp, mmp_policy
            demos = _demos(tr, None, with_start, init)
            # Signed features (theta, thetadot): w >= 0 would force the cost's sign; with a
            # fixed horizon every policy visits T states, so negative costs are not degenerate.
            res = fit_mmp([d.demonstrator for d in demos], [d.features for d in demos],
                          [cam.sequence_states(s.pan_deg) for s in tr], demos[0].loss,
                          l2=params['l2'], max_iter=cfg.mmp_iter, nonnegative=False,
                          progress=cfg.progress)
            out.fit_time = time.perf_counter() - t0
            out.note = f'{res.iterations} steps, {res.message}'
            t0 = time.perf_counter()
            # MMP learns under the human's dynamics and re-plans its cost under the learner's
            # (the two cameras share the 305 states, so the features carry over).
            marginals = [d.learner.marginals(mmp_policy(res.weights, d.learner, d.features).policy)
                         for d in _demos(te, emb.options, with_start, init)]
        else:
            demos = _demos(tr, emb.options, with_start, init)
            if cfg.fitter == 'lp':
                res = fit_lp(demos, bound=params['bound'], tol=cfg.solve_tol,
                             max_iter=cfg.adv_iter, progress=cfg.progress)
            elif cfg.fitter == 'subgradient':
                res = fit(demos, l2=params['l2'], step_size=cfg.adv_step, max_iter=cfg.adv_iter,
                          solve_tol=cfg.solve_tol, max_strategies=cfg.max_strategies,
                          progress=cfg.progress)
            else:
                raise ValueError(f"fitter: 'lp' or 'subgradient', got {cfg.fitter!r}")
            out.fit_time = time.perf_counter() - t0
            out.note = f'{res.iterations} steps, {res.message}'
            t0 = time.perf_counter()
            marginals, solve_times, gaps = [], [], []
            for d in _demos(te, emb.options, with_start, init):
                g = predict(res.weights, d.demonstrator, d.learner, d.loss, d.features,
                            tol=cfg.solve_tol)
                solve_times.append(g.solve_time)
                gaps.append(g.gap)
                marginals.append(g.learner_marginals)
            # Without the support sets (they hold HiGHS models): the report needs none, and
            # the result must cross process boundaries with --jobs.
            info = dict(fit=replace(res, strategies=None), solve_times=np.asarray(solve_times),
                        test_gaps=np.asarray(gaps))
    for j, s in enumerate(test):
        if marginals is None:
            pan = hold(per_step[j], k, len(s))
            sq, ab = point_losses(pan, s.pan_deg)
        else:
            m = hold(marginals[j], k, len(s))
            sq, ab = cam.expected_losses(m, s.pan_deg)
            pan = cam.expected_pan(m)
        out.squared.append(sq)
        out.absolute.append(ab)
        out.pan.append(pan)
    out.predict_time = time.perf_counter() - t0
    return out, info


def _demos(seqs, learner_options, with_start, initial):
    """``initial``: None (with_start) or (demonstrator distribution, learner home state)."""
    demo0, home = (None, None) if initial is None else initial
    return [cam.demonstration_from_sequence(s, learner_options, with_start=with_start,
                                            initial=demo0, learner_initial=home) for s in seqs]


def select_params(method: str, train: Sequence[CameraSequence], emb: Embodiment,
                  cfg: 'ExperimentConfig') -> Selection:
    """The method's settings chosen on the training sequences only: fit on the earlier ones,
    score the executed pan's squared loss on the held-out ones (:mod:`aioc_ros.online.validation`,
    the node's protocol)."""
    def score(params, fit_seqs, val_seqs):
        quiet = replace(cfg, progress=False)
        r, _ = run_method(method, fit_seqs, val_seqs, emb, params, quiet)
        return [float(np.sum(x)) for x in r.squared], [x.size for x in r.squared]

    axes, start = search_axes(method, cfg), default_params(method, cfg)
    how = dict(scheme=cfg.split, n_folds=cfg.folds, rule=cfg.rule)
    if method in REGRESSIONS:          # cheap: every combination
        return choose(grid(**axes), train, score, **how)
    # Planner fits take seconds to minutes: one axis at a time, from the defaults.
    return choose_coordinatewise(axes, start, train, score, **how)


def run_variant(variant: str, train: Sequence[CameraSequence], test: Sequence[CameraSequence],
                cfg: 'ExperimentConfig', fixed: Optional[Dict[str, dict]] = None) -> dict:
    """Every method under one learner camera: settings chosen by validation on ``train``
    (unless ``cfg.select`` is off, or ``fixed`` gives a method's settings), then fitted on all
    of ``train`` and scored on ``test``."""
    fixed = fixed or {}
    log = cfg.log
    emb = get_embodiment(variant, cfg)
    methods = [m for m in METHODS if not (m == 'LS' and variant != 'same')]  # LS projected is LS_C
    results, infos, selections = [], {}, {}
    home_deg, _ = _home(train, emb)
    log(f'[camera] variant {variant}: {emb.description}; learner home position without '
        f'start location {home_deg:+.0f} deg')
    for m in methods:
        t0 = time.perf_counter()
        if m in fixed:
            params = fixed[m]
        elif cfg.select:
            sel = select_params(m, train, emb, cfg)
            selections[m] = sel
            params = sel.chosen
        else:
            params = default_params(m, cfg)
        r, info = run_method(m, train, test, emb, params, cfg)
        r.params = params
        r.validation_loss = selections[m].loss if m in selections else float('nan')
        if m in fixed:
            r.note = (r.note + '; ' if r.note else '') + 'settings chosen on same'
        results.append(r)
        if info is not None:
            infos[f'{variant}/{m}'] = info
        log(f'[camera]   {variant}/{m}: {format_params(params)}'
            + (f' (validation {r.validation_loss:.2f} deg^2)' if m in selections else '')
            + f', test {ratio_ci(r.squared, 0)[0]:.2f} deg^2, {time.perf_counter() - t0:.0f} s')
    return dict(results=results, infos=infos, selections=selections)


# -- the experiment --------------------------------------------------------------------------

def run(cfg: ExperimentConfig) -> dict:
    log = cfg.log
    train, test = load_sequences(cfg)
    log(f'[camera] {len(train)} training, {len(test)} test sequences '
        f'({"simulator" if cfg.simulate else "bags"}); mean length '
        f'{np.mean([len(s) for s in train + test]):.0f} frames; settings '
        + ('chosen by validation on the training sequences' if cfg.select else 'fixed'))
    variants = list(dict.fromkeys(cfg.variants))
    for v in variants:
        get_embodiment(v, cfg)          # unknown names fail before any fit
    first = []
    if cfg.select and cfg.planners_select_on_same and 'same' in variants and len(variants) > 1:
        # The planners' validation (many fits) once, on the human's camera; the other learner
        # cameras reuse those settings (the regressions, cheap, still choose per camera).
        first = [run_variant('same', train, test, cfg)]
        variants = ['same'] + [v for v in variants if v != 'same']
        chosen = {r.method: r.params for r in first[0]['results'] if r.method in PLANNERS}
        jobs = [dict(variant=v, train=train, test=test, cfg=cfg, fixed=chosen)
                for v in variants[1:]]
    else:
        jobs = [dict(variant=v, train=train, test=test, cfg=cfg) for v in variants]
    if cfg.jobs > 1 and len(jobs) > 1:
        from .parallel import run_jobs
        # Workers print nothing of their own (their log would interleave); the table says all.
        quiet = replace(cfg, progress=False, log=_no_log)
        for j in jobs:
            j['cfg'] = quiet
        parts = run_jobs(run_variant, jobs, n_jobs=cfg.jobs, progress=cfg.progress,
                         desc='variants')
    else:
        parts = [run_variant(**j) for j in jobs]
    parts = first + parts
    results: List[MethodResult] = [r for p in parts for r in p['results']]
    infos: Dict[str, dict] = {k: v for p in parts for k, v in p['infos'].items()}
    selections = {(v, m): sel for v, p in zip(variants, parts) for m, sel in p['selections'].items()}
    summaries = summarise(results, cfg.bootstrap)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out, results, summaries, infos, test)
    write_selection_csv(out / 'selection.csv', selections)
    table = markdown_table(summaries, infos, len(train))
    (out / 'table.md').write_text(table)
    plot_trajectory(out / 'trajectory.png', results, test, cfg.plot_index)
    plot_losses(out / 'losses.png', summaries)
    log(table)
    log(f'[camera] wrote {out}/')
    return dict(results=results, summaries=summaries, infos=infos, selections=selections,
                train=train, test=test)


def _no_log(_msg: str) -> None:
    pass


def write_selection_csv(path: Path, selections: dict) -> None:
    """Every candidate setting tried by validation, its loss and whether it was chosen."""
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['variant', 'method', 'params', 'validation_squared_deg2', 'chosen',
                    'fit_sequences', 'validation_sequences', 'rule',
                    'validation_per_frame_deg2'])
        for (variant, method), sel in selections.items():
            n_fit = '+'.join(str(len(f)) for f, _ in sel.splits)
            n_val = '+'.join(str(len(v)) for _, v in sel.splits)
            for c, loss, frames in zip(sel.candidates, sel.losses, sel.frame_losses):
                w.writerow([variant, method, format_params(c), f'{loss:.6g}',
                            int(c == sel.chosen), n_fit, n_val, sel.rule, f'{frames:.6g}'])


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
                    'absolute_lo', 'absolute_hi', 'fit_time_s', 'predict_time_s', 'note',
                    'params', 'validation_squared_deg2'])
        for s in summaries:
            w.writerow([s.variant, s.method, f'{s.squared:.6g}', f'{s.squared_ci[0]:.6g}',
                        f'{s.squared_ci[1]:.6g}', f'{s.absolute:.6g}', f'{s.absolute_ci[0]:.6g}',
                        f'{s.absolute_ci[1]:.6g}', f'{s.fit_time:.3f}', f'{s.predict_time:.3f}', s.note,
                        format_params(s.params), f'{s.validation_loss:.6g}'])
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
        emb = EMBODIMENTS.get(variant)
        title = f'Learner camera `{variant}`' + (f': {emb.description}' if emb else '')
        lines += [f'**{title}**', '',
                  '| method | squared loss (deg^2) [95% CI] | absolute loss (deg) [95% CI] '
                  '| settings | validation (deg^2) | fit time (s) | note |',
                  '|---|---|---|---|---|---|---|']
        for s in summaries:
            if s.variant != variant:
                continue
            val = '' if np.isnan(s.validation_loss) else f'{s.validation_loss:.2f}'
            lines.append(f'| {s.method} | {s.squared:.2f} [{s.squared_ci[0]:.2f}, {s.squared_ci[1]:.2f}] '
                         f'| {s.absolute:.2f} [{s.absolute_ci[0]:.2f}, {s.absolute_ci[1]:.2f}] '
                         f'| {format_params(s.params)} | {val} | {s.fit_time:.1f} | {s.note} |')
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
    p.add_argument('--n-train', type=int, default=d.n_train,
                   help='use the first N training sequences (default 23)')
    p.add_argument('--n-test', type=int, default=d.n_test,
                   help='use the first N test sequences (default 23)')
    p.add_argument('--max-frames', type=int, default=None, help='truncate every sequence')
    p.add_argument('--variants', default=','.join(d.variants),
                   help='comma-separated learner cameras: ' + ', '.join(EMBODIMENTS)
                        + ', embodiment (the --emb-* options); default: same,embodiment')
    p.add_argument('--no-select', action='store_true',
                   help='fixed settings (window 1, --adv-bound, --mmp-l2, no ridge) instead of '
                        'choosing them by validation on the training sequences')
    p.add_argument('--split', choices=SCHEMES, default=d.split,
                   help='validation splits of the training sequences: blocks (each of --folds '
                        'blocks scored by a fit on the others, the node\'s) or forward (fit on '
                        'earlier, score later)')
    p.add_argument('--folds', type=int, default=d.folds,
                   help='blocks, or forward folds (default 3; --split forward --folds 1: fit '
                        'on the first two thirds, score the last third)')
    p.add_argument('--rule', choices=RULES, default=d.rule,
                   help='validation loss of a candidate: geometric (mean over sequences of '
                        'the log loss per frame, the node\'s) or frames (per scored frame)')
    p.add_argument('--windows', default=','.join(map(str, d.windows)),
                   help='game_state_window grid in frames (default: the node\'s selection_windows)')
    p.add_argument('--ridges', default=','.join(f'{x:g}' for x in d.ridges),
                   help='LS/LS_C/LS_MI ridge grid (per frame)')
    p.add_argument('--mmp-l2s', default=','.join(f'{x:g}' for x in d.mmp_l2s))
    p.add_argument('--adv-bounds', default=','.join(f'{x:g}' for x in d.adv_bounds),
                   help='fit_lp box bound grid')
    p.add_argument('--adv-l2s', default=','.join(f'{x:g}' for x in d.adv_l2s),
                   help='Algorithm 2 l2 grid (--fitter subgradient)')
    p.add_argument('--jobs', type=int, default=d.jobs, help='variants run in parallel (joblib)')
    p.add_argument('--planners-select-on-same', action='store_true',
                   help='choose MMP/Adv settings once, on the same camera, and reuse them for '
                        'the other learner cameras (saves most of the fits)')
    p.add_argument('--no-embodiment', action='store_true',
                   help='only the same camera (= --variants same)')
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
                           mmp_l2=args.mmp_l2, n_train=args.n_train, n_test=args.n_test,
                           max_frames=args.max_frames,
                           variants=('same',) if args.no_embodiment else _names(args.variants),
                           select=not args.no_select, split=args.split,
                           folds=args.folds, rule=args.rule,
                           windows=_numbers(args.windows, int, '--windows'),
                           ridges=_numbers(args.ridges, float, '--ridges'),
                           mmp_l2s=_numbers(args.mmp_l2s, float, '--mmp-l2s'),
                           adv_bounds=_numbers(args.adv_bounds, float, '--adv-bounds'),
                           adv_l2s=_numbers(args.adv_l2s, float, '--adv-l2s'), jobs=args.jobs,
                           planners_select_on_same=args.planners_select_on_same,
                           emb_max_speed=args.emb_max_speed, emb_max_accel=args.emb_max_accel,
                           emb_slip=args.emb_slip, plot_index=args.plot_index,
                           progress=not args.no_progress)
    for v in cfg.variants:
        get_embodiment(v, cfg)
    if 1 not in cfg.windows:
        raise ValueError('--windows: the grid must include 1 (X_t itself)')
    if args.quick:
        cfg.n_train, cfg.n_test, cfg.max_frames = 4, 3, 120
        cfg.adv_iter, cfg.mmp_iter, cfg.bootstrap = min(cfg.adv_iter, 20), min(cfg.mmp_iter, 10), 200
    if cfg.emb_slip > 0:
        cfg.log('[camera] note: the regression baselines are projected open loop; slip is not '
                'modelled for them')
    return cfg


def _names(text: str) -> Tuple[str, ...]:
    names = tuple(t.strip() for t in text.split(',') if t.strip())
    if not names:
        raise ValueError('--variants: at least one name')
    return names


def _numbers(text: str, kind, option: str) -> tuple:
    try:
        values = tuple(kind(t) for t in text.split(',') if t.strip())
    except ValueError:
        raise ValueError(f'{option}: comma-separated numbers, got {text!r}') from None
    if not values:
        raise ValueError(f'{option}: at least one value')
    return values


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
