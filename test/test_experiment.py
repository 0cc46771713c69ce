"""The main job, end to end: sim + controller + logger as processes, one run folder out.

Lock-step so the result does not depend on machine load; the real-time run is what
``scripts/experiment`` does by default and what ``scripts/bench`` measures.
"""

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
import yaml

from crane_control.metrics import METRIC_KEYS
from crane_msgs_py.runtime.childproc import die_with_parent
from crane_msgs_py.runtime.domain import RUN_DOMAINS

from helpers import ROOT, fresh_domain_env, spin_until

pytestmark = [pytest.mark.system, pytest.mark.slow]

SCRIPT = ROOT / "scripts" / "experiment.py"

NO_LOOK = ("--graph-window", "0")
"""For the runs whose subject is not the look at the domain for another run's nodes (each
runs on a fresh domain of its own): the main run and the two-runs tests keep the look."""


def run_experiment(
    *args: str, timeout: float = 150.0, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        env=fresh_domain_env() if env is None else env,
        preexec_fn=die_with_parent,  # its nodes die with this session, even in a crash
    )


def start_experiment(*args: str, log) -> subprocess.Popen:
    """scripts/experiment in the background, its output to the file ``log``."""
    return subprocess.Popen(
        [sys.executable, str(SCRIPT), *args],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=fresh_domain_env(),
    )


def child_running(parent: int, name: str) -> int | None:
    """PID of ``parent``'s child process whose command line contains ``name``, or None."""
    try:
        kids = open(f"/proc/{parent}/task/{parent}/children").read().split()
    except OSError:
        return None
    for k in kids:
        try:
            if name in open(f"/proc/{k}/cmdline").read():
                return int(k)
        except OSError:
            continue
    return None


def wait_for(
    predicate, timeout: float, what: str, proc: subprocess.Popen, poll: float = 0.2
) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, f"the experiment ended before {what}"
        assert time.monotonic() < deadline, f"no {what} within {timeout:.0f} s"
        time.sleep(poll)


def rows_in(path) -> int:
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except OSError:
        return 0


def printed_domain(log_path) -> int | None:
    m = re.search(r"ROS_DOMAIN_ID=(\d+)", log_path.read_text(errors="replace"))
    return int(m.group(1)) if m else None


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp") / "run"
    r = run_experiment("--lockstep", "--duration", "12", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


def test_the_run_folder_has_log_params_metrics_and_plot(lockstep_run):
    out, _ = lockstep_run
    for name in ("log.csv", "params.yaml", "metrics.json", "plot.png"):
        assert (out / name).is_file(), (
            f"{name} missing from {sorted(p.name for p in out.iterdir())}"
        )


def test_the_log_has_one_row_per_millisecond_without_gaps(lockstep_run):
    out, _ = lockstep_run
    df = pd.read_csv(out / "log.csv")
    assert len(df) >= 12_000
    assert (df["time_s"].diff().dropna() > 0).all()
    assert df["time_s"].diff().dropna().max() == pytest.approx(1e-3, abs=1e-9)
    assert (df["law"] == "apdsmc").all()


def test_apdsmc_brings_the_trolley_to_0_6_m_and_the_swing_dies_out(lockstep_run):
    out, stdout = lockstep_run
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) >= set(METRIC_KEYS)
    assert abs(m["final_error_m"]) < 0.02
    assert m["residual_swing_deg"] < 0.5
    assert "max swing" in stdout


def test_the_logged_trajectory_equals_the_pure_model_run(lockstep_run):
    # Lock-step through three processes and DDS gives the offline numbers.
    from crane_control.laws import LAWS
    from crane_control.simulate import simulate

    out, _ = lockstep_run
    df = pd.read_csv(out / "log.csv")
    tr = simulate(LAWS["apdsmc"](), duration=12.0)
    n = min(len(df), len(tr.x))
    assert max(abs(df["x_m"].to_numpy()[:n] - tr.x[:n])) < 1e-9
    assert max(abs(df["force_n"].to_numpy()[:n] - tr.force[:n])) < 1e-9


