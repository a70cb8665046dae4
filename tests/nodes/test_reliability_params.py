"""Bad input: every node's parameters, tried through its parameter services.

Each node runs as a real process (tests/graph.py start_node). The test asks the node itself
what it has (rcl_interfaces list_parameters / describe_parameters), then for every
parameter it declares, through set_parameters:

* a value of the wrong type (a string for a number or bool, a number for a string, a string
  for an array) is refused with a reason;
* a value out of range (below from_value / above to_value of its declared range, NaN for a
  float, a string outside the choices its description lists) is refused with a reason;
* a read-only parameter refuses any new value;
* after each refusal get_parameters returns the old value, and at the end the process is still
  running and still answers.

Lifecycle drivers are tried unconfigured (no device needed). One process per node; all of its
parameters share that process.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import (  # noqa: E402
    DescribeParameters,
    GetParameters,
    ListParameters,
    SetParameters,
)

from tests.graph import probe_node, start_node, stop  # noqa: E402

pytestmark = pytest.mark.graph

# rclpy's own node-level parameters: not the node author's, not tried here
SKIP = {"use_sim_time", "start_type_description_service", "qos_overrides"}


@pytest.fixture(scope="module")
def probe():
    with probe_node("param_probe") as node:
        yield node


def pvalue(v: Any) -> ParameterValue:
    pv = ParameterValue()
    if isinstance(v, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, v
    elif isinstance(v, int):
        pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, v
    elif isinstance(v, float):
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, v
    elif isinstance(v, str):
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, v
    elif isinstance(v, list) and all(isinstance(x, str) for x in v):
        pv.type, pv.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, v
    elif isinstance(v, list) and all(isinstance(x, bool) for x in v):
        pv.type, pv.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, v
    elif isinstance(v, list) and all(isinstance(x, int) for x in v):
        pv.type, pv.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, v
    elif isinstance(v, list):
        pv.type, pv.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(x) for x in v]
    else:
        raise TypeError(v)
    return pv


def value_of(pv: ParameterValue) -> Any:
    return {
        ParameterType.PARAMETER_BOOL: lambda: pv.bool_value,
        ParameterType.PARAMETER_INTEGER: lambda: pv.integer_value,
        ParameterType.PARAMETER_DOUBLE: lambda: pv.double_value,
        ParameterType.PARAMETER_STRING: lambda: pv.string_value,
        ParameterType.PARAMETER_STRING_ARRAY: lambda: list(pv.string_array_value),
        ParameterType.PARAMETER_INTEGER_ARRAY: lambda: list(pv.integer_array_value),
        ParameterType.PARAMETER_DOUBLE_ARRAY: lambda: list(pv.double_array_value),
        ParameterType.PARAMETER_BOOL_ARRAY: lambda: list(pv.bool_array_value),
    }.get(pv.type, lambda: None)()


class Remote:
    """The parameter services of one running node (one client each, kept: discovering a new
    client per call would cost more than the calls)."""

    def __init__(self, probe, fqn: str) -> None:
        self.probe, self.fqn = probe, fqn
        self._clients: dict[str, Any] = {}

    def _call(self, srv_type, service: str, req, timeout: float = 10.0):
        cli = self._clients.get(service)
        if cli is None:
            cli = self._clients[service] = self.probe.create_client(srv_type, f"{self.fqn}/{service}")
            assert cli.wait_for_service(timeout_sec=20.0), f"no service {self.fqn}/{service}"
        # a request sent before the server has matched our response reader can go unanswered
        # (DDS discovery is per endpoint): ask again after a short wait
        for _ in range(int(timeout / 2.0)):
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(self.probe, fut, timeout_sec=2.0)
            if fut.done():
                return fut.result()
            cli.remove_pending_request(fut)
        raise AssertionError(f"{self.fqn}/{service} did not answer within {timeout} s")

    def close(self) -> None:
        for cli in self._clients.values():
            self.probe.destroy_client(cli)

    def names(self) -> list[str]:
        # the first call: the node's parameter services are discovered as soon as the node
        # exists, but it answers only once its constructor is done (the controller builds its
        # rule base), which takes seconds on a loaded machine
        r = self._call(ListParameters, "list_parameters", ListParameters.Request(), timeout=60.0)
        return [n for n in r.result.names if n.split(".")[0] not in SKIP]

    def describe(self, names: list[str]):
        return self._call(
            DescribeParameters, "describe_parameters", DescribeParameters.Request(names=names)
        ).descriptors

    def get(self, names: list[str]) -> list[Any]:
        r = self._call(GetParameters, "get_parameters", GetParameters.Request(names=names))
        return [value_of(v) for v in r.values]

    def set(self, name: str, value: Any):
        req = SetParameters.Request(parameters=[Parameter(name=name, value=pvalue(value))])
        return self._call(SetParameters, "set_parameters", req).results[0]


def bad_values(desc, current: Any) -> list[tuple[str, Any]]:
    """(what, value) pairs that the node must refuse for this parameter."""
    t = desc.type
    out: list[tuple[str, Any]] = []
    if t in (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_BOOL):
        out.append(("wrong type", "not-a-number"))
    elif t == ParameterType.PARAMETER_STRING:
        out.append(("wrong type", 1.5))
    else:  # arrays
        out.append(("wrong type", "not-an-array"))
    for r in desc.floating_point_range:
        if math.isfinite(r.from_value) and r.from_value > -1e300:
            out.append(("below range", r.from_value - max(1.0, abs(r.from_value))))
        if math.isfinite(r.to_value) and r.to_value < 1e300:
            out.append(("above range", r.to_value + max(1.0, abs(r.to_value))))
    if t == ParameterType.PARAMETER_DOUBLE:
        out.append(("NaN", math.nan))
    for r in desc.integer_range:
        if r.from_value > -(2**62):
            out.append(("below range", int(r.from_value) - 1))
        if r.to_value < 2**62:
            out.append(("above range", int(r.to_value) + 1))
    m = re.search(r"\(one of: ([^)]*)\)", desc.description)
    if m and t == ParameterType.PARAMETER_STRING:
        out.append(("not a choice", "no_such_choice"))
    # a safety limit moves only its safe way at runtime: loosening it is refused
    if "(a safety limit: at runtime only lowered)" in desc.description:
        out.append(("loosened", current * 2 + 1e-3))
    if "(a safety limit: at runtime only raised)" in desc.description:
        out.append(("loosened", current / 2))
    if desc.read_only:
        if t == ParameterType.PARAMETER_STRING:
            out.append(("read-only", str(current) + "_changed"))
        elif t == ParameterType.PARAMETER_BOOL:
            out.append(("read-only", not current))
    return out


def try_every_parameter(probe, proc, fqn: str) -> dict[str, int]:
    remote = Remote(probe, fqn)
    try:
        return _try_every_parameter(remote, proc, fqn)
    finally:
        remote.close()


def _try_every_parameter(remote: Remote, proc, fqn: str) -> dict[str, int]:
    names = remote.names()
    assert names, f"{fqn} declares no parameters"
    descs = remote.describe(names)
    before = dict(zip(names, remote.get(names), strict=True))
    tried: dict[str, int] = {}
    problems: list[str] = []
    for name, desc in zip(names, descs, strict=True):
        for what, value in bad_values(desc, before[name]):
            res = remote.set(name, value)
            tried[name] = tried.get(name, 0) + 1
            if res.successful:
                problems.append(f"{name} = {value!r} ({what}) was accepted")
            elif not res.reason.strip():
                problems.append(f"{name} = {value!r} ({what}) refused without a reason")
            now = remote.get([name])[0]
            same = now == before[name] or (
                isinstance(now, float) and math.isnan(now) and math.isnan(before[name])
            )
            if not same:
                problems.append(f"{name} changed from {before[name]!r} to {now!r} after refusing {value!r}")
        if not desc.read_only:
            res = remote.set(name, before[name])  # the current value itself is accepted
            if not res.successful:
                problems.append(
                    f"{name}: re-setting its current value {before[name]!r} refused: {res.reason}"
                )
    assert proc.poll() is None, f"{fqn} died while its parameters were tried"
    assert remote.get(names) == [before[n] for n in names]
    assert not problems, "\n".join(problems)
    return tried


NODES: dict[str, dict[str, Any]] = {
    "sim_plant": {"realtime": False, "autofeed": False},
    "stepper_driver": {},
    "encoder_reader": {},
    "load_cell_reader": {},
    "line_velocity_estimator": {},
    "slip_monitor": {},
    "fuzzy_controller": {},
    "bag_recorder": {"start_paused": True},
}


@pytest.mark.parametrize("exe", sorted(NODES))
def test_every_parameter_refuses_bad_values_with_a_reason_and_keeps_the_old_one(
    probe, exe: str, tmp_path: Path
) -> None:
    params = dict(NODES[exe])
    if exe == "bag_recorder":
        params["output"] = str(tmp_path / "bag")
    proc = start_node(exe, params, log=tmp_path / f"{exe}.log")
    try:
        t0 = time.monotonic()
        tried = try_every_parameter(probe, proc, f"/rig/{exe}")
        assert sum(tried.values()) >= len(tried) >= 1
        print(f"{exe}: {sum(tried.values())} bad values over {len(tried)} parameters, "
              f"{time.monotonic() - t0:.1f} s")  # fmt: skip
    except BaseException:
        print((tmp_path / f"{exe}.log").read_text(errors="replace")[-3000:])
        raise
    finally:
        stop(proc)
