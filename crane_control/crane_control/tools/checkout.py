"""Where the checkout the scripts run from is: its root, the colcon install space, params/.

``scripts/_env.sh`` exports ``CRANE_ROOT`` for every script (and ``scripts/test`` for the
tests); without it the current directory is taken.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(os.environ.get("CRANE_ROOT") or os.getcwd()).resolve()
INSTALL = ROOT / "install"
"""The colcon install space (``scripts/setup`` builds it)."""
PARAMS = ROOT / "params"
"""The suite's ROS parameter files."""