def test_an_existing_run_folder_is_refused(tmp_path):
    (tmp_path / "run").mkdir()
    r = run_experiment("--lockstep", "--duration", "1", "--out", str(tmp_path / "run"))
    assert r.returncode != 0
    assert "exists" in r.stdout + r.stderr


def test_bad_options_are_refused_with_a_reason():
    r = run_experiment("--duration", "-3")
    assert r.returncode == 2 and "--duration must be" in r.stderr
    r = run_experiment("--law", "magic")
    assert r.returncode == 2 and "invalid choice" in r.stderr
    r = run_experiment("--graph-window", "-1")
    assert r.returncode == 2 and "--graph-window must be in [0, 60] s" in r.stderr


def test_the_in_process_bringup_gives_the_same_lockstep_run(tmp_path):
    # All three nodes on one executor in one process: the same numbers as the pure model.
    from crane_control.laws import LAWS
    from crane_control.simulate import simulate

    out = tmp_path / "inproc"
    r = run_experiment(
        "--in-process", "--lockstep", "--duration", "3", *NO_LOOK, "--out", str(out)
    )
    assert r.returncode == 0, r.stdout + r.stderr
    df = pd.read_csv(out / "log.csv")
    assert len(df) == 3000
    tr = simulate(LAWS["apdsmc"](), duration=3.0)
    assert max(abs(df["x_m"].to_numpy() - tr.x[:3000])) < 1e-9
    assert max(abs(df["force_n"].to_numpy() - tr.force[:3000])) < 1e-9
    # its logger flushes on the loop's thread: every 10 ms, not its own 0.1 s
    snapshot = yaml.safe_load((out / "params.yaml").read_text())
    assert snapshot["/crane_logger"]["ros__parameters"]["flush_period"] == 0.01


# --- two runs, one domain ------------------------------------------------------------------


def test_a_run_refuses_a_domain_that_already_has_a_crane_node(start_node, ros_context, tmp_path):
    # A lone simulator in lock-step waits for subscribers, so it does nothing by itself.
    import rclpy

    sim = start_node("crane_sim", "sim", "-p", "mode:=lockstep")
    probe = rclpy.create_node("probe", context=ros_context, start_parameter_services=False)
    deadline = time.monotonic() + 60.0
    while "crane_sim" not in probe.get_node_names():
        assert sim.alive(), sim.output()
        assert time.monotonic() < deadline, "crane_sim did not appear on the graph"
        time.sleep(0.1)
    domain = os.environ["ROS_DOMAIN_ID"]
    out = tmp_path / "runs" / "second"
    r = run_experiment("--lockstep", "--duration", "2", "--out", str(out), env=dict(os.environ))
    assert r.returncode == 2, r.stdout + r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in r.stdout + r.stderr, r.stderr
    assert f"ROS_DOMAIN_ID={domain} already has crane nodes: /crane_sim" in err[0]
    assert "unset ROS_DOMAIN_ID" in err[0]
    assert not (tmp_path / "runs").exists(), list((tmp_path / "runs").iterdir())
    assert sim.alive()  # the other run is left alone


