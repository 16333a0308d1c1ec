"""aioc_ros's solve_game against a plain reference double oracle, side by side in one run.

    python benchmarks/bench_reference.py [--grid-games 10] [--camera-games 12] [--tol 1e-6]

The reference is what a careful first implementation of Algorithm 1 looks like, written here
independently of the package: numpy backward and forward passes over sparse successor lists,
the dense state loss, the payoff matrix grown by one row and column per iteration, and the
subgame LP re-solved by HiGHS (scipy's ``linprog``) every iteration; it stops on the same
certified gap. Each game is solved by both back to back (the machine's load varies), the
values are checked to agree within the tolerance, and the script prints per-case medians and
their ratio. Cases: 9x9 grid games (the grid experiment's processes, 7 features, w ~ N(0, 1))
and camera games (305 states, T = 376 frames of simulated sequences, the camera's features
and loss, w = scale * N(0, 1) with scales 0.01-0.3). Prints figures, asserts nothing.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linprog

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aioc_ros.core import solve_game  # noqa: E402
from aioc_ros.tasks import camera, gridworld  # noqa: E402


class _Process:
    """A decision process as plain arrays: successors and probabilities (T-1 or 1, A, S, K),
    the (S, A) mask and the initial distribution."""

    def __init__(self, p):
        succ, prob, tv = p._kernel_args
        self.succ, self.prob, self.tv = succ, prob, tv
        self.mask, self.initial, self.T = p.mask, p.initial, p.horizon
        self.S, self.A = p.n_states, p.n_actions

    def best_response(self, reward: np.ndarray, sign: float):
        """Backward induction for ``sign * reward`` (T, S), maximised: (policy, value)."""
        T, S = reward.shape
        policy = np.zeros((T, S), dtype=np.intp)
        V = sign * reward[T - 1]
        policy[T - 1] = np.argmax(self.mask, axis=1)
        penalty = np.where(self.mask.T, 0.0, -np.inf)
        for t in range(T - 2, -1, -1):
            st = t if self.tv else 0
            Q = (self.prob[st] * V[self.succ[st]]).sum(axis=2) + penalty       # (A, S)
            policy[t] = np.argmax(Q, axis=0)
            V = Q[policy[t], np.arange(S)] + sign * reward[t]
        return policy, sign * float(self.initial @ V)

    def marginals(self, policy: np.ndarray) -> np.ndarray:
        m = np.zeros((self.T, self.S))
        m[0] = self.initial
        s = np.arange(self.S)
        for t in range(self.T - 1):
            st = t if self.tv else 0
            a = policy[t]
            m[t + 1] = np.bincount(self.succ[st, a, s].ravel(),
                                   weights=(m[t][:, None] * self.prob[st, a, s]).ravel(),
                                   minlength=self.S)
        return m


def reference_solve(demonstrator, learner, loss, features, w, tol=1e-6, max_iter=1000):
    """The plain double oracle: (value, iterations, converged)."""
    d, l = _Process(demonstrator), _Process(learner)
    L = loss.dense()                                          # (S_d, S_l)
    R = features.reward(w, d.T)                               # w . phi, (T, S_d)
    ml, md, LTmd, psi = [], [], [], []                         # per strategy

    def add_adversary(policy):
        m = d.marginals(policy)
        md.append(m)
        LTmd.append(m @ L)
        psi.append(float(np.sum(m * R)))

    def add_learner(policy):
        ml.append(l.marginals(policy))

    add_adversary(d.best_response(R, 1.0)[0])
    add_learner(l.best_response(LTmd[0], -1.0)[0])
    value = np.nan
    for it in range(1, max_iter + 1):
        J, K = len(ml), len(md)
        M = np.einsum('jts,kts->jk', np.array(ml), np.array(LTmd)) + np.array(psi)[None]
        # min v  s.t.  M^T q - v <= 0,  sum q = 1,  q >= 0
        res = linprog(np.r_[np.zeros(J), 1.0], A_ub=np.c_[M.T, -np.ones(K)], b_ub=np.zeros(K),
                      A_eq=np.r_[np.ones(J), 0.0][None], b_eq=[1.0],
                      bounds=[(0, None)] * J + [(None, None)], method='highs')
        q, value = res.x[:J], res.x[J]
        r = np.maximum(-res.ineqlin.marginals, 0.0)
        r /= r.sum()
        ml_q = np.tensordot(q, np.array(ml), axes=1)
        md_r = np.tensordot(r, np.array(md), axes=1)
        adv, upper = d.best_response(ml_q @ L.T + R, 1.0)
        lrn, lower = l.best_response(md_r @ L, -1.0)
        lower += float(r @ np.array(psi))
        if upper - lower <= tol * max(1.0, abs(value)):
            return value, it, True
        add_adversary(adv)
        add_learner(lrn)
    return value, max_iter, False


def _grid_games(n: int):
    rng = np.random.default_rng(11)
    theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
    tasks = gridworld.make_tasks(rng, n, theta, size=9, p_demonstrator=0.7, p_learner=0.7)
    return [((t.demonstrator, t.learner, t.loss, t.features),
             rng.normal(size=t.features.n_features), f'grid {i}') for i, t in enumerate(tasks)]


def _camera_games(n: int):
    from aioc_ros.data.basketball import simulate_dataset
    rng = np.random.default_rng(24)
    scales = (0.01, 0.03, 0.1, 0.3)
    seqs = simulate_dataset(n_sequences=max(1, -(-n // len(scales))), seed=0)
    games = []
    for s in seqs:
        s = type(s)(s.game_state[:376], s.pan_deg[:376], s.rate_hz, s.name)
        dm = camera.demonstration_from_sequence(s, with_start=True)
        for scale in scales:
            games.append(((dm.demonstrator, dm.learner, dm.loss, dm.features),
                          scale * rng.normal(size=dm.features.n_features),
                          f'{s.name} scale {scale}'))
    return games[:n]


def compare(name: str, games, tol: float) -> None:
    solve_game(*games[0][0], games[0][1], tol=tol)           # compilation, caches: not timed
    ref_t, new_t, dv, its = [], [], [], []
    for g, w, label in games:
        t = time.perf_counter()
        v_ref, it_ref, ok = reference_solve(*g, w, tol=tol)
        ref_t.append(time.perf_counter() - t)
        res = solve_game(*g, w, tol=tol)
        new_t.append(res.solve_time)
        dv.append(abs(res.value - v_ref) / max(1.0, abs(v_ref)))
        its.append((it_ref, res.iterations))
        if not (ok and res.converged):
            print(f'  {label}: not certified (reference {ok}, aioc_ros {res.converged})')
    med_r, med_n = statistics.median(ref_t), statistics.median(new_t)
    print(f'| {name} | {len(games)} | {med_r * 1e3:.1f} | {med_n * 1e3:.2f} | {med_r / med_n:.1f}x '
          f'| {sum(ref_t) / sum(new_t):.1f}x | {max(dv):.1e} | '
          f'{statistics.median(i for i, _ in its):.0f} / {statistics.median(i for _, i in its):.0f} |',
          flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--grid-games', type=int, default=10)
    ap.add_argument('--camera-games', type=int, default=12)
    ap.add_argument('--tol', type=float, default=1e-6)
    args = ap.parse_args(argv)
    print(f'tol {args.tol}; ratio = reference / aioc_ros; |dvalue| relative to max(1, |value|)')
    print('| case | games | reference median ms | aioc_ros median ms | ratio median | '
          'ratio total | max |dvalue| | median iterations ref / aioc_ros |')
    print('|---|---|---|---|---|---|---|---|')
    if args.grid_games:
        compare('9x9 grid, w ~ N(0, 1)', _grid_games(args.grid_games), args.tol)
    if args.camera_games:
        compare('camera, T = 376, w scale 0.01-0.3', _camera_games(args.camera_games), args.tol)


if __name__ == '__main__':
    main()
