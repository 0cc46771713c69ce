"""docs/extending.md, followed literally on a copy of the checkout.

The page's code blocks carry what to do with them in their info string: ``python
file=PATH`` is saved as PATH, ``diff file=PATH`` is applied to PATH (context lines must be
there, ``+`` lines go after the line before them), ``bash run`` is run and must exit 0,
``bash node`` starts a node that must come up with the new law. The copy is the checkout's
files (tracked and new, as they are now) with the same ``.venv``; ``scripts/setup`` builds its
own ``install/`` there, so the real source tree and install space are never touched.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from crane_control.laws import LAWS
from crane_msgs_py.runtime.domain import HELD_ENV

from helpers import ROOT

pytestmark = [pytest.mark.system, pytest.mark.timeout(900)]

PAGE = ROOT / "docs" / "extending.md"
BLOCK = re.compile(r"^```(\w+)[ \t]+([^\n]*)\n(.*?)^```$", re.S | re.M)
NODE_UP_TIMEOUT = 60.0  # [s] a node process starting on a loaded 2-core machine


def blocks(text: str) -> list[tuple[str, str, str]]:
    """(language, directive, body) of every marked code block, in page order."""
    return [(m[1], m[2].strip(), m[3]) for m in BLOCK.finditer(text)]


def apply_diff(text: str, diff: str) -> str:
    """``text`` with the ``+`` lines of ``diff`` inserted after the context line before
    each; every context line must be found, in order (ValueError otherwise)."""
    lines = text.splitlines(keepends=True)
    at = 0  # index after the last matched context line
    for d in diff.splitlines():
        mark, body = d[:1], d[1:]
        if mark == "+":
            lines.insert(at, body + "\n")
            at += 1
        elif mark in (" ", ""):
            for i in range(at, len(lines)):
                if lines[i].rstrip("\n") == body:
                    at = i + 1
                    break
            else:
                raise ValueError(f"context line not found: {body!r}")
        else:
            raise ValueError(f"only context and + lines are supported: {d!r}")
    return "".join(lines)


def test_apply_diff_inserts_after_context_and_refuses_missing_context():
    assert apply_diff("a\nb\nc\n", " a\n+x\n b\n c\n+y\n") == "a\nx\nb\nc\ny\n"
    with pytest.raises(ValueError, match="not found"):
        apply_diff("a\n", " z\n+x\n")


def copy_checkout(dest: Path) -> None:
    """The checkout's tracked and untracked (not ignored) files, as they are, plus .venv."""
    files = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout.split(b"\0")
    for f in filter(None, files):
        src = ROOT / f.decode()
        if src.is_file():
            (dest / f.decode()).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / f.decode())
    (dest / ".venv").symlink_to((ROOT / ".venv").resolve())


def clean_env() -> dict[str, str]:
    """This environment without the real install space (the copy sources its own)."""
    env = dict(os.environ)
    install = str(ROOT / "install")
    for key in ("PYTHONPATH", "AMENT_PREFIX_PATH", "LD_LIBRARY_PATH", "PATH", "CMAKE_PREFIX_PATH"):
        if key in env:
            env[key] = os.pathsep.join(p for p in env[key].split(os.pathsep) if install not in p)
    return env


def run_block(body: str, cwd: Path, env: dict[str, str]) -> str:
    """Run a ``bash run`` block as a user types it: without ROS_DOMAIN_ID, so a script that
    starts nodes claims a free domain of its own (as it does for a user) instead of the
    test session's, where a node of an earlier test may still be listed."""
    own = {k: v for k, v in env.items() if k not in ("ROS_DOMAIN_ID", HELD_ENV)}
    r = subprocess.run(
        ["bash", "-e", "-c", body],
        cwd=cwd,
        env=own,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=600,
    )
    out = r.stdout + r.stderr
    assert r.returncode == 0, f"{body!r} exited {r.returncode}:\n{out[-4000:]}"
    return out


def start_node_block(body: str, cwd: Path, env: dict[str, str], log: Path) -> str:
    """Run a ``bash node`` block until the controller says it runs ``mylaw``; its log."""
    with open(log, "w") as out:
        p = subprocess.Popen(
            ["bash", "-e", "-c", body],
            cwd=cwd,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # its own process group: stopped as one below
        )
    try:
        deadline = time.monotonic() + NODE_UP_TIMEOUT
        while time.monotonic() < deadline and p.poll() is None:
            if "law 'mylaw'" in log.read_text():
                break
            time.sleep(0.2)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    return log.read_text()


def test_the_page_adds_a_law_that_runs_in_every_tool(tmp_path):
    page = blocks(PAGE.read_text())
    kinds = [(lang, directive.split("=")[0]) for lang, directive, _ in page]
    assert kinds.count(("python", "file")) == 2 and ("diff", "file") in kinds
    assert ("bash", "node") in kinds and kinds.count(("bash", "run")) == 4
    work = tmp_path / "checkout"
    work.mkdir()
    copy_checkout(work)
    env = clean_env()
    outputs = []
    for lang, directive, body in page:
        if directive.startswith("file="):
            path = work / directive[len("file=") :]
            if lang == "diff":
                path.write_text(apply_diff(path.read_text(), body))
            else:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(body)
        elif directive == "run":
            outputs.append(run_block(body, work, env))
        elif directive == "node":
            outputs.append(start_node_block(body, work, env, tmp_path / "node.log"))
        else:
            raise AssertionError(f"unknown block directive {directive!r}")
    _setup, pure, ros, node, batch = outputs
    # the real tree is untouched; the copy built its own install space with the new law
    assert not (ROOT / "crane_control" / "crane_control" / "laws" / "mylaw.py").exists()
    assert (work / "install" / "crane_control").is_dir()
    # scripts/compare on the pure model: a metrics row for the new law
    assert re.search(r"^\| mylaw \|", pure, re.M), pure[-2000:]
    assert (work / "runs" / "mylaw-pure" / "metrics.csv").read_text().count("mylaw") == 1
    # --ros: three nodes in lock-step, equal to the pure model (the command checks 1e-9)
    assert "the same numbers" in ros, ros[-2000:]
    log = (work / "runs" / "mylaw-ros" / "ros" / "nominal-mylaw" / "log.csv").read_text()
    header = log.splitlines()[0].split(",")
    assert {"e_x_m", "f_pd_n", "f_transfer_n"} <= set(header) and "mylaw" in log
    # the controller node started with the law and the gain set on its command line
    assert "law 'mylaw'" in node, node[-2000:]
    # the batch runner (compiled), the law id and the declared parameters
    # appended to the registry: its id is the number of laws before it
    assert batch.count("max swing") == 3 and f"law_id {len(LAWS)}" in batch, batch[-2000:]
    for gain in ("k_p", "k_d", "k_omega", "transfer_tau"):
        assert f"mylaw.{gain} True" in batch, batch
    finals = [float(v) for v in re.findall(r"x\(10 s\) = ([-\d.]+) m", batch)]
    assert all(abs(x - 0.6) < 0.1 for x in finals), finals  # it does move to p_d
