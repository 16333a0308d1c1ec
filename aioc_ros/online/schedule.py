"""The fixed schedule of an online learner's work: which fits and choices of settings the model
after n demonstrations is made of.

The model published after the first n demonstrations is a function of those n demonstrations,
the parameters and nothing else -- not of when the work ran, how the demonstrations arrived in
batches, or how loaded the machine was:

* **Fits.** The scheduled fit at n is the one-LP fit of demonstrations 1..n, cold (no warm
  start from an earlier fit), with the settings in force at n and a budget counted in pricing
  rounds. Being cold, it does not depend on which earlier fits ran: a learner that falls
  behind fits the newest count only, and ends where one that fitted every count ends.
* **Choices.** The settings in force at n are the choice made on the prefix 1..L(n), where
  L(n) is the largest point of the ladder ``first, 2 first, 4 first, ...`` not above n
  (:func:`choice_count`); before ``first`` nothing is chosen. A choice depends on its prefix
  only (its validation fits are cold too), so a learner that skipped ladder points makes the
  one it needs.
* **Quiet.** When the stream goes quiet (the node: no new demonstration for
  ``settle_after_s`` seconds) the learner *settles*: a last choice on all n demonstrations
  (unless the scheduled one already covers them) and a fit on all n with it. That model is a
  side branch: the scheduled fit at n + 1 uses the ladder's choice again (kept with the
  settings as ``scheduled``), so whether and when the learner settled changes nothing that
  comes after.

Seconds only decide *when* work starts, never what it computes. The offline replay and the
node call the same two methods (:meth:`ScheduledLearning.update` after new demonstrations,
:meth:`ScheduledLearning.settle` when quiet).
"""
from __future__ import annotations

import time
from typing import Optional, Sequence, Tuple

# Keys of a learner's ``settings`` that are bookkeeping of the schedule, not chosen settings.
_BOOKKEEPING = ('scheduled', 'fitted_on')


def choice_count(n: int, first: int) -> int:
    """The prefix the settings in force at ``n`` demonstrations were chosen on: the largest
    ``first * 2**k`` not above ``n`` (0 below ``first``: nothing chosen yet)."""
    n, first = int(n), int(first)
    if first < 1:
        raise ValueError(f'first: at least 1, got {first}')
    if n < first:
        return 0
    m = first
    while 2 * m <= n:
        m *= 2
    return m


def ladder(n: int, first: int) -> list:
    """The counts at which choices are scheduled, up to ``n``: first, 2 first, 4 first, ..."""
    out, m = [], int(first)
    while m <= n:
        out.append(m)
        m *= 2
    return out


def chosen_part(settings: dict) -> dict:
    """``settings`` without the schedule's bookkeeping."""
    return {k: v for k, v in settings.items() if k not in _BOOKKEEPING}


class ScheduledLearning:
    """The schedule of :mod:`this module` for a learner with a growing ``sequences`` list and
    JSON ``settings`` (saved with the model).

    The learner provides ``sequences``, ``settings``, ``dropped`` and:
    ``_restore(weights, accumulator, updates, settings)`` (the rest of :meth:`set_state`),
    ``_selects()`` (whether some setting is chosen), ``_selection_from()`` (the ladder's
    first point), ``_context()`` (what a choice was made for besides the data: JSON),
    ``_choose(sequences)`` (a choice on those: settings with ``selected_at``) and
    ``_fit(settings, start, selection)`` (the fit on every sequence with those settings,
    which installs ``settings`` and w together and returns the :class:`UpdateReport`)."""

    def set_state(self, weights, accumulator, updates: int, sequences: Sequence, *,
                  entry_ids: Optional[Sequence[Optional[int]]] = None,
                  settings: Optional[dict] = None, **saved) -> None:
        """The learner as a restart restores it: w, the accumulator, the update count, the
        learning set with each one's journal entry, and the settings saved with the model;
        ``saved``: what else a learner keeps with its model (the camera's forecast sums,
        ``forecast_grams``), handed to its ``_restore``."""
        self.sequences = list(sequences)
        self.entry_ids = (list(entry_ids) if entry_ids is not None
                          else [None] * len(self.sequences))
        self._restore(weights, accumulator, int(updates), dict(settings or {}), **saved)

    # -- what the schedule says ----------------------------------------------------------
    @property
    def received(self) -> int:
        """Demonstrations received so far (those that left the learning set included)."""
        return int(self.dropped) + len(self.sequences)

    @property
    def learned(self) -> int:
        """The demonstrations (as :attr:`received` counts them) the model in force was fitted
        on (0: none)."""
        return int(self.settings.get('fitted_on', 0))

    def _covers(self, settings: dict, n: int) -> bool:
        return settings.get('selected_at') == n and settings.get('selected_for') == self._context()

    def choice_covers_all(self) -> bool:
        """Whether the settings in force were chosen on every demonstration of the set (or
        nothing is chosen: all fixed, or fewer than the ladder's first point)."""
        n = len(self.sequences)
        return (not self._selects() or n < self._selection_from()
                or self._covers(self.settings, n))

    @property
    def settled(self) -> bool:
        """Everything received is learned and the last choice covers all of it."""
        return self.learned == self.received and self.choice_covers_all()

    def selection_due(self) -> bool:
        """Whether the next scheduled fit (:meth:`update`) makes a choice first."""
        return self._scheduled_settings(len(self.sequences), dry=True)[1] is not None

    def _scheduled_settings(self, n: int, dry: bool = False) -> Tuple[dict, Optional[dict]]:
        """The settings in force at the scheduled fit at ``n``, and the new choice when one
        had to be made for them (``dry``: not made, only said: ``{}``)."""
        if not self._selects():
            return chosen_part(self.settings), None
        L = choice_count(n, self._selection_from())
        if L == 0:
            return {}, None
        for have in (self.settings, self.settings.get('scheduled') or {}):
            if self._covers(have, L):
                return chosen_part(have), None
        if dry:
            return {}, {}
        chosen = {**self._choose(list(self.sequences[:L])), 'selected_for': self._context()}
        return chosen, chosen

    # -- the two calls ---------------------------------------------------------------------
    def update(self):
        """The scheduled fit at the current count (making the choice it needs first); None
        with no demonstrations."""
        n = len(self.sequences)
        if n == 0:
            return None
        start = time.perf_counter()
        settings, selection = self._scheduled_settings(n)
        return self._fit(settings, start, selection)

    def settle(self):
        """The quiet step: a choice on every demonstration (when the one in force does not
        cover them all) and the fit on all of them with it; None when already settled."""
        n = len(self.sequences)
        if n == 0 or self.settled:
            return None
        start = time.perf_counter()
        if self.choice_covers_all():
            return self._fit(chosen_part(self.settings), start, None)
        L = choice_count(n, self._selection_from())
        # The ladder's choice, kept for the scheduled fit after the next demonstration.
        keep = next((chosen_part(h) for h in (self.settings, self.settings.get('scheduled') or {})
                     if self._covers(h, L)), None)
        chosen = {**self._choose(list(self.sequences)), 'selected_for': self._context()}
        return self._fit({**chosen, **({'scheduled': keep} if keep else {})}, start, chosen)

