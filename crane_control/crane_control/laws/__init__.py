"""Control laws behind one interface (:class:`~crane_control.laws.base.ControlLaw`).

``LAWS`` is the one registry of laws: the controller node's ``law`` parameter and its
``<law>.<gain>`` parameters, the ``law_id`` of ``controller_state`` (:data:`LAW_IDS`),
``scripts/compare``, the batch runner and the tests all take the laws from it. Adding a
law is its module plus one entry here (docs/extending.md). ``PAPER_LAWS`` are the four the
paper compares (Section IV, Table I). Pure: no rclpy.
"""

from crane_control.laws.apdsmc import APDSMCLaw
from crane_control.laws.apdsmc_plus import APDSMCPlusLaw
from crane_control.laws.base import ControlLaw, GainSpec
from crane_control.laws.ecc import ECCLaw
from crane_control.laws.lqr import LQRLaw
from crane_control.laws.pd import PDLaw
from crane_control.laws.smc import SMCLaw

LAWS: dict[str, type[ControlLaw]] = {
    "apdsmc": APDSMCLaw,
    "lqr": LQRLaw,
    "ecc": ECCLaw,
    "smc": SMCLaw,
    "pd": PDLaw,
    "apdsmc_plus": APDSMCPlusLaw,
}
"""law name -> class, in the order tools list them. Add new laws at the end: a law's
``law_id`` is its position here."""

LAW_IDS: dict[str, int] = {name: i for i, name in enumerate(LAWS)}
"""Numeric code of each law in the ``law_id`` entry of ``controller_state``."""

LAW_NAMES: dict[int, str] = {i: name for name, i in LAW_IDS.items()}
"""``law_id`` -> law name, for the logger's ``law`` column."""

PAPER_LAWS: tuple[str, ...] = ("apdsmc", "lqr", "ecc", "smc")
"""The laws of the paper's comparison, in its order (Figs. 3-6)."""

__all__ = [
    "LAWS",
    "LAW_IDS",
    "LAW_NAMES",
    "PAPER_LAWS",
    "APDSMCLaw",
    "APDSMCPlusLaw",
    "ControlLaw",
    "ECCLaw",
    "GainSpec",
    "LQRLaw",
    "PDLaw",
    "SMCLaw",
]
