"""The CSV columns of a label set of the controller's record, and the text of its rows.

Pure: no rclpy. The labels are checked by the contract's one label rule
(:func:`crane_msgs_py.controller_state.check_labels`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from crane_msgs_py.controller_state import check_labels


class Layout:
    """The CSV columns for one label set of the controller's record, and its row format.

    Columns: ``time_s`` (stamp_s minus the run's first stamp_s, rounded to 1 us), then the
    record's header entries in their order except ``law_id``, then ``law`` (the law's
    name), then every entry of the law's own record under its own label (labels carry
    their units: ``s_mps``, ``P_hat_1_kg``). A law label that collides with ``time_s`` or
    ``law`` is prefixed ``law_`` (then suffixed ``_2``, ``_3`` until unique).

    Values are written with ``repr`` (shortest round-trip form, ``nan``/``inf`` for
    non-finite values), ``seq`` and ``samples`` as integers.
    """

    def __init__(self, labels: tuple[str, ...], header: Sequence[str]) -> None:
        h = len(header)
        if tuple(labels[:h]) != tuple(header):
            raise ValueError(
                f"record labels {list(labels[:h])} do not start with the controller_state "
                f"header {list(header)}"
            )
        reason = check_labels(labels)
        if reason:
            raise ValueError(reason)
        self.labels = labels
        self.n_values = len(labels)
        self.header_len = h
        self.law_index = list(header).index("law_id")
        self.stamp_index = list(header).index("stamp_s")
        self.seq_index = list(header).index("seq")
        self.samples_index = list(header).index("samples")
        base = ["time_s"] + [x for x in header if x != "law_id"] + ["law"]
        taken = set(base)
        law_cols = []
        for lab in labels[h:]:
            col = lab
            if col in taken:
                col = "law_" + lab
                k = 2
                while col in taken or col in labels:
                    col = f"law_{lab}_{k}"
                    k += 1
            taken.add(col)
            law_cols.append(col)
        self.columns: tuple[str, ...] = tuple(base + law_cols)
        counters = ("seq", "samples")
        fmts = ["%r"] + ["%d" if x in counters else "%r" for x in header if x != "law_id"]
        fmts += ["%s"] + ["%r"] * len(law_cols)
        self.row_format = ",".join(fmts) + "\n"
        self.header_line = ",".join(self.columns) + "\n"

    def row(self, time_s: float, values: tuple[float, ...], law: str) -> tuple:
        """The argument tuple of :attr:`row_format` for one record."""
        li, h = self.law_index, self.header_len
        return (time_s, *values[:li], *values[li + 1 : h], law, *values[h:])


def format_rows(layout: Layout, rows: Iterable[tuple]) -> str:
    """CSV text of many rows at once (one ``%`` per row, one join)."""
    return "".join(map(layout.row_format.__mod__, rows))
