"""Pairing plant samples with the control records that answer them. Pure: no rclpy."""

from __future__ import annotations

import math
from collections import deque

MATCH_HORIZON_S = 10.0
"""How long a plant sample waits for its record [s of stamp time] before it is settled as
unanswered. Longer than a reliable-QoS retransmission can hold the record stream back
(Fast DDS re-sends after a heartbeat, 3 s by default), so a delayed record still finds
its sample; 10 s of 1 kHz stamps are 80 kB."""


class SampleMatcher:
    """Pairs plant samples (joint_states stamps) with the control records answering them.

    A record answers the sample whose stamp equals its ``stamp_s`` (the same float, see
    :func:`crane_msgs_py.cdr.joint_state_stamp`). Each stream arrives in stamp order, but
    the two topics may interleave either way and one may be held back (a retransmission),
    so an unanswered sample waits in ``pending`` and a record that arrives before its
    sample in ``early``. Since samples come in order, a record older than the newest
    sample has lost its sample for good and is settled at once.

    Counted (see ``docs/logger.md``):

    - ``without_record``: samples stamped between the first and the last record that no
      record answered (the controller skipped them, or their record was lost: those are
      also counted as lost records by
      :class:`~crane_control.csvlog.seqtrack.SeqTracker`);
    - ``before_first``: samples before the first record (logger or controller starting);
    - ``after_last``: samples after the last record when the log closes;
    - ``records_without_sample``: records whose sample the logger never saw, of which
      ``records_before_first_sample`` came before the logger's first sample (its
      joint_states subscription matched the plant later than the controller's did).

    Memory stays bounded: samples older than ``horizon_s`` [s] behind the newest sample
    are settled even when no record came (a stopped controller), and at most
    ``max_early`` records wait for their sample.
    """

    def __init__(self, horizon_s: float = MATCH_HORIZON_S, max_early: int = 10000) -> None:
        self.horizon_s = horizon_s
        self.max_early = max_early
        self.pending: deque[float] = deque()
        self.early: deque[float] = deque()
        self.samples = 0
        self.records = 0
        self.matched = 0
        self.without_record = 0
        self.before_first = 0
        self.records_without_sample = 0
        self.records_before_first_sample = 0
        self.after_last = 0
        self.first_sample: float | None = None
        self.first_record: float | None = None
        self.last_record = -math.inf
        self.new_notes: list[str] = []
        self._expired_after_last = 0
        self._finished = False

    def _no_sample(self, record_stamp: float) -> None:
        self.records_without_sample += 1
        if self.first_sample is None or record_stamp < self.first_sample:
            self.records_before_first_sample += 1

    def add_sample(self, stamp: float) -> None:
        self.samples += 1
        early = self.early
        if self.first_sample is None:
            self.first_sample = stamp
            n = sum(1 for r in early if r < stamp)
            if n:
                self.new_notes.append(
                    f"the first plant sample came after {n} control record(s) "
                    f"({stamp - early[0]:.3f} s of stamps): they have no plant sample "
                    "(the logger's joint_states subscription matched the plant late)"
                )
        if early:
            while early and early[0] < stamp:
                self._no_sample(early.popleft())
            if early and early[0] == stamp:
                early.popleft()
                self.matched += 1
                return
        if stamp < self.last_record:
            self.without_record += 1  # its record would have come before the later one
            return
        p = self.pending
        p.append(stamp)
        if p[0] < stamp - self.horizon_s:
            while p and p[0] < stamp - self.horizon_s:
                p.popleft()
                if self.first_record is None:
                    self.before_first += 1
                else:
                    self._expired_after_last += 1

    def add_record(self, stamp: float) -> None:
        self.records += 1
        p = self.pending
        if self.first_record is None:
            self.first_record = stamp
            while p and p[0] < stamp:
                p.popleft()
                self.before_first += 1
        if self._expired_after_last:
            self.without_record += self._expired_after_last
            self._expired_after_last = 0
        if stamp > self.last_record:
            self.last_record = stamp
        if p and p[0] == stamp:
            p.popleft()
            self.matched += 1
            return
        while p and p[0] < stamp:
            p.popleft()
            self.without_record += 1
        if p and p[0] == stamp:
            p.popleft()
            self.matched += 1
            return
        self.early.append(stamp)
        if len(self.early) > self.max_early:
            self._no_sample(self.early.popleft())

    def finish(self) -> None:
        """Settle what is left when the log closes (idempotent)."""
        if self._finished:
            return
        self._finished = True
        if self.first_record is None:
            self.before_first += len(self.pending) + self._expired_after_last
        else:
            for s in self.pending:
                if s < self.last_record:
                    self.without_record += 1
                else:
                    self.after_last += 1
            self.after_last += self._expired_after_last
        self.pending.clear()
        self._expired_after_last = 0
        for r in self.early:
            self._no_sample(r)
        self.early.clear()

    def counts(self) -> dict[str, int]:
        return {
            "plant_samples": self.samples,
            "plant_samples_with_record": self.matched,
            "plant_samples_without_record": self.without_record,
            "plant_samples_before_first_record": self.before_first,
            "plant_samples_after_last_record": self.after_last,
            "records_without_plant_sample": self.records_without_sample,
            "records_before_first_plant_sample": self.records_before_first_sample,
        }

    def plant_log_note(self) -> str:
        """ "" when every record so far has its plant sample, else one line saying how
        many have none and why that is likely."""
        n = self.records_without_sample
        if not n:
            return ""
        at_start = self.records_before_first_sample
        why = []
        if at_start:
            why.append(
                f"{at_start} before the logger's first plant sample (its joint_states "
                "subscription matched the plant after the controller's)"
            )
        if n - at_start:
            why.append(
                f"{n - at_start} later (samples lost, or held back more than {self.horizon_s:g} s)"
            )
        return (
            f"plant log incomplete: {n} of {self.records} control records have no plant "
            f"sample: {'; '.join(why)}"
        )
