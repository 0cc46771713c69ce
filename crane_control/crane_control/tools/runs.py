"""Run folders and the logs in them (pure, no rclpy).

A run folder is new (never overwritten), created with its missing parents just before the
nodes start, and removed again, with what was created for it, when the start fails. The
node logs go to a hidden ``.<run>.nodes`` folder beside it during the run and into the run
folder as ``node-<name>.log`` at the end. :func:`finish` writes metrics.json and plot.png
from the whole log.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path


class StartError(Exception):
    """The run could not start; ``status`` 2 when the input is to blame (a parameter a
    node refused), 1 otherwise."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status


def node_log_folder(run: Path) -> Path:
    """The hidden folder beside ``run`` that holds the node logs until the run ends."""
    return run.parent / f".{run.name}.nodes"


def check_out(run: Path) -> str:
    """Reason ``--out`` cannot be a new run folder, or "" (checked before anything starts)."""
    if os.path.lexists(run):
        return f"--out {run} exists; choose another --out (runs are never overwritten)"
    probe = run.parent
    while not os.path.exists(probe) and probe != probe.parent:
        probe = probe.parent
    if not os.path.isdir(probe):
        return f"--out {run}: {probe} is not a folder"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"--out {run}: {probe} is not writable"
    return ""


def make_folders(run: Path, node_logs: Path) -> list[Path]:
    """Create ``run``'s missing parents and the hidden node-log folder beside it; returns
    the folders created, deepest last (what a failed start removes again)."""
    missing = [d for d in (*reversed(run.parents), node_logs) if not d.exists()]
    made: list[Path] = []
    for d in missing:
        try:
            d.mkdir()
        except OSError as e:
            remove_created(made)
            raise StartError(f"--out {run}: cannot create {d}: {e.strerror or e}", 2) from e
        made.append(d)
    return made


def remove_created(folders: list[Path], run: Path | None = None) -> None:
    """Undo a start that failed: the run folder the logger created (it did not exist
    before: :func:`check_out`), then ``folders`` from the deepest (only if empty, except
    the node-log folder, which is ours alone)."""
    if run is not None and run.is_dir():
        shutil.rmtree(run, ignore_errors=True)
    for d in reversed(folders):
        if d.name.startswith(".") and d.name.endswith(".nodes"):
            shutil.rmtree(d, ignore_errors=True)
        else:
            try:
                d.rmdir()
            except OSError:
                pass


def move_node_logs(run: Path, node_logs: Path) -> None:
    """The node logs into the run folder as ``node-<name>``; the hidden folder goes."""
    for f in node_logs.iterdir():
        f.rename(run / f"node-{f.name}")
    node_logs.rmdir()


def keep_node_logs(run: Path, node_logs: Path, made: list[Path]) -> None:
    """After a failure mid-run: the node logs go into the run folder (beside the partial
    log), or everything goes when the logger never created the folder."""
    if run.is_dir():
        move_node_logs(run, node_logs)
        print(f"  the partial run and the node logs are in {run}")
    else:
        remove_created(made)


# --- a growing log -------------------------------------------------------------------------


def last_csv_row(path: Path) -> dict[str, str] | None:
    """Header and last complete line of a growing CSV, cheaply (reads the tail only)."""
    try:
        with open(path, "rb") as f:
            header = f.readline().decode().strip().split(",")
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 4096))
            lines = f.read().decode(errors="replace").split("\n")
    except OSError:
        return None
    full = [ln for ln in lines[:-1] if ln and not ln.startswith(header[0])]
    if not full:
        return None
    vals = full[-1].split(",")
    return dict(zip(header, vals, strict=False)) if len(vals) == len(header) else None


def csv_rows(path: Path) -> int:
    """Data rows of a CSV (0 when it does not exist yet)."""
    try:
        with open(path, "rb") as f:
            return max(0, f.read().count(b"\n") - 1)
    except OSError:
        return 0


def count_lines(path: Path, state: dict) -> int:
    """Data rows of a growing CSV, reading only what was appended since the last call."""
    try:
        with open(path, "rb") as f:
            f.seek(state.get("pos", 0))
            chunk = f.read()
    except OSError:
        return 0
    # count whole lines only; a half-written last line is counted next time
    nl = chunk.count(b"\n")
    if nl:
        state["pos"] = state.get("pos", 0) + chunk.rfind(b"\n") + 1
        state["lines"] = state.get("lines", 0) + nl
    return max(0, state.get("lines", 0) - 1)  # minus the header


def progress(run: Path, t_wall: float, duration: float) -> str:
    """One progress line of a running experiment, from the last row logged so far."""
    from crane_control.report import log_parts

    parts = log_parts(run) if run.is_dir() else []
    row = last_csv_row(parts[-1]) if parts else None
    if row is None:
        return f"  {t_wall:5.1f} s  waiting for the first control step"
    return (
        f"  {t_wall:5.1f}/{duration:.0f} s  t={float(row['time_s']):6.2f} s  "
        f"x={float(row['x_m']):+.3f} m  θ={math.degrees(float(row['theta_rad'])):+6.2f}°  "
        f"F={float(row['force_n']):+6.1f} N"
    )


def read_summary(path: Path) -> dict:
    """The logger's summary.json, or {} when it is missing or unreadable (the log itself is
    what the report is made from)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def finish(run: Path, node_logs: Path, title: str) -> int:
    """Move the node logs into the run folder, then write metrics.json and plot.png from
    the whole log (every part file) and print the summary; the exit status (1: no log)."""
    move_node_logs(run, node_logs)

    from crane_control.report import (
        load_run_log,
        plot_run,
        run_metrics,
        summary_lines,
        write_metrics,
    )

    try:
        df, files = load_run_log(run)
    except FileNotFoundError as e:
        print(f"error: {e}")
        return 1
    if len(df) < 2:
        print(f"error: the log of {run} has {len(df)} rows")
        return 1
    m = run_metrics(df)
    write_metrics(m, run / "metrics.json")
    plot_run(df, run / "plot.png", title=title)
    where = (
        files[0].name
        if len(files) == 1
        else f"{len(files)} parts: " + ", ".join(f.name for f in files)
    )
    print(f"\n{len(df)} control steps logged over {df['time_s'].iloc[-1]:.3f} s ({where});")
    print("metrics:")
    for line in summary_lines(m):
        print("  " + line)
    print(f"files: {', '.join(sorted(p.name for p in run.iterdir()))}\n  in {run}")
    summary = read_summary(run / "summary.json")
    if not summary.get("plant_log_complete", True):
        print(f"warning: {summary.get('plant_log_note', 'the plant log is incomplete')}")
    return 0
