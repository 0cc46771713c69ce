"""The run folder and its files: whole-line writes, atomic replacement. Pure: no rclpy."""

from __future__ import annotations

import os
import queue
import threading
import time
from pathlib import Path


class RunFolderError(Exception):
    """The run folder cannot be created or written at start: a message for the user."""


class LineFile:
    """A file written in whole lines with plain ``os.write`` (no hidden buffer).

    Whatever is passed to :meth:`write` ends with a newline, and a write that fails
    half-way (disk full, file-size limit) is cut back to the last complete line, so the
    file always ends on a whole line; the error is then raised as ``OSError``.
    """

    _os_write = staticmethod(os.write)  # replaced in tests to simulate a full disk

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        self.size = 0
        self.lines_kept = 0
        """After a failed write: the complete lines of it that stayed in the file."""

    def write(self, text: str) -> int:
        """Write complete lines; returns the number of lines written. Raises OSError after
        truncating the file to its last complete line."""
        data = text.encode()
        view = memoryview(data)
        done = 0
        try:
            while done < len(data):
                done += self._os_write(self.fd, view[done:])
        except OSError:
            keep = data.rfind(b"\n", 0, done) + 1
            try:
                os.ftruncate(self.fd, self.size + keep)
                os.lseek(self.fd, self.size + keep, os.SEEK_SET)
            except OSError:
                pass
            self.size += keep
            self.lines_kept = data.count(b"\n", 0, keep)
            raise
        self.size += done
        return data.count(b"\n")

    def close(self) -> None:
        if self.fd >= 0:
            try:
                os.fsync(self.fd)
            except OSError:
                pass
            os.close(self.fd)
            self.fd = -1


class BackgroundSync:
    """fsyncs files on a thread of its own, one at a time.

    An fsync blocks for milliseconds; on the executor's thread it delays everything that
    thread runs (in the in-process bringup, the control loop). :meth:`request` returns at
    once: it hands a duplicate of the file's descriptor to the thread (so the file may be
    closed meanwhile) or, while the previous fsync still runs, skips this one (the next
    request covers what came since). The first failure is kept in :attr:`failure` as
    ``(file name, OSError)``; the owner reports it. :meth:`close` ends the thread.
    """

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue[tuple[int, str] | None] = queue.SimpleQueue()
        self._busy = threading.Event()
        self._thread: threading.Thread | None = None
        self.failure: tuple[str, OSError] | None = None
        self.done = 0

    def request(self, file: LineFile) -> bool:
        """Start an fsync of ``file``; False when the previous one is still running."""
        if self._busy.is_set():
            return False
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="fsync", daemon=True)
            self._thread.start()
        try:
            fd = os.dup(file.fd)
        except OSError as e:  # no descriptor left: an error like a failed fsync
            if self.failure is None:
                self.failure = (file.path.name, e)
            return False
        self._busy.set()
        self._queue.put((fd, file.path.name))
        return True

    def _run(self) -> None:
        while (job := self._queue.get()) is not None:
            fd, name = job
            try:
                os.fsync(fd)
            except OSError as e:
                if self.failure is None:
                    self.failure = (name, e)
            finally:
                os.close(fd)
                self.done += 1
                self._busy.clear()

    def close(self, timeout: float = 5.0) -> None:
        """Wait for a running fsync (at most ``timeout`` s), then end the thread."""
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout)
            self._thread = None


def write_file_atomically(path: Path, text: str) -> None:
    """Write ``path`` through a temporary file and a rename: a reader sees the old file or
    the whole new one, never a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def default_run_folder(now: float | None = None) -> Path:
    """``runs/<YYYYmmdd-HHMMSS>`` in the current directory."""
    return Path("runs") / time.strftime("%Y%m%d-%H%M%S", time.localtime(now))


def create_run_folder(path: str | os.PathLike) -> Path:
    """Create the run folder (and missing parents). Never reuses a folder: an existing
    target is an error, so nothing of an earlier run is overwritten."""
    p = Path(os.path.expanduser(os.fspath(path)))
    if os.path.lexists(p):
        raise RunFolderError(
            f"output_dir '{p}' already exists; the logger never overwrites a run: "
            "pass a new folder (output_dir:=...)"
        )
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.mkdir()
    except FileExistsError as e:
        if os.path.lexists(p):
            raise RunFolderError(
                f"output_dir '{p}' already exists; the logger never overwrites a run"
            ) from e
        raise RunFolderError(
            f"cannot create the run folder '{p}': a path component is a file, not a folder "
            "(choose a writable output_dir)"
        ) from e
    except OSError as e:
        raise RunFolderError(
            f"cannot create the run folder '{p}': {e.strerror or e} (choose a writable output_dir)"
        ) from e
    return p.absolute()
