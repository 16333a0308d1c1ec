"""Synthetic basketball games filmed by a simulated human camera operator (paper section 5.2).

SYNTHETIC STAND-IN. The paper's data (46 sequences recorded at high-school games by a human
camera operator, Chen and Carr 2015) were never published. This module produces data with the
same statistics and the same structure so that the camera experiment runs end to end:

- 46 sequences at 60 Hz, lengths 300..450 frames with mean 376;
- X_t: a 14-dim player-presence vector per frame: the detected players in 14 equal zones along
  the court's long axis, divided by the 10 players on court (so the entries sum to about 1;
  a simulated detector misses players and adds false positives, as a vision system would);
- theta_t: the operator's pan angle in degrees within [-30, 30], mostly changing by less than
  2 deg per frame (the camera process's velocity levels are -2..2 deg per frame).

The game: 10 players (team 0 attacks the right basket, team 1 the left), possession changes
after made shots, defensive rebounds and steals; after a change the teams run the length of
the court (a fast break after steals and many defensive rebounds, with one player leaking out
and an outlet pass), then settle into a half-court set with passes around the perimeter.

The operator: looks at a focus point between the ball and the players' centroid, anticipates
a little in the direction of play, reacts only after a lag of 0.2-0.35 s, holds the camera
still while the framing error is within a dead band and then pans to recentre with a bounded
speed (2 deg per frame) and acceleration, keeps an idiosyncratic, slowly drifting framing
offset and has hand jitter. So theta_t is a noisy, lagged, smoothed function of where
the players are: linear regression on X_t predicts it reasonably but noisily.

Everything is seeded: `simulate_dataset(seed=s)` gives the same data on every machine.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aioc_ros.tasks.camera.sequences import (FRAME_RATE_HZ, N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG,
                                     CameraSequence)

# Court geometry in metres (a high-school court is 25.6 x 15.2 m; a round 28 x 15 keeps the
# zones 2 m wide). x runs along the long axis, y across; the camera sits at mid-court.
COURT_LENGTH_M = 28.0
COURT_WIDTH_M = 15.0
BASKET_INSET_M = 1.6
N_PLAYERS = 10
TEAM_SIZE = 5

# Half-court formation, as (distance from the basket along x, y): point guard, two wings,
# two bigs. Offence targets wander around these spots.
_FORMATION = np.array([[7.5, 7.5], [5.5, 2.5], [5.5, 12.5], [2.5, 5.0], [1.5, 10.5]])


@dataclass(frozen=True)
class GameParams:
    """Rates (per second) and speeds (m/s) of the simulated game."""

    pass_rate: float = 0.9            # half-court passes
    shot_rate: float = 0.35           # half-court shots, after min_set_s
    min_set_s: float = 1.5
    steal_rate: float = 0.05
    make_prob: float = 0.45
    defensive_rebound_prob: float = 0.7
    fast_break_prob: float = 0.5      # after a defensive rebound (always after a steal)
    sprint_speed: float = 7.0
    jog_speed: float = 4.5
    set_speed: float = 3.0
    accel: float = 6.0                # m/s^2
    wander_m: float = 1.6             # spread of offence players around their spots
    wander_tau_s: float = 1.2
    ball_speed: float = 13.0
    # Detector that produces X_t.
    miss_start_prob: float = 0.02     # per frame: a player becomes occluded
    miss_end_prob: float = 0.25       # per frame: an occluded player is found again
    false_positive_rate: float = 0.25  # per frame (Poisson)
    position_noise_m: float = 0.3

    def new_game(self, rng: np.random.Generator, dt: float) -> '_Game':
        """A game in its first frame (man-to-man defence, 5 on 5); other game models override
        this."""
        return _Game(rng, self, dt)


@dataclass(frozen=True)
class OperatorParams:
    """The simulated human operator. Angles in degrees, times in seconds."""

    camera_distance_m: float = 12.0   # from the near sideline
    ball_weight: float = 0.55         # focus = w * ball + (1 - w) * players' centroid
    lead_s: float = 0.4               # anticipation along the players' mean velocity
    lag_s: tuple = (0.2, 0.35)        # reaction delay, drawn per sequence
    # Intermittent control, as human operators of pan heads do: hold still while the error is
    # small, start a corrective pan once it exceeds the dead band (drawn per sequence), stop
    # once the shot is recentred.
    dead_band_deg: tuple = (4.0, 8.0)
    settle_deg: float = 0.8
    gain_per_s: float = 24.0          # while panning: desired pan rate = gain * error
    max_speed_deg: float = 2.0        # per frame
    max_accel_deg: float = 0.3        # per frame^2
    hold_decay: float = 0.5           # per frame, of the pan rate while holding
    offset_sd_deg: float = 1.2        # framing preference, slowly drifting
    offset_tau_s: float = 3.0
    jitter_sd_deg: float = 0.06       # per frame hand jitter

    def pan(self, focus_deg: np.ndarray, rng: np.random.Generator,
            rate_hz: float = FRAME_RATE_HZ) -> np.ndarray:
        """The operator's pan following `focus_deg` (:func:`operator_pan`); other operator
        models override this."""
        return operator_pan(focus_deg, rng, self, rate_hz)


def _basket_x(team: int) -> float:
    """x of the basket that `team` attacks."""
    return COURT_LENGTH_M - BASKET_INSET_M if team == 0 else BASKET_INSET_M


def _spots(team: int, offence: bool, formation: np.ndarray = _FORMATION) -> np.ndarray:
    """(n, 2) half-court spots of `formation` for `team` at the end where the offence
    attacks."""
    attack = team if offence else 1 - team
    bx = _basket_x(attack)
    toward_centre = -1.0 if attack == 0 else 1.0
    spots = np.column_stack([bx + toward_centre * formation[:, 0], formation[:, 1]])
    if not offence:
        # Defenders stand between their man's spot and the basket.
        spots = spots + 0.35 * (np.array([bx, COURT_WIDTH_M / 2]) - spots)
    return spots


class _Game:
    """State machine of one simulated game; step() advances one frame."""

    def __init__(self, rng: np.random.Generator, params: GameParams, dt: float):
        self.rng, self.p, self.dt = rng, params, dt
        self.offence = int(rng.integers(2))
        self.phase = 'halfcourt' if rng.random() < 0.6 else 'transition'
        self.fast_break = False
        self.phase_time = 0.0
        self.leaker = -1
        pos = np.empty((N_PLAYERS, 2))
        for team in (0, 1):
            # Start a transition mid-court, a half-court set at its end.
            spots = _spots(team, team == self.offence)
            if self.phase == 'transition':
                spots = spots.copy()
                spots[:, 0] = COURT_LENGTH_M / 2 + rng.normal(0, 3, TEAM_SIZE)
            pos[team * TEAM_SIZE:(team + 1) * TEAM_SIZE] = spots + rng.normal(0, 1, (TEAM_SIZE, 2))
        self.pos = pos
        self.vel = np.zeros_like(pos)
        self.wander = rng.normal(0, params.wander_m, (N_PLAYERS, 2))
        self.holder = self._team_idx(self.offence)[0]
        self.flight = None            # (start xy, end xy, duration, elapsed, on_arrival)
        self.ball = self.pos[self.holder].copy()

    @staticmethod
    def _team_idx(team: int) -> np.ndarray:
        return np.arange(team * TEAM_SIZE, (team + 1) * TEAM_SIZE)

    def _change_possession(self, fast_break: bool, holder: int | None = None):
        self.offence = 1 - self.offence
        self.phase, self.phase_time, self.fast_break = 'transition', 0.0, fast_break
        off = self._team_idx(self.offence)
        if holder is None:
            # Rebound or inbound: the new offence's player nearest their own (defended) basket.
            own_basket = _basket_x(1 - self.offence)
            holder = off[np.argmin(np.abs(self.pos[off, 0] - own_basket))]
        self.holder = int(holder)
        others = off[off != self.holder]
        self.leaker = int(self.rng.choice(others)) if fast_break else -1

    def _throw(self, target_xy: np.ndarray, on_arrival):
        start = self.ball.copy()
        duration = max(np.linalg.norm(target_xy - start) / self.p.ball_speed, 0.2)
        self.flight = [start, target_xy.copy(), duration, 0.0, on_arrival]
        self.holder = -1

    def _targets(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-player target positions and top speeds for this frame."""
        p = self.p
        targets = np.empty((N_PLAYERS, 2))
        speeds = np.empty(N_PLAYERS)
        off, dfn = self._team_idx(self.offence), self._team_idx(1 - self.offence)
        off_spots = _spots(self.offence, True) + self.wander[off]
        targets[off] = off_spots
        # Each defender marks the offence player with the same slot, between him and the basket.
        bx = np.array([_basket_x(self.offence), COURT_WIDTH_M / 2])
        targets[dfn] = self.pos[off] + 0.35 * (bx - self.pos[off]) + 0.3 * self.wander[dfn]
        if self.phase == 'halfcourt':
            speeds[:] = p.set_speed
        else:
            speeds[:] = p.sprint_speed if self.fast_break else p.jog_speed
            # Retreating defenders run back to their spots first.
            home = _spots(1 - self.offence, False)
            behind = np.abs(self.pos[dfn, 0] - bx[0]) > np.abs(home[:, 0] - bx[0]) + 2.0
            targets[dfn] = np.where(behind[:, None], home, targets[dfn])
            if self.leaker >= 0:
                # The leaker runs to a metre in front of the basket.
                in_front = -np.sign(bx[0] - COURT_LENGTH_M / 2) * 1.0
                targets[self.leaker] = bx + np.array([in_front, 0.0])
                speeds[self.leaker] = p.sprint_speed * 1.08
        return targets, speeds

    def step(self):
        p, dt, rng = self.p, self.dt, self.rng
        self.phase_time += dt
        # Offence players wander around their spots (Ornstein-Uhlenbeck).
        a = dt / p.wander_tau_s
        noise = rng.normal(size=self.wander.shape)
        self.wander += -a * self.wander + p.wander_m * np.sqrt(2 * a) * noise

        targets, speeds = self._targets()
        delta = targets - self.pos
        dist = np.linalg.norm(delta, axis=1, keepdims=True)
        # Arrive smoothly: slow down within ~1 s of the target.
        want = delta / np.maximum(dist, 1e-9) * np.minimum(speeds[:, None], dist * 1.5)
        dv = want - self.vel
        dv_norm = np.linalg.norm(dv, axis=1, keepdims=True)
        self.vel += dv * np.minimum(1.0, p.accel * dt / np.maximum(dv_norm, 1e-9))
        self.pos += self.vel * dt
        self.pos[:, 0] = np.clip(self.pos[:, 0], 0.0, COURT_LENGTH_M)
        self.pos[:, 1] = np.clip(self.pos[:, 1], 0.0, COURT_WIDTH_M)

        if self.flight is not None:
            start, end, duration, elapsed, on_arrival = self.flight
            elapsed += dt
            self.flight[3] = elapsed
            self.ball = start + (end - start) * min(elapsed / duration, 1.0)
            if elapsed >= duration:
                self.flight = None
                on_arrival()
        else:
            self.ball = self.pos[self.holder].copy()
            self._decide()

    def _decide(self):
        """Random events while a player holds the ball."""
        p, dt, rng = self.p, self.dt, self.rng
        off = self._team_idx(self.offence)
        bx = _basket_x(self.offence)
        depth = abs(self.pos[self.holder, 0] - bx)
        if rng.random() < p.steal_rate * dt:
            dfn = self._team_idx(1 - self.offence)
            thief = dfn[np.argmin(np.linalg.norm(self.pos[dfn] - self.pos[self.holder], axis=1))]
            self._change_possession(fast_break=True, holder=thief)
            return
        if self.phase == 'transition':
            if self.leaker >= 0 and self.holder != self.leaker and rng.random() < 2.0 * dt \
                    and abs(self.pos[self.leaker, 0] - bx) < depth - 3:
                # Outlet / long pass ahead to the leaking player.
                receiver = self.leaker
                self._throw(self.pos[receiver] + self.vel[receiver] * 0.5,
                            lambda r=receiver: self._receive(r))
            elif self.holder == self.leaker and depth < 2.5:
                self._shoot()
            elif depth < 9.0 or self.phase_time > 6.0:
                self.phase, self.phase_time, self.leaker = 'halfcourt', 0.0, -1
            return
        if self.phase_time > p.min_set_s and rng.random() < p.shot_rate * dt:
            self._shoot()
        elif rng.random() < p.pass_rate * dt:
            receiver = int(rng.choice(off[off != self.holder]))
            self._throw(self.pos[receiver] + self.vel[receiver] * 0.3,
                        lambda r=receiver: self._receive(r))

    def _receive(self, receiver: int):
        self.holder = receiver

    def _shoot(self):
        bx = np.array([_basket_x(self.offence), COURT_WIDTH_M / 2])
        self._throw(bx, self._shot_lands)

    def _shot_lands(self):
        p, rng = self.p, self.rng
        if rng.random() < p.make_prob:
            self._change_possession(fast_break=False)
        elif rng.random() < p.defensive_rebound_prob:
            self._change_possession(fast_break=rng.random() < p.fast_break_prob)
        else:
            off = self._team_idx(self.offence)
            self.holder = int(off[np.argmin(np.linalg.norm(self.pos[off] - self.ball, axis=1))])
            self.phase_time = 0.0


