"""Lost-record accounting from the controller's record counter ``seq``. Pure: no rclpy."""

from __future__ import annotations


class SeqTracker:
    """Counts lost records from the controller's ``seq`` (0, 1, 2, ... per record).

    - A jump forward by k > 1 is one gap of k - 1 lost records.
    - A jump backward to n is a reset (a restarted controller): the new controller numbers
      its records from 0, so the n records before this one were published and never
      received. They are one gap of n lost records (none if n = 0), listed with
      ``reset: True``.
    - A repeat of the last ``seq`` is a reset too (a duplicate), not a loss.

    The first ``seq`` seen is not judged: a logger that starts after the controller has
    lost nothing while it ran (``first`` tells). A restarted controller whose first
    record reaching the logger is numbered above the old one's last looks like a forward
    gap, so the count is then a lower bound.
    """

    MAX_LISTED = 200
    """Gaps listed one by one in the summary (all are counted)."""

    def __init__(self) -> None:
        self.first: int | None = None
        self.last: int | None = None
        self.gaps = 0
        self.lost = 0
        self.resets = 0
        self.listed: list[dict[str, float]] = []
        self.new_notes: list[str] = []

    def see(self, seq: int, time_s: float) -> None:
        last = self.last
        self.last = seq
        if last is None:
            self.first = seq
            return
        if seq == last + 1:
            return
        if seq > last:
            self.gaps += 1
            self.lost += seq - last - 1
            if len(self.listed) < self.MAX_LISTED:
                self.listed.append(
                    {"time_s": time_s, "after_seq": last, "next_seq": seq, "lost": seq - last - 1}
                )
            if len(self.new_notes) < 5:
                self.new_notes.append(
                    f"lost {seq - last - 1} record(s) between seq {last} and {seq} "
                    f"(at time_s ~{time_s:.3f})"
                )
        else:
            self.resets += 1
            if seq == last:
                if len(self.new_notes) < 5:
                    self.new_notes.append(f"seq {seq} came twice (a duplicate record?)")
                return
            if seq > 0:
                self.gaps += 1
                self.lost += seq
                if len(self.listed) < self.MAX_LISTED:
                    self.listed.append(
                        {
                            "time_s": time_s,
                            "after_seq": last,
                            "next_seq": seq,
                            "lost": seq,
                            "reset": True,
                        }
                    )
            if len(self.new_notes) < 5:
                self.new_notes.append(
                    f"seq went back from {last} to {seq} (controller restart?)"
                    + (
                        f": lost the {seq} record(s) it numbered before (at time_s ~{time_s:.3f})"
                        if seq
                        else ""
                    )
                )
