"""Drive ``crane_driver``'s life cycle from a script or a test: what ``ros2 lifecycle get`` /
``set`` do, through the node's ``~/get_state`` and ``~/change_state`` services.

The caller spins ``node`` elsewhere (a :class:`~crane_msgs_py.runtime.executor.BackgroundSpin`);
the calls here wait on their futures by polling.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from crane_control.tools.service_call import one_attempt

DRIVER = "/crane_driver"


TARGET_STATE = {
    "configure": "inactive",
    "activate": "active",
    "deactivate": "inactive",
    "cleanup": "unconfigured",
    "shutdown": "finalized",
}
"""Where each transition ends when it succeeds."""


class LifecycleClient:
    """``get_state()`` and ``change(label)`` for one lifecycle node."""

    def __init__(self, node, target: str = DRIVER, timeout: float = 10.0) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self._ChangeState, self._GetState = ChangeState, GetState
        self._get = node.create_client(GetState, f"{target}/get_state")
        self._change = node.create_client(ChangeState, f"{target}/change_state")
        self.timeout = timeout

    def _call(self, client, request, deadline: float):
        """The response, or None when none came within one attempt (or by ``deadline``)."""
        left = deadline - time.monotonic()
        if not client.wait_for_service(timeout_sec=max(left, 0.0)):
            raise TimeoutError(f"{client.srv_name} not available")
        return one_attempt(client, request, deadline, lambda: time.sleep(0.005))

    def get_state(self) -> str:
        """The node's state label: ``unconfigured``, ``inactive``, ``active``, ``finalized``
        (asked again while no response comes, up to ``timeout``)."""
        deadline = time.monotonic() + self.timeout
        while True:
            got = self._call(self._get, self._GetState.Request(), deadline)
            if got is not None:
                return got.current_state.label
            if time.monotonic() >= deadline:
                raise TimeoutError(f"{self._get.srv_name} did not answer")

    def change(self, label: str) -> bool:
        """Request the transition ``label`` (``configure``, ``activate``, ``deactivate``,
        ``cleanup``, ``shutdown``); True if it succeeded. A request whose response is lost
        is not simply sent again (a transition is not idempotent): the node's state says
        whether it happened, and only if it did not is it asked again. After a lost response
        to ``shutdown``, a node that has left the graph counts as shut down (the driver's
        process ends when finalized; its exit status tells a crash apart)."""
        deadline = time.monotonic() + self.timeout
        before = None
        while True:
            req = self._ChangeState.Request()
            req.transition.label = label
            got = self._call(self._change, req, deadline)
            if got is not None:
                return bool(got.success)
            if time.monotonic() >= deadline:
                raise TimeoutError(f"{self._change.srv_name} did not answer")
            try:
                now = self.get_state()
            except TimeoutError:
                if label == "shutdown":
                    return True  # the node is gone: a finalized node ends its process
                raise
            if now == TARGET_STATE.get(label):
                return True
            if before is not None and now != before:
                return False  # it moved elsewhere (an error transition): refused
            before = now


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
