"""Named operator/game models: the bundled one and others that differ from it.

The bundled bags come from one simulated operator filming one simulated game
(:mod:`aioc_ros.data.basketball`). Settings that only suit that operator would look good here
and fail on a user's data, so these presets exist to test generalisation. They differ in what
the operator follows, reaction lag, dead band, pan speed, framing noise, the game's pace and
the detector's error rates. Defaults must not be tuned to any of them (docs/bags.md).

    get_operator('ball_watcher').simulate(n_sequences=46, seed=0)

``bundled`` is exactly ``GameParams()`` / ``OperatorParams()``: the bundled bags stay
reproducible from it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

from aioc_ros.data.basketball import (GameParams, OperatorParams, OvershootOperatorParams,
                                      PressGameParams, SmoothOperatorParams, ZoneGameParams,
                                      simulate_dataset)
from aioc_ros.tasks.camera.sequences import CameraSequence


@dataclass(frozen=True)
class OperatorModel:
    """One simulated operator filming one simulated game."""

    name: str
    description: str
    game: GameParams                  # or a subclass: another game (new_game)
    operator: Union[OperatorParams, SmoothOperatorParams, OvershootOperatorParams]

    def simulate(self, n_sequences: int = 46, seed: int = 0) -> list[CameraSequence]:
        """The model's sequences seq_000... (deterministic given `seed`)."""
        return simulate_dataset(n_sequences=n_sequences, seed=seed, game=self.game,
                                operator=self.operator)


