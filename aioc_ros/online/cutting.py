"""Frames cut into demonstrated sequences: begin/end markers, gaps and silences.

One rule for every task (the camera's :class:`~aioc_ros.online.demonstrations.DemonstrationSet`
and the generic :class:`~aioc_ros.online.task_demonstrations.TaskDemonstrationSet` subclass
it; what a frame holds and what a closed sequence becomes is theirs):

* ``begin [name]`` opens a named sequence. A ``begin`` that comes within ``marker_grace_s``
  after the first frames of an unnamed open sequence names it instead (topics are not ordered
  with each other, so a sequence's first frames may overtake its marker).
* ``end`` closes the open sequence ``marker_grace_s`` later (frames may still be in flight).
* **Markers are placed among the frames in the order the middleware received them**, not the
  order the executor hands them over: a loaded node, draining frames of the previous sequence
  from its queues, takes the next ``begin`` (a lone message on its own topic) before them, and
  placing it then would cut that sequence short and start the next one with its tail. Each
  input may carry its ``arrival``: the time the middleware received it (rmw's
  ``received_timestamp``, one clock for every topic; a bag's receive time offline). A marker
  with an arrival takes effect before the first frame that arrived after it (``end``: after
  ``marker_grace_s`` more), or once the frames have been silent for ``marker_grace_s``; one
  without (or before a frame without) is placed on receipt.
* A silence of ``gap_s`` in receive time closes it, and so does a jump of ``gap_s`` in header
  stamps. After a silence the stream may start over (a new bag, a loop), so its stamps may
  restart; otherwise stamps going backwards and bursts (closer than ``min_stamp_interval``)
  are rejected. A frame that ends a receive silence but whose stamp continues the open
  sequence (no stamp gap) stays in it: the stream was delayed (a loaded publisher or node
  delivering queued frames late), not ended. :meth:`poll` still closes a sequence after
  ``gap_s`` without frames (``MARKED_SILENCE_S`` for a sequence a ``begin`` opened and no
  ``end`` closed yet), so that the last one of a stream is learned.
* Sequences shorter than ``min_frames`` are dropped (``demonstration/short_sequence``).
* A sequence that reaches ``max_frames``, or whose stamps span ``max_sequence_s`` (0: no
  limit), is closed there and the stream goes on as its next part (``<name>+1``, ``<name>+2``,
  ...; counted in :attr:`SequenceCutter.long_sequences_cut`): a stream without markers or gaps
  would otherwise grow one demonstration, in memory and in the learner's LP, without bound.
* A clock that jumps back (a bag that loops, a restarted simulation) cuts the open sequence:
  a stamp more than ``gap_s`` behind the last one is rejected as ``timestamp_backwards``, and
  when the next frame continues from it (within ``gap_s``) the stream has restarted: the open
  sequence is closed, that frame starts the next one (counted in
  :attr:`SequenceCutter.clock_jumps_cut`), and no sequence holds frames from both sides.

Rejections are counted in the shared :class:`~aioc_ros.online.rejections.Rejections` under the
frame topic the subclass names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, List, Optional


# Receive-time silence (s) after which a sequence opened by a 'begin' marker and not ended is
# closed anyway (the operator's stream stopped without an 'end').
MARKED_SILENCE_S = 5.0


@dataclass
class PendingMarker:
    """A marker waiting for a frame that arrived after it."""

    kind: str                          # 'begin' or 'end'
    name: str
    arrival: float                     # its receipt by the middleware
    recv: float
    ends: Any = None                   # an 'end': the sequence open when a later frame came


@dataclass
class OpenSequence:
    """The sequence being recorded; ``frames`` holds what the subclass keeps per frame."""

    name: str
    marked: bool = False               # named by a 'begin' marker
    first_recv: Optional[float] = None
    first_stamp: Optional[float] = None
    first_arrival: Optional[float] = None      # its first frame's receipt by the middleware
    frames: list = field(default_factory=list)
    setting: Any = None                # the task's setting at its first frame (if any)
    close_at: Optional[float] = None   # receive time after which an 'end' marker closes it


class SequenceCutter:
    """Markers, gaps and silences -> closed sequences (:meth:`poll`).

    A subclass calls :meth:`_admit` for each frame it has validated, then :meth:`_append`;
    it implements :meth:`_build`, which turns a closed :class:`OpenSequence` into what
    :meth:`poll` returns (or None, counted by the subclass, when it is not a demonstration).
    ``config`` needs ``gap_s``, ``marker_grace_s``, ``min_frames``, ``max_frames``,
    ``max_sequence_s`` and ``min_stamp_interval``.
    """

    frame_topic = 'frame'              # what rejections of frames are counted under

    def __init__(self, config, rejections):
        self.config = config
        self.rejections = rejections
        self._open: Optional[OpenSequence] = None
        self._counter = 0
        self._last_stamp: Optional[float] = None
        self._last_frame_recv: Optional[float] = None
        self.frames_accepted = 0
        self.long_sequences_cut = 0        # parts closed at max_frames or max_sequence_s
        self.clock_jumps_cut = 0           # sequences closed where the stamps jumped back
        self._jump_from: Optional[float] = None    # a stamp far behind the last one, rejected
        self._finished: list = []
        self._pending: List[PendingMarker] = []    # markers no frame that came after has reached
        self._frame_arrival: Optional[float] = None    # the middleware's receipt of the frame admitted

    # frames
    def _admit(self, stamp: float, recv: float, finished: list,
               arrival: Optional[float] = None) -> bool:
        """The stamp and timing checks of one frame: a silence or a stamp gap closes the open
        sequence into ``finished``; False (counted) for stamps backwards and bursts. Markers
        that arrived before the frame (``arrival``: its receipt by the middleware) take effect
        first."""
        c = self.config
        self._place_markers(arrival, finished)
        self._frame_arrival = arrival
        if self._last_frame_recv is not None and recv - self._last_frame_recv > c.gap_s \
                and not self._continues(stamp):
            self._close(finished)
            self._last_stamp = None
        jump_from, self._jump_from = self._jump_from, None
        if self._last_stamp is not None and stamp < self._last_stamp - c.gap_s \
                and jump_from is not None \
                and c.min_stamp_interval <= stamp - jump_from <= c.gap_s:
            # The frame before went back in time and this one continues from it: the clock
            # jumped back. Nothing before the jump joins what comes after it.
            self._close(finished)
            self._last_stamp = None
            self.clock_jumps_cut += 1
        if self._last_stamp is not None:
            if stamp < self._last_stamp:
                if stamp < self._last_stamp - c.gap_s:
                    self._jump_from = stamp       # a jump if the next frame follows this one
                self.rejections.add(self.frame_topic, 'timestamp_backwards')
                return False
            if stamp - self._last_stamp < c.min_stamp_interval:
                self.rejections.add(self.frame_topic, 'burst')
                return False
            if stamp - self._last_stamp > c.gap_s:
                self._close(finished)
        return True

    def _continues(self, stamp: float) -> bool:
        """The frame's stamp follows the open sequence's last one (no stamp gap, no restart):
        a silence in receive time before it is a stall of the publisher or of this process
        (frames queued, then delivered in a burst), not the end of the sequence. Cutting there
        would start a new sequence mid-demonstration and reset the learner to the operator."""
        last = self._last_stamp
        return self._open is not None and bool(self._open.frames) and last is not None \
            and self.config.min_stamp_interval <= stamp - last <= self.config.gap_s

    @property
    def _starting(self) -> bool:
        """The next frame starts a sequence."""
        return self._open is None or not self._open.frames

    def _append(self, stamp: float, recv: float, row: Any, finished: list,
                setting: Any = None) -> str:
        """Append an admitted frame's ``row``; ``'start'`` when it starts a sequence (whose
        setting is then ``setting``), else ``'frame'``."""
        status = 'frame'
        if self._open is None:
            self._counter += 1
            self._open = OpenSequence(name=f'seq_{self._counter:04d}')
        if not self._open.frames:
            status = 'start'
            self._open.first_recv = recv
            self._open.first_arrival = self._frame_arrival
            self._open.first_stamp = stamp
            self._open.setting = setting
        self._open.frames.append(row)
        self._appended(self._open, stamp, recv)
        self._last_stamp = stamp
        self._last_frame_recv = recv
        self.frames_accepted += 1
        longest = getattr(self.config, 'max_sequence_s', 0.0)
        if len(self._open.frames) >= self.config.max_frames or \
                (longest > 0 and stamp - self._open.first_stamp >= longest):
            self._cut_long_sequence(finished)
        self._finished.extend(finished)
        return status

    def _cut_long_sequence(self, finished: list) -> None:
        """Close the open sequence at ``max_frames`` or ``max_sequence_s``; its stream goes on as the next part,
        under the same marker (an 'end' still pending applies to the part)."""
        o = self._open
        base, _, part = o.name.rpartition('+')
        base, part = (base, int(part) + 1) if base and part.isdigit() else (o.name, 1)
        self._close(finished)
        self.long_sequences_cut += 1
        self._open = OpenSequence(name=f'{base}+{part}', marked=o.marked, close_at=o.close_at)

    # markers
    def add_marker(self, text: str, recv: float, arrival: Optional[float] = None) -> bool:
        """A ``begin [name]`` or ``end`` marker handed over at ``recv``; ``arrival``: its
        receipt by the middleware (placed among the frames by it), None to place it now."""
        parts = str(text).strip().split(maxsplit=1)
        if not parts or parts[0] not in ('begin', 'end'):
            self.rejections.add('marker', 'unknown_marker')
            return False
        kind, name = parts[0], parts[1] if len(parts) > 1 else ''
        if arrival is not None and math.isfinite(arrival):
            self._pending.append(PendingMarker(kind, name, float(arrival), recv))
            return True
        self._place_markers(None, self._finished)      # after those received before it
        o = self._open
        if kind == 'begin':
            self._begin(name, self._finished,
                        None if o is None or o.first_recv is None else recv - o.first_recv)
        elif o is not None:
            # Frames of this sequence may still be in flight on the other topics.
            o.close_at = recv + self.config.marker_grace_s
        return True

    def _begin(self, name: str, finished: list, since_first: Optional[float] = None) -> None:
        """A ``begin``: it names the open unnamed sequence when that started at most
        ``marker_grace_s`` before it (``since_first``: the first frame came first, topics are
        not ordered with each other), else it opens a new one."""
        o = self._open
        if o is not None and not o.marked and since_first is not None \
                and since_first <= self.config.marker_grace_s:
            o.name, o.marked = name or o.name, True
            return
        self._close(finished)
        self._counter += 1
        self._open = OpenSequence(name=name or f'seq_{self._counter:04d}', marked=True)
        self._last_stamp = None       # a new sequence may restart its stamps

    def _place_markers(self, arrival: Optional[float], finished: list) -> None:
        """Markers due before a frame that arrived at ``arrival`` (None: all of them): a
        ``begin`` that arrived before it (or with it: a bag's marker is written before the
        first frame it stamps alike), an ``end`` more than ``marker_grace_s`` before it, and
        every marker received before a due one."""
        if not self._pending:
            return
        grace = self.config.marker_grace_s
        due = len(self._pending) if arrival is None else max(
            (k + 1 for k, m in enumerate(self._pending)
             if (m.arrival <= arrival if m.kind == 'begin' else m.arrival + grace < arrival)),
            default=0)
        for m in self._pending[due:]:
            if m.kind == 'end' and m.ends is None and arrival is not None and m.arrival < arrival:
                # The frames it ends are in: what it closes is this sequence, not one a frame
                # after it (within the grace, past a stamp gap) may start.
                m.ends = self._open
        for m in self._pending[:due]:
            self._apply_marker(m, finished)
        del self._pending[:due]

    def _apply_marker(self, m: PendingMarker, finished: list) -> None:
        """A marker placed by arrival takes effect: every frame that came before it is in."""
        if m.kind == 'end':
            if self._open is not None and self._open.frames and m.ends in (None, self._open):
                self._close(finished)
            return
        o = self._open
        self._begin(m.name, finished, None if o is None or o.first_arrival is None
                    else m.arrival - o.first_arrival)

    # closing
    def poll(self, now: float) -> list:
        """Sequences finished by markers, gaps or silence up to ``now`` (receive time). A
        sequence opened by a ``begin`` and not yet ended waits ``MARKED_SILENCE_S`` of silence
        (not ``gap_s``): its end is its marker or a stamp gap, and a silence in receive time
        is more likely a stall of this process (the queued frames not yet delivered) than its
        end; closing there would cut one demonstration in two. Markers no frame has reached
        take effect once the frames have been silent for ``marker_grace_s``."""
        if self._pending and now - max(self._pending[-1].recv, self._last_frame_recv or -math.inf) \
                >= self.config.marker_grace_s:
            self._place_markers(None, self._finished)
        o = self._open
        silence = max(self.config.gap_s, MARKED_SILENCE_S) \
            if o is not None and o.marked and o.close_at is None else self.config.gap_s
        if o is not None and o.frames and (
                (o.close_at is not None and now >= o.close_at)
                or (self._last_frame_recv is not None
                    and now - self._last_frame_recv > silence)):
            self._close(self._finished)
        out, self._finished = self._finished, []
        return out

    def _close(self, finished: list) -> None:
        o, self._open = self._open, None
        self._closing()
        if o is None or not o.frames:
            self._open = o          # a named sequence that has no frames yet stays open
            return
        if len(o.frames) < self.config.min_frames:
            self.rejections.add('demonstration', 'short_sequence')
            return
        seq = self._build(o)
        if seq is not None:
            finished.append(seq)

    def _appended(self, o: OpenSequence, stamp: float, recv: float) -> None:
        """Hook: a frame stamped ``stamp`` was appended to ``o`` (its last row)."""

    def _closing(self) -> None:
        """Hook: the open sequence is being closed (the subclass resets what it pairs)."""

    def _build(self, o: OpenSequence) -> Optional[Any]:
        raise NotImplementedError

    @property
    def open_frames(self) -> int:
        return 0 if self._open is None else len(self._open.frames)

    def _open_rows(self) -> List[Any]:
        return [] if self._open is None else self._open.frames
