"""The docs' parameter tables are printed from the schemas (crane_control.paramdoc), and the
tables in docs/controller.md, docs/sim.md, docs/logger.md and docs/driver.md are exactly the
nodes' schemas."""

from __future__ import annotations

import subprocess
import sys

import pytest

from crane_control import driver_config
from crane_control.controller_params import SCHEMA
from crane_control.csvlog.settings import SCHEMA as LOGGER_SCHEMA
from crane_control.paramdoc import begin_marker, main, section, table, updated
from crane_msgs_py.runtime.schema import markdown_table
from crane_sim.settings import SCHEMA as SIM_SCHEMA

from helpers import ROOT


@pytest.mark.parametrize(
    "node, page", [("controller", "controller.md"), ("sim", "sim.md"), ("logger", "logger.md")]
)
def test_each_nodes_table_in_the_docs_is_its_schemas(node, page):
    text = (ROOT / "docs" / page).read_text()
    assert section(text, node) == table(node), (
        f"docs/{page} is stale: run python -m crane_control.paramdoc {node} --update docs/{page}"
    )


def test_the_sim_and_logger_tables_are_their_schemas_row_by_row():
    for node, schema in (("sim", SIM_SCHEMA), ("logger", LOGGER_SCHEMA)):
        rows = table(node).splitlines()[2:]
        assert [r.split("`")[1] for r in rows] == [p.name for p in schema], node
    sim = {r.split("`")[1]: r for r in table("sim").splitlines()[2:]}
    assert sim["cable_length"].startswith("| `cable_length` | double | 0.75 | m | [0.05, 20] |")
    assert sim["lockstep_steps"].startswith(
        "| `lockstep_steps` | int | 0 | steps | [0, 2147483647] |"
    )
    assert sim["mode"].endswith("(read-only) |")
    logger = {r.split("`")[1]: r for r in table("logger").splitlines()[2:]}
    assert logger["output_dir"].startswith('| `output_dir` | string | `""` |  |  |')
    assert logger["snapshot_nodes"].startswith(
        "| `snapshot_nodes` | string_array | [`crane_sim`, `crane_controller`] |"
    )


def test_the_driver_table_in_the_docs_is_the_schemas():
    text = (ROOT / "docs" / "driver.md").read_text()
    assert section(text, "driver") == table("driver"), (
        "docs/driver.md is stale: run python -m crane_control.paramdoc driver "
        "--update docs/driver.md"
    )
    rows = table("driver").splitlines()[2:]
    assert [r.split("`")[1] for r in rows] == [p.name for p in driver_config.SCHEMA]
    by_name = {r.split("`")[1]: r for r in rows}
    assert by_name["command_grace"].startswith("| `command_grace` | double | 0.5 | s | [0, 10] |")
    assert by_name["trolley_sign"].startswith("| `trolley_sign` | int | 1 | 1 | one of -1, 1 |")
    assert by_name["transport"].endswith("(read-only) |")
    assert by_name["counts_per_metre"].endswith("(only while disarmed) |")


def test_the_table_has_one_row_per_parameter_with_type_default_and_range():
    rows = table("controller").splitlines()[2:]
    assert [r.split("`")[1] for r in rows] == [p.name for p in SCHEMA]
    by_name = {r.split("`")[1]: r for r in rows}
    assert by_name["apdsmc.use_sign"].startswith(
        "| `apdsmc.use_sign` | bool | false |  | true or false |"
    )
    assert by_name["apdsmc.k_p"].startswith("| `apdsmc.k_p` | double | 50 | N/m | (0, 10000] |")
    assert by_name["apdsmc.sigma"].startswith(
        "| `apdsmc.sigma` | double_array | [20, 20, 20] | 1 | (0, 1e+06] each |"
    )
    assert "\\|F\\|" in by_name["max_force"]  # a | in a description does not split the row


def test_update_rewrites_only_the_marked_block(tmp_path):
    begin = begin_marker("controller")
    stale = f"# Title\n\nbefore\n{begin}\n| old |\n<!-- /paramdoc -->\nafter\n"
    new = updated(stale, "controller")
    assert new.startswith(f"# Title\n\nbefore\n{begin_marker('controller')}\n")
    assert new.endswith("<!-- /paramdoc -->\nafter\n")
    assert section(new, "controller") == markdown_table(SCHEMA)
    f = tmp_path / "page.md"
    f.write_text(stale)
    assert main(["controller", "--update", str(f)]) == 0
    assert f.read_text() == new


def test_bad_input_is_one_error_line_and_exit_2(tmp_path, capsys):
    assert main(["driverr"]) == 2
    err = capsys.readouterr().err
    names = "controller, sim, logger, driver, dashboard"
    assert err == f"error: unknown node 'driverr': one of {names}\n"
    plain = tmp_path / "plain.md"
    plain.write_text("no markers here\n")
    assert main(["controller", "--update", str(plain)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {plain}: no '<!-- paramdoc controller") and err.count("\n") == 1
    assert plain.read_text() == "no markers here\n"  # untouched
    assert main(["controller", "--update", str(tmp_path / "missing.md")]) == 2
    assert "No such file or directory" in capsys.readouterr().err
    assert main([]) == 2


@pytest.mark.parametrize("node", ["controller", "sim", "logger"])
def test_python_m_paramdoc_prints_the_table(node):
    r = subprocess.run(
        [sys.executable, "-m", "crane_control.paramdoc", node],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout == table(node)
