"""Publishing from a thread of its own with the GIL released: for a node whose publishes
must never stop its other threads (the hardware driver)."""

from __future__ import annotations

import ctypes
import queue
import threading
from collections.abc import Callable

from rclpy.serialization import serialize_message


class _Allocator(ctypes.Structure):  # rcutils_allocator_t
    _fields_ = [
        ("allocate", ctypes.c_void_p),
        ("deallocate", ctypes.c_void_p),
        ("reallocate", ctypes.c_void_p),
        ("zero_allocate", ctypes.c_void_p),
        ("state", ctypes.c_void_p),
    ]


class _SerializedMessage(ctypes.Structure):  # rcl_serialized_message_t (rcutils_uint8_array_t)
    _fields_ = [
        ("buffer", ctypes.c_void_p),
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", _Allocator),
    ]


def _rcl_publish_serialized():
    """``rcl_publish_serialized_message`` through ctypes: a foreign call that releases the
    GIL while it runs (rclpy's ``Publisher.publish`` holds it). librcl is already loaded by
    rclpy, so this is the same library, not a second copy."""
    rcl = ctypes.CDLL("librcl.so")
    fn = rcl.rcl_publish_serialized_message
    fn.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
    fn.restype = ctypes.c_int
    rcutils = ctypes.CDLL("librcutils.so")
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcutils.rcutils_reset_error.restype = None
    return fn, rcutils.rcutils_get_default_allocator(), rcutils.rcutils_reset_error


class BackgroundPublisher:
    """Publishes for a node from one thread of its own, with the GIL released while the
    middleware sends, so a publish that blocks stops neither the caller nor any other
    Python thread of the process.

    Why: Fast DDS can hold a participant's send lock for 333 ms. When a new participant
    joins (any ``ros2`` command, a listener), the discovery thread sends to it and opens
    its shared-memory port; ``SharedMemGlobal::Port::healthy_check`` may then sleep
    ``port_wait_timeout_ms`` (a third of the 1000 ms ``healthy_check_timeout_ms``), and
    every writer of the participant waits in ``RTPSWriter::send_nts`` meanwhile. rclpy's
    ``Publisher.publish`` waits there with the GIL held, which froze the whole driver,
    its device thread and watchdogs included (docs/driver.md, "A new node froze the
    driver"). Here the caller serialises the message (a few µs; the message may be
    reused at once, as :class:`~crane_msgs_py.convert.JointStateWriter` does) and queues
    the bytes (:meth:`publisher`); this thread hands them to
    ``rcl_publish_serialized_message`` through ctypes.

    Messages leave in the order they were queued, whatever publisher they go to. At most
    ``limit`` wait; beyond that a message is dropped and counted (``dropped``), so a
    middleware that stays blocked cannot grow the process. Failed sends are counted
    (``errors``, the last reason in ``last_error``). :meth:`stop` before the publishers
    are destroyed: this thread uses their rcl handles.
    """

    def __init__(self, name: str, limit: int = 1000) -> None:
        self._publish, self._allocator, self._reset_error = _rcl_publish_serialized()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.limit = limit
        self.dropped = 0
        self.errors = 0
        self.last_error = ""
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def publisher(self, pub) -> Callable[[object], None]:
        """A ``publish(msg)`` for the rclpy publisher ``pub``: serialises, queues, returns."""
        target = (pub, pub.handle.pointer)
        put, size = self._queue.put, self._queue.qsize

        def publish(msg) -> None:
            if size() >= self.limit:
                self.dropped += 1
                return
            put((target, serialize_message(msg)))

        return publish

    def _run(self) -> None:
        message = _SerializedMessage(allocator=self._allocator)
        while True:
            item = self._queue.get()
            if item is None:
                return
            (_pub, handle), data = item
            message.buffer = ctypes.cast(ctypes.c_char_p(data), ctypes.c_void_p)
            message.buffer_length = message.buffer_capacity = len(data)
            rc = self._publish(handle, ctypes.byref(message), None)
            if rc != 0:
                self.errors += 1
                self.last_error = f"rcl_publish_serialized_message returned {rc}"
                self._reset_error()

    def pending(self) -> int:
        """Messages queued and not sent yet."""
        return self._queue.qsize()

    def stop(self, timeout: float = 2.0) -> None:
        """Sends what is queued, then ends the thread (waits at most ``timeout`` [s])."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout=timeout)
