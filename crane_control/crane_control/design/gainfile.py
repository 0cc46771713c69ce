"""Gains in ``--params-file`` form for the controller node: read and written (pure).

A gains file is a ROS parameter file with a ``crane_controller`` section that sets
``<law>.<gain>`` (and, as ``scripts/tune`` writes it, ``law``). It is what
``scripts/experiment --params``, ``ros2 run crane_control controller --ros-args
--params-file`` and :mod:`crane_control.paramfiles` read.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml

from crane_control.laws import LAWS
from crane_control.paramfiles import check_files
from crane_control.scenarios import flatten, ros_parameters

NODE = "crane_controller"


def read_gains(path: Path, laws: Sequence[str] = tuple(LAWS)) -> dict[str, dict]:
    """law -> the gains ``path`` sets for it (vector gains as tuples); ValueError with the
    one-line reasons of :func:`crane_control.paramfiles.check_files` or of the law's own
    validation."""
    errors = check_files([path])
    if errors:
        raise ValueError("; ".join(errors))
    flat = flatten(ros_parameters(Path(path), NODE))
    out: dict[str, dict] = {law: {} for law in laws}
    for key, v in flat.items():
        law, _, gain = key.partition(".")
        if law in out and gain:
            out[law][gain] = tuple(float(e) for e in v) if isinstance(v, list) else v
    for law, gains in out.items():
        reason = LAWS[law].validate(gains) if gains else ""
        if reason:
            raise ValueError(f"{path}: {law}: {reason}")
    return out


def _yaml_value(v: object) -> object:
    if isinstance(v, tuple):
        return [float(e) for e in v]
    return v if isinstance(v, bool) else float(v)  # type: ignore[arg-type]


def write_gains(path: Path, law: str, gains: Mapping[str, object], header: str) -> list[str]:
    """Write ``gains`` of ``law`` as a params file (``law`` set too) and return the
    one-line errors :func:`crane_control.paramfiles.check_files` finds in it ([] when
    fine). Floats are written as floats with their repr (``1.0e+8`` style when YAML needs
    it), so the file reloads to the same numbers."""
    doc = {
        NODE: {"ros__parameters": {"law": law, law: {k: _yaml_value(v) for k, v in gains.items()}}}
    }
    text = "".join(f"# {line}\n" for line in header.splitlines())
    text += yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    Path(path).write_text(text)
    return check_files([path])
