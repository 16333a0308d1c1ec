"""Shared fixtures: small random decision processes and full policy enumeration."""
import itertools

import numpy as np
import pytest

from aioc_ros.core import DecisionProcess


def random_process(rng, S, A, T, K=2, initial=None, mask=None):
    succ = rng.integers(0, S, (A, S, K))
    prob = rng.random((A, S, K))
    prob /= prob.sum(axis=-1, keepdims=True)
    if initial is None:
        initial = rng.dirichlet(np.ones(S))
    return DecisionProcess.from_successors(succ, prob, initial, T, mask=mask)


def all_policies(S, A, T, mask=None):
    """Every deterministic time-varying policy (T, S), respecting a mask."""
    choices = [[a for a in range(A) if mask is None or mask[s, a]] for s in range(S)] * T
    for flat in itertools.product(*choices):
        yield np.array(flat).reshape(T, S)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
