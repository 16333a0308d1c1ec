"""The one in-memory form of camera-operator demonstrations, shared by simulator, bags and tasks."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAN_MIN_DEG = -30.0
PAN_MAX_DEG = 30.0
N_GAME_FEATURES = 14
FRAME_RATE_HZ = 60.0


@dataclass
class CameraSequence:
    """One demonstrated sequence: game state and the human operator's pan angle per frame.

    game_state : (T, 14) player-presence features X_t
    pan_deg    : (T,) the operator's pan angle in degrees, within [-30, 30]
    rate_hz    : frame rate (60 Hz in the paper's data)
    name       : identifier (e.g. 'seq_007')
    """

    game_state: np.ndarray
    pan_deg: np.ndarray
    rate_hz: float = FRAME_RATE_HZ
    name: str = ''

    def __post_init__(self):
        self.game_state = np.asarray(self.game_state, dtype=float)
        self.pan_deg = np.asarray(self.pan_deg, dtype=float)
        if self.game_state.ndim != 2 or self.pan_deg.shape != (self.game_state.shape[0],):
            raise ValueError(f'{self.name or "sequence"}: game_state (T, F) and pan_deg (T,) '
                             f'must agree, got {self.game_state.shape} and {self.pan_deg.shape}')

    def __len__(self) -> int:
        return self.pan_deg.shape[0]

    @property
    def pan_velocity_deg(self) -> np.ndarray:
        """Per-frame pan change (first frame: 0)."""
        return np.diff(self.pan_deg, prepend=self.pan_deg[:1])
