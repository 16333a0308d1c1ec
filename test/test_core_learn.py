"""Algorithm 2 (fit), the single-LP fit, the model file, and the core's import boundary."""
import subprocess
import sys

import numpy as np
import pytest

from aioc_ros.core import AIOCModel, Demonstration, fit, fit_lp, objective, predict

from conftest import random_process


def random_demos(rng, n=4, T=5, Sd=6, Sl=5, K=3):
    d = random_process(rng, Sd, 3, T)
    l = random_process(rng, Sl, 2, T)
    L = rng.random((Sd, Sl))
    phi = rng.normal(size=(Sd, K))
    demos = []
    for _ in range(n):
        dn = d.with_initial(int(rng.integers(Sd)))
        ln = l.with_initial(int(rng.integers(Sl)))
        m = dn.marginals(rng.integers(0, 3, (T, Sd)))
        states = np.array([rng.choice(Sd, p=m[t] / m[t].sum()) for t in range(T)])
        demos.append(Demonstration.from_states(dn, ln, L, phi, states))
    return demos


def test_fit_and_fit_lp_reach_the_same_minimum(rng):
    compared = 0
    for _ in range(12):
        demos = random_demos(rng)
        lp = fit_lp(demos, bound=50.0)
        assert lp.converged
        # The LP is exact: its value is F at its own w, and no lower than any other F(w).
        assert objective(demos, lp.weights) == pytest.approx(lp.objective, abs=1e-7)
        sg = fit(demos, max_iter=400, step_size=0.5)
        assert sg.objective >= lp.objective - 1e-7
        for w in (np.zeros(3), sg.weights, np.clip(lp.weights + 0.1, -50, 50)):
            assert objective(demos, w) >= lp.objective - 1e-7
        if np.abs(lp.weights).max() < 49.0:     # F bounded below: both find its minimum
            assert sg.converged, sg.message
            assert sg.objective == pytest.approx(lp.objective, rel=1e-3, abs=1e-3)
            compared += 1
    assert compared >= 4


def test_fit_decreases_the_objective_and_reports_history(rng):
    demos = random_demos(rng)
    res = fit(demos, max_iter=50, step_size=0.5)
    F0 = objective(demos, np.zeros(3))
    # The exact LP gives min F: the problem lets F fall well below its start, and the fit
    # closes at least 95% of that gap in its 50 steps (its reported F is F at its w).
    best = fit_lp(demos, bound=50.0)
    assert best.converged and np.abs(best.weights).max() < 49.0      # an interior minimum
    assert F0 - best.objective > 0.05
    assert objective(demos, res.weights) == pytest.approx(res.objective, abs=1e-9)
    assert res.objective - best.objective <= 0.05 * (F0 - best.objective)
    assert res.history['objective'][0] == pytest.approx(F0, abs=1e-6)
    assert len(res.history['objective']) == res.iterations
    assert res.objective == pytest.approx(res.history['objective'].min())


def test_l2_regularisation_shrinks_the_weights(rng):
    demos = random_demos(rng)
    free = fit(demos, max_iter=150, step_size=0.5)
    shrunk = fit(demos, l2=5.0, max_iter=150, step_size=0.5)
    assert np.linalg.norm(shrunk.weights) < np.linalg.norm(free.weights)


def test_fit_lp_box_binds(rng):
    demos = random_demos(rng)
    res = fit_lp(demos, bound=0.01)
    assert np.all(np.abs(res.weights) <= 0.01 + 1e-9)


def test_predict_returns_a_certified_equilibrium(rng):
    demos = random_demos(rng)
    w = fit_lp(demos, bound=50.0).weights
    d = demos[0]
    res = predict(w, d.demonstrator, d.learner, d.loss, d.features)
    assert res.converged and res.gap <= 1e-6 * max(1, abs(res.value))
    assert res.learner_policy.shape == (d.learner.horizon, d.learner.n_states, d.learner.n_actions)


def test_model_round_trip_and_corrupt_file(tmp_path):
    m = AIOCModel(np.array([0.5, -1.0]), ['a', 'b'], {'task': 'grid', 'n': 3})
    path = tmp_path / 'model.npz'
    m.save(path)
    back = AIOCModel.load(path)
    np.testing.assert_array_equal(back.weights, m.weights)
    assert back.feature_names == ['a', 'b'] and back.metadata == {'task': 'grid', 'n': 3}
    assert not [p for p in tmp_path.iterdir() if p.name != 'model.npz']   # no temp left
    path.write_bytes(b'not a zip file')
    with pytest.raises(ValueError, match='not a valid aioc_ros model'):
        AIOCModel.load(path)


def test_demonstration_validation(rng):
    d = random_demos(rng, n=1)[0]
    with pytest.raises(ValueError, match='states'):
        Demonstration.from_states(d.demonstrator, d.learner, d.loss, d.features, [0, 1])
    with pytest.raises(ValueError, match='feature_counts'):
        Demonstration(d.demonstrator, d.learner, d.loss, d.features, np.zeros(2))
    with pytest.raises(ValueError, match='demonstrations'):
        fit([])


