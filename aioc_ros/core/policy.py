"""From a mixture of deterministic policies to one Markov policy, and expected trajectories."""
from __future__ import annotations

import numpy as np


def mixture_policy(policies: np.ndarray, marginals: np.ndarray, weights: np.ndarray,
                   n_actions: int) -> np.ndarray:
    """The Markov policy with exactly the state marginals of a mixture of deterministic ones.

    ``pi[t, s, a] = sum_j q_j m_j[t, s] [delta_j[t, s] = a] / sum_j q_j m_j[t, s]``.

    Where no policy of the mixture reaches s at t, the denominator is 0 and any distribution
    preserves the marginals; we then use the weights alone, ``sum_j q_j [delta_j[t, s] = a]``, so
    that executing the policy off its own distribution still follows the mixture.

    Parameters
    ----------
    policies : (J, T, S) int
    marginals : (J, T, S)
    weights : (J,) non-negative, summing to 1
    """
    J, T, S = policies.shape
    keep = np.flatnonzero(weights > 0)
    numerator = np.zeros((T, S, n_actions))
    fallback = np.zeros((T, S, n_actions))
    t_idx, s_idx = np.indices((T, S))
    for j in keep:          # a handful of strategies carry weight; the work per j is vectorised
        # Within one policy every (t, s) names one action, so plain fancy-index += is exact.
        a = policies[j]
        numerator[t_idx, s_idx, a] += weights[j] * marginals[j]
        fallback[t_idx, s_idx, a] += weights[j]
    total = numerator.sum(axis=2, keepdims=True)
    reached = total > 1e-300
    pi = np.where(reached, numerator / np.where(reached, total, 1.0), fallback)
    return pi / pi.sum(axis=2, keepdims=True)


def expected_trajectory(marginals: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
    """Expected state coordinates per time step: ``marginals (T, S) @ coordinates (S, D)``."""
    return np.asarray(marginals) @ np.asarray(coordinates, dtype=float)
