"""Drive ``crane_driver``'s life cycle from a script or a test: what ``ros2 lifecycle get`` /
``set`` do, through the node's ``~/get_state`` and ``~/change_state`` services.

The caller spins ``node`` elsewhere (a :class:`~crane_msgs_py.runtime.executor.BackgroundSpin`);
the calls here wait on their futures by polling.
"""

from __future__ import annotations

import time
from collections.abc import Callable

DRIVER = "/crane_driver"


class LifecycleClient:
    """``get_state()`` and ``change(label)`` for one lifecycle node."""

    def __init__(self, node, target: str = DRIVER, timeout: float = 10.0) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self._ChangeState, self._GetState = ChangeState, GetState
        self._get = node.create_client(GetState, f"{target}/get_state")
        self._change = node.create_client(ChangeState, f"{target}/change_state")
        self.timeout = timeout

    def _call(self, client, request):
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise TimeoutError(f"{client.srv_name} not available")
        fut = client.call_async(request)
        deadline = time.monotonic() + self.timeout
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        if not fut.done():
            raise TimeoutError(f"{client.srv_name} did not answer")
        return fut.result()

    def get_state(self) -> str:
        """The node's state label: ``unconfigured``, ``inactive``, ``active``, ``finalized``."""
        return self._call(self._get, self._GetState.Request()).current_state.label

    def change(self, label: str) -> bool:
        """Request the transition ``label`` (``configure``, ``activate``, ``deactivate``,
        ``cleanup``, ``shutdown``); True if it succeeded."""
        req = self._ChangeState.Request()
        req.transition.label = label
        return bool(self._call(self._change, req).success)


def arm(lc: LifecycleClient, trigger: Callable[[str], tuple[bool, str]]) -> tuple[bool, str]:
    """Arm the driver whatever its state: configure if unconfigured, activate if inactive
    (activating arms), ``~/arm`` if already active (after a disarm or a reset).
    ``trigger(name)`` calls ``/crane_driver/<name>``; returns (ok, message)."""
    state = lc.get_state()
    if state == "unconfigured":
        if not lc.change("configure"):
            return False, "configure refused (the driver logs why)"
        state = "inactive"
    if state == "inactive":
        if lc.change("activate"):
            return True, "activated"
        return False, "activate refused (the driver logs why)"
    return trigger("arm")
