"""Middleware settings every process of the suite starts with, before ``rclpy.init``.

Transport: UDP on loopback, not Fast DDS's shared memory. With Fast DDS 2.14 (the version
the Jazzy wheels carry) a subscriber process that dies without cleaning up (``kill -9``, a
crash) and is started again is matched but receives nothing over shared memory, until the
publisher restarts (eProsima/Fast-DDS issues 5053 and 5469; seen here: after some killed
controllers in a row, every new controller got no ``joint_states`` from the running driver,
while with UDPv4 20 kills and restarts in a row all worked). A controller that can be
restarted after a crash matters more than the little shared memory saves for messages this
small (no difference in CPU or round trip measured, docs/performance.md).

``FASTDDS_BUILTIN_TRANSPORTS`` is only set when the environment does not set it, so a user
can still choose (``export FASTDDS_BUILTIN_TRANSPORTS=DEFAULT`` for shared memory).
Discovery stays on this machine either way: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
"""

from __future__ import annotations

import os

TRANSPORT_VARIABLE = "FASTDDS_BUILTIN_TRANSPORTS"
TRANSPORT = "UDPv4"


def apply_defaults(environ: dict[str, str] | None = None) -> str:
    """Set the suite's transport unless ``environ`` (default: this process's) has one.
    Returns the transport in force. Call before ``rclpy.init``: Fast DDS reads it when the
    participant is created."""
    env = os.environ if environ is None else environ
    return env.setdefault(TRANSPORT_VARIABLE, TRANSPORT)
