"""Where the checkout the scripts run from is: its root, the colcon install space, params/.

``scripts/_env.sh`` exports ``CRANE_ROOT`` for every script (and ``scripts/test`` for the
tests). Without it, or when it names something that is not a checkout of this suite, a
script stops at once with the reason (status 2), rather than guess from the current
directory and write a run folder somewhere unexpected.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def _refuse(reason: str) -> SystemExit:
    print(f"error: {reason}", file=sys.stderr)
    return SystemExit(2)


def checkout_root(environ: dict[str, str] | os._Environ = os.environ) -> Path:
    """The checkout named by ``CRANE_ROOT``; SystemExit (status 2) with the reason when it
    is unset or is not a checkout (no ``params/`` and ``scripts/`` in it)."""
    named = environ.get("CRANE_ROOT")
    if not named:
        raise _refuse(
            "CRANE_ROOT is not set; run the scripts/ command line, which sets it "
            "(scripts/_env.sh), or export CRANE_ROOT=<the checkout>"
        )
    root = Path(named).resolve()
    if not (root / "params").is_dir() or not (root / "scripts").is_dir():
        raise _refuse(f"CRANE_ROOT={named} is not a checkout of the crane suite")
    return root


ROOT = checkout_root()
INSTALL = ROOT / "install"
"""The colcon install space (``scripts/setup`` builds it)."""
PARAMS = ROOT / "params"
"""The suite's ROS parameter files."""