def test_a_run_refuses_a_domain_another_run_holds(tmp_path):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from crane_msgs_py.runtime import domain as d; "
            f"print(d.claim_free_domain(range({RUN_DOMAINS[0]}, {RUN_DOMAINS[-1] + 1})), "
            "flush=True); sys.stdin.read()",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=fresh_domain_env(),
    )
    try:
        d = holder.stdout.readline().strip()
        env = {**fresh_domain_env(), "ROS_DOMAIN_ID": d}
        r = run_experiment("--duration", "1", "--out", str(tmp_path / "r"), env=env)
    finally:
        holder.stdin.close()
        holder.wait(10)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"ROS_DOMAIN_ID={d} is in use by another crane run" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_an_interrupted_run_exits_130_holds_its_domain_and_keeps_a_complete_log(tmp_path):
    out = tmp_path / "run"
    log_path = tmp_path / "experiment.out"
    with open(log_path, "wb") as log:
        p = start_experiment(
            "--lockstep", "--duration", "60", *NO_LOOK, "--out", str(out), log=log
        )
        try:
            wait_for(lambda: rows_in(out / "log.csv") >= 300, 120, "300 logged rows", p)
            d = printed_domain(log_path)
            assert d is not None and d in RUN_DOMAINS, log_path.read_text()
            other = subprocess.run(
                [
                    sys.executable,
                    "-c",
                    f"from crane_msgs_py.runtime import domain as d; print(d.try_lock({d}))",
                ],
                capture_output=True,
                text=True,
            )
            assert other.stdout.strip() == "False"  # the run holds its domain's lock
            p.send_signal(signal.SIGINT)
            rc = p.wait(60)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait(10)
    text = log_path.read_text(errors="replace")
    assert rc == 130, text
    assert "Traceback" not in text, text
    df = pd.read_csv(out / "log.csv")
    assert 300 <= len(df) < 60_000
    assert (df["time_s"].diff().dropna() > 0).all()
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
    assert (out / "metrics.json").is_file()


def test_the_exit_statuses_are_in_the_help():
    r = run_experiment("--help")
    assert r.returncode == 0
    assert "130" in r.stdout and "interrupted" in r.stdout


# --- bad input: one line, exit 2, nothing left --------------------------------------------


@pytest.mark.parametrize("out", ["/proc/x", "/proc/x/y"])
def test_an_out_folder_that_cannot_be_made_is_one_line_and_exit_2(out):
    r = run_experiment("--duration", "1", "--out", out, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and f"--out {out}" in err[0], r.stderr


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            "crane_controller:\n  ros__parameters:\n    apdsmc.k_p: [1.0,\n",
            "not valid YAML at line",
        ),
        ("crane_controller: {ros__parameters: {a: 1}\n", "not valid YAML at line 2"),
        ("- crane_controller\n- crane_sim\n", "expected a mapping of node names"),
        ("", "got an empty file"),
        (
            "crane_controller:\n  ros__parameters:\n    apdsmc.k_pp: 40.0\n",
            "unknown parameter 'apdsmc.k_pp' for crane_controller (did you mean 'apdsmc.k_p'?)",
        ),
        (
            "crane_sim:\n  ros__parameters:\n    payload_mas: 3.0\n",
            "unknown parameter 'payload_mas' for crane_sim (did you mean 'payload_mass'?)",
        ),
        (
            "crane_controler:\n  ros__parameters:\n    apdsmc.k_p: 40.0\n",
            "unknown node 'crane_controler' (did you mean 'crane_controller'?)",
        ),
    ],
    ids=["unclosed-list", "unclosed-mapping", "a-list", "empty", "k_pp", "payload_mas", "node"],
)
def test_a_params_file_that_is_not_a_ros_params_file_is_one_line_and_exit_2(
    tmp_path, text, expected
):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    r = run_experiment("--duration", "1", "--params", str(f), "--out", str(tmp_path / "r"))
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and f"--params {f}" in err[0] and expected in err[0], r.stderr
    assert not (tmp_path / "r").exists() and not (tmp_path / ".r.nodes").exists()


K_P_NEGATIVE = "crane_controller:\n  ros__parameters:\n    apdsmc.k_p: -5.0\n"
"""Refused by the check of the files, before anything starts."""
WINDOW_BACKWARDS = (
    "crane_sim:\n  ros__parameters:\n    disturbance_start: 5.0\n    disturbance_end: 2.0\n"
)
"""Each value in range, the pair refused by the simulator itself at its start (it starts
beside the logger and the controller): the run is stopped before the plant ran."""


