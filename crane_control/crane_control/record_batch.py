"""The controller's ``controller_state`` records, sent in batches of ``record_batch`` steps.

Pure: no rclpy (the node hands in its publish function). Each step appends its record's
values; every ``size`` records one message carrying all of them goes out (the codec's
batch form, :meth:`crane_msgs_py.controller_state.RecordEncoder.encode_many`). The logger
is not in the control loop, so a record may wait up to ``size`` periods; what the
controller saves is one message (its serialisation, the writer's work, the reader's
wake-up and its acknowledgement) per step: docs/performance.md.

A batch never mixes label sets: a law switch sends what is pending first. The node also
sends what is pending when its input goes stale and at shutdown, so no record stays
behind when the plant stops.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from crane_msgs_py.controller_state import RecordEncoder

MAX_BATCH = 100
"""Largest ``record_batch``: 100 ms of records at 1 kHz."""


class RecordBatcher:
    """Collects records of one label set and publishes them ``size`` at a time."""

    def __init__(self, publish: Callable[[bytes], None], size: int = 1) -> None:
        if not 1 <= size <= MAX_BATCH:
            raise ValueError(f"record batch must be 1..{MAX_BATCH}, got {size}")
        self._publish = publish
        self.size = size
        self._encoder: RecordEncoder | None = None
        self._flat: list[float] = []
        self._n = 0
        self.messages = 0  # messages published

    @property
    def pending(self) -> int:
        """Records collected and not yet published."""
        return self._n

    def set_labels(self, labels: Sequence[str]) -> None:
        """The label set of the records from now on (ValueError if the codec refuses it);
        the pending records of the previous set are published first."""
        encoder = RecordEncoder(labels)
        self.flush()
        self._encoder = encoder
        self._width = len(encoder.labels)

    def add(self, values: Sequence[float]) -> None:
        """One step's record; publishes when the batch is full. ValueError when the
        values do not match the labels (the record is dropped, the batch kept)."""
        if len(values) != self._width:
            raise ValueError(f"{self._width} labels but {len(values)} values")
        if self.size == 1:
            self._publish(self._encoder.encode(values))
            self.messages += 1
            return
        self._flat.extend(values)
        self._n += 1
        if self._n >= self.size:
            self.flush()

    def flush(self) -> None:
        """Publish the pending records now (nothing when there are none)."""
        if not self._n:
            return
        buf = self._encoder.encode_many(self._flat, self._n)
        self._flat = []
        self._n = 0
        self._publish(buf)
        self.messages += 1
