"""The run log: one run folder and everything written into it. Pure: no rclpy.

The logger node hands it decoded records and plant stamps (hot path, no I/O) and calls
:meth:`RunLog.flush` from a timer; see the package docstring for the folder's files.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from crane_control.csvlog.columns import Layout, format_rows
from crane_control.csvlog.files import (
    BackgroundSync,
    LineFile,
    RunFolderError,
    create_run_folder,
    write_file_atomically,
)
from crane_control.csvlog.pairing import SampleMatcher
from crane_control.csvlog.paramlog import EVENTS_COLUMNS, events_rows
from crane_control.csvlog.samplecount import ControllerSampleCount
from crane_control.csvlog.seqtrack import SeqTracker


@dataclass
class _Part:
    layout: Layout
    file: LineFile
    rows: int = 0
    header_written: bool = False
    first_time_s: float | None = None
    last_time_s: float | None = None
    laws: set[str] = field(default_factory=set)


class RunLog:
    """The run folder and everything written into it.

    Hot path (per message, no I/O): :meth:`add_record`, :meth:`add_sample`. From a timer:
    :meth:`flush` (formats and writes the buffered rows as whole lines), :meth:`sync_soon`
    (an fsync on a thread of its own: :class:`BackgroundSync`).
    At the end: :meth:`close` (writes ``summary.json``).

    The first OSError while writing (disk full, file-size limit, I/O error) stops all
    logging: the file is cut back to its last complete line, nothing more is written
    (except ``summary.json`` at the end, if it fits), the error is returned once by
    :meth:`take_notes`, and the rows that follow are counted as not written.
    """

    def __init__(
        self,
        folder: str | os.PathLike,
        header: Sequence[str],
        law_names: Mapping[int, str],
        duration_s: float = 0.0,
        plant_samples: bool = False,
    ) -> None:
        """``plant_samples``: pair the plant's own samples (:meth:`add_sample`) with the
        records (:class:`SampleMatcher`); otherwise the samples without a record are counted
        from the records' ``samples`` entry (:class:`ControllerSampleCount`)."""
        self.folder = create_run_folder(folder)
        self.header = tuple(header)
        for need in ("stamp_s", "seq", "samples", "law_id"):
            if need not in self.header:
                raise ValueError(f"the controller_state header has no {need!r}")
        self.law_names = dict(law_names)
        self.duration_s = float(duration_s)
        self.wall_start = time.time()
        try:
            self.events = LineFile(self.folder / "events.csv")
            self.events.write(",".join(EVENTS_COLUMNS) + "\n")
            self._first_file = LineFile(self.folder / "log.csv")
        except OSError as e:
            self._abandon_folder()
            raise RunFolderError(
                f"cannot write in the run folder '{self.folder}': {e.strerror or e}"
            ) from e
        self.seq = SeqTracker()
        self.matcher = SampleMatcher() if plant_samples else None
        self.sample_count = None if plant_samples else ControllerSampleCount()
        self.parts: list[_Part] = []
        self._part: _Part | None = None
        self._labels: tuple[str, ...] | None = None
        self._pending: list[tuple] = []
        self._t0: float | None = None
        self._last_t = -math.inf
        self.records_received = 0
        self.malformed = 0
        self.malformed_reason = ""
        self.bad_samples = 0
        self.non_monotonic = 0
        self.records_after_duration = 0
        self.rows_not_written = 0
        self.parameter_events = 0
        self.disk_error: str | None = None
        self.finished = False
        self.closed = False
        self.snapshot_nodes: list[str] = []
        self.snapshot_missing: list[str] = []
        self._notes: list[tuple[str, str]] = []
        self._syncer = BackgroundSync()

    def _abandon_folder(self) -> None:
        """Remove what this run created when the start fails (only our own files)."""
        for name in ("events.csv", "log.csv"):
            try:
                (self.folder / name).unlink()
            except OSError:
                pass
        try:
            self.folder.rmdir()
        except OSError:
            pass

    # -- hot path --

    def add_sample(self, stamp: float) -> None:
        """One plant sample (its stamp [s]); only with ``plant_samples``."""
        if self.matcher is not None:
            self.matcher.add_sample(stamp)

    def bad_sample(self) -> None:
        self.bad_samples += 1

    def reject(self, reason: str) -> None:
        """A controller_state message that cannot be decoded."""
        self.records_received += 1
        self._malformed(reason)

    def _malformed(self, reason: str) -> None:
        self.malformed += 1
        if not self.malformed_reason:
            self.malformed_reason = reason
            self._notes.append(("warn", f"malformed controller_state record: {reason}"))

    def add_record(self, labels: tuple[str, ...], values: tuple[float, ...]) -> None:
        """One controller_state record: its labels and values, as decoded."""
        self.records_received += 1
        if labels is not self._labels:
            if labels != self._labels and not self._switch_layout(labels):
                return
            self._labels = labels
        layout = self._part.layout  # type: ignore[union-attr]
        if len(values) != layout.n_values:
            self._malformed(f"{len(labels)} labels but {len(values)} values")
            return
        stamp = values[layout.stamp_index]
        seq = values[layout.seq_index]
        samples = values[layout.samples_index]
        if not (
            math.isfinite(stamp)
            and math.isfinite(seq)
            and seq == int(seq)
            and math.isfinite(samples)
            and samples == int(samples)
        ):
            self._malformed(
                f"non-finite stamp_s or non-integer seq or samples ({stamp!r}, {seq!r}, "
                f"{samples!r})"
            )
            return
        if self._t0 is None:
            self._t0 = stamp
        t = round(stamp - self._t0, 6)
        self.seq.see(int(seq), t)
        if self.finished:
            self.records_after_duration += 1
            return
        if t <= self._last_t:
            self.non_monotonic += 1
            return
        if self.duration_s and t >= self.duration_s:
            self.finished = True
            self.records_after_duration += 1
            return
        self._last_t = t
        if self.matcher is not None:
            self.matcher.add_record(stamp)
        else:
            self.sample_count.add(int(seq), int(samples))  # type: ignore[union-attr]
        law = values[layout.law_index]
        name = self.law_names.get(law)  # type: ignore[call-overload]
        if name is None:
            name = f"law_{law:g}"
        part = self._part
        if name not in part.laws:  # type: ignore[union-attr]
            part.laws.add(name)  # type: ignore[union-attr]
        self._pending.append(layout.row(t, values, name))

    def _switch_layout(self, labels: tuple[str, ...]) -> bool:
        try:
            layout = Layout(labels, self.header)
        except ValueError as e:
            self._malformed(str(e))
            return False
        self.flush()
        if self.disk_error is not None:
            # Keep counting on a layout of its own; nothing is written any more.
            self._part = _Part(layout, self._part.file if self._part else self._first_file)
            return True
        if self._part is None:
            f = self._first_file
        else:
            name = f"log.part{len(self.parts) + 1}.csv"
            try:
                f = LineFile(self.folder / name)
            except OSError as e:
                self._disk_failed(e, name)
                self._part = _Part(layout, self._part.file)
                return True
            self._notes.append(
                ("info", f"record labels changed: rows continue in {name} ({len(labels)} entries)")
            )
        self._part = _Part(layout, f)
        self.parts.append(self._part)
        return True

    # -- timer --

    def flush(self) -> int:
        """Write the buffered rows as whole lines; returns the rows written."""
        rows = self._pending
        part = self._part
        if not rows or part is None:
            return 0
        self._pending = []
        if self.disk_error is not None:
            self.rows_not_written += len(rows)
            return 0
        text = format_rows(part.layout, rows)
        header = 0
        if not part.header_written:
            text = part.layout.header_line + text
            header = 1
        try:
            n = part.file.write(text) - header
        except OSError as e:
            kept = part.file.lines_kept
            if header and kept:
                part.header_written = True
                kept -= 1
            written = max(0, kept)
            self._count_rows(part, rows[:written])
            self.rows_not_written += len(rows) - written
            self._disk_failed(e, part.file.path.name)
            return written
        part.header_written = True
        self._count_rows(part, rows)
        return n

    @staticmethod
    def _count_rows(part: _Part, rows: list[tuple]) -> None:
        if not rows:
            return
        if part.first_time_s is None:
            part.first_time_s = rows[0][0]
        part.last_time_s = rows[-1][0]
        part.rows += len(rows)

    def sync_soon(self) -> None:
        """fsync the log (a power cut then loses at most what came since) on the syncer's
        thread: returns at once; a failure is reported as a disk error like a failed write,
        by the next :meth:`take_notes`."""
        if self.disk_error is None and self._part is not None:
            self._syncer.request(self._part.file)

    def _disk_failed(self, e: OSError, name: str) -> None:
        if self.disk_error is not None:
            return
        self.disk_error = f"writing {self.folder / name} failed: {e.strerror or e}"
        self._notes.append(
            ("error", f"{self.disk_error}; logging stopped (files end on their last full line)")
        )

    def take_notes(self) -> list[tuple[str, str]]:
        """``[(level, message), ...]`` to report since the last call: the disk error (once),
        lost records, a malformed record (first one), a new part file, records that came
        before the first plant sample."""
        failed = self._syncer.failure
        if failed is not None and self.disk_error is None:
            self._disk_failed(failed[1], failed[0])
        notes = self._notes
        self._notes = []
        for source in (self.seq, self.matcher):
            if source is not None and source.new_notes:
                notes += [("warn", m) for m in source.new_notes]
                source.new_notes = []
        return notes

    # -- parameters --

    def last_time_s(self) -> float | None:
        """time_s of the newest accepted row, or None before the first one."""
        return None if self._last_t == -math.inf else self._last_t

    def add_parameter_event(
        self, stamp_s: float, node: str, changes: list[tuple[str, str, object, object]]
    ) -> None:
        """Append one ParameterEvent's changes to events.csv (written at once)."""
        if not changes:
            return
        self.parameter_events += len(changes)
        if self.disk_error is not None:
            return
        try:
            self.events.write(events_rows(self.last_time_s(), stamp_s, node, changes))
        except OSError as e:
            self._disk_failed(e, "events.csv")

    def write_snapshot(self, text: str) -> None:
        if self.disk_error is not None:
            return
        try:
            write_file_atomically(self.folder / "params.yaml", text)
        except OSError as e:
            self._disk_failed(e, "params.yaml")

    # -- end --

    @property
    def rows_written(self) -> int:
        return sum(p.rows for p in self.parts)

    def close(self, interrupted: bool, stop_reason: str = "") -> dict[str, object]:
        """Flush, close the files, write ``summary.json``; returns the summary.

        With no record at all, ``log.csv`` still gets the header of the common columns,
        so it reads as an empty table.
        """
        if self.closed:
            return self.summary(interrupted, stop_reason)
        self.closed = True
        self._syncer.close()
        self.flush()
        if not self.parts and self.disk_error is None:
            cols = ["time_s"] + [x for x in self.header if x != "law_id"] + ["law"]
            try:
                self._first_file.write(",".join(cols) + "\n")
            except OSError as e:
                self._disk_failed(e, "log.csv")
        files = {self._first_file, self.events} | {p.file for p in self.parts}
        for f in files:
            f.close()
        if self.matcher is not None:
            self.matcher.finish()
        summary = self.summary(interrupted, stop_reason)
        try:
            write_file_atomically(
                self.folder / "summary.json", json.dumps(summary, indent=2) + "\n"
            )
        except OSError as e:
            summary["summary_error"] = f"writing summary.json failed: {e.strerror or e}"
        return summary

    def summary(self, interrupted: bool, stop_reason: str = "") -> dict[str, object]:
        parts = [
            {
                "file": p.file.path.name,
                "rows": p.rows,
                "first_time_s": p.first_time_s,
                "last_time_s": p.last_time_s,
                "laws": sorted(p.laws),
                "columns": list(p.layout.columns),
            }
            for p in self.parts
        ]
        m = self.matcher
        s: dict[str, object] = {
            "output_dir": str(self.folder),
            "interrupted": bool(interrupted),
            "stop_reason": stop_reason,
            "rows_written": self.rows_written,
            "records_received": self.records_received,
            "lost_records": self.seq.lost,
            "gaps": self.seq.gaps,
            "gap_list": list(self.seq.listed),
            "seq_resets": self.seq.resets,
            "first_seq": self.seq.first,
            "last_seq": self.seq.last,
            "non_monotonic_dropped": self.non_monotonic,
            "malformed_records": self.malformed,
            "malformed_reason": self.malformed_reason,
            "records_after_duration": self.records_after_duration,
            "plant_samples_from": "joint_states" if m is not None else "controller_state",
            **(m.counts() if m is not None else self.sample_count.counts()),  # type: ignore[union-attr]
            "plant_log_complete": m is None or m.records_without_sample == 0,
            "plant_log_note": "" if m is None else m.plant_log_note(),
            "bad_plant_samples": self.bad_samples,
            "parameter_changes": self.parameter_events,
            "disk_error": self.disk_error,
            "rows_not_written": self.rows_not_written + len(self._pending),
            "first_stamp_s": self._t0,
            "last_time_s": self.last_time_s(),
            "duration_s": self.duration_s,
            "wall_start": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(self.wall_start)),
            "wall_seconds": round(time.time() - self.wall_start, 3),
            "parts": parts,
            "params_snapshot": {"nodes": self.snapshot_nodes, "missing": self.snapshot_missing},
        }
        return s