OPERATORS: dict[str, OperatorModel] = {m.name: m for m in (
    OperatorModel(
        'bundled',
        'the bundled bags: frames between ball and players (ball weight 0.55, 0.4 s lead), '
        '0.2-0.35 s lag, 4-8 deg dead band, up to 2 deg/frame',
        GameParams(), OperatorParams()),
    OperatorModel(
        # Follows the ball alone and reacts quickly with a narrow dead band: many small, fast
        # corrections, jerky framing. Fast-paced game (more passes, fast breaks), a poor
        # detector (frequent occlusions, many false positives), so X_t says less about the ball.
        'ball_watcher',
        'follows the ball only (no lead), 0.08-0.15 s lag, 1.5-3 deg dead band, up to '
        '2.6 deg/frame with quick acceleration, more jitter; fast game, noisy detector',
        GameParams(pass_rate=1.5, shot_rate=0.45, fast_break_prob=0.75, steal_rate=0.09,
                   sprint_speed=7.6, miss_start_prob=0.05, miss_end_prob=0.15,
                   false_positive_rate=0.7, position_noise_m=0.6),
        OperatorParams(ball_weight=1.0, lead_s=0.0, lag_s=(0.08, 0.15),
                       dead_band_deg=(1.5, 3.0), settle_deg=0.5, gain_per_s=36.0,
                       max_speed_deg=2.6, max_accel_deg=0.6, hold_decay=0.3,
                       offset_sd_deg=0.6, jitter_sd_deg=0.15)),
    OperatorModel(
        # Frames the players' centroid and anticipates play strongly, but reacts late and lets
        # the error grow large before a slow, smooth pan; a strong, drifting framing
        # preference. Slow, deliberate game; a clean detector.
        'anticipator',
        'follows the players\' centroid (ball weight 0.1) with a 1.2 s lead, 0.45-0.7 s lag, '
        '8-12 deg dead band, slow pans (1.4 deg/frame, gentle acceleration), large drifting '
        'offset; slow game, clean detector',
        GameParams(pass_rate=0.6, shot_rate=0.25, min_set_s=3.0, steal_rate=0.03,
                   fast_break_prob=0.25, set_speed=2.4, jog_speed=4.0,
                   miss_start_prob=0.008, miss_end_prob=0.35, false_positive_rate=0.08,
                   position_noise_m=0.15),
        OperatorParams(ball_weight=0.1, lead_s=1.2, lag_s=(0.45, 0.7),
                       dead_band_deg=(8.0, 12.0), settle_deg=1.5, gain_per_s=14.0,
                       max_speed_deg=1.4, max_accel_deg=0.12, hold_decay=0.7,
                       offset_sd_deg=2.5, offset_tau_s=6.0, jitter_sd_deg=0.04)),
    OperatorModel(
        # The held-out model ("data nobody has seen"): written before any method was
        # run on it and never used to choose anything. Frames mostly the players with a
        # moderate lead, reacts at a medium lag with a dead band that varies widely from one
        # sequence to the next, pans at a medium speed, with a large quick-drifting offset and
        # more hand jitter. A game of medium pace; a detector with long occlusions and a
        # moderate false-positive rate.
        'held_out',
        'follows 0.3 ball + 0.7 players\' centroid with a 0.8 s lead, 0.3-0.55 s lag, '
        '3-10 deg dead band (wide spread between sequences), up to 1.7 deg/frame, accel 0.2, '
        'offset 1.8 deg drifting over 2 s, jitter 0.1; medium game, long occlusions',
        GameParams(pass_rate=1.1, shot_rate=0.3, min_set_s=2.0, steal_rate=0.06,
                   fast_break_prob=0.4, sprint_speed=7.2, jog_speed=4.8, set_speed=2.7,
                   miss_start_prob=0.012, miss_end_prob=0.08, false_positive_rate=0.4,
                   position_noise_m=0.4),
        OperatorParams(ball_weight=0.3, lead_s=0.8, lag_s=(0.3, 0.55),
                       dead_band_deg=(3.0, 10.0), settle_deg=1.0, gain_per_s=18.0,
                       max_speed_deg=1.7, max_accel_deg=0.2, hold_decay=0.6,
                       offset_sd_deg=1.8, offset_tau_s=2.0, jitter_sd_deg=0.1)),
    # Two models that differ from the four above in the game itself, not only in its rates,
    # and in how the operator moves; like held_out, written before any method was run on
    # them, and nothing is chosen on them.
    OperatorModel(
        # A slow half-court game against a 2-3 zone that drifts slowly toward the ball;
        # possession changes about every ten seconds, so most clips are one set. The operator
        # has no dead band: a lagging low-pass of the framing error (never still, always
        # behind), no anticipation, a very slowly drifting offset. Camera further back.
        'zone_smooth',
        'zone defence drifting with the ball, rare possession changes (about every 10 s), '
        'short frequent occlusions; operator 0.45 ball + 0.55 centroid, no lead, 0.5-0.8 s '
        'lag, no dead band: first-order pan with a 0.7-1.2 s time constant, up to 1.2 '
        'deg/frame, accel 0.08, offset 1.5 deg drifting over 8 s; camera 14 m back',
        ZoneGameParams(),
        SmoothOperatorParams(camera_distance_m=14.0)),
    OperatorModel(
        # A fast 4-on-4 game with a full-court press: many steals and fast breaks, possession
        # every two to three seconds, both teams running together; a noisy detector. The
        # operator follows the ball with a lead along the run and overshoots: springy
        # under-damped pans past the target and back, with a small dead band.
        'press_overshoot',
        '4 on 4, full-court press, many steals and fast breaks, noisy detector; operator '
        '0.7 ball + 0.3 centroid, 0.6 s lead, 0.12-0.25 s lag, 1.5-3 deg dead band, '
        'under-damped pans (5-7 rad/s, damping 0.25-0.4: 25-45% overshoot), up to 2.2 '
        'deg/frame, offset 0.8 deg',
        PressGameParams(),
        OvershootOperatorParams()),
)}


def operator_names() -> list[str]:
    return list(OPERATORS)


def get_operator(name: str) -> OperatorModel:
    """The named model; ValueError listing the names for an unknown one."""
    try:
        return OPERATORS[name]
    except KeyError:
        raise ValueError(f'unknown operator model {name!r}; known: '
                         f'{", ".join(OPERATORS)}') from None
