"""rosbag2 bag metadata: ``metadata.yaml`` (version 9, as Jazzy writes it) and QoS profiles.

Version 9 (ROS 2 Jazzy) differs from 8 in two ways that matter here: in ``metadata.yaml``
``offered_qos_profiles`` is a YAML sequence of maps (not a string holding YAML), and QoS
policies are names (``keep_last``, ``reliable``, ``volatile``, ``automatic``) instead of the
rmw enum integers. The MCAP channel metadata keeps the profiles as a YAML string, with names.
Readers here accept every version from 4 to 9 (integer or name policies, string or list).

The YAML is emitted in the block style yaml-cpp produces (``YAML::Dump``), so the files look
like the ones rosbag2 writes; any YAML parser reads them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import yaml

METADATA_VERSION = 9
INFINITE_SEC = 9223372036
INFINITE_NSEC = 854775807

# rmw enum integers (metadata versions < 9) <-> names (version 9).
HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
LIVELINESS = {
    0: "system_default",
    1: "automatic",
    2: "manual_by_node",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}
_POLICIES = {
    "history": HISTORY,
    "reliability": RELIABILITY,
    "durability": DURABILITY,
    "liveliness": LIVELINESS,
}


def default_qos() -> dict[str, Any]:
    """A QoS profile as a plain dict (policy names; durations as {sec, nsec})."""
    inf = {"sec": INFINITE_SEC, "nsec": INFINITE_NSEC}
    return {
        "history": "keep_last",
        "depth": 10,
        "reliability": "reliable",
        "durability": "volatile",
        "deadline": dict(inf),
        "lifespan": dict(inf),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(inf),
        "avoid_ros_namespace_conventions": False,
    }


def normalize_qos(p: dict[str, Any]) -> dict[str, Any]:
    """Any version's profile -> names, all keys present (missing ones from default_qos)."""
    out = default_qos()
    for k, v in p.items():
        if k in _POLICIES and isinstance(v, int) and not isinstance(v, bool):
            out[k] = _POLICIES[k].get(v, "unknown")
        elif k in out:
            out[k] = v
    return out


def parse_qos_profiles(value: Any) -> list[dict[str, Any]]:
    """offered_qos_profiles as found in metadata.yaml or channel metadata -> list of dicts."""
    if value is None or value == "":
        return []
    if isinstance(value, str):
        value = yaml.safe_load(value)
        if value is None:
            return []
    if not isinstance(value, list):
        raise ValueError(f"offered_qos_profiles must be a list, got {type(value).__name__}")
    return [normalize_qos(p) for p in value if isinstance(p, dict)]


# --- yaml-cpp style emitter -----------------------------------------------------------------
_PLAIN = re.compile(r"^[A-Za-z_/][A-Za-z0-9_./\-]*$")
_RESERVED = {"true", "false", "yes", "no", "on", "off", "null", "~", "y", "n"}


def _scalar(v: Any) -> str:
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    s = str(v)
    if _PLAIN.match(s) and s.lower() not in _RESERVED:
        return s
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _emit(v: Any, indent: int, lines: list[str]) -> None:
    pad = " " * indent
    if isinstance(v, dict):
        for k, x in v.items():
            if isinstance(x, dict) and x:
                lines.append(f"{pad}{k}:")
                _emit(x, indent + 2, lines)
            elif isinstance(x, list) and x:
                lines.append(f"{pad}{k}:")
                _emit(x, indent + 2, lines)
            elif isinstance(x, list):
                lines.append(f"{pad}{k}:")
                lines.append(f"{pad}  []")
            elif isinstance(x, dict):
                lines.append(f"{pad}{k}: ~")
            else:
                lines.append(f"{pad}{k}: {_scalar(x)}")
    elif isinstance(v, list):
        for x in v:
            if isinstance(x, (dict, list)) and x:
                sub: list[str] = []
                _emit(x, indent + 2, sub)
                first = sub[0][indent + 2 :]
                lines.append(f"{pad}- {first}")
                lines.extend(sub[1:])
            else:
                lines.append(f"{pad}- {_scalar(x)}")
    else:
        lines.append(pad + _scalar(v))


def dump_yaml(v: Any) -> str:
    """Block-style YAML as yaml-cpp's YAML::Dump writes it (no trailing newline)."""
    lines: list[str] = []
    _emit(v, 0, lines)
    return "\n".join(lines)


