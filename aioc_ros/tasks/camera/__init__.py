"""The pan camera: its decision process and features (``model``), its demonstrations
(``sequences``), the forecast of the game state X over the planning horizon (``forecast``)
and the task behind the protocol of ``tasks/base.py`` (``task``).

``from aioc_ros.tasks import camera`` gives the model's names (``camera.state_index``, ...).
"""
from .model import *  # noqa: F401,F403  (the model's public names, as camera.X)
from .sequences import CameraSequence  # noqa: F401