def presence_features(player_x: np.ndarray, rng: np.random.Generator | None = None,
                      params: GameParams = GameParams()) -> np.ndarray:
    """X_t from player x positions (T, N) in metres: detections per court zone / 10.

    With `rng`, a detector is simulated: occlusions that last several frames, false positives
    and position noise. Without it the exact occupancy is returned.
    """
    player_x = np.asarray(player_x, dtype=float)
    if player_x.ndim != 2:
        raise ValueError(f'player_x must be (T, N), got shape {player_x.shape}')
    n_frames, n_players = player_x.shape
    zone_w = COURT_LENGTH_M / N_GAME_FEATURES
    x = player_x
    seen = np.ones_like(x, dtype=bool)
    if rng is not None:
        x = x + rng.normal(0, params.position_noise_m, x.shape)
        # Occlusions: a two-state Markov chain per player (this loop is over time, cheap).
        missing = np.zeros(n_players, dtype=bool)
        u = rng.random(x.shape)
        for t in range(n_frames):
            missing = np.where(missing, u[t] >= params.miss_end_prob, u[t] < params.miss_start_prob)
            seen[t] = ~missing
    zones = np.clip((x // zone_w).astype(int), 0, N_GAME_FEATURES - 1)
    counts = np.zeros((n_frames, N_GAME_FEATURES))
    rows = np.broadcast_to(np.arange(n_frames)[:, None], x.shape)
    np.add.at(counts, (rows[seen], zones[seen]), 1.0)
    if rng is not None:
        n_false = rng.poisson(params.false_positive_rate, n_frames)
        fp_rows = np.repeat(np.arange(n_frames), n_false)
        fp_zones = rng.integers(0, N_GAME_FEATURES, fp_rows.size)
        np.add.at(counts, (fp_rows, fp_zones), 1.0)
    return counts / N_PLAYERS


def pan_toward(xy: np.ndarray, camera_distance_m: float) -> np.ndarray:
    """Pan angle (deg) that centres court point(s) xy (..., 2); the camera is at mid-court,
    `camera_distance_m` behind the near sideline. Negative pans look left (x small)."""
    xy = np.asarray(xy, dtype=float)
    return np.degrees(np.arctan2(xy[..., 0] - COURT_LENGTH_M / 2, xy[..., 1] + camera_distance_m))


def operator_pan(focus_deg: np.ndarray, rng: np.random.Generator,
                 params: OperatorParams = OperatorParams(), rate_hz: float = FRAME_RATE_HZ,
                 lag_frames: int | None = None) -> np.ndarray:
    """The operator's pan (deg) following a desired pan `focus_deg` (T,) with lag, a bounded
    speed and acceleration, a drifting framing offset and jitter; clipped to [-30, 30]."""
    focus_deg = np.asarray(focus_deg, dtype=float)
    n = focus_deg.shape[0]
    if lag_frames is None:
        lag_frames = int(round(rng.uniform(*params.lag_s) * rate_hz))
    if lag_frames < 0:
        raise ValueError(f'lag_frames must be >= 0, got {lag_frames}')
    # What the operator reacts to at frame t is what happened lag_frames earlier.
    seen = np.concatenate([np.full(lag_frames, focus_deg[0]), focus_deg])[:n]
    a = 1.0 / (params.offset_tau_s * rate_hz)
    offset_noise = rng.normal(0, params.offset_sd_deg * np.sqrt(2 * a), n).tolist()
    jitter = rng.normal(0, params.jitter_sd_deg, n).tolist()
    seen = seen.tolist()
    gain = params.gain_per_s / rate_hz
    dead_band = rng.uniform(*params.dead_band_deg)
    pan = np.empty(n)
    theta = float(np.clip(seen[0], PAN_MIN_DEG, PAN_MAX_DEG))
    vel, offset, panning = 0.0, float(rng.normal(0, params.offset_sd_deg)), False
    for t in range(n):  # a feedback loop: inherently sequential
        offset += -a * offset + offset_noise[t]
        error = seen[t] + offset - theta
        if panning:
            panning = abs(error) > params.settle_deg or abs(vel) > 0.2
        else:
            panning = abs(error) > dead_band
        if panning:
            # No faster than allows stopping on target at the acceleration limit (no overshoot).
            speed = min(params.max_speed_deg, gain * abs(error),
                        math.sqrt(2 * params.max_accel_deg * abs(error)))
            accel = math.copysign(speed, error) - vel
            vel += max(-params.max_accel_deg, min(params.max_accel_deg, accel))
        else:
            vel *= params.hold_decay
        theta += vel + jitter[t]
        if not PAN_MIN_DEG <= theta <= PAN_MAX_DEG:  # the pan head's end stops
            theta, vel = max(PAN_MIN_DEG, min(PAN_MAX_DEG, theta)), 0.0
        pan[t] = theta
    return pan


def simulate_sequence(rng: np.random.Generator, n_frames: int, *, name: str = '',
                      rate_hz: float = FRAME_RATE_HZ, game: GameParams = GameParams(),
                      operator: OperatorParams = OperatorParams(),
                      burn_in_s: float = 3.0) -> CameraSequence:
    """One clip of `n_frames` frames: a game simulated for `burn_in_s` + the clip (so players
    and operator have settled), its presence features X_t and the operator's pan."""
    if int(n_frames) != n_frames or n_frames < 2:
        raise ValueError(f'n_frames must be an integer >= 2, got {n_frames!r}')
    if not rate_hz > 0:
        raise ValueError(f'rate_hz must be > 0, got {rate_hz!r}')
    if burn_in_s < 0:
        raise ValueError(f'burn_in_s must be >= 0, got {burn_in_s!r}')
    n_frames = int(n_frames)
    n_burn = int(round(burn_in_s * rate_hz))
    total = n_burn + n_frames
    sim = game.new_game(rng, 1.0 / rate_hz)
    pos = np.empty((total,) + sim.pos.shape)
    vel = np.empty((total,) + sim.pos.shape)
    ball = np.empty((total, 2))
    for t in range(total):
        sim.step()
        pos[t], vel[t], ball[t] = sim.pos, sim.vel, sim.ball
    centroid = pos.mean(axis=1) + operator.lead_s * vel.mean(axis=1)
    focus = operator.ball_weight * ball + (1 - operator.ball_weight) * centroid
    desired = np.clip(pan_toward(focus, operator.camera_distance_m), PAN_MIN_DEG, PAN_MAX_DEG)
    pan = operator.pan(desired, rng, rate_hz)
    features = presence_features(pos[:, :, 0], rng, game)
    return CameraSequence(game_state=features[n_burn:], pan_deg=pan[n_burn:], rate_hz=rate_hz,
                          name=name)


def sequence_lengths(n_sequences: int, rng: np.random.Generator, mean_length: int = 376,
                     min_length: int = 300, max_length: int = 450) -> np.ndarray:
    """Lengths spread over [min_length, max_length] whose mean is mean_length (to within
    1/n_sequences)."""
    if not min_length <= mean_length <= max_length or min_length < 2:
        raise ValueError(f'need 2 <= min_length <= mean_length <= max_length, got '
                         f'{min_length}, {mean_length}, {max_length}')
    half = min(mean_length - min_length, max_length - mean_length)
    lengths = mean_length + rng.integers(-half, half + 1, n_sequences)
    # Pull the sample mean onto the target (the paper reports 376 on average): spread the
    # residual total one frame at a time over sequences that stay within the bounds.
    residual = int(mean_length * n_sequences - lengths.sum())
    step = int(np.sign(residual))
    while residual:
        room = np.flatnonzero((lengths + step >= min_length) & (lengths + step <= max_length))
        pick = rng.choice(room, size=min(abs(residual), room.size), replace=False)
        lengths[pick] += step
        residual -= step * pick.size
    return lengths


def simulate_dataset(n_sequences: int = 46, seed: int = 0, *, mean_length: int = 376,
                     min_length: int = 300, max_length: int = 450,
                     rate_hz: float = FRAME_RATE_HZ, game: GameParams = GameParams(),
                     operator: OperatorParams = OperatorParams()) -> list[CameraSequence]:
    """The synthetic stand-in for the paper's 46 basketball sequences (names seq_000...).

    The paper trains on the first 23 and tests on the last 23. Deterministic given `seed`;
    each sequence is simulated from its own child generator.
    """
    if int(n_sequences) != n_sequences or n_sequences < 1:
        raise ValueError(f'n_sequences must be a positive integer, got {n_sequences!r}')
    length_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))
    lengths = sequence_lengths(int(n_sequences), length_rng,
                               mean_length, min_length, max_length)
    children = np.random.SeedSequence(seed, spawn_key=(1,)).spawn(int(n_sequences))
    return [simulate_sequence(np.random.default_rng(child), int(n), name=f'seq_{k:03d}',
                              rate_hz=rate_hz, game=game, operator=operator)
            for k, (child, n) in enumerate(zip(children, lengths))]


