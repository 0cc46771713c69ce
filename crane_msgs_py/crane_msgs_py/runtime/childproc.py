"""Child processes that die with the process that started them (Linux).

A test session or a script that starts nodes and then crashes (a segfault, SIGKILL, the OOM
killer) runs no ``finally`` and no fixture teardown: without help its nodes keep running,
on a ROS domain the next run may pick. :func:`die_with_parent` passed as ``preexec_fn`` to
:class:`subprocess.Popen` asks the kernel to send the child SIGKILL when its parent goes
(``prctl(PR_SET_PDEATHSIG, SIGKILL)``). The setting survives ``execve`` (the ROS wheels'
interpreter re-executes itself once at start-up), so it holds for the node's whole life;
a child that starts children of its own passes it on the same way, so a whole tree goes.

Caveat: the kernel sends the signal when the *thread* that forked the child ends, not the
process. Start long-lived children from a thread that lives as long as they should (the
main thread), never from a short-lived worker thread.

No rclpy here: scripts import it before any ROS set-up, and the tests without ROS can too.
"""

from __future__ import annotations

import ctypes
import os
import signal

PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal the calling process gets when its parent thread ends
(``<linux/prctl.h>``)."""

# Looked up now, in the parent: after a fork in a process with other threads (rclpy's,
# the middleware's) the child must not take the dynamic loader's locks, which another
# thread may have held at the fork; calling an already resolved function takes none.
_prctl = ctypes.CDLL(None, use_errno=True).prctl
_prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
_prctl.restype = ctypes.c_int


def die_with_parent() -> None:
    """``preexec_fn`` for :class:`subprocess.Popen`: the child gets SIGKILL when the thread
    that started it ends (see the module docstring).

    Runs in the child between ``fork`` and ``exec``. If the parent dies while the request
    is being made (the child has been adopted by another process by the time it took
    effect), the child kills itself at once rather than run as an orphan."""
    parent = os.getppid()
    if _prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"prctl(PR_SET_PDEATHSIG) failed: {os.strerror(err)}")
    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGKILL)
