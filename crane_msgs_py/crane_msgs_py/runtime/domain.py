"""Which ROS domain a run uses: one that no other crane run or test session here holds.

Two runs on one domain see each other's nodes: each controller drives both simulators and
each logger records both controllers. So every script that starts nodes, and every test
session, holds a lock file per domain (``flock``, released by the kernel when the holding
process ends, even on SIGKILL) for as long as it runs:

- test sessions (``test/conftest.py``) take a free domain in :data:`TEST_DOMAINS`;
- the scripts (``experiment``, ``compare --ros``, ``soak``, ``bench``, ``measure_*``) take
  a free one in :data:`RUN_DOMAINS` when ``ROS_DOMAIN_ID`` is not set, and lock the given
  one when it is; a domain another run holds is refused (:class:`DomainError`).

The holder exports :data:`HELD_ENV` (the domain), so the processes it starts, which see
the same ``ROS_DOMAIN_ID``, know the lock is their parent's and do not take it again.
The lock only covers processes that use this module; ``scripts/experiment`` also looks
at the ROS graph before it starts anything (nodes started by hand hold no lock).

No rclpy here: the domain must be fixed before rclpy is imported.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import random
import sys
import time
from collections.abc import MutableMapping, Sequence

TEST_DOMAINS = range(1, 101)
"""Test sessions' domains (clear of 0, the ROS default that hand-started nodes use)."""

RUN_DOMAINS = range(110, 210)
"""The scripts' domains when ``ROS_DOMAIN_ID`` is not set: never a test session's."""

MAX_DOMAIN = 232
"""Largest ROS_DOMAIN_ID whose DDS ports fit in 16 bits (ROS 2 documentation)."""

HELD_ENV = "CRANE_DOMAIN_HELD"
"""Set to the domain by the process that holds its lock; inherited by its children."""

LOCK_DIR = "/tmp"

COOL_DOWN_S = 90.0
"""A domain claimed or released less than this long ago [s] is taken only when no other is
free: nodes of an ended run stay listed on its domain until their DDS lease runs out (about
20 s after a SIGKILL), and the next run there would see them and refuse to start."""

_held: dict[int, int] = {}
"""domain -> locked file descriptor, kept open for the life of this process."""


class DomainError(Exception):
    """No domain can be used: the message says which and what to do."""


def lock_path(domain: int) -> str:
    """The lock file of ``domain`` (the tests' name for their range, kept as it was)."""
    kind = "test" if domain in TEST_DOMAINS else "run"
    return os.path.join(LOCK_DIR, f"crane-{kind}-domain-{domain}.lock")


def try_lock(domain: int) -> bool:
    """Lock ``domain`` for this process (non-blocking); False when another process has it."""
    if domain in _held:
        return True
    path = lock_path(domain)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False
    _held[domain] = fd
    _touch(path)
    return True


def _touch(path: str) -> None:
    """Mark ``path``'s domain as used now (its mtime: see :data:`COOL_DOWN_S`)."""
    try:
        os.utime(path)
    except OSError:
        pass


def recently_used(domain: int, now: float | None = None) -> bool:
    """Whether ``domain`` was claimed or released less than :data:`COOL_DOWN_S` ago."""
    try:
        mtime = os.stat(lock_path(domain)).st_mtime
    except OSError:
        return False
    return (time.time() if now is None else now) - mtime < COOL_DOWN_S


def release(domain: int) -> None:
    """Give up this process's lock of ``domain`` (it ends with the process anyway)."""
    fd = _held.pop(domain, None)
    if fd is not None:
        _touch(lock_path(domain))
        os.close(fd)


@atexit.register
def _release_all() -> None:
    for d in list(_held):
        release(d)


def claim_free_domain(domains: Sequence[int], seed: int | None = None) -> int:
    """Lock a free domain of ``domains``, tried in a random order (two runs started at
    the same moment then rarely try the same one first), those not used for
    :data:`COOL_DOWN_S` first. Raises :class:`DomainError`."""
    order = list(domains)
    random.Random(os.getpid() ^ time.time_ns() if seed is None else seed).shuffle(order)
    now = time.time()
    order.sort(key=lambda d: recently_used(d, now))  # stable: random within each group
    for d in order:
        if try_lock(d):
            return d
    raise DomainError(
        f"every ROS domain in {domains[0]}..{domains[-1]} is held by another crane run "
        "(lock files /tmp/crane-*-domain-N.lock); wait for one to end"
    )


def parse_domain(text: str) -> int:
    """``ROS_DOMAIN_ID`` as an int; :class:`DomainError` with the reason when it is not one."""
    try:
        d = int(text.strip())
    except ValueError:
        d = -1
    if not 0 <= d <= MAX_DOMAIN:
        raise DomainError(f"ROS_DOMAIN_ID must be an integer in 0..{MAX_DOMAIN}, got {text!r}")
    return d


def hold_domain(
    env: MutableMapping[str, str] | None = None, domains: Sequence[int] = RUN_DOMAINS
) -> int:
    """Make ``env["ROS_DOMAIN_ID"]`` (default ``os.environ``) a domain this process or its
    parent holds, and return it.

    Unset: a free domain of ``domains`` is locked and set. Set and held by a parent
    (:data:`HELD_ENV` equal): kept. Set otherwise: locked, or :class:`DomainError` when
    another run holds it.
    """
    env = os.environ if env is None else env
    given = env.get("ROS_DOMAIN_ID", "")
    if not given.strip():
        d = claim_free_domain(domains)
    else:
        d = parse_domain(given)
        if env.get(HELD_ENV) != str(d) and not try_lock(d):
            raise DomainError(
                f"ROS_DOMAIN_ID={d} is in use by another crane run or test session "
                f"(it holds {lock_path(d)}); never start a second run on a domain in use: "
                "unset ROS_DOMAIN_ID to get a free one"
            )
    env["ROS_DOMAIN_ID"] = str(d)
    env[HELD_ENV] = str(d)
    return d


def hold_domain_or_exit(prog: str) -> int:
    """:func:`hold_domain` for a script's ``main``: on :class:`DomainError`, one line on
    stderr and exit status 2."""
    try:
        return hold_domain()
    except DomainError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
