"""``mts bag info``: the report ``ros2 bag info`` prints, from a bag's MCAP summaries."""

from __future__ import annotations

import os
import time
from typing import Any

from mts_core.bag.reader import BagInfo, open_bag


def _size(n: int) -> str:
    units = ["B", "KiB", "MiB", "GiB", "TiB"]
    v = float(n)
    for u in units:
        if v < 1024 or u == units[-1]:
            return f"{v:.0f} {u}" if u == "B" else f"{v:.1f} {u}"
        v /= 1024
    return f"{n} B"


def _stamp(ns: int) -> str:
    sec, nsec = divmod(ns, 1_000_000_000)
    human = time.strftime("%b %e %Y %H:%M:%S", time.localtime(sec))
    return f"{human}.{nsec:09d} ({sec}.{nsec:09d})"


SERVICE_EVENT_SUFFIX = "/_service_event"


def is_service_event(name: str, type_name: str) -> bool:
    """A service's event topic, as rosbag2_cpp's is_service_event_topic tells it: the name
    ends in /_service_event and the type is a pkg/srv/Name_Event."""
    return name.endswith(SERVICE_EVENT_SUFFIX) and "/srv/" in type_name and type_name.endswith("_Event")


def topic_names(info: BagInfo) -> list[str]:
    """``ros2 bag info -t``: the names of the topics that are not service events, in order."""
    return [t.name for t in info.topics if not is_service_event(t.name, t.type)]


def format_info(info: BagInfo, service_counts: dict[str, tuple[int, int]] | None = None) -> str:
    """The ros2 bag info layout (rosbag2_py format_bag_metadata.cpp): files, size, storage,
    distro, times, the count of messages that are not service events, topics in
    ``info.topics``' order, then the services with their event counts; with
    ``service_counts`` (service event topic -> (requests, responses), ``-v``) each service
    with its request and response counts instead (format_service_info.cpp)."""
    pad = 19
    topics = [t for t in info.topics if not is_service_event(t.name, t.type)]
    services = [t for t in info.topics if is_service_event(t.name, t.type)]
    lines = [
        f"{'Files:':<{pad}}" + f"\n{'':<{pad}}".join(str(f.name) for f in info.files),
        f"{'Bag size:':<{pad}}{_size(info.size_bytes)}",
        f"{'Storage id:':<{pad}}{info.storage_identifier}",
        f"{'ROS Distro:':<{pad}}{info.ros_distro or 'unknown'}",
        f"{'Duration:':<{pad}}{info.duration_ns / 1e9:.9f}s",
        f"{'Start:':<{pad}}{_stamp(info.starting_time_ns)}",
        f"{'End:':<{pad}}{_stamp(info.end_time_ns)}",
        f"{'Messages:':<{pad}}{info.message_count - sum(t.message_count for t in services)}",
    ]
    if info.compression:
        lines.append(f"{'Chunk compression:':<{pad}}{info.compression}")
    rows = [
        f"Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | Serialization Format: {t.serialization_format}"
        for t in topics
    ]
    lines.append(f"{'Topic information:':<{pad}}" + f"\n{'':<{pad}}".join(rows))
    lines.append(f"{'Service:':<{pad}}{len(services)}")
    label = "Service information: "
    srows = []
    for t in services:
        name, type_name = t.name[: -len(SERVICE_EVENT_SUFFIX)], t.type[: -len("_Event")]
        if service_counts is None:
            counts = f"Event Count: {t.message_count}"
        else:
            requests, responses = service_counts.get(t.name, (0, 0))
            counts = f"Request Count: {requests} | Response Count: {responses}"
        srows.append(
            f"Service: {name} | Type: {type_name} | {counts} | Serialization Format: {t.serialization_format}"
        )
    lines.append(label + f"\n{'':<{len(label)}}".join(srows))
    return "\n".join(lines)


def info_dict(info: BagInfo) -> dict[str, Any]:
    """The info report as plain data (for JSON): times in ns, sizes in bytes."""
    return {
        "path": str(info.path),
        "files": [str(f) for f in info.files],
        "size_bytes": info.size_bytes,
        "storage_identifier": info.storage_identifier,
        "ros_distro": info.ros_distro,
        "starting_time_ns": info.starting_time_ns,
        "duration_ns": info.duration_ns,
        "end_time_ns": info.end_time_ns,
        "message_count": info.message_count,
        "compression": info.compression,
        "topics": [
            {
                "name": t.name,
                "type": t.type,
                "message_count": t.message_count,
                "serialization_format": t.serialization_format,
                "offered_qos_profiles": t.offered_qos_profiles,
                "type_description_hash": t.type_description_hash,
            }
            for t in info.topics
        ],
    }


def bag_info(path: str | os.PathLike[str]) -> str:
    """The info report of a bag directory or .mcap file, topics in rosbag2's order (raises
    BagError when unreadable)."""
    return format_info(open_bag(path).info(order="rosbag2"))
