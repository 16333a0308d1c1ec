"""Pure numpy/scipy/HiGHS/numba core of aioc_ros: no ROS imports here or below.

Decision processes (forward and backward passes), the AIOC game for fixed weights (double
oracle with a certified gap), learning of the weights (Algorithm 2), and prediction.
"""
from .game import GameResult, StrategySets, solve_game, solve_matrix_game
from .learn import AIOCModel, Demonstration, FitResult, evaluate, fit, objective, predict
from .learn_lp import LPState, fit_lp
from .policy import expected_trajectory, mixture_policy
from .process import BestResponse, DecisionProcess
from .structures import Features, ProductFeatures, StateLoss, as_features, as_loss

__all__ = [
    'AIOCModel', 'BestResponse', 'DecisionProcess', 'Demonstration', 'Features', 'FitResult',
    'GameResult', 'LPState', 'ProductFeatures', 'StateLoss', 'StrategySets', 'as_features', 'as_loss',
    'evaluate', 'expected_trajectory', 'fit', 'fit_lp', 'mixture_policy', 'objective', 'predict',
    'solve_game', 'solve_matrix_game',
]