@pytest.mark.parametrize(
    "bad, mode, retry",
    [
        (K_P_NEGATIVE, [], False),
        (WINDOW_BACKWARDS, [], True),
        (WINDOW_BACKWARDS, ["--in-process"], False),
    ],
    ids=["refused-by-the-check", "refused-by-a-node", "refused-by-a-node-in-process"],
)
def test_a_failed_start_leaves_nothing_and_the_same_out_works_on_retry(tmp_path, bad, mode, retry):
    bad_file = tmp_path / "bad.yaml"
    bad_file.write_text(bad)
    out = tmp_path / "runs" / "r"
    args = [*mode, "--lockstep", "--duration", "1", "--quiet", *NO_LOOK, "--out", str(out)]
    r = run_experiment(*args, "--params", str(bad_file))
    assert r.returncode == 2, r.stdout + r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in r.stdout + r.stderr, r.stderr
    assert ("apdsmc.k_p" if bad == K_P_NEGATIVE else "disturbance_end") in err[0], r.stderr
    assert not (tmp_path / "runs").exists(), sorted(str(p) for p in (tmp_path / "runs").rglob("*"))
    if retry:
        good = tmp_path / "good.yaml"
        good.write_text("crane_controller:\n  ros__parameters:\n    apdsmc.k_p: 50.0\n")
        r = run_experiment(*args, "--params", str(good))
        assert r.returncode == 0, r.stdout + r.stderr
        assert len(pd.read_csv(out / "log.csv")) == 1000
        assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["r"]


# --- a law switch mid-run: the report covers every part -----------------------------------


def test_a_law_switch_mid_run_is_reported_over_the_whole_run(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.signals import SignalHandlerOptions

    out = tmp_path / "run"
    log_path = tmp_path / "experiment.out"
    with open(log_path, "wb") as log:
        p = start_experiment("--lockstep", "--duration", "5", *NO_LOOK, "--out", str(out), log=log)
        ctx = Context()
        sim = None
        try:
            # polled often: the steps after the first 1000 take about 2 s
            wait_for(lambda: rows_in(out / "log.csv") >= 1000, 120, "1000 logged rows", p, 0.02)
            # Lock-step waits for every step of the simulator: stopped, it holds the run at
            # this point while the switcher finds the controller (discovery can take
            # seconds on a loaded machine), so the switch lands mid-run.
            sim = child_running(p.pid, "crane_sim/sim")
            assert sim is not None, "no simulator process under the experiment"
            os.kill(sim, signal.SIGSTOP)
            d = printed_domain(log_path)
            rclpy.init(context=ctx, domain_id=d, signal_handler_options=SignalHandlerOptions.NO)
            node = rclpy.create_node("switcher", context=ctx, start_parameter_services=False)
            client = AsyncParameterClient(node, "crane_controller")
            assert client.wait_for_services(timeout_sec=60.0)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            fut = client.set_parameters([Parameter("law", value="lqr")])
            assert spin_until(ex, fut.done, 60.0)
            assert fut.result().results[0].successful
            os.kill(sim, signal.SIGCONT)
            rc = p.wait(150)
        finally:
            if sim is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(sim, signal.SIGCONT)
            ctx.try_shutdown()
            if p.poll() is None:
                p.kill()
                p.wait(10)
    text = log_path.read_text(errors="replace")
    assert rc == 0, text
    a, b = pd.read_csv(out / "log.csv"), pd.read_csv(out / "log.part2.csv")
    assert len(a) + len(b) == 5000 and len(b) > 0
    assert "5000 control steps logged over 4.999 s (2 parts: log.csv, log.part2.csv)" in text
    m = json.loads((out / "metrics.json").read_text())
    assert m["final_error_m"] == pytest.approx(b["x_m"].iloc[-1] - b["target_m"].iloc[-1])
