"""Fixtures every test uses.

Hard rule: DDS discovery stays on this machine and each test session gets its own
domain, set here before anything imports rclpy, so it holds for in-process nodes and
for every child process (they inherit os.environ).
"""

from __future__ import annotations

import faulthandler
import json
import os
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from crane_msgs_py.runtime.domain import HELD_ENV, TEST_DOMAINS, DomainError, claim_free_domain

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# The suite's Fast DDS discovery profile, as scripts/_env.sh sets it (the file says why).
os.environ.setdefault(
    "FASTRTPS_DEFAULT_PROFILES_FILE",
    str(Path(__file__).resolve().parents[1] / "crane_msgs_py/config/fastdds_discovery.xml"),
)
if "CRANE_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["CRANE_TEST_DOMAIN_ID"]
    os.environ.pop(HELD_ENV, None)
else:
    # A domain no other test session on this machine holds (its lock file is held for
    # the whole session). TEST_DOMAINS keeps clear of 0 and of the scripts' RUN_DOMAINS,
    # so a test run never joins an experiment.
    try:
        os.environ["ROS_DOMAIN_ID"] = str(claim_free_domain(TEST_DOMAINS))
    except DomainError as e:
        sys.exit(f"conftest: {e}")
    os.environ[HELD_ENV] = os.environ["ROS_DOMAIN_ID"]
os.environ.setdefault("PYTHONUNBUFFERED", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
# A shell without job control starts a background command (`scripts/test &` in a script)
# with SIGINT ignored, and every child inherits that: the Ctrl-C tests' scripts would then
# never see their SIGINT and run to the end. Tests stand for a user at a terminal.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

from helpers import NodeProcess, executable

# Property tests (test_properties_*.py): 2,000 cases per test and run, derandomised (the
# same cases every run: a CI failure reproduces), no example database, no deadline (a
# loaded VM pauses). HYPOTHESIS_PROFILE=explore draws new random cases (20,000 per test),
# HYPOTHESIS_PROFILE=quick (what scripts/test --quick sets) 200.
settings.register_profile(
    "ci",
    max_examples=2000,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "explore", parent=settings.get_profile("ci"), max_examples=20000, derandomize=False
)
# scripts/test --quick: the same derandomised cases, the first 200 of each (a quick look;
# the full run, which CI runs, keeps 2,000).
settings.register_profile("quick", parent=settings.get_profile("ci"), max_examples=200)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_configure(config: pytest.Config) -> None:
    """Register the test tiers; keep a crash's stack on the terminal."""
    for tier, what in TIER_DOCS.items():
        config.addinivalue_line("markers", f"{tier}: {what}")
    _faulthandler_on_terminal()


def _faulthandler_on_terminal() -> None:
    """A crash of this process (a segfault in rclpy's C++) prints every thread's Python
    stack on the terminal, not into a capture file that dies with the process.

    pytest's own faulthandler writes to the terminal, but rclpy's ``EventsExecutor()``
    calls ``faulthandler.enable()`` each time one is made, which points it at
    ``sys.stderr``: during a test that is pytest's capture file, lost at the crash (the
    run then ends with a bare "Segmentation fault"). So file-less ``enable()`` calls are
    sent to a copy of the terminal's stderr taken here (capture is suspended now)."""
    terminal = os.dup(sys.stderr.fileno())
    enable = faulthandler.enable

    def enable_on_terminal(file=None, all_threads: bool = True) -> None:
        enable(file=terminal if file is None else file, all_threads=all_threads)

    faulthandler.enable = enable_on_terminal
    enable_on_terminal()


_exit_status: list[int] = []


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    _exit_status.append(int(exitstatus))
    worker = hasattr(session.config, "workerinput")  # the xdist controller sees every file
    if os.environ.get("CRANE_TEST_DURATIONS") == "write" and not worker and _file_seconds:
        ordered = dict(sorted(_file_seconds.items(), key=lambda kv: -kv[1]))
        DURATIONS.write_text(json.dumps({k: round(v, 1) for k, v in ordered.items()}, indent=1))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    """End the process here, with pytest's status, once everything is reported, when rclpy
    was loaded: the interpreter's own teardown would then destroy rclpy's and Fast DDS's
    objects (contexts, executors, their threads) in whatever order the garbage collector
    picks, native code a crash there could take down after a run that passed
    (docs/testing.md)."""
    if "rclpy" in sys.modules and _exit_status and os.environ.get("CRANE_TEST_FULL_EXIT") != "1":
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status[-1])


TIER_DOCS = {
    "unit": "tier 1, pure (no rclpy, no node process); the default of an unmarked test",
    "node": "tier 2, one node with rclpy (in-process or a process; private ROS_DOMAIN_ID)",
    "system": "tier 3, several nodes or a script that starts them",
}
TIERS = tuple(TIER_DOCS)
"""Every test is in exactly one tier (docs/testing.md): ``unit`` (pure: no rclpy, no node
process; the default), ``node`` (one node, in-process or as a process, with rclpy) and
``system`` (several nodes or a script that starts them). ``scripts/test --quick`` runs the
unit tier."""