# -- other games and operators ------------------------------------------------------------------
# Models that differ from the bundled one in the game as well as in the operator, for testing
# whether settings chosen on one data set carry over (aioc_ros/data/operators.py). Written from
# their descriptions, not fitted to any method's result.

# A 2-3 zone as (distance from the defended basket along x, y): two guards up top, two wings
# and the centre along the baseline.
_ZONE_2_3 = np.array([[6.0, 5.0], [6.0, 10.0], [1.8, 2.2], [1.2, 7.5], [1.8, 12.8]])


@dataclass(frozen=True)
class ZoneGameParams(GameParams):
    """A slow half-court game against a 2-3 zone, where possession rarely changes.

    The defence does not mark players: it holds the zone's five spots in front of its basket,
    and the whole zone drifts slowly (low-pass, `zone_tau_s`) toward the ball, by
    `zone_follow` of the ball's offset from the zone's centre. Few shots, few steals, many
    offensive rebounds: a possession lasts about ten seconds, longer than most clips, so a clip
    is mostly one half-court set with the ball swung around the perimeter. The offence's
    players drift slowly and far around their spots (`wander_m`, `wander_tau_s`).
    """

    pass_rate: float = 1.3
    shot_rate: float = 0.12
    min_set_s: float = 4.0
    steal_rate: float = 0.01
    make_prob: float = 0.4
    defensive_rebound_prob: float = 0.45
    fast_break_prob: float = 0.1
    jog_speed: float = 3.8
    set_speed: float = 2.2
    wander_m: float = 2.2
    wander_tau_s: float = 3.5
    miss_start_prob: float = 0.03      # many short occlusions (a packed zone hides players)
    miss_end_prob: float = 0.4
    false_positive_rate: float = 0.12
    position_noise_m: float = 0.2
    zone_follow: float = 0.35
    zone_tau_s: float = 2.5

    def new_game(self, rng: np.random.Generator, dt: float) -> '_ZoneGame':
        return _ZoneGame(rng, self, dt)


