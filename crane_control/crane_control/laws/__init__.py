"""Control laws behind one interface (:class:`~crane_control.laws.base.ControlLaw`).

``LAWS`` maps the ``law`` parameter's values to classes. Pure: no rclpy.
"""

from crane_control.laws.base import ControlLaw, GainSpec
from crane_control.laws.pd import PDLaw

LAWS: dict[str, type[ControlLaw]] = {"pd": PDLaw}

__all__ = ["LAWS", "ControlLaw", "GainSpec", "PDLaw"]
