"""A rosbag2 bag directory writer: metadata.yaml (version 9) plus one or more .mcap files,
each written through the ``mcap`` library (mcap_writer.McapWriter).

What it writes is what ``ros2 bag record -s mcap`` (rosbag2_storage_mcap, Jazzy) writes:
``<dir>/<name>_<n>.mcap`` files (``name`` = the directory's name, ``n`` from 0 per split),
profile ``ros2``, one ``ros2msg`` schema per type with the complete definition, one channel
per topic with ``offered_qos_profiles`` and ``topic_type_hash`` metadata, a ``rosbag2``
Metadata record at the start of each file and again at its end, chunks with message
indexes, the summary; and ``metadata.yaml`` when the bag is closed.

Times are integer nanoseconds: ``log_time`` the receive time, ``publish_time`` the source
timestamp. Not thread-safe: one thread (the recorder's writer thread) owns a BagWriter.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mts_core.bag.mcap_writer import COMPRESSIONS, McapWriter
from mts_core.bag.metadata import BagMetadata, FileInfo, TopicInfo, qos_profiles_yaml
from mts_core.bag.schema import message_definition, type_description_hash

LIBRARY = "mts_core.bag (rosbag2_storage_mcap layout) through the mcap library"
MIN_SPLIT_SIZE = 1024  # bytes, as rosbag2_storage_mcap's get_minimum_split_file_size


@dataclass
class _Topic:
    info: TopicInfo
    encoding: str
    definition: str


@dataclass
class _File:
    path: Path
    writer: McapWriter
    start_ns: int = -1
    end_ns: int = 0
    count: int = 0
    opened_at: float = field(default_factory=time.monotonic)
    schemas: dict[str, int] = field(default_factory=dict)  # type name -> schema id in this file
    channels: dict[str, int] = field(default_factory=dict)  # topic -> channel id in this file


class BagWriter:
    """Writes one rosbag2 bag directory.

    ``compression``: MCAP chunk compression, none | zstd | lz4. ``max_bag_size`` (bytes) and
    ``max_bag_duration`` (s, of log time) split to a new file; 0 means never.
    ``flush_interval`` (s): an open chunk is closed and flushed at most this long after its
    first record (the crash-loss bound); ``chunk_size`` (bytes) closes it earlier.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        compression: str = "none",
        max_bag_size: int = 0,
        max_bag_duration: float = 0.0,
        flush_interval: float = 0.5,
        chunk_size: int = 768 * 1024,
        custom_data: dict[str, str] | None = None,
        ros_distro: str | None = None,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r} is not one of {', '.join(COMPRESSIONS)}")
        if max_bag_size < 0 or (0 < max_bag_size < MIN_SPLIT_SIZE):
            raise ValueError(
                f"max_bag_size {max_bag_size} B must be 0 (no split) or at least {MIN_SPLIT_SIZE} B"
            )
        if max_bag_duration < 0:
            raise ValueError(f"max_bag_duration {max_bag_duration} s must be 0 (no split) or positive")
        if flush_interval < 0:
            raise ValueError(f"flush_interval {flush_interval} s must be >= 0")
        self.directory = Path(directory)
        if self.directory.exists():
            raise FileExistsError(f"bag directory {self.directory} already exists; will not overwrite it")
        self.directory.mkdir(parents=True)
        self.name = self.directory.name
        self.compression = compression
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(max_bag_duration * 1e9)
        self.flush_interval = flush_interval
        self.chunk_size = chunk_size
        self.metadata = BagMetadata(
            custom_data=dict(custom_data or {}),
            ros_distro=ros_distro
            if ros_distro is not None
            else os.environ.get("ROS_DISTRO", "jazzy") or "jazzy",
        )
        self._topics: dict[str, _Topic] = {}
        self._files: list[FileInfo] = []
        self._file: _File | None = None
        self._closed = False
        self._open_file()

    # -- files ---------------------------------------------------------------------------
    def _open_file(self) -> None:
        index = len(self._files)
        path = self.directory / f"{self.name}_{index}.mcap"
        w = McapWriter(str(path), self.compression, self.chunk_size, self.flush_interval, LIBRARY)
        self._file = _File(path=path, writer=w)
        w.add_metadata("rosbag2", {"serialized_metadata": self._snapshot(initial=True).serialized()})
        for topic in self._topics.values():
            self._register(topic)

    def _file_info(self, f: _File) -> FileInfo:
        start = f.start_ns if f.start_ns >= 0 else 0
        return FileInfo(f.path.name, start, max(0, f.end_ns - start), f.count)

    def _snapshot(self, initial: bool = False) -> BagMetadata:
        m = self.metadata
        files = list(self._files)
        if self._file is not None:
            if initial:
                files.append(FileInfo(self._file.path.name, 2**63 - 1, 0, 0))
            else:
                files.append(self._file_info(self._file))
        m.files = files
        m.relative_file_paths = [f.path for f in files]
        m.topics = [t.info for t in self._topics.values()]
        m.message_count = sum(t.info.message_count for t in self._topics.values())
        starts = [f.starting_time_ns for f in files if f.message_count > 0]
        ends = [f.starting_time_ns + f.duration_ns for f in files if f.message_count > 0]
        m.starting_time_ns = min(starts) if starts else (2**63 - 1 if initial else 0)
        m.duration_ns = (max(ends) - m.starting_time_ns) if starts else 0
        return m

    def _close_file(self) -> None:
        f = self._file
        assert f is not None
        f.writer.add_metadata("rosbag2", {"serialized_metadata": self._snapshot().serialized()})
        f.writer.finish()
        self._files.append(self._file_info(f))
        self._file = None

    def split(self) -> None:
        """Close the current file and continue in the next ``<name>_<n>.mcap``."""
        self._close_file()
        self._open_file()

    # -- topics and messages ----------------------------------------------------------------
    def _register(self, topic: _Topic) -> None:
        f = self._file
        assert f is not None
        t = topic.info
        sid = f.schemas.get(t.type)
        if sid is None:
            sid = f.schemas[t.type] = f.writer.add_schema(
                t.type, topic.encoding, topic.definition.encode("utf-8")
            )
        f.channels[t.name] = f.writer.add_channel(
            sid,
            t.name,
            t.serialization_format,
            {
                "offered_qos_profiles": qos_profiles_yaml(t.offered_qos_profiles),
                "topic_type_hash": t.type_description_hash,
            },
        )

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: list[dict[str, Any]] | None = None,
        type_hash: str | None = None,
        serialization_format: str = "cdr",
        definition: tuple[str, str] | None = None,
    ) -> int:
        """Register a topic (idempotent); returns its channel id in the current file.

        The schema text and hash come from the installed interface files unless given.
        """
        assert self._file is not None
        if name in self._topics:
            return self._file.channels[name]
        encoding, text = definition if definition is not None else message_definition(type_name)
        info = TopicInfo(
            name=name,
            type=type_name,
            serialization_format=serialization_format,
            offered_qos_profiles=list(offered_qos_profiles or []),
            type_description_hash=type_hash if type_hash is not None else type_description_hash(type_name),
        )
        topic = _Topic(info=info, encoding=encoding, definition=text)
        self._topics[name] = topic
        self._register(topic)
        return self._file.channels[name]

    def write(
        self, topic: str, log_time_ns: int, publish_time_ns: int, data: bytes, sequence: int = 0
    ) -> None:
        """Append one serialized message (the topic must have been added)."""
        t = self._topics.get(topic)
        if t is None:
            raise KeyError(f"topic {topic!r} was not added to the bag before its first message")
        f = self._file
        assert f is not None
        if f.count and (
            (self.max_bag_size and f.writer.size >= self.max_bag_size)
            or (self.max_bag_duration_ns and log_time_ns - f.start_ns > self.max_bag_duration_ns)
        ):
            self.split()
            f = self._file
            assert f is not None
        f.writer.add_message(f.channels[topic], log_time_ns, publish_time_ns, data, sequence)
        if f.start_ns < 0 or log_time_ns < f.start_ns:
            f.start_ns = log_time_ns
        if log_time_ns > f.end_ns:
            f.end_ns = log_time_ns
        f.count += 1
        t.info.message_count += 1

    def tick(self) -> None:
        """Close the open chunk if it is older than flush_interval (call when idle)."""
        if self._file is not None:
            self._file.writer.tick()

    @property
    def files(self) -> list[Path]:
        paths = [self.directory / f.path for f in self._files]
        if self._file is not None:
            paths.append(self._file.path)
        return paths

    @property
    def message_count(self) -> int:
        return sum(t.info.message_count for t in self._topics.values())

    @property
    def messages_on_disk(self) -> int:
        """Messages in files and chunks already written whole: what recovery reads back if
        the bag is never closed."""
        open_file = self._file.writer.flushed_count if self._file is not None else 0
        return sum(f.message_count for f in self._files) + open_file

    def abandon(self) -> None:
        """Give the bag up after a write failed (disk full, I/O error): the open file is
        closed as it stands, no summary and no metadata.yaml are attempted, and the bag
        stays recoverable (``mts bag recover``) up to its last whole chunk."""
        if self._file is not None:
            self._file.writer.abandon()
            self._file = None
        self._closed = True

    def close(self) -> BagMetadata:
        """Finish the last file and write metadata.yaml; returns the bag's metadata."""
        if self._closed:
            return self.metadata
        self._close_file()
        m = self._snapshot()
        (self.directory / "metadata.yaml").write_text(m.to_yaml(), encoding="utf-8")
        self._closed = True
        return m

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
