"""What ``scripts/soak`` watches and reports: the nodes' ``/diagnostics`` (a monitor node,
rclpy imported when it is made), the logged rate's drift, and figures as strict JSON.

The monitor subscribes to ``/diagnostics`` only (about 3 messages a second), so it adds
no load to the 1 kHz loop.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
import threading
import time

from crane_control.tools.graph import graph_ready

STATUS_NAMES = {
    "sim": "crane_sim: plant",
    "controller": "crane_controller: control loop",
    "logger": "crane_logger: csv log",
}
"""The DiagnosticStatus name of each node."""


class Monitor:
    """An rclpy node in this process, spun in a thread: the graph and ``/diagnostics``."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        from crane_msgs_py.qos import DIAGNOSTICS_QOS
        from crane_msgs_py.runtime.executor import BackgroundSpin, make_executor
        from crane_msgs_py.topics import DIAGNOSTICS

        self._ctx = Context()
        rclpy.init(context=self._ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("crane_soak_monitor", context=self._ctx)
        self._lock = threading.Lock()
        self.statuses: dict[str, list[tuple[float, int, str, dict[str, str]]]] = {
            k: [] for k in STATUS_NAMES
        }
        by_name = {v: k for k, v in STATUS_NAMES.items()}

        def on_diag(msg) -> None:
            now = time.monotonic()
            for st in msg.status:
                who = by_name.get(st.name)
                if who is None:
                    continue
                level = ord(st.level) if isinstance(st.level, bytes) else int(st.level)
                kv = {v.key: v.value for v in st.values}
                with self._lock:
                    self.statuses[who].append((now, level, st.message, kv))

        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diag, DIAGNOSTICS_QOS)
        # rclpy's plain executor: three messages a second need no events executor, and
        # this one's spin_once(timeout) is the long-proven path
        self._ex = make_executor("single", context=self._ctx)
        self._ex.add_node(self.node)
        self.errors: list[str] = []
        self._spin = BackgroundSpin(self._ex, on_error=self._spin_error)

    def _spin_error(self, e: Exception) -> None:  # keep listening; the figures say it happened
        self.errors.append(f"{type(e).__name__}: {e}")
        print(f"warning: monitor: {self.errors[-1]}", file=sys.stderr)

    def history(self, who: str) -> list[tuple[float, int, str, dict[str, str]]]:
        with self._lock:
            return list(self.statuses[who])

    def wait_graph(self, timeout: float, alive) -> bool:
        """Wait until the controller and the logger are on the graph: the controller's
        record publisher, the logger's record subscription, both joint_states
        subscriptions and the controller's force_command publisher."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if graph_ready(self.node):
                return True
            if not alive():
                return False
            time.sleep(0.05)
        return False

    def settled(self, who: str, key: str, after: float, timeout: float) -> int | None:
        """The value of ``key`` once two statuses of ``who`` received after ``after``
        [monotonic s] agree (the count has stopped changing), or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            vals = [kv.get(key) for t, _, _, kv in self.history(who) if t > after]
            if len(vals) >= 2 and vals[-1] is not None and vals[-1] == vals[-2]:
                return int(vals[-1])
            time.sleep(0.05)
        seen = [(round(t - after, 2), kv.get(key)) for t, _, _, kv in self.history(who)[-12:]]
        alive = self._spin.alive()
        n = self.node
        print(
            f"warning: {who}'s {key} did not settle; last statuses (s after, value): {seen}; "
            f"on the graph: {n.count_publishers('/force_command')} force_command publishers, "
            f"{n.count_publishers('/joint_states')} joint_states publishers; "
            f"monitor thread alive: {alive}"
        )
        return None

    def close(self) -> None:
        self._spin.stop()
        self._ex.shutdown()
        self.node.destroy_node()
        self._ctx.try_shutdown()


def floats_after(hist, key: str, after: float) -> list[float]:
    """The finite values of ``key`` in the statuses received from ``after`` on."""
    out = []
    for t, _, _, kv in hist:
        if t >= after and key in kv:
            try:
                v = float(kv[key])
            except ValueError:
                continue
            if math.isfinite(v):
                out.append(v)
    return out


def last_int(hist, key: str) -> int | None:
    """The last value of ``key`` in the statuses, as an int (None: none, or not one)."""
    for _, _, _, kv in reversed(hist):
        if key in kv:
            try:
                return int(kv[key])
            except ValueError:
                return None
    return None


def spread(values: list[float]) -> dict[str, float] | None:
    """min, median, max (rounded to 0.1), or None for no values."""
    if not values:
        return None
    return {
        "min": round(min(values), 1),
        "median": round(statistics.median(values), 1),
        "max": round(max(values), 1),
    }


def rate_drift(
    samples: list[dict], warmup: float
) -> tuple[float | None, float | None, float | None]:
    """Rows per second over the first and the second half of the samples after the
    warm-up [Hz], and the drift of the second against the first [%].

    Windows of one sample are too noisy on a VM that pauses 150 ms, so the halves are
    long. A figure that cannot be formed is None, never NaN: fewer than three samples
    after the warm-up (a run shorter than two sampling periods after it), halves of no
    length, or no row in the first half (no drift relative to nothing).
    """
    after = [s for s in samples if s["t"] >= warmup]
    if len(after) < 3:
        return None, None, None
    mid = after[len(after) // 2]

    def rate(a: dict, b: dict) -> float | None:
        return (b["rows"] - a["rows"]) / (b["t"] - a["t"]) if b["t"] > a["t"] else None

    first, second = rate(after[0], mid), rate(mid, after[-1])
    if first is None or second is None or first <= 0.0:
        return first, second, None
    return first, second, 100.0 * (second - first) / first


def without_nan(value: object) -> object:
    """``value`` with every non-finite float (in dicts, lists, tuples) replaced by None,
    so JSON gets ``null`` where a figure is undefined."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: without_nan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [without_nan(v) for v in value]
    return value


def json_text(fig: dict) -> str:
    """The figures as JSON: undefined ones are ``null``; a NaN left anywhere raises
    instead of writing text that JSON parsers refuse."""
    return json.dumps(without_nan(fig), indent=2, allow_nan=False)


def rounded(v: float | None, ndigits: int) -> float | None:
    return None if v is None else round(v, ndigits)