class _ZoneGame(_Game):
    """The bundled game with a zone defence in the half court (transitions unchanged)."""

    def __init__(self, rng: np.random.Generator, params: ZoneGameParams, dt: float):
        super().__init__(rng, params, dt)
        self.zone_shift = np.zeros(2)

    def _targets(self) -> tuple[np.ndarray, np.ndarray]:
        targets, speeds = super()._targets()
        if self.phase == 'halfcourt':
            p = self.p
            zone = _spots(self.offence, True, _ZONE_2_3)   # at the basket the offence attacks
            centre = zone.mean(axis=0)
            want = p.zone_follow * (self.ball - centre)
            self.zone_shift += (want - self.zone_shift) * min(1.0, self.dt / p.zone_tau_s)
            targets[self._team_idx(1 - self.offence)] = zone + self.zone_shift
        return targets, speeds


# Four-player half-court spots: point guard, two wings, one big.
_FORMATION_4 = np.array([[7.5, 7.5], [5.0, 2.5], [5.0, 12.5], [2.0, 7.5]])


@dataclass(frozen=True)
class PressGameParams(GameParams):
    """A fast 4-on-4 game with a full-court press: the court swings end to end.

    Eight players (X_t still counts detections per zone / 10, so it sums to about 0.8).
    Defenders never retreat to their spots: they pick up their man wherever he is, tight
    (`press_tightness` of the way from the man to the basket), so both teams run together.
    Many steals and fast breaks, quick shots: possession changes every two to three seconds.
    A noisy detector (many false positives, position noise).
    """

    team_size: int = 4
    pass_rate: float = 1.2
    shot_rate: float = 0.6
    min_set_s: float = 0.8
    steal_rate: float = 0.15
    make_prob: float = 0.5
    defensive_rebound_prob: float = 0.75
    fast_break_prob: float = 0.9
    sprint_speed: float = 7.8
    jog_speed: float = 5.5
    set_speed: float = 3.4
    accel: float = 7.0
    miss_start_prob: float = 0.04
    miss_end_prob: float = 0.2
    false_positive_rate: float = 0.5
    position_noise_m: float = 0.5
    press_tightness: float = 0.15

    def new_game(self, rng: np.random.Generator, dt: float) -> '_PressGame':
        return _PressGame(rng, self, dt)


