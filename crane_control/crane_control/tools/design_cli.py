"""What ``scripts/robustness`` and ``scripts/tune`` share: the options every design study
has (laws' gains, run length, scheduler, output folder), checked before anything is
written, and the one-line error with exit status 2 for bad input."""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import sys
from pathlib import Path

from crane_control.design import grid as gr
from crane_control.design.gainfile import read_gains
from crane_control.design.runs import CaseRun, Settings, case_runs
from crane_control.scenarios import table1_gains
from crane_control.tools.checkout import PARAMS, ROOT
from crane_control.tools.compare import MAX_DT_S, MAX_DURATION_S


class InputError(Exception):
    """Bad input: the message is the one line printed; exit status 2."""


def add_common(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--out", type=Path, help="output folder (new or empty)")
    ap.add_argument("--duration", type=float, default=20.0, help="run length [s] (20)")
    ap.add_argument("--dt", type=float, default=1e-3, help="sample period [s] (0.001)")
    ap.add_argument(
        "--gains",
        type=Path,
        help="params file whose crane_controller section sets <law>.<gain> (laid over "
        "params/table1.yaml; e.g. the gains.yaml of scripts/tune)",
    )
    ap.add_argument(
        "--scheduler",
        help="'local' (a Dask LocalCluster here) or a Dask scheduler address "
        "(tcp://host:8786); without it everything runs in this process",
    )
    ap.add_argument("--workers", type=int, help="workers of --scheduler local (2)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")


def check_settings(a: argparse.Namespace) -> Settings:
    """The run settings from the options and the nominal testbed (params/testbed.yaml)."""
    if not (0.0 < a.duration <= MAX_DURATION_S):
        raise InputError(f"--duration must be in (0, {MAX_DURATION_S:g}] s, got {a.duration:g}")
    if not (0.0 < a.dt <= MAX_DT_S):
        raise InputError(f"--dt must be in (0, {MAX_DT_S:g}] s, got {a.dt:g}")
    if a.dt > a.duration:
        raise InputError(f"--dt {a.dt:g} s is longer than --duration {a.duration:g} s")
    if a.workers is not None and not (1 <= a.workers <= 64 and a.scheduler == "local"):
        raise InputError("--workers must be 1..64 and goes with --scheduler local")
    nominal = nominal_case()
    return Settings(duration=a.duration, dt=a.dt, target=nominal.target)


def nominal_case() -> CaseRun:
    return case_runs(PARAMS, ["nominal"])[0]


def gains_of(a: argparse.Namespace, laws) -> dict[str, dict]:
    """Table I gains of each law with the ``--gains`` file laid over them."""
    gains = table1_gains(PARAMS)
    if a.gains is not None:
        if not a.gains.is_file():
            raise InputError(f"--gains {a.gains}: no such file")
        try:
            extra = read_gains(a.gains, list(gains))
        except ValueError as e:
            raise InputError(f"--gains {e}") from None
        for law, g in extra.items():
            gains[law] = {**gains[law], **g}
    return {law: gains.get(law, {}) for law in laws}


def check_out(out: Path | None, prog: str) -> Path:
    """``--out`` (default runs/<prog>-<date-time>): a new or empty folder; not created."""
    if out is None:
        return ROOT / "runs" / f"{prog}-{_dt.datetime.now():%Y%m%d-%H%M%S-%f}"
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"--out {out} exists and is not an empty folder; choose another --out")
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"--out {out}: {probe} is not a writable folder")
    return out


def make_out(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"--out {out}: cannot create it: {e.strerror or e}") from None


def fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


def finite(v: float) -> bool:
    return isinstance(v, float) and math.isfinite(v)


def add_plant_ranges(ap: argparse.ArgumentParser, flag: str) -> None:
    ap.add_argument(
        flag,
        nargs="+",
        metavar="NAME=lo:hi",
        help="ranges of the sampled plants (default: payload 0.5-3 kg, cable 0.4-1.2 m, "
        "friction +-30 %%)",
    )


def plant_ranges(specs: list[str] | None, flag: str) -> dict[str, tuple[float, float]]:
    """The Monte Carlo ranges of ``specs`` (``NAME=lo:hi``), or the defaults."""
    if not specs:
        return dict(gr.DEFAULT_RANGES)
    try:
        parsed = [gr.parse_range(s) for s in specs]
        gr.unique_names([p[0] for p in parsed], flag)
    except gr.SpecError as e:
        raise InputError(str(e)) from None
    return {n: (lo, hi) for n, lo, hi in parsed}
