"""Plant samples without a record, counted from the records alone. Pure: no rclpy.

Every controller_state record carries ``seq`` (records the controller has published before
it) and ``samples`` (joint_states samples the controller has received, this one included),
both counted from the controller's start. Between two logged records of one controller,
``Δsamples − Δseq`` samples got no record: the controller received them and answered none
(an invalid state, a repeated or old stamp). A lost record still answered its sample, so it
counts in ``Δseq`` and not here: lost records stay :class:`~crane_control.csvlog.seqtrack.
SeqTracker`'s count. The logger needs no joint_states subscription for this (one 1 kHz
stream instead of two: docs/performance.md); samples lost before they reached the
controller are the controller's and the middleware's to count, as for any subscriber.
"""

from __future__ import annotations


class ControllerSampleCount:
    """Counts plant samples from the ``seq`` and ``samples`` entries of the logged records.

    ``add(seq, samples)`` is called for each logged record in arrival order (one publisher,
    a reliable stream: in seq order). A record whose counters go back (``seq`` or
    ``samples`` smaller than the previous record's) comes from a restarted controller:
    counting goes on from its numbers, and its samples before this record count as
    ``samples - 1 - seq`` without a record (those with a record are lost records).

    Counts, named as :meth:`~crane_control.csvlog.pairing.SampleMatcher.counts` names them
    (``docs/logger.md``):

    - ``plant_samples``: samples the controller received from the first logged record's
      sample to the last one's (each controller's span, summed);
    - ``plant_samples_with_record`` / ``plant_samples_without_record``: of those, answered
      by a record (logged or lost) / by none;
    - ``plant_samples_before_first_record``: what the controller received before the first
      logged record (a logger started late, the controller's start-up).

    What came after the last record is not known from the records (``None``), nor whether a
    record's sample reached the logger (it subscribes to no samples: ``None``).
    """

    def __init__(self) -> None:
        self.samples = 0
        self.without_record = 0
        self.before_first: int | None = None
        self._seq: int | None = None
        self._samples = 0

    def add(self, seq: int, samples: int) -> None:
        last_seq = self._seq
        if last_seq is None:
            self.before_first = max(0, samples - 1)
            self.samples = 1
        elif seq == last_seq and samples == self._samples:
            return  # a duplicate of the last record
        elif seq > last_seq and samples >= self._samples:
            d = samples - self._samples
            self.samples += d
            self.without_record += max(0, d - (seq - last_seq))
        else:  # a restarted controller (or a duplicate): its own numbers from here
            self.samples += samples
            self.without_record += max(0, samples - 1 - seq)
        self._seq, self._samples = seq, samples

    def counts(self) -> dict[str, int | None]:
        return {
            "plant_samples": self.samples,
            "plant_samples_with_record": self.samples - self.without_record,
            "plant_samples_without_record": self.without_record,
            "plant_samples_before_first_record": self.before_first or 0,
            "plant_samples_after_last_record": None,
            "records_without_plant_sample": None,
            "records_before_first_plant_sample": None,
        }
