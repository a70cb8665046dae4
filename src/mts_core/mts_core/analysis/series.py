"""Time series of a run, read from its rosbag2 MCAP bag (simulated or from the rig).

Messages are decoded with the ros2msg schemas stored in the file itself (mcap_ros2), so no
ROS installation is needed to analyse a bag. Times are the messages' header stamps (the
sample instant; sim time in lockstep), in seconds.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

TOPICS = {
    "sheet": "sheet/state",
    "slip": "sheet/slip",
    "rollers": "rollers/surface_speeds",
    "command": "feed/speed_command",
    "controller": "controller/state",
    "truth": "sim/truth",
    "force": "nip/force",
}


def iter_decoded(bag: Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, Any, int]]:
    """(topic, decoded message, log_time ns) for every message, in log-time order."""
    from mts_core.bag.reader import decode_messages

    for topic, _msgtype, log_t, _pub_t, msg in decode_messages(bag, topics):
        yield topic, msg, log_t


def _stamp(msg: Any) -> float:
    s = msg.header.stamp
    return float(s.sec) + 1e-9 * float(s.nanosec)


@dataclass
class Series:
    """Columns of one topic: ``t`` (s) and one array per field read."""

    t: NDArray[np.float64]
    cols: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        return self.cols[name]

    def __len__(self) -> int:
        return int(self.t.size)


FIELDS: dict[str, list[str]] = {
    "sheet": ["position", "velocity", "acceleration", "skew", "sheet_present", "quality", "extrapolated"],
    "slip": ["roller_speed", "sheet_speed", "slip", "slip_percent", "valid"],
    "rollers": ["driving", "driven"],
    "command": ["speed"],
    "controller": ["target_speed", "feedforward", "trim", "command", "error", "stale_input", "saturated"],
    "truth": [
        "sheet_position",
        "sheet_velocity",
        "driving_roller_speed",
        "driven_roller_speed",
        "slip",
        "slip_percent",
        "normal_force",
        "sheet_in_nip",
    ],
    "force": ["normal_force"],
}
# fields that are not top-level attributes of the message
_NESTED: dict[str, Any] = {"force": lambda m: [float(m.wrench.force.z)]}


@dataclass
class Run:
    """Everything a report needs from one bag; missing topics give empty series."""

    series: dict[str, Series]
    namespace: str
    controller: str = "unknown"  # the law named by the first controller/state
    # lockstep steps the plant took without the loop's answer (its last /diagnostics report;
    # None: the bag holds none). A run with stalls is not the deterministic run it claims.
    lockstep_stalls: int | None = None
    # the estimator's check of its line table against the sheets of the run (its last
    # /diagnostics report of ``line_table_run``; None: the bag holds none)
    line_table: str | None = None

    def __getitem__(self, key: str) -> Series:
        return self.series[key]

    def has(self, key: str) -> bool:
        return key in self.series and len(self.series[key]) > 0

    def until(self, t_end: float) -> Run:
        """The run up to ``t_end`` (s, stamps): what a run cut at a fixed simulated time
        reports, whenever the recording itself stopped after it."""
        cut = {}
        for k, ser in self.series.items():
            keep = ser.t <= t_end + 1e-9
            cut[k] = Series(ser.t[keep], {c: v[keep] for c, v in ser.cols.items()})
        return Run(cut, self.namespace, self.controller, self.lockstep_stalls, self.line_table)


def load_run(bag: Path, namespace: str | None = None) -> Run:
    """Read the rig topics of a bag in one pass. The namespace is found from the topics when
    not given (the first ``/<ns>/sheet/state``)."""
    rows: dict[str, list[tuple[float, list[float]]]] = {k: [] for k in FIELDS}
    controller = ""
    stalls: int | None = None
    line_table: str | None = None
    ns = namespace
    by_topic: dict[str, str] = {}
    for topic, msg, _log in iter_decoded(bag):
        if topic == "/diagnostics":
            for st in msg.status:
                if st.name.endswith("/sim_plant") and (ns is None or st.name == f"{ns}/sim_plant"):
                    value = next((kv.value for kv in st.values if kv.key == "lockstep_stalls"), None)
                    if value is not None and value.isdigit():
                        stalls = int(value)
                elif st.name.endswith("/line_velocity_estimator") and (
                    ns is None or st.name == f"{ns}/line_velocity_estimator"
                ):
                    # every sheet's verdict (a mismatch stays), else this sheet's (older nodes)
                    kvs = {kv.key: kv.value for kv in st.values}
                    line_table = kvs.get("line_table_run", kvs.get("line_table", line_table))
            continue
        if ns is None:
            for _key, rel in TOPICS.items():
                if topic.endswith("/" + rel):
                    ns = topic[: -len(rel) - 1]
                    break
            if ns is None:
                continue
        if not by_topic:
            by_topic = {f"{ns}/{rel}": key for key, rel in TOPICS.items()}
        key = by_topic.get(topic)
        if key is None or key not in FIELDS:
            continue
        if key == "controller" and not controller:
            controller = str(getattr(msg, "controller", "") or "")
        nested = _NESTED.get(key)
        try:
            values = nested(msg) if nested else [float(getattr(msg, f)) for f in FIELDS[key]]
            rows[key].append((_stamp(msg), values))
        except (AttributeError, TypeError, ValueError):
            continue
    series: dict[str, Series] = {}
    for key, data in rows.items():
        data.sort(key=lambda r: r[0])
        t = np.array([r[0] for r in data], dtype=float)
        vals = np.array([r[1] for r in data], dtype=float).reshape(len(data), len(FIELDS[key]))
        series[key] = Series(t=t, cols={f: vals[:, i] for i, f in enumerate(FIELDS[key])})
    return Run(series=series, namespace=ns or "", controller=controller or "unknown", lockstep_stalls=stalls,
               line_table=line_table)  # fmt: skip
