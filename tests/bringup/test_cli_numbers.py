"""Numbers on the command line as ros2cli reads them: ``6e-2`` and ``1e308`` are numbers to
`mts param set`, `mts topic pub` and `mts service call`, though YAML 1.1 (yaml.safe_load)
reads them as text (its floats need a dot). ros2topic pub and ros2service call (Jazzy) fill a
float field with ``float(value)`` (rosidl_runtime_py set_message_fields); ros2param set sends
such a value as a string, which a node that declares the parameter a double refuses, so mts
param set sends a double to a double parameter and the text to a string one."""

from __future__ import annotations

import time

import pytest

pytest.importorskip("rclpy")

from mts_bringup.rostools.convert import parameter_value, parse_yaml_values, set_fields  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray, String  # noqa: E402

from tests.graph import mts, start_node, stop  # noqa: E402


@pytest.mark.parametrize(("text", "number"), [("6e-2", 0.06), ("1e308", 1e308), ("-2E+3", -2000.0)])
def test_a_float_field_takes_an_exponent_without_a_dot(text: str, number: float) -> None:
    values = parse_yaml_values(f"{{data: {text}}}")
    assert values == {"data": text}  # YAML 1.1: text
    msg = Float64()
    set_fields(msg, values)
    assert msg.data == number
    arr = Float64MultiArray()
    set_fields(arr, parse_yaml_values(f"{{data: [{text}, 1.5]}}"))
    assert list(arr.data) == [number, 1.5]


def test_text_that_is_no_number_is_still_refused_and_a_string_field_keeps_the_text() -> None:
    with pytest.raises(ValueError, match=r"field 'data' \(double\): expected a number, got 'fast'"):
        set_fields(Float64(), parse_yaml_values("{data: fast}"))
    s = String()
    set_fields(s, parse_yaml_values("{data: 6e-2}"))
    assert s.data == "6e-2"


def test_param_set_value_is_a_double_for_a_double_parameter_and_text_for_a_string_one() -> None:
    v = parameter_value("6e-2", ParameterType.PARAMETER_DOUBLE)
    assert (v.type, v.double_value) == (ParameterType.PARAMETER_DOUBLE, 0.06)
    v = parameter_value("1e308", ParameterType.PARAMETER_DOUBLE)
    assert (v.type, v.double_value) == (ParameterType.PARAMETER_DOUBLE, 1e308)
    v = parameter_value("6e-2", ParameterType.PARAMETER_STRING)  # as ros2param set types it
    assert (v.type, v.string_value) == (ParameterType.PARAMETER_STRING, "6e-2")
    v = parameter_value("fast", ParameterType.PARAMETER_DOUBLE)  # the node refuses it, naming why
    assert (v.type, v.string_value) == (ParameterType.PARAMETER_STRING, "fast")
    v = parameter_value("0.08", ParameterType.PARAMETER_DOUBLE)
    assert (v.type, v.double_value) == (ParameterType.PARAMETER_DOUBLE, 0.08)


@pytest.mark.graph
def test_param_set_topic_pub_and_service_call_take_6e_2_and_1e308_as_numbers() -> None:
    proc = start_node("fuzzy_controller", {"controller": "pi"}, ns="/numbers")
    try:
        deadline = time.monotonic() + 30.0
        while True:
            r = mts("param", "set", "/numbers/fuzzy_controller", "target_speed", "6e-2")
            if r.returncode == 0 and "Set parameter successful" in r.stdout:
                break
            assert time.monotonic() < deadline, (r.returncode, r.stdout, r.stderr)
            time.sleep(0.5)
        got = mts("param", "get", "/numbers/fuzzy_controller", "target_speed")
        assert got.stdout.strip() == "Double value is: 0.06", got.stdout + got.stderr
        # 1e308 is a number too: the node refuses it for its range, not as the wrong type
        high = mts("param", "set", "/numbers/fuzzy_controller", "target_speed", "1e308")
        assert "Setting parameter failed" in high.stderr and "target_speed" in high.stderr, high.stderr
        assert "type" not in high.stderr.lower(), high.stderr
        pub = mts(
            "topic", "pub", "/numbers/cli_value", "std_msgs/msg/Float64", "{data: 1e308}", "-1", "-w", "0"
        )
        assert pub.returncode == 0, pub.stderr
        assert "publishing #1: std_msgs.msg.Float64(data=1e+308)" in pub.stdout, pub.stdout
        call = mts("service", "call", "/numbers/fuzzy_controller/set_target_speed",
                   "mts_interfaces/srv/SetTargetSpeed", "{speed: 5e-2}")  # fmt: skip
        assert call.returncode == 0, call.stderr
        assert "SetTargetSpeed_Response(success=True" in call.stdout, call.stdout
        after = mts("param", "get", "/numbers/fuzzy_controller", "target_speed")
        assert after.stdout.strip() == "Double value is: 0.05", after.stdout + after.stderr
    finally:
        stop(proc)
