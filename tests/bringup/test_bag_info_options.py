"""`mts bag info -t` and `-v` as `ros2 bag info` (ros2bag/verb/info.py, rosbag2_py's
format_bag_metadata.cpp and format_service_info.cpp on Jazzy), topics in rosbag2's order."""

from __future__ import annotations

from pathlib import Path

from tests.graph import SAMPLE_BAGS, mts

T0 = 1_700_000_000_000_000_000  # ns
EVENT = "/rig/stepper_driver/emergency_stop/_service_event"


def _bag_with_a_service(path: Path) -> Path:
    """Topics added /z, the service's events, /a (not name order); the service called twice
    by one client, both calls' events recorded on both sides, a third call's request only."""
    from mts_core.bag.writer import BagWriter
    from rclpy.serialization import serialize_message
    from service_msgs.msg import ServiceEventInfo as Info
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    w = BagWriter(path)
    w.add_topic("/z", "std_msgs/msg/String")
    w.add_topic(EVENT, "std_srvs/srv/Trigger_Event")
    w.add_topic("/a", "std_msgs/msg/String")
    t = T0
    events = [(Info.REQUEST_SENT, 1), (Info.REQUEST_RECEIVED, 1), (Info.RESPONSE_SENT, 1),
              (Info.RESPONSE_RECEIVED, 1), (Info.REQUEST_SENT, 2), (Info.RESPONSE_RECEIVED, 2),
              (Info.REQUEST_SENT, 3)]  # fmt: skip
    for kind, seq in events:
        ev = Trigger.Event()
        ev.info.event_type, ev.info.sequence_number, ev.info.client_gid = kind, seq, [7] * 16
        if kind in (Info.RESPONSE_SENT, Info.RESPONSE_RECEIVED):
            ev.response = [Trigger.Response(success=True, message="latched")]
        t += 1000
        w.write(EVENT, t, t, serialize_message(ev))
    for i in range(3):
        t += 1000
        w.write("/z", t, t, serialize_message(String(data=f"z{i}")))
        w.write("/a", t + 1, t + 1, serialize_message(String(data=f"a{i}")))
    w.close()
    return path


def test_bag_info_t_lists_the_topic_names_in_rosbag2s_order_without_services(tmp_path: Path) -> None:
    r = mts("bag", "info", "-t", str(SAMPLE_BAGS / "talker"))
    assert r.returncode == 0, r.stderr
    # metadata.yaml's order, as rosbag2 reads it (not sorted by name)
    assert r.stdout.splitlines() == ["/topic", "/rosout", "/parameter_events"]
    bag = _bag_with_a_service(tmp_path / "bag")
    assert mts("bag", "info", "--topic-name", str(bag)).stdout.splitlines() == ["/z", "/a"]


def test_bag_info_counts_services_apart_and_v_gives_requests_and_responses(tmp_path: Path) -> None:
    bag = _bag_with_a_service(tmp_path / "bag")
    text = mts("bag", "info", str(bag)).stdout
    lines = text.splitlines()
    assert "Messages:          6" in lines  # the 7 service events are not messages to rosbag2
    i = next(n for n, line in enumerate(lines) if line.startswith("Topic information: "))
    assert lines[i].startswith("Topic information: Topic: /z |") and lines[i + 1].startswith(
        f"{'':19}Topic: /a |"
    )
    assert "Service:           1" in lines
    assert lines[-1] == (
        "Service information: Service: /rig/stepper_driver/emergency_stop | Type: std_srvs/srv/Trigger | "
        "Event Count: 7 | Serialization Format: cdr"
    )
    v = mts("bag", "info", "-v", str(bag))
    assert v.returncode == 0, v.stderr
    # requests 1, 2, 3 and responses 1, 2 of one client: each counted once, sent or received
    assert v.stdout.splitlines()[-1] == (
        "Service information: Service: /rig/stepper_driver/emergency_stop | Type: std_srvs/srv/Trigger | "
        "Request Count: 3 | Response Count: 2 | Serialization Format: cdr"
    )
    both = mts("bag", "info", "-t", "-v", str(bag))
    assert both.stdout.startswith("Warning! You have set both the '-t' and '-v' parameters.")
    assert both.stdout.splitlines()[1:] == v.stdout.splitlines()
