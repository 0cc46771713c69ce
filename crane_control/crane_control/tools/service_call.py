"""One attempt at a ROS service call from a script or a test, for callers that ask again
when a response is lost (rclpy's client, imported by the caller)."""

from __future__ import annotations

import time
from collections.abc import Callable

ATTEMPT_S = 2.0
"""How long one request waits for its response before it is asked again [s]: a response can
be lost when the server's reply writer has not yet matched a newly discovered client."""


def one_attempt(client, request, deadline: float, wait: Callable[[], None]):
    """The response to ``request`` sent once on ``client``, or None when none came within
    :data:`ATTEMPT_S` (or by ``deadline``, monotonic seconds): the request is then dropped,
    so a late response cannot be taken for the next one. ``wait()`` lets responses arrive
    (a short sleep while another thread spins the node, or a spin of its executor)."""
    fut = client.call_async(request)
    end = min(deadline, time.monotonic() + ATTEMPT_S)
    while not fut.done() and time.monotonic() < end:
        wait()
    if not fut.done():
        client.remove_pending_request(fut)
        return None
    return fut.result()