def test_core_imports_nothing_above_it():
    code = ('import sys, aioc_ros.core; '
            'bad = [m for m in sys.modules if m.startswith(("rclpy", "msg_adapters")) '
            'or (m.startswith("aioc_ros.") and not m.startswith("aioc_ros.core"))]; '
            'print(bad); sys.exit(1 if bad else 0)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_fit_lp_stall_rule_stops_early_and_says_so(rng):
    demos = random_demos(rng)
    res = fit_lp(demos, bound=50.0, ftol=1e9, patience=1)
    assert not res.converged and 'not proven optimal' in res.message
    assert res.iterations == 2


def test_fit_lp_warm_start_reaches_the_same_optimum_in_fewer_rounds(rng):
    demos = random_demos(rng, n=5)
    cold = fit_lp(demos[:4], bound=50.0)
    assert cold.converged and len(cold.strategies) == 4
    # Refit after one more demonstration arrives, from the earlier support.
    full = fit_lp(demos, bound=50.0)
    warm = fit_lp(demos, bound=50.0, warm_start=list(cold.strategies) + [None])
    assert warm.converged
    assert warm.objective == pytest.approx(full.objective, abs=1e-8)
    again = fit_lp(demos, bound=50.0, warm_start=warm.strategies)
    assert again.objective == pytest.approx(full.objective, abs=1e-8)
    assert again.iterations <= full.iterations
    with pytest.raises(ValueError, match='warm_start'):
        fit_lp(demos, warm_start=[None])


def test_fit_lp_resume_continues_to_the_cold_optimum_as_tasks_join_and_leave(rng):
    demos = random_demos(rng, n=6)
    first = fit_lp(demos[:4], bound=50.0)
    assert first.converged and first.gap == pytest.approx(0.0, abs=1e-6)
    # A demonstration joins: the same LP goes on (same objects keep their rows and columns).
    grown = fit_lp(demos[:5], bound=50.0, resume=first.lp_state)
    assert grown.converged
    assert grown.objective == pytest.approx(fit_lp(demos[:5], bound=50.0).objective, abs=1e-8)
    assert grown.history['priced'][0] == 5
    # One leaves and another joins; then the box changes.
    moved = fit_lp(demos[1:6], bound=50.0, resume=grown.lp_state)
    assert moved.objective == pytest.approx(fit_lp(demos[1:6], bound=50.0).objective, abs=1e-8)
    boxed = fit_lp(demos[1:6], bound=0.05, resume=moved.lp_state)
    assert boxed.objective == pytest.approx(fit_lp(demos[1:6], bound=0.05).objective, abs=1e-8)
    assert np.abs(boxed.weights).max() <= 0.05 + 1e-9
    assert boxed.lp_state.n_tasks == 5
    with pytest.raises(ValueError, match='resume'):
        fit_lp(demos, resume=object())
    with pytest.raises(ValueError, match='warm_start'):
        fit_lp(demos, resume=boxed.lp_state, warm_start=[None] * 6)


def test_fit_lp_gap_bounds_the_returned_weights_when_stopped_early(rng):
    checked = 0
    for _ in range(6):
        demos = random_demos(rng, n=5, T=6)
        best = fit_lp(demos, bound=5.0, tol=1e-10)
        assert best.converged
        for rounds in (1, 2, 3):
            early = fit_lp(demos, bound=5.0, max_iter=rounds, price_limit=2)
            assert all(p <= 2 for p in early.history['priced'])
            if early.converged:
                continue
            # F(w) at the returned w lies between the optimum and optimum + the certified gap.
            F = objective(demos, early.weights)
            assert early.gap >= 0
            assert best.objective - 1e-7 <= F <= best.objective + early.gap + 1e-7
            checked += 1
            uncertified = fit_lp(demos, bound=5.0, max_iter=rounds, price_limit=2, certify=False)
            assert np.isnan(uncertified.gap) or uncertified.converged
    assert checked >= 3


def test_fit_lp_price_limit_still_converges_to_the_optimum(rng):
    demos = random_demos(rng, n=6)
    full = fit_lp(demos, bound=50.0)
    limited = fit_lp(demos, bound=50.0, price_limit=2, max_iter=2000)
    assert limited.converged
    assert limited.objective == pytest.approx(full.objective, abs=1e-8)
    assert max(limited.history['priced']) <= 2
    with pytest.raises(ValueError, match='price_limit'):
        fit_lp(demos, price_limit=0)


def test_fit_lp_strategies_warm_start_a_game_without_their_own_subgame_lp(rng):
    from aioc_ros.core import solve_game
    demos = random_demos(rng, n=3)
    res = fit_lp(demos, bound=5.0)
    for d, sets in zip(demos, res.strategies):
        assert sets.lp is None          # fit_lp's sets carry no subgame LP of their own
        cold = solve_game(d.demonstrator, d.learner, d.loss, d.features, res.weights, tol=1e-10)
        warm = solve_game(d.demonstrator, d.learner, d.loss, d.features, res.weights, tol=1e-10,
                          warm_start=sets)
        assert warm.converged and warm.value == pytest.approx(cold.value, abs=1e-8)


def test_fit_lp_time_limit_stops_starting_rounds_and_still_certifies(rng):
    demos = random_demos(rng, n=4)
    res = fit_lp(demos, bound=50.0, time_limit=1e-9, price_limit=1)
    assert res.iterations == 1 and 'time_limit' in res.message
    assert res.gap >= 0 and res.history['certify_priced'][0] == 3
    with pytest.raises(ValueError, match='time_limit'):
        fit_lp(demos, time_limit=0)


def test_fit_lp_result_pickles_without_its_lp_state(rng):
    import pickle
    res = fit_lp(random_demos(rng, n=2), bound=5.0)
    assert res.lp_state is not None
    back = pickle.loads(pickle.dumps(res))
    assert back.lp_state is None and back.objective == res.objective


def test_fit_lp_stabilised_fits_return_certified_weights_of_the_same_minimum(rng):
    """Box step and smoothing change the path, not the answer: each returns a w whose F lies
    within its certified gap of the plain fit's exact minimum."""
    for _ in range(4):
        demos = random_demos(rng, n=5, T=6)
        plain = fit_lp(demos, bound=5.0, tol=1e-10, stabilisation=None)
        assert plain.converged
        for kw in (dict(stabilisation='box'), dict(stabilisation='box', smoothing=0.5),
                   dict(stabilisation=None, smoothing=0.5),
                   dict(stabilisation='box', trust_radius=0.01)):
            res = fit_lp(demos, bound=5.0, tol=1e-10, **kw)
            assert res.converged, (kw, res.message)
            F = objective(demos, res.weights)
            lower, upper = res.history['bounds']
            assert lower <= plain.objective + 1e-8 and F <= upper + 1e-8
            assert F == pytest.approx(plain.objective, abs=1e-7)
            assert np.all(np.abs(res.weights) <= 5.0 + 1e-9)
            # Stopped early, the returned w is still bounded by its gap.
            early = fit_lp(demos, bound=5.0, max_iter=3, **kw)
            if np.isfinite(early.gap):
                assert plain.objective - 1e-7 <= objective(demos, early.weights) \
                    <= plain.objective + early.gap + 1e-7


def test_fit_lp_stabilised_resume_reaches_the_cold_optimum(rng):
    demos = random_demos(rng, n=6)
    first = fit_lp(demos[:4], bound=50.0, smoothing=0.5)
    grown = fit_lp(demos[:5], bound=50.0, resume=first.lp_state, smoothing=0.5)
    cold = fit_lp(demos[:5], bound=50.0, stabilisation=None, tol=1e-10)
    assert grown.converged
    assert objective(demos[:5], grown.weights) == pytest.approx(cold.objective, abs=1e-6)
    boxed = fit_lp(demos[1:6], bound=0.05, resume=grown.lp_state)
    assert objective(demos[1:6], boxed.weights) == pytest.approx(
        fit_lp(demos[1:6], bound=0.05, stabilisation=None, tol=1e-10).objective, abs=1e-6)
    assert np.all(np.abs(boxed.weights) <= 0.05 + 1e-12)


def test_fit_lp_bad_stabilisation_arguments_name_themselves(rng):
    demos = random_demos(rng, n=1)
    with pytest.raises(ValueError, match='stabilisation'):
        fit_lp(demos, stabilisation='bundle')
    with pytest.raises(ValueError, match='smoothing'):
        fit_lp(demos, smoothing=1.0)
    with pytest.raises(ValueError, match='trust_radius'):
        fit_lp(demos, trust_radius=0.0)


def test_fit_lp_is_the_same_fit_on_one_or_two_pricing_threads(rng):
    """Priced strategies join their task's sets on the pricing threads, but each task is
    priced by one thread and the LP takes the new columns and rows in task order: the
    weights, objective and history do not depend on which thread finishes first."""
    demos = random_demos(rng, n=6, T=6, Sd=8, Sl=6, K=3)
    one = fit_lp(demos, bound=5.0, workers=1, max_iter=40)
    for _ in range(2):
        two = fit_lp(demos, bound=5.0, workers=2, max_iter=40)
        np.testing.assert_array_equal(one.weights, two.weights)
        assert one.objective == two.objective and one.iterations == two.iterations
        np.testing.assert_array_equal(one.history['objective'], two.history['objective'])
        np.testing.assert_array_equal(one.history['added'], two.history['added'])