def qos_profiles_yaml(profiles: list[dict[str, Any]]) -> str:
    """The channel-metadata string ``offered_qos_profiles`` (rosbag2 serialize_rclcpp_qos_vector)."""
    if not profiles:
        return ""
    return dump_yaml([normalize_qos(p) for p in profiles])


# --- bag metadata ---------------------------------------------------------------------------
@dataclass
class TopicInfo:
    """One topic of a bag: what `ros2 bag info` lists."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0


@dataclass
class FileInfo:
    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass
class BagMetadata:
    """The content of metadata.yaml (rosbag2_bagfile_information)."""

    version: int = METADATA_VERSION
    storage_identifier: str = "mcap"
    duration_ns: int = 0
    starting_time_ns: int = 0
    message_count: int = 0
    topics: list[TopicInfo] = field(default_factory=list)
    compression_format: str = ""
    compression_mode: str = ""
    relative_file_paths: list[str] = field(default_factory=list)
    files: list[FileInfo] = field(default_factory=list)
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The BagMetadata node as rosbag2 encodes it (version 9)."""
        return {
            "version": METADATA_VERSION,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration_ns},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time_ns},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": [normalize_qos(p) for p in t.offered_qos_profiles],
                        "type_description_hash": t.type_description_hash,
                    },
                    "message_count": t.message_count,
                }
                for t in self.topics
            ],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": list(self.relative_file_paths),
            "files": [
                {
                    "path": f.path,
                    "starting_time": {"nanoseconds_since_epoch": f.starting_time_ns},
                    "duration": {"nanoseconds": f.duration_ns},
                    "message_count": f.message_count,
                }
                for f in self.files
            ],
            "custom_data": dict(self.custom_data) if self.custom_data else None,
            "ros_distro": self.ros_distro,
        }

    def serialized(self) -> str:
        """The ``serialized_metadata`` string of the MCAP ``rosbag2`` metadata record."""
        return dump_yaml(self.to_dict())

    def to_yaml(self) -> str:
        """The metadata.yaml file content."""
        return dump_yaml({"rosbag2_bagfile_information": self.to_dict()}) + "\n"

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "metadata") -> BagMetadata:
        """Parse any metadata version 1..9; raises ValueError naming the missing field."""
        if "rosbag2_bagfile_information" in d:
            d = d["rosbag2_bagfile_information"]
        try:
            version = int(d["version"])
            topics = []
            for entry in d.get("topics_with_message_count") or []:
                tm = entry["topic_metadata"]
                topics.append(
                    TopicInfo(
                        name=str(tm["name"]),
                        type=str(tm["type"]),
                        serialization_format=str(tm.get("serialization_format", "cdr")),
                        offered_qos_profiles=parse_qos_profiles(tm.get("offered_qos_profiles")),
                        type_description_hash=str(tm.get("type_description_hash") or ""),
                        message_count=int(entry.get("message_count", 0)),
                    )
                )
            files = [
                FileInfo(
                    path=str(f["path"]),
                    starting_time_ns=int(f["starting_time"]["nanoseconds_since_epoch"]),
                    duration_ns=int(f["duration"]["nanoseconds"]),
                    message_count=int(f["message_count"]),
                )
                for f in d.get("files") or []
            ]
            return cls(
                version=version,
                storage_identifier=str(d.get("storage_identifier", "")),
                duration_ns=int(d["duration"]["nanoseconds"]),
                starting_time_ns=int(d["starting_time"]["nanoseconds_since_epoch"]),
                message_count=int(d["message_count"]),
                topics=topics,
                compression_format=str(d.get("compression_format") or ""),
                compression_mode=str(d.get("compression_mode") or ""),
                relative_file_paths=[str(p) for p in d.get("relative_file_paths") or []],
                files=files,
                custom_data={str(k): str(v) for k, v in (d.get("custom_data") or {}).items()},
                ros_distro=str(d.get("ros_distro") or ""),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{source}: missing or invalid field {e}") from e

    @classmethod
    def from_yaml(cls, text: str, source: str = "metadata.yaml") -> BagMetadata:
        try:
            d = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ValueError(f"{source}: not valid YAML: {e}") from e
        if not isinstance(d, dict):
            raise ValueError(f"{source}: expected a mapping at the top level")
        return cls.from_dict(d, source)
