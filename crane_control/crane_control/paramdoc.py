"""The parameter tables of the docs, printed from the nodes' schemas (pure).

::

    python -m crane_control.paramdoc controller                            # print the table
    python -m crane_control.paramdoc controller --update docs/controller.md  # rewrite it there
    python -m crane_control.paramdoc sim --update docs/sim.md
    python -m crane_control.paramdoc logger --update docs/logger.md
    python -m crane_control.paramdoc driver --update docs/driver.md
    python -m crane_control.paramdoc dashboard --update docs/dashboard.md

In a docs page the table sits between the markers of :func:`begin_marker` and
:data:`END_MARKER`; ``--update`` replaces what is between them, and ``test_paramdoc``
holds the page equal to the schema, so the table cannot drift from what the node declares.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from crane_msgs_py.runtime.schema import Schema, markdown_table


def _controller() -> Schema:
    from crane_control.controller_params import SCHEMA

    return SCHEMA


def _sim() -> Schema:
    from crane_sim.settings import SCHEMA

    return SCHEMA


def _driver() -> Schema:
    from crane_control.driver_config import SCHEMA

    return SCHEMA


def _logger() -> Schema:
    from crane_control.csvlog.settings import SCHEMA

    return SCHEMA


def _dashboard() -> Schema:
    from crane_control.dashboard.settings import SCHEMA

    return SCHEMA


SCHEMAS: dict[str, Callable[[], Schema]] = {
    "controller": _controller,
    "sim": _sim,
    "logger": _logger,
    "driver": _driver,
    "dashboard": _dashboard,
}
"""{name on the command line: the node's schema}."""

END_MARKER = "<!-- /paramdoc -->"


def begin_marker(node: str) -> str:
    return (
        f"<!-- paramdoc {node}: generated from the schema by "
        f"`python -m crane_control.paramdoc {node} --update FILE`; do not edit by hand -->"
    )


def table(node: str) -> str:
    """The Markdown table of ``node``'s parameters."""
    return markdown_table(SCHEMAS[node]())


def _span(text: str, node: str) -> tuple[int, int]:
    """Start and end of the generated part in ``text`` (ValueError if the markers are
    missing)."""
    begin = begin_marker(node)
    i = text.find(begin)
    j = text.find(END_MARKER, i + 1) if i >= 0 else -1
    if i < 0 or j < 0:
        raise ValueError(f"no '{begin}' ... '{END_MARKER}' block for {node}")
    return i + len(begin) + 1, j


def section(text: str, node: str) -> str:
    """The table now between ``node``'s markers in ``text``."""
    i, j = _span(text, node)
    return text[i:j]


def updated(text: str, node: str) -> str:
    """``text`` with the table between ``node``'s markers generated afresh."""
    i, j = _span(text, node)
    return text[:i] + table(node) + text[j:]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m crane_control.paramdoc NODE [--update FILE]``; exit 2 on bad input."""
    args = list(sys.argv[1:] if argv is None else argv)
    usage = f"usage: python -m crane_control.paramdoc {{{','.join(SCHEMAS)}}} [--update FILE]"
    if args[:1] in (["-h"], ["--help"]):
        print(usage)
        return 0
    if len(args) not in (1, 3) or (len(args) == 3 and args[1] != "--update"):
        print(usage, file=sys.stderr)
        return 2
    node = args[0]
    if node not in SCHEMAS:
        print(f"error: unknown node '{node}': one of {', '.join(SCHEMAS)}", file=sys.stderr)
        return 2
    if len(args) == 1:
        sys.stdout.write(table(node))
        return 0
    path = Path(args[2])
    try:
        path.write_text(updated(path.read_text(), node))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        print(f"error: {path}: {getattr(e, 'strerror', None) or e}", file=sys.stderr)
        return 2
    print(f"updated the {node} table in {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
