"""The framework's pure helpers: stamps <-> seconds and nanoseconds, a message filled
from the core dataclass that mirrors it, and devices opened all or none. No graph."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

pytest.importorskip("rclpy")

from mts_core.estimation.slip import slip  # noqa: E402
from mts_core.plant import Plant, load_plant_config  # noqa: E402
from mts_nodes.framework import Mirror, ns_to_stamp, sec_to_stamp, stamp_to_ns, stamp_to_sec  # noqa: E402

from mts_interfaces.msg import PlantTruth, Slip  # noqa: E402


@pytest.mark.parametrize("ns", [0, 1, 999_999_999, 1_000_000_000, 1_734_000_123_456_789_012])
def test_ns_round_trips_exactly_through_a_stamp(ns):
    stamp = ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert stamp_to_ns(stamp) == ns


def test_seconds_to_stamp_rounds_to_the_nearest_nanosecond_and_carries_into_seconds():
    assert stamp_to_ns(sec_to_stamp(2.9999999996)) == 3_000_000_000
    assert stamp_to_ns(sec_to_stamp(1.25)) == 1_250_000_000
    assert stamp_to_sec(sec_to_stamp(12.345678901)) == pytest.approx(12.345678901, abs=1e-9)


def test_slip_message_carries_every_field_of_the_core_sample():
    s = slip(0.061, 0.0575, True, 0.001, 0.0, 0.05)
    msg = Mirror(Slip)(s, ns_to_stamp(5))
    assert stamp_to_ns(msg.header.stamp) == 5
    for f in dataclasses.fields(s):
        assert getattr(msg, f.name) == getattr(s, f.name), f.name


def test_plant_truth_takes_numpy_scalars_in_the_message_types():
    truth = Plant(load_plant_config()).truth()
    # the truth's fields as numpy scalars (a plain object: PlantTruth itself is compiled,
    # mts_core.compiled, and refuses a numpy integer for an int field where it is built)
    numpy_truth = types.SimpleNamespace(
        **{**dataclasses.asdict(truth), "sheet_velocity": np.float64(0.06), "lost_steps": np.uint64(3)}
    )
    msg = Mirror(PlantTruth)(numpy_truth, ns_to_stamp(0))
    assert type(msg.sheet_velocity) is float and msg.sheet_velocity == 0.06
    assert type(msg.lost_steps) is int and msg.lost_steps == 3


def test_a_message_field_the_dataclass_lacks_is_named():
    @dataclasses.dataclass
    class Partial:
        roller_speed: float = 0.0

    with pytest.raises(AttributeError, match="sheet_speed"):
        Mirror(Slip)(Partial(), ns_to_stamp(0))


def test_a_configure_whose_second_device_fails_leaves_the_first_closed(tmp_path):
    """open_all: counter0 exists, counter1 does not; the DeviceError names counter1 and
    counter0 is closed again (a read of it is refused), so a failed configure holds nothing."""
    from mts_core.devices.counter_sysfs import CounterEncoder
    from mts_core.devices.sysfs import DeviceError
    from mts_nodes.framework import open_all

    count = tmp_path / "counter0" / "count0"
    count.mkdir(parents=True)
    (count / "count").write_text("17\n")
    first = CounterEncoder(tmp_path, 0, 0)
    devices = {"driving": first, "driven": CounterEncoder(tmp_path, 1, 0)}
    with pytest.raises(DeviceError, match="counter1"):
        open_all(devices)
    with pytest.raises(DeviceError, match="not open"):
        first.read()
    assert open_all({"driving": first})["driving"].read() == 17


def test_a_safety_limit_is_only_tightened_at_runtime_and_its_old_value_kept():
    """Param(safer=...): command_timeout (safer lower) goes down and back to its start-up
    value, never above it; accel_limit (safer higher) the other way; a refused request keeps
    the old value and names the start-up value and the restart that loosens it."""
    import rclpy
    from mts_nodes.framework.params import Param, Parameters
    from rclpy.parameter import Parameter

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("safer_limits", context=ctx)
        p = Parameters(node, [Param("command_timeout", 0.1, "s", lo=0.005, hi=10.0, safer="lower"),
                              Param("accel_limit", 2.0, "m/s^2", lo=0.01, hi=100.0, safer="higher")])  # fmt: skip

        def set_(name: str, value: float):
            return node.set_parameters([Parameter(name, value=value)])[0]

        assert set_("command_timeout", 0.05).successful and p["command_timeout"] == 0.05
        assert set_("command_timeout", 0.1).successful  # back to the start-up value
        r = set_("command_timeout", 10.0)
        assert not r.successful and p["command_timeout"] == 0.1
        assert (
            "only lowered at runtime (start-up value 0.1)" in r.reason and "command_timeout:=10.0" in r.reason
        )
        assert set_("accel_limit", 4.0).successful
        r = set_("accel_limit", 0.01)
        assert not r.successful and "only raised" in r.reason and p["accel_limit"] == 4.0
        assert (
            "(a safety limit: at runtime only lowered)"
            in node.describe_parameter("command_timeout").description
        )
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
