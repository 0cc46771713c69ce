"""crane_msgs_py.runtime.childproc: what a test or a script starts dies with it, crash or not.

Each test starts a stand-in parent (a small Python program, or a real script) as a child
of this process, waits until the parent has started its node (and the node's interpreter
has re-executed itself, as the ROS wheels do), kills the parent with SIGKILL, as a
segfault would end it (no ``finally``, no fixture teardown), and then waits, with a
generous bound, for every process the parent had started to be gone. Only processes
descended from the stand-in are looked at; any left over are killed at the end (by PID,
checked against their start time), so a failing test leaves nothing behind either.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from crane_msgs_py.runtime.childproc import die_with_parent

from helpers import ROOT, executable, fresh_domain_env

START_TIMEOUT = 30.0  # [s] a stand-in starting its node on a loaded machine
GONE_TIMEOUT = 20.0  # [s] the kernel's SIGKILL is immediate; room for a loaded machine
REEXECUTED = b"_ROS_WHEELS_BOOTSTRAP_COMPLETE=1"
"""In a process's environment once the ROS wheels' start-up has re-executed it."""

TEST_DIR = Path(__file__).resolve().parent

# --- processes by PID, identified by their start time ----------------------------------------


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, parent PID, start time [clock ticks since boot]) of a process, or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()  # after "pid (comm) "
    return fields[0], int(fields[1]), int(fields[19])


def _descendants(root: int) -> dict[int, int]:
    """PID -> start time of every living process below ``root``."""
    children: dict[int, list[int]] = {}
    started: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (st := _stat(int(entry))) is not None and st[0] not in "ZX":
            children.setdefault(st[1], []).append(int(entry))
            started[int(entry)] = st[2]
    found: dict[int, int] = {}
    todo = list(children.get(root, ()))
    while todo:
        pid = todo.pop()
        if pid in started and pid not in found:
            found[pid] = started[pid]
            todo.extend(children.get(pid, ()))
    return found


def _alive(pid: int, started: int) -> bool:
    """The process that had this PID and start time still runs (a zombie does not)."""
    st = _stat(pid)
    return st is not None and st[2] == started and st[0] not in "ZX"


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _reexecuted(pid: int) -> bool:
    try:
        return REEXECUTED in Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return False


def _wait(predicate: Callable[[], object], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return bool(predicate())


def _node(exe: Path) -> Callable[[int], bool]:
    """Is this process ``exe``, and has its interpreter re-executed itself already?"""
    marker = os.fsencode(exe)
    return lambda pid: marker in _cmdline(pid) and _reexecuted(pid)


def _kill_parent_and_watch(
    parent: subprocess.Popen, is_target: Callable[[int], bool], what: str, log: Path
) -> None:
    """Wait for a process below ``parent`` that ``is_target``, SIGKILL the parent, and
    assert that every process below it is gone within :data:`GONE_TIMEOUT`."""

    def target_up() -> bool:
        return any(is_target(p) for p in _descendants(parent.pid))

    below: dict[int, int] = {}
    try:
        up = _wait(lambda: target_up() or parent.poll() is not None, START_TIMEOUT)
        assert up and parent.poll() is None and target_up(), (
            f"{what} did not start under the parent:\n" + log.read_text(errors="replace")[-3000:]
        )
        below = _descendants(parent.pid)
        parent.kill()  # SIGKILL: no handler, no teardown, as after a segfault
        assert parent.wait(10.0) == -signal.SIGKILL
        gone = _wait(lambda: not any(_alive(p, t) for p, t in below.items()), GONE_TIMEOUT)
        left = [_cmdline(p).split(b"\0")[:2] for p, t in below.items() if _alive(p, t)]
        assert gone, f"still running {GONE_TIMEOUT:.0f} s after their parent died: {left}"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(10.0)
        for pid, t in {**_descendants(parent.pid), **below}.items():
            if _alive(pid, t):
                os.kill(pid, signal.SIGKILL)


def _start_parent(argv: list[str], log: Path) -> subprocess.Popen:
    """The stand-in, itself tied to this process (so this test leaves nothing either)."""
    with open(log, "wb") as fh:
        return subprocess.Popen(
            argv,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            env=fresh_domain_env(),  # scripts pick a domain; SIGKILLed nodes stay listed ~20 s
            preexec_fn=die_with_parent,
        )


# --- the bare mechanism ---------------------------------------------------------------------


def test_a_child_started_with_die_with_parent_is_killed_when_its_parent_is_killed(tmp_path):
    code = (
        "import subprocess, time\n"
        "from crane_msgs_py.runtime.childproc import die_with_parent\n"
        "subprocess.Popen(['sleep', '600'], preexec_fn=die_with_parent)\n"
        "time.sleep(600)\n"
    )
    log = tmp_path / "parent.log"
    parent = _start_parent([sys.executable, "-c", code], log)

    def is_sleep(pid: int) -> bool:
        return _cmdline(pid) == b"sleep\x00600\x00"

    _kill_parent_and_watch(parent, is_sleep, "sleep 600", log)


def test_die_with_parent_keeps_the_child_while_its_parent_lives(tmp_path):
    # The request must not kill anything by itself: the child runs to its own end.
    r = subprocess.run(
        [sys.executable, "-c", "print('ran')"],
        capture_output=True,
        text=True,
        timeout=60,
        preexec_fn=die_with_parent,
    )
    assert r.returncode == 0 and r.stdout.strip() == "ran", r.stderr


# --- what the tests and the scripts start ---------------------------------------------------

STARTERS = {
    # the tests' node processes (the start_node fixture)
    "NodeProcess": (
        "from helpers import NodeProcess\np = NodeProcess([{exe!r}], Path({log!r}))\n"
    ),
    # the scripts' node processes (experiment, bench, soak)
    "tools.procs.Proc": (
        "from crane_control.tools.procs import Proc\np = Proc('sim', [{exe!r}], Path({log!r}))\n"
    ),
}


@pytest.mark.system
@pytest.mark.timeout(120)
@pytest.mark.parametrize("starter", list(STARTERS))
def test_a_node_started_by_a_test_or_a_script_dies_when_its_starter_is_killed(starter, tmp_path):
    sim = executable("crane_sim", "sim")
    code = (
        "import sys, time\n"
        "from pathlib import Path\n"
        f"sys.path.insert(0, {str(TEST_DIR)!r})\n"
        + STARTERS[starter].format(exe=str(sim), log=str(tmp_path / "sim.log"))
        + "time.sleep(600)\n"
    )
    log = tmp_path / "parent.log"
    parent = _start_parent([sys.executable, "-c", code], log)
    _kill_parent_and_watch(parent, _node(sim), "the simulator", log)


SCRIPTS = {
    "experiment": (["experiment.py", "--duration", "120", "--quiet"], ("crane_sim", "sim")),
    "compare --ros": (
        ["compare.py", "--ros", "--laws", "pd", "--cases", "nominal", "--duration", "120"],
        ("crane_sim", "sim"),
    ),
    "measure_sim_rate": (["measure_sim_rate.py", "--seconds", "120"], ("crane_sim", "sim")),
    "measure_driver_failsafe": (
        ["measure_driver_failsafe.py", "--trials", "1"],
        ("crane_sim", "fake_testbed"),
    ),
}


@pytest.mark.system
@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("script", list(SCRIPTS))
def test_the_nodes_a_script_started_die_when_the_script_is_killed(script, tmp_path):
    args, node = SCRIPTS[script]
    argv = [sys.executable, str(ROOT / "scripts" / args[0]), *args[1:]]
    if script in ("experiment", "compare --ros"):
        argv += ["--out", str(tmp_path / "out")]
    log = tmp_path / "script.log"
    _kill_parent_and_watch(_start_parent(argv, log), _node(executable(*node)), node[1], log)
