"""Message <-> YAML/CSV conversion, interface look-up and tab completion of the ros2cli
verbs: pure functions and the real command line, no graph."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mts_bringup.rostools.convert import parse_yaml_values, set_fields, to_csv, to_yaml
from mts_bringup.rostools.interfaces import InterfaceError, get_message, get_service, interfaces


def mts(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", *args], capture_output=True, text=True, timeout=60,
        env=os.environ.copy(),
    )  # fmt: skip


def test_yaml_keeps_definition_order_nests_messages_and_truncates_long_arrays() -> None:
    from sensor_msgs.msg import JointState

    msg = JointState(name=["left", "right"], position=[float(i) for i in range(200)])
    msg.header.frame_id = "nip"
    data = yaml.safe_load(to_yaml(msg, truncate_length=128))
    assert list(data) == ["header", "name", "position", "velocity", "effort"]
    assert data["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "nip"}
    assert (
        data["position"][:3] == [0.0, 1.0, 2.0]
        and len(data["position"]) == 129
        and data["position"][-1] == "..."
    )
    assert len(yaml.safe_load(to_yaml(msg))["position"]) == 200
    short = yaml.safe_load(to_yaml(msg, truncate_length=128, no_arr=True, no_str=True))
    assert short["position"] == "<sequence type: double, length: 200>"
    assert short["header"]["frame_id"] == "<string length: <3>>"
    assert to_yaml(msg, flow_style=True).startswith("{header: {stamp: {sec: 0, nanosec: 0}, frame_id: nip}")


def test_csv_is_every_leaf_value_in_definition_order() -> None:
    from geometry_msgs.msg import WrenchStamped

    msg = WrenchStamped()
    msg.header.stamp.sec = 3
    msg.wrench.force.z = -0.7
    assert to_csv(msg) == "3,0,,0.0,0.0,-0.7,0.0,0.0,0.0"


def test_set_fields_fills_nested_messages_and_lists_and_converts_integers_to_floats() -> None:
    from geometry_msgs.msg import PoseArray

    msg = PoseArray()
    set_fields(
        msg, {"header": {"frame_id": "rig"}, "poses": [{"position": {"x": 1}}, {"orientation": {"w": 0.5}}]}
    )
    assert msg.header.frame_id == "rig" and len(msg.poses) == 2
    assert msg.poses[0].position.x == 1.0 and isinstance(msg.poses[0].position.x, float)
    assert msg.poses[1].orientation.w == 0.5


def test_header_auto_and_time_now_are_left_to_the_returned_stamp_setters() -> None:
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PointStamped

    msg = PointStamped()
    (stamp,) = set_fields(msg, {"header": "auto", "point": {"x": 2.0}}, expand_header_auto=True)
    stamp(Time(sec=7, nanosec=5))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.point.x) == (7, 5, 2.0)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"dat": True}, "SetBool_Request has no field 'dat' (fields: data)"),
        ({"data": 3}, "field 'data' (bool): expected true or false, got 3"),
        ({"data": "yes"}, "field 'data' (bool): expected true or false"),
    ],
)
def test_set_fields_refuses_unknown_fields_and_wrong_types_naming_the_field(
    values: dict, message: str
) -> None:
    from std_srvs.srv import SetBool

    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        set_fields(SetBool.Request(), values)


def test_integer_fields_are_range_checked_and_float_lists_typed() -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import UInt8

    with pytest.raises(ValueError, match=r"field 'data' \(uint8\): 300 is outside 0..255"):
        set_fields(UInt8(), {"data": 300})
    with pytest.raises(ValueError, match=r"field 'position\[1\]' \(double\): expected a number"):
        set_fields(JointState(), {"position": [1.0, "x"]})


def test_yaml_values_must_be_a_mapping() -> None:
    assert parse_yaml_values("{speed: 0.05}") == {"speed": 0.05}
    assert parse_yaml_values("") == {}
    with pytest.raises(ValueError, match="expected a YAML mapping"):
        parse_yaml_values("[1, 2]")
    with pytest.raises(ValueError, match="not valid YAML"):
        parse_yaml_values("{a: [1, 2")


def test_interfaces_come_from_the_ament_index() -> None:
    assert "SheetState" in interfaces("msg")["mts_interfaces"]
    assert "SetTargetSpeed" in interfaces("srv")["mts_interfaces"]
    assert get_message("std_msgs/String").__name__ == "String"
    assert get_service("std_srvs/srv/Trigger").__name__ == "Trigger"
    with pytest.raises(InterfaceError, match="not an installed interface"):
        get_message("std_msgs/msg/Nope")
    with pytest.raises(InterfaceError, match="is not a message type"):
        get_message("std_srvs/srv/Trigger")


def test_interface_show_prints_the_definition_with_nested_types_indented_by_tabs() -> None:
    r = mts("interface", "show", "geometry_msgs/msg/PointStamped")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    i = lines.index("std_msgs/Header header")
    assert lines[i + 1 : i + 5] == [
        "\tbuiltin_interfaces/Time stamp",
        "\t\tint32 sec",
        "\t\tuint32 nanosec",
        "\tstring frame_id",
    ]
    assert lines[-4:] == ["Point point", "\tfloat64 x", "\tfloat64 y", "\tfloat64 z"]
    srv = mts("interface", "show", "std_srvs/srv/SetBool", "--no-comments").stdout
    assert srv == "bool data\n---\nbool success\nstring message\n"
    bad = mts("interface", "show", "std_msgs/msg/Nope")
    assert bad.returncode == 1 and "Traceback" not in bad.stderr


def test_interface_list_has_the_three_sections() -> None:
    out = mts("interface", "list").stdout.splitlines()
    assert out[0] == "Messages:" and "Services:" in out and "Actions:" in out
    assert "    mts_interfaces/msg/SheetState" in out and "    std_srvs/srv/Trigger" in out
    assert mts("interface", "list", "-s").stdout.splitlines()[0] == "Services:"


def _complete(line: str, tmp: Path) -> list[str]:
    out = tmp / "completions"
    env = {**os.environ, "_ARGCOMPLETE": "1", "COMP_LINE": line, "COMP_POINT": str(len(line)),
           "_ARGCOMPLETE_STDOUT_FILENAME": str(out)}  # fmt: skip
    subprocess.run([sys.executable, "-m", "mts_bringup.cli"], env=env, timeout=60, capture_output=True)
    return out.read_text().replace("\v", " ").split()


def test_tab_completion_completes_verbs_subcommands_options_and_types(tmp_path: Path) -> None:
    assert _complete("mts to", tmp_path) == ["topic"]
    assert set(_complete("mts param ", tmp_path)) >= {"list", "get", "set", "describe", "dump", "load"}
    assert _complete("mts topic echo --on", tmp_path) == ["--once"]
    assert _complete("mts interface show std_srvs/srv/Se", tmp_path) == ["std_srvs/srv/SetBool"]
