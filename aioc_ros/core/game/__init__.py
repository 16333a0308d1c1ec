"""The AIOC game for fixed weights: payoffs from marginals, subgame LP, double oracle.

Rows are learner policies j (the learner minimises), columns adversary policies k (the
adversary maximises)::

    M[j, k] = l[j, k] + psi_k,   l[j, k] = sum_t ml_j[t] . (L^T md_k[t]),   psi_k = w . Phi_k

with ``Phi_k = E[sum_t phi(S_t) | adversary policy k]``. Only ``psi`` depends on w, and with
``sum_j q_j = 1`` the LP row of column k, ``sum_j M[j, k] q_j <= v``, is
``sum_j l[j, k] q_j - v <= -psi_k``: a new w changes only row bounds, so HiGHS re-solves from
the previous basis and the strategy sets carry over between w steps (Algorithm 2).

The package, one part each: :mod:`.stacks` (growable storage), :mod:`.highs_lp` (the subgame
LP in HiGHS), :mod:`.subgame` (the matrix
game over the strategy sets: HiGHS or the compiled simplex), :mod:`.strategy_sets` (the
policies found so far and their payoffs), :mod:`.double_oracle` (``solve_game``, the plain and
multi-response double oracle), :mod:`.stabilized` (the default method).
"""
from .double_oracle import METHODS, GameResult, solve_game
from .strategy_sets import StrategySets, q_pad
from .highs_lp import new_highs, solve_matrix_game
from .subgame import COMPILED_MAX_ENTRIES, SUBGAMES
# The subgame classes, by these names, for the benchmarks that time their solves.
from .highs_lp import _SubgameLP  # noqa: F401
from .subgame import _Subgame  # noqa: F401

__all__ = ['COMPILED_MAX_ENTRIES', 'GameResult', 'METHODS', 'SUBGAMES', 'StrategySets', 'new_highs',
           'q_pad', 'solve_game', 'solve_matrix_game']
