"""One pass over a bag gives the run: series, the controller's name, and whether the lockstep
plant stalled (a stalled run is not the deterministic run its seed names, and says so)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from mts_core.analysis.series import load_run
from mts_core.bag.writer import BagWriter


@pytest.fixture(scope="module")
def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _diagnostics(ts: Any, name: str, stalls: str) -> bytes:
    t = ts.types
    status = t["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name=name, message="ok", hardware_id="sim",
        values=[t["diagnostic_msgs/msg/KeyValue"](key="lockstep_stalls", value=stalls)],
    )  # fmt: skip
    stamp = t["builtin_interfaces/msg/Time"](sec=1, nanosec=0)
    header = t["std_msgs/msg/Header"](stamp=stamp, frame_id="")
    msg = t["diagnostic_msgs/msg/DiagnosticArray"](header=header, status=[status])
    return bytes(ts.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray"))


def _bag(path: Path, ts: Any, reports: list[tuple[str, str]]) -> Path:
    with BagWriter(path) as w:
        w.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for i, (name, stalls) in enumerate(reports):
            t = 1_000_000_000 + i * 1_000_000
            w.write("/diagnostics", t, t, _diagnostics(ts, name, stalls))
    return path


def test_the_plants_last_stall_count_comes_with_the_run(tmp_path: Path, typestore: Any) -> None:
    bag = _bag(tmp_path / "bag", typestore, [("/rig/sim_plant", "0"), ("/rig/stepper_driver", "9"),
                                             ("/rig/sim_plant", "3")])  # fmt: skip
    assert load_run(bag).lockstep_stalls == 3


def test_a_bag_without_the_plants_diagnostics_says_nothing_of_stalls(tmp_path: Path, typestore: Any) -> None:
    bag = _bag(tmp_path / "bag", typestore, [("/rig/stepper_driver", "1")])
    assert load_run(bag).lockstep_stalls is None
