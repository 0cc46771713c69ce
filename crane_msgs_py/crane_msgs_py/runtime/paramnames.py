"""Unknown parameter names: the closest valid name and the one wording of the error (pure).

Used by the nodes at start (:func:`crane_msgs_py.runtime.params.unknown_overrides`, for the
overrides of ``--params-file`` and ``-p``) and by the parameter-file checker
(:mod:`crane_control.paramfiles`) before a run, so both say the same thing::

    unknown parameter 'apdsmc.k_pp' for crane_controller (did you mean 'apdsmc.k_p'?)
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
"""The parameters rclpy's ``Node`` declares itself (Jazzy): valid for every node."""

CLOSE_CUTOFF = 0.6
"""difflib similarity (0..1) a valid name needs to be offered as "did you mean"."""


def closest_name(name: str, valid: Iterable[str]) -> str:
    """The valid name most like ``name`` (difflib's ratio >= :data:`CLOSE_CUTOFF`), or ""."""
    found = difflib.get_close_matches(name, sorted(valid), n=1, cutoff=CLOSE_CUTOFF)
    return found[0] if found else ""


def suggestion(name: str, valid: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest valid name, or "" when none is close."""
    best = closest_name(name, valid)
    return f" (did you mean '{best}'?)" if best else ""


def unknown_parameter(name: str, node: str, valid: Iterable[str]) -> str:
    """The error for a parameter ``name`` that ``node`` does not declare (``valid``)."""
    return f"unknown parameter '{name}' for {node}{suggestion(name, valid)}"
