"""Control laws behind one interface (:class:`~crane_control.laws.base.ControlLaw`).

``LAWS`` maps the ``law`` parameter's values to classes; ``PAPER_LAWS`` are the four the
paper compares (Section IV, Table I). Pure: no rclpy.
"""

from crane_control.laws.apdsmc import APDSMCLaw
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
}

PAPER_LAWS: tuple[str, ...] = ("apdsmc", "lqr", "ecc", "smc")
"""The laws of the paper's comparison, in its order (Figs. 3-6)."""

__all__ = [
    "LAWS",
    "PAPER_LAWS",
    "APDSMCLaw",
    "ControlLaw",
    "ECCLaw",
    "GainSpec",
    "LQRLaw",
    "PDLaw",
    "SMCLaw",
]
