"""The dashboard node's start: a bad parameter or a port in use is one line and status 2."""

from __future__ import annotations

import socket

import pytest

pytestmark = [pytest.mark.node]


def _one_error_line(p) -> str:
    assert p.wait(60) == 2, p.output()
    out = p.output()
    assert "Traceback" not in out, out
    errors = [line for line in out.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, out
    return errors[0]


def test_a_port_out_of_range_is_refused_with_the_reason(start_node):
    line = _one_error_line(start_node("crane_control", "dashboard", "-p", "port:=70000"))
    assert "port" in line


def test_a_port_in_use_is_one_line_and_status_2(start_node):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        line = _one_error_line(start_node("crane_control", "dashboard", "-p", f"port:={port}"))
    assert f"cannot serve on 127.0.0.1:{port}" in line
