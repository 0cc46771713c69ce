"""Property test of parameter validation (hypothesis, unit tier, 2,000 derandomised cases per
node): for every declared parameter of every node, any type and value, alone or several in
one atomic request, is applied whole or refused whole with a reason, and what is applied
leaves a configuration the node can run.

It goes through the pure layer the nodes call (``LiveParameters`` runs exactly this:
:func:`~crane_msgs_py.runtime.schema.check_values` on each value, then the node's validator
on the request): the simulator's :func:`~crane_sim.settings.validate_settings`, the
controller's :func:`~crane_control.controller_params.validate_set`, the logger's schema
alone, the driver's connection check and ``DriverCore.check_update``.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from crane_control import controller_params as ctl
from crane_control import driver_config as drv
from crane_control.csvlog import settings as logger
from crane_control.dashboard import settings as dashboard
from crane_control.driver_core import DriverCore
from crane_control.laws import LAWS
from crane_msgs_py.runtime.schema import Param, by_name, check_values
from crane_sim import settings as sim

pytestmark = pytest.mark.unit


def _driver_validate(proposed, current):
    core = DriverCore(drv.DriverConfig(**{n: current[n] for n in drv.PARAMS_BY_NAME}), 0.0)
    conn = {n: v for n, v in proposed.items() if n in drv.CONNECTION_PARAMS}
    return drv.check_connection(conn) or core.check_update(
        {n: v for n, v in proposed.items() if n in drv.PARAMS_BY_NAME}
    )


def _driver_whole(values):
    return drv.check_connection(values) or drv.validate_config(
        {n: values[n] for n in drv.PARAMS_BY_NAME}
    )


NODES = {
    # node: (schema, validator of a request given the values in force, check of a whole set)
    "crane_sim": (sim.SCHEMA, sim.validate_settings, lambda v: sim.validate_settings(v)),
    "crane_controller": (
        ctl.SCHEMA,
        lambda p, cur: ctl.validate_set(p, cur, LAWS, complete=True, make=ctl.build_law),
        lambda v: ctl.validate_config(v, LAWS, ctl.build_law),
    ),
    "crane_logger": (logger.SCHEMA, lambda p, cur: "", lambda v: ""),
    "crane_driver": (drv.SCHEMA, _driver_validate, _driver_whole),
    "crane_dashboard": (dashboard.SCHEMA, lambda p, cur: "", lambda v: ""),
}

JUNK = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(("", "x", "apdsmc", "udp", "1.0")),
    st.lists(st.floats(-2.0, 2.0), max_size=3).map(tuple),
    st.sampled_from(((), (1, 2), ("a",), (math.nan, 0.0))),
)
"""Values of any ROS parameter type, mostly of the wrong one for the name they go with."""


def _near(p: Param) -> st.SearchStrategy:
    """Values close to what the parameter takes: in range, at and just past its bounds."""
    kind = p.element_type
    if kind == "bool":
        one = st.booleans()
    elif kind == "string":
        one = st.sampled_from((*p.choices, p.default, "", "x")) if not p.is_array else st.text()
    elif p.choices:
        one = st.sampled_from((*p.choices, 0, 2))
    else:
        lo = p.lo if p.lo is not None else -1e3
        hi = p.hi if p.hi is not None else 1e3
        edges = [lo, hi, lo - 1, hi + 1, 0]
        if kind == "int":
            one = st.one_of(st.integers(int(lo) - 1, int(hi) + 1), st.sampled_from(edges).map(int))
        else:
            one = st.one_of(st.floats(lo - 1.0, hi + 1.0), st.sampled_from(edges).map(float))
    if p.is_array:
        return st.lists(one, min_size=max(0, p.length - 1), max_size=p.length + 1).map(tuple)
    return one


def _requests(schema) -> st.SearchStrategy:
    """One set request: 1-4 (name, value) pairs (a name drawn twice: its last value)."""
    pairs = st.one_of([st.tuples(st.just(p.name), st.one_of(_near(p), JUNK)) for p in schema])
    return st.lists(pairs, min_size=1, max_size=4).map(dict)


def _defaults(schema) -> dict[str, object]:
    return {p.name: p.coerce(p.default) for p in schema}


def _run_requests(node: str, requests) -> None:
    schema, validate, whole = NODES[node]
    params = by_name(schema)
    values = _defaults(schema)
    assert whole(values) == ""
    for req in requests:
        before = dict(values)
        reason = check_values(params, req) or validate(req, values)  # as LiveParameters
        assert isinstance(reason, str)
        if reason:  # refused whole: nothing of it applies
            assert values == before
            continue
        for name, v in req.items():  # applied whole: every value is valid on its own ...
            assert params[name].check(v, exact=True) == "", (name, v)
        values.update({n: params[n].coerce(v) for n, v in req.items()})
        # ... and together with the values in force
        assert whole(values) == "", (req, whole(values))
        for v in values.values():
            assert not isinstance(v, float) or math.isfinite(v)


@pytest.mark.parametrize("node", sorted(NODES))
def test_any_parameter_request_is_applied_whole_or_refused_whole(node):
    schema = NODES[node][0]

    @given(st.lists(_requests(schema), min_size=1, max_size=2))
    def check(requests):
        _run_requests(node, requests)

    check()


def test_every_declared_parameter_of_every_node_is_drawn():
    """The property covers every parameter the nodes declare (their schemas are what they
    declare: test_*_node.py checks that against the running nodes)."""
    assert {p.name for p in NODES["crane_driver"][0]} == drv.parameter_names()
    assert {p.name for p in NODES["crane_sim"][0]} == sim.parameter_names()
    assert {p.name for p in NODES["crane_controller"][0]} == ctl.parameter_names()
    assert {p.name for p in NODES["crane_logger"][0]} == logger.parameter_names()
