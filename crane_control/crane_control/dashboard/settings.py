"""The dashboard node's parameters as one schema, without ROS: :data:`SCHEMA`.

All read-only: they shape the server, so they are set at start (``-p``, ``--params-file``).
"""

from __future__ import annotations

from crane_msgs_py.runtime.schema import Param, Schema

NODE_NAME = "crane_dashboard"

CRANE_NODES = ("crane_controller", "crane_sim", "crane_driver", "crane_logger")
"""The nodes whose parameters and services the page may reach (each module's NODE_NAME;
``test_dashboard_protocol`` checks they match). Nothing else on the graph is reachable."""

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")

SCHEMA: Schema = (
    Param(
        "host",
        "127.0.0.1",
        "",
        "address the page is served on; anything but 127.0.0.1 (or localhost) opens the "
        "dashboard, and with it every crane parameter, to the network: a warning is logged",
        read_only=True,
    ),
    Param(
        "port",
        8080,
        "",
        "TCP port of the page and of /ws (0: a free one, logged)",
        0,
        65535,
        read_only=True,
    ),
    Param(
        "rate",
        50.0,
        "Hz",
        "state messages per second to each page (the 1 kHz topics decimated)",
        1.0,
        60.0,
        read_only=True,
    ),
    Param(
        "graph_period",
        1.0,
        "s",
        "how often the graph is looked at for crane nodes, their parameters and services",
        0.2,
        10.0,
        read_only=True,
    ),
)
