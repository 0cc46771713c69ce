"""The cases in one registry, and the plant, law model and gains they run with (pure).

Every case is ``params/testbed.yaml`` with one file laid over it (none for the nominal
testbed). ``scripts/experiment``, ``scripts/compare``, the launch file and the tests take
the case names, files and titles from :data:`CASES`; :func:`load_case` reads what a case
runs from the same parameter files the ROS nodes load, so the offline paths and the nodes
cannot drift apart. The laws keep the nominal plant in every case (Section IV): only the
simulated plant changes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from crane_control.laws import LAWS
from crane_sim.model import (
    PARAM_UNITS,
    CraneParams,
    PayloadPulse,
    case3_disturbance,
    wind_disturbance,
)

TESTBED_FILE = "testbed.yaml"
"""The nominal testbed: plant, controller model, target (both nodes' sections)."""

GAINS_FILE = "table1.yaml"
"""Table I gains of every law (the controller's section only)."""


@dataclass(frozen=True)
class Case:
    """One case of Section IV."""

    name: str
    """The ``--case`` / ``case:=`` value."""
    params_file: str | None
    """The file laid over testbed.yaml (simulator section only), or None."""
    title: str
    """One line for tables and figures."""
    plant_changes: Mapping[str, float] = field(default_factory=dict)
    """What the file changes in the simulated plant (CraneParams fields)."""
    disturbance: PayloadPulse | None = None
    """The push on the payload the case applies (the paper's value; the file holds it to
    six digits)."""


CASES: dict[str, Case] = {
    c.name: c
    for c in (
        Case("nominal", None, "nominal testbed"),
        Case(
            "heavy_payload",
            "case1_heavy_payload.yaml",
            "Case 1: payload 2.05 kg",
            {"payload_mass": 2.05},
        ),
        Case(
            "short_cable", "case2_short_cable.yaml", "Case 2: cable 0.6 m", {"cable_length": 0.6}
        ),
        Case(
            "disturbance",
            "case3_disturbance.yaml",
            "Case 3: 1 deg knock on the payload at 8 s",
            disturbance=case3_disturbance(),
        ),
        Case(
            "wind",
            "case5_wind.yaml",
            "wind: 1 deg steady push on the payload, 8-9 s",
            disturbance=wind_disturbance(),
        ),
    )
}
"""Case name -> :class:`Case`: the paper's three after the nominal testbed, then ``wind``
(the one-sided push Case 3 was once modelled as)."""


def ros_parameters(path: Path, node: str) -> dict:
    """The ``ros__parameters`` of ``node`` in a parameter file ({} when it has none)."""
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    return dict(doc.get(node, {}).get("ros__parameters", {}))


def flatten(d: Mapping, prefix: str = "") -> dict:
    """Nested ROS 2 parameter dicts -> dotted names, as the node sees them."""
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, name + "."))
        else:
            out[name] = v
    return out


def case_files(case: str) -> list[str]:
    """The simulator's parameter files of ``case``, in load order (names in params/)."""
    overlay = CASES[case].params_file
    return [TESTBED_FILE] + ([overlay] if overlay else [])


def load_case(
    case: str, params_dir: Path
) -> tuple[CraneParams, PayloadPulse | None, CraneParams, float]:
    """(simulated plant, payload disturbance or None, nominal plant, target) of a case,
    from the files in ``params_dir``."""
    sim: dict = {}
    for name in case_files(case):
        sim.update(flatten(ros_parameters(params_dir / name, "crane_sim")))
    plant = CraneParams(**{k: float(v) for k, v in sim.items() if k in PARAM_UNITS}).checked()
    disturbance = None
    if "disturbance_force" in sim:
        disturbance = PayloadPulse(
            float(sim["disturbance_start"]),
            float(sim["disturbance_end"]),
            float(sim["disturbance_force"]),
            str(sim.get("disturbance_shape", "constant")),
        )
    ctl = flatten(ros_parameters(params_dir / TESTBED_FILE, "crane_controller"))
    nominal = CraneParams(
        **{k[len("plant.") :]: float(v) for k, v in ctl.items() if k.startswith("plant.")}
    ).checked()
    return plant, disturbance, nominal, float(ctl["target_position"])


def table1_gains(params_dir: Path) -> dict[str, dict]:
    """law -> gains from table1.yaml (vector gains as tuples), one entry per law of
    :data:`crane_control.laws.LAWS` (empty for a law the file does not set)."""
    flat = flatten(ros_parameters(params_dir / GAINS_FILE, "crane_controller"))
    gains: dict[str, dict] = {name: {} for name in LAWS}
    for key, v in flat.items():
        law, _, gain = key.partition(".")
        gains[law][gain] = tuple(float(e) for e in v) if isinstance(v, list) else float(v)
    return gains