_ROS_FIXTURES = ("start_node", "ros_context")


DURATIONS = Path(__file__).with_name("durations.json")
"""Seconds per test file of a whole run (``CRANE_TEST_DURATIONS=write scripts/test``
rewrites it); only the order of the files comes from it."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Give every unmarked test the unit tier; a test marked with two tiers is an error.

    Then order the files longest first (:data:`DURATIONS`; a file not in it first of all,
    then by its heaviest tier), each file's tests together and in their own order: the
    xdist workers of ``scripts/test`` take a file at a time in this order, so the short
    files fill the end of the run instead of a long one starting last."""
    known = _load_durations()
    rank: dict[str, tuple[int, float]] = {}
    for item in items:
        tiers = [t for t in TIERS if item.get_closest_marker(t) is not None]
        if len(tiers) > 1:
            raise pytest.UsageError(f"{item.nodeid}: marked with tiers {tiers}; choose one")
        if not tiers:
            item.add_marker(pytest.mark.unit)
            tiers = ["unit"]
        f = _file_of(item.nodeid)
        seconds = known.get(f)
        key = (1, -seconds) if seconds is not None else (0, -TIERS.index(tiers[0]))
        rank[f] = min(rank.get(f, key), key)
    items.sort(key=lambda item: rank[_file_of(item.nodeid)])  # stable: a file keeps its order


def _file_of(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def _load_durations() -> dict[str, float]:
    try:
        data = json.loads(DURATIONS.read_text())
    except (OSError, ValueError):
        return {}
    return {k: float(v) for k, v in data.items()} if isinstance(data, dict) else {}


_file_seconds: dict[str, float] = {}


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Sum each file's set-up, call and tear-down times (for :data:`DURATIONS`)."""
    f = _file_of(report.nodeid)
    _file_seconds[f] = _file_seconds.get(f, 0.0) + report.duration


def pytest_runtest_setup(item: pytest.Item) -> None:
    """A unit test that asks for a ROS fixture is mis-tiered: fail it rather than let the
    quick tier start nodes."""
    if item.get_closest_marker("unit") is not None:
        used = [f for f in _ROS_FIXTURES if f in getattr(item, "fixturenames", ())]
        if used:
            pytest.fail(f"unit-tier test uses {used}: mark it node or system", pytrace=False)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item):
    """While a unit-tier test runs, ``rclpy.init`` fails with a message naming the tier (the
    quick tier must not start ROS; modules of other tiers may have imported rclpy)."""
    rclpy = sys.modules.get("rclpy")
    if rclpy is None or item.get_closest_marker("unit") is None:
        return (yield)
    real_init = rclpy.init

    def refuse(*args, **kwargs):
        raise RuntimeError(f"{item.nodeid} is in the unit tier: it may not call rclpy.init")

    rclpy.init = refuse
    try:
        return (yield)
    finally:
        rclpy.init = real_init


@pytest.fixture(autouse=True)
def _normal_scheduling_in_the_test_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """Nodes built inside the pytest process (harnesses) do not put it under SCHED_FIFO:
    a real-time pytest would starve the machine's other work. The nodes' own processes
    (``start_node``, the scripts) keep their ``realtime_priority``."""
    from crane_msgs_py.runtime import realtime

    monkeypatch.setattr(
        realtime,
        "request_fifo_for_process",
        lambda priority: (False, "normal scheduling (inside the test process)"),
    )


@pytest.fixture
def start_node(tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """Factory: ``start_node("crane_sim", "sim", "-p", "rate:=500.0")`` starts an installed
    executable with ``--ros-args`` and stops it (and all others started) at teardown.

    ``start_node.stop_all()`` stops them earlier: a fixture that tears down in-process
    subscribers calls it first, so no node is still sending to a subscription while it
    is destroyed (a known crash of the events executor with Fast DDS, docs/testing.md)."""
    procs: list[NodeProcess] = []

    def _start(package: str, name: str, *ros_args: str, env: dict[str, str] | None = None):
        exe = executable(package, name)
        if not exe.exists():
            pytest.fail(f"{exe} is not installed (scripts/setup builds it)")
        argv = [str(exe)]
        if ros_args:
            argv += ["--ros-args", *ros_args]
        p = NodeProcess(argv, tmp_path / f"{name}-{len(procs)}.log", env)
        procs.append(p)
        return p

    def _stop_all() -> None:
        for p in procs:
            p.stop()

    _start.stop_all = _stop_all
    yield _start
    _stop_all()


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A private, initialised rclpy context for in-process nodes in one test."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
