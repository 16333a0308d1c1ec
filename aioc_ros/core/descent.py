"""Diagonal-AdaGrad (sub)gradient descent that keeps the best iterate.

One loop for every learner of weights in the package: Algorithm 2 (:func:`aioc_ros.core.fit`),
MMP and MaxEnt IRL. The objectives are convex but piecewise linear (AIOC, MMP) or nearly so,
where a plain subgradient method circles the minimum: AdaGrad makes the step invariant to each
feature's scale, the best iterate is what is returned, and on a stall the descent either stops
or (``restart_min_step``) restarts from the best iterate with half the step.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np


@dataclass
class DescentResult:
    x: np.ndarray            # best iterate
    fun: float               # objective at x
    grad_norm: float         # |g| at x
    info: dict               # what the objective reported with x
    iterations: int
    converged: bool
    message: str
    history: dict = field(repr=False, default_factory=dict)
    time: float = 0.0


def adagrad_minimize(fun: Callable[[np.ndarray], tuple], x0: np.ndarray, *, step_size: float,
                     max_iter: int, gtol: float, ftol: float, patience: int,
                     restart_min_step: Optional[float] = None,
                     project: Optional[Callable[[np.ndarray], np.ndarray]] = None,
                     progress=None, callback: Optional[Callable] = None) -> DescentResult:
    """Minimise ``fun`` from ``x0``.

    ``fun(x)`` returns ``(F, g, info)``: the objective, a (projected) subgradient, and a dict
    whose scalar entries are recorded in the history and which is returned with the best x.

    Stops when ``|g| <= gtol``, after ``max_iter`` evaluations, or when the best objective has
    not improved by ``ftol * max(1, |F|)`` for ``patience`` evaluations; with
    ``restart_min_step`` a stall instead halves the step and restarts from the best iterate,
    and the descent stops once the step is below ``restart_min_step * step_size``.
    ``project`` maps every new iterate back onto the feasible set (e.g. w >= 0). ``progress``
    is an optional tqdm bar; ``callback(iteration, x, F, g)`` is called after each evaluation.
    """
    start = time.perf_counter()
    x = np.array(x0, dtype=float)
    accum = np.zeros_like(x)
    step = step_size
    best_F, best_x, best_gnorm, best_g, best_info = np.inf, x.copy(), np.inf, np.zeros_like(x), {}
    since_best = 0
    hist: dict = {'objective': [], 'gradient_norm': [], 'time': []}
    converged, message = False, f'max_iter={max_iter} reached'
    it = 0
    for it in range(1, max_iter + 1):
        F, g, info = fun(x)
        gnorm = float(np.linalg.norm(g))
        hist['objective'].append(F)
        hist['gradient_norm'].append(gnorm)
        hist['time'].append(time.perf_counter() - start)
        for key, value in info.items():
            if np.ndim(value) == 0:
                hist.setdefault(key, []).append(value)
        if callback is not None:
            callback(it, x.copy(), F, g)
        if progress is not None:
            progress.update(1)
            progress.set_postfix(F=f'{F:.5g}', g=f'{gnorm:.3g}')
        if F < best_F - ftol * max(1.0, abs(best_F) if np.isfinite(best_F) else 1.0):
            best_F, best_x, best_gnorm, best_g, best_info = F, x.copy(), gnorm, g.copy(), info
            since_best = 0
        else:
            since_best += 1
        if gnorm <= gtol:
            if F <= best_F:
                best_F, best_x, best_gnorm, best_info = F, x.copy(), gnorm, info
            converged, message = True, 'gradient norm below gtol'
            break
        if since_best >= patience:
            if restart_min_step is None:
                converged, message = True, f'objective stalled for {patience} iterations'
                break
            step /= 2.0
            if step < restart_min_step * step_size:
                converged, message = True, 'step size below min_step after repeated stalls'
                break
            x, accum, since_best, g = best_x.copy(), np.zeros_like(x), 0, best_g.copy()
        accum += g * g
        x = x - step * g / (np.sqrt(accum) + 1e-12)
        if project is not None:
            x = project(x)
    return DescentResult(x=best_x, fun=best_F, grad_norm=best_gnorm, info=best_info,
                         iterations=it, converged=converged, message=message,
                         history={k: np.asarray(v) for k, v in hist.items()},
                         time=time.perf_counter() - start)
