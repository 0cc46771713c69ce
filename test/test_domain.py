"""Which ROS domain a run uses (crane_msgs_py.runtime.domain): free ones, held for the run's life.

Pure: lock files in a temporary folder, other holders are child processes; no ROS.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from crane_msgs_py.runtime import domain as dom

from helpers import ROOT


@pytest.fixture
def locks(tmp_path, monkeypatch):
    """Lock files in ``tmp_path`` and a fresh table of held domains."""
    monkeypatch.setattr(dom, "LOCK_DIR", str(tmp_path))
    monkeypatch.setattr(dom, "_held", {})
    yield tmp_path
    for d in list(dom._held):
        dom.release(d)


def hold_in_child(lock_dir, *domains: int) -> subprocess.Popen:
    """A child process that holds ``domains`` until its stdin closes."""
    code = (
        "import sys; from crane_msgs_py.runtime import domain as d; d.LOCK_DIR = sys.argv[1]; "
        "ok = [d.try_lock(int(x)) for x in sys.argv[2:]]; print(all(ok), flush=True); "
        "sys.stdin.read()"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code, str(lock_dir), *map(str, domains)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().strip() == "True"
    return p


def release(p: subprocess.Popen) -> None:
    p.stdin.close()
    p.wait(10)


def test_a_free_domain_is_one_no_other_process_holds(locks):
    holder = hold_in_child(locks, 5, 6)
    try:
        for seed in range(5):
            assert dom.claim_free_domain(range(5, 8), seed=seed) == 7
            dom.release(7)
    finally:
        release(holder)


def test_no_free_domain_is_an_error_naming_the_range(locks):
    holder = hold_in_child(locks, 5, 6)
    try:
        with pytest.raises(dom.DomainError, match=r"5\.\.6"):
            dom.claim_free_domain(range(5, 7))
    finally:
        release(holder)


def test_the_lock_lasts_as_long_as_its_process(locks):
    holder = hold_in_child(locks, 9)
    assert not dom.try_lock(9)
    release(holder)
    assert dom.try_lock(9)


def test_a_domain_used_moments_ago_is_taken_only_when_no_other_is_free(locks):
    # An ended run's nodes stay listed on its domain until their lease expires: the next
    # run should go elsewhere, so it does not find them and refuse to start.
    holder = hold_in_child(locks, 5)
    release(holder)  # 5 was claimed and released just now
    for seed in range(8):
        d = dom.claim_free_domain(range(5, 7), seed=seed)
        assert d == 6
        dom.release(d)
        os.utime(dom.lock_path(6), (0, 0))  # 6 long unused again
    os.utime(dom.lock_path(6), None)  # both used moments ago: one of them is still given
    assert dom.claim_free_domain(range(5, 7)) in (5, 6)


def test_a_domain_unused_for_the_cool_down_is_not_recent(locks):
    assert not dom.recently_used(42)  # never used: no lock file
    assert dom.try_lock(42)
    assert dom.recently_used(42)
    old = os.stat(dom.lock_path(42)).st_mtime
    assert not dom.recently_used(42, now=old + dom.COOL_DOWN_S + 1.0)


def test_the_scripts_range_is_not_the_tests_range():
    assert not set(dom.RUN_DOMAINS) & set(dom.TEST_DOMAINS)
    assert 0 not in dom.RUN_DOMAINS and 0 not in dom.TEST_DOMAINS
    assert max(dom.RUN_DOMAINS) <= dom.MAX_DOMAIN
    assert dom.lock_path(7).endswith("crane-test-domain-7.lock")  # what test sessions lock


def test_an_unset_domain_becomes_a_free_held_one(locks):
    env: dict[str, str] = {}
    d = dom.hold_domain(env, domains=range(40, 45))
    assert env["ROS_DOMAIN_ID"] == str(d) and env[dom.HELD_ENV] == str(d)
    assert 40 <= d < 45
    holder = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from crane_msgs_py.runtime import domain as m; "
            "m.LOCK_DIR = sys.argv[1]; print(m.try_lock(int(sys.argv[2])))",
            str(locks),
            str(d),
        ],
        capture_output=True,
        text=True,
    )
    assert holder.stdout.strip() == "False"  # held by this process now


def test_a_given_domain_another_run_holds_is_refused_with_the_way_out(locks):
    holder = hold_in_child(locks, 150)
    try:
        with pytest.raises(dom.DomainError) as e:
            dom.hold_domain({"ROS_DOMAIN_ID": "150"})
        assert "ROS_DOMAIN_ID=150 is in use" in str(e.value)
        assert "unset ROS_DOMAIN_ID" in str(e.value)
    finally:
        release(holder)


def test_a_domain_the_parent_holds_is_kept_without_locking_it_again(locks):
    holder = hold_in_child(locks, 150)
    try:
        env = {"ROS_DOMAIN_ID": "150", dom.HELD_ENV: "150"}
        assert dom.hold_domain(env) == 150
    finally:
        release(holder)


@pytest.mark.parametrize("bad", ["abc", "-1", "233", "1.5"])
def test_a_domain_that_is_not_a_ros_domain_is_refused(locks, bad):
    with pytest.raises(dom.DomainError, match=r"ROS_DOMAIN_ID must be an integer in 0\.\.232"):
        dom.hold_domain({"ROS_DOMAIN_ID": bad})


def test_env_sh_leaves_the_domain_to_the_scripts_instead_of_deriving_it_from_the_pid():
    # $$ % 100 + 110 gave two runs the same domain whenever their PIDs agreed mod 100.
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    out = subprocess.run(
        ["bash", "-c", f"source '{ROOT}/scripts/_env.sh'; echo ${{ROS_DOMAIN_ID-unset}}"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    ).stdout
    assert out.strip() == "unset"


@pytest.mark.parametrize(
    "script", ["experiment", "soak", "bench", "measure_sim_rate", "measure_driver_failsafe"]
)
def test_every_script_that_starts_nodes_holds_its_domain(script):
    assert "hold_domain_or_exit(" in (ROOT / "scripts" / f"{script}.py").read_text()