class _PressGame(_Game):
    """The bundled game's events (passes, shots, rebounds, steals, leakers) with
    `team_size` players a side and a full-court man-to-man press."""

    def __init__(self, rng: np.random.Generator, params: PressGameParams, dt: float):
        if params.team_size != len(_FORMATION_4):
            raise ValueError(f'team_size: {len(_FORMATION_4)} (the formation), got '
                             f'{params.team_size}')
        self.rng, self.p, self.dt = rng, params, dt
        n = params.team_size
        self.offence = int(rng.integers(2))
        self.phase = 'halfcourt' if rng.random() < 0.4 else 'transition'
        self.fast_break = False
        self.phase_time = 0.0
        self.leaker = -1
        pos = np.empty((2 * n, 2))
        for team in (0, 1):
            spots = _spots(team, team == self.offence, _FORMATION_4)
            if self.phase == 'transition':
                spots = spots.copy()
                spots[:, 0] = COURT_LENGTH_M / 2 + rng.normal(0, 4, n)
            pos[team * n:(team + 1) * n] = spots + rng.normal(0, 1, (n, 2))
        self.pos = pos
        self.vel = np.zeros_like(pos)
        self.wander = rng.normal(0, params.wander_m, (2 * n, 2))
        self.holder = self._team_idx(self.offence)[0]
        self.flight = None
        self.ball = self.pos[self.holder].copy()

    def _team_idx(self, team: int) -> np.ndarray:
        n = self.p.team_size
        return np.arange(team * n, (team + 1) * n)

    def _targets(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.p
        n_players = self.pos.shape[0]
        targets = np.empty((n_players, 2))
        speeds = np.empty(n_players)
        off, dfn = self._team_idx(self.offence), self._team_idx(1 - self.offence)
        targets[off] = _spots(self.offence, True, _FORMATION_4) + self.wander[off]
        bx = np.array([_basket_x(self.offence), COURT_WIDTH_M / 2])
        # The press: each defender stays on his man, anywhere on the court.
        targets[dfn] = (self.pos[off] + p.press_tightness * (bx - self.pos[off])
                        + 0.3 * self.wander[dfn])
        if self.phase == 'halfcourt':
            speeds[:] = p.set_speed
        else:
            speeds[:] = p.sprint_speed if self.fast_break else p.jog_speed
            if self.leaker >= 0:
                in_front = -np.sign(bx[0] - COURT_LENGTH_M / 2) * 1.0
                targets[self.leaker] = bx + np.array([in_front, 0.0])
                speeds[self.leaker] = p.sprint_speed * 1.08
        return targets, speeds


@dataclass(frozen=True)
class SmoothOperatorParams:
    """A lagging, smooth operator: no dead band, always easing toward the target.

    Reacts to what happened `lag_s` ago (drawn per sequence), and pans continuously at a rate
    proportional to the framing error, as a first-order low-pass of time constant `tau_s`
    (drawn per sequence), bounded in speed and acceleration: never still, never abrupt, always
    behind. A very slowly drifting framing offset, little jitter. Angles in degrees, times in
    seconds.
    """

    camera_distance_m: float = 12.0
    ball_weight: float = 0.45
    lead_s: float = 0.0
    lag_s: tuple = (0.5, 0.8)
    tau_s: tuple = (0.7, 1.2)
    max_speed_deg: float = 1.2        # per frame
    max_accel_deg: float = 0.08       # per frame^2
    offset_sd_deg: float = 1.5
    offset_tau_s: float = 8.0
    jitter_sd_deg: float = 0.03

    def pan(self, focus_deg: np.ndarray, rng: np.random.Generator,
            rate_hz: float = FRAME_RATE_HZ) -> np.ndarray:
        focus_deg = np.asarray(focus_deg, dtype=float)
        n = focus_deg.shape[0]
        lag = int(round(rng.uniform(*self.lag_s) * rate_hz))
        gain = 1.0 / (rng.uniform(*self.tau_s) * rate_hz)     # per frame
        seen = np.concatenate([np.full(lag, focus_deg[0]), focus_deg])[:n].tolist()
        a = 1.0 / (self.offset_tau_s * rate_hz)
        offset_noise = rng.normal(0, self.offset_sd_deg * np.sqrt(2 * a), n).tolist()
        jitter = rng.normal(0, self.jitter_sd_deg, n).tolist()
        theta = float(np.clip(seen[0], PAN_MIN_DEG, PAN_MAX_DEG))
        vel, offset = 0.0, float(rng.normal(0, self.offset_sd_deg))
        pan = np.empty(n)
        for t in range(n):  # a feedback loop: inherently sequential
            offset += -a * offset + offset_noise[t]
            error = seen[t] + offset - theta
            want = max(-self.max_speed_deg, min(self.max_speed_deg, gain * error))
            vel += max(-self.max_accel_deg, min(self.max_accel_deg, want - vel))
            theta += vel + jitter[t]
            if not PAN_MIN_DEG <= theta <= PAN_MAX_DEG:
                theta, vel = max(PAN_MIN_DEG, min(PAN_MAX_DEG, theta)), 0.0
            pan[t] = theta
        return pan


@dataclass(frozen=True)
class OvershootOperatorParams:
    """An operator who overshoots: quick, springy pans that swing past the target and back.

    Holds still while the framing error is within a dead band (drawn per sequence); beyond it,
    the pan is an under-damped spring toward the target (natural frequency `omega_rad_s` and
    damping ratio `damping`, drawn per sequence: about 25-45% overshoot, a period near one
    second), bounded in speed, until it settles. Short lag, frames mostly the ball with a
    lead along the players' run. Angles in degrees, times in seconds.
    """

    camera_distance_m: float = 12.0
    ball_weight: float = 0.7
    lead_s: float = 0.6
    lag_s: tuple = (0.12, 0.25)
    dead_band_deg: tuple = (1.5, 3.0)
    settle_deg: float = 0.5
    omega_rad_s: tuple = (5.0, 7.0)
    damping: tuple = (0.25, 0.4)
    max_speed_deg: float = 2.2        # per frame
    offset_sd_deg: float = 0.8
    offset_tau_s: float = 4.0
    jitter_sd_deg: float = 0.08

    def pan(self, focus_deg: np.ndarray, rng: np.random.Generator,
            rate_hz: float = FRAME_RATE_HZ) -> np.ndarray:
        focus_deg = np.asarray(focus_deg, dtype=float)
        n = focus_deg.shape[0]
        lag = int(round(rng.uniform(*self.lag_s) * rate_hz))
        dead_band = rng.uniform(*self.dead_band_deg)
        omega = rng.uniform(*self.omega_rad_s) / rate_hz       # per frame
        zeta = rng.uniform(*self.damping)
        seen = np.concatenate([np.full(lag, focus_deg[0]), focus_deg])[:n].tolist()
        a = 1.0 / (self.offset_tau_s * rate_hz)
        offset_noise = rng.normal(0, self.offset_sd_deg * np.sqrt(2 * a), n).tolist()
        jitter = rng.normal(0, self.jitter_sd_deg, n).tolist()
        theta = float(np.clip(seen[0], PAN_MIN_DEG, PAN_MAX_DEG))
        vel, offset, moving = 0.0, float(rng.normal(0, self.offset_sd_deg)), False
        pan = np.empty(n)
        for t in range(n):  # a feedback loop: inherently sequential
            offset += -a * offset + offset_noise[t]
            error = seen[t] + offset - theta
            if moving:
                moving = abs(error) > self.settle_deg or abs(vel) > 0.1
            else:
                moving = abs(error) > dead_band
            if moving:
                vel += omega * omega * error - 2.0 * zeta * omega * vel
                vel = max(-self.max_speed_deg, min(self.max_speed_deg, vel))
            else:
                vel *= 0.5
            theta += vel + jitter[t]
            if not PAN_MIN_DEG <= theta <= PAN_MAX_DEG:
                theta, vel = max(PAN_MIN_DEG, min(PAN_MAX_DEG, theta)), 0.0
            pan[t] = theta
        return pan
