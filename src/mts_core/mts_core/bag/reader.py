"""Reading rosbag2 MCAP bags: a bag directory (any metadata version), or a bare .mcap file.

``read_messages(bag, topics=None)`` yields ``(topic, msgtype, log_time_ns, publish_time_ns,
raw_cdr)`` in log-time order across all of a bag's files; ``decode_messages`` does the same
with the CDR decoded (mcap_ros2, from the schema stored in the bag, no ROS needed).
``open_bag(bag).info()`` gives what ``ros2 bag info`` shows, read from the MCAP summaries
(as rosbag2_storage_mcap does), so a bag without metadata.yaml reads the same.

Every failure to read (missing path, not MCAP, truncated, corrupt chunk) raises BagError
with the file named and what to do; nothing here lets a parser traceback through.
"""

from __future__ import annotations

import heapq
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mts_core.bag.mcap_scan import MAGIC
from mts_core.bag.metadata import BagMetadata, TopicInfo, parse_qos_profiles
from mts_core.bag.schema import normalize_type

RawMessage = tuple[str, str, int, int, bytes]


class BagError(Exception):
    """A bag cannot be read; the message names the file and the remedy."""


def bag_files(path: str | os.PathLike[str]) -> tuple[list[Path], BagMetadata | None]:
    """The .mcap files of a bag (directory or file) and its metadata.yaml if there is one."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag (directory or .mcap file)")
    if p.is_file():
        return [p], None
    meta_path = p / "metadata.yaml"
    meta: BagMetadata | None = None
    if meta_path.is_file():
        try:
            meta = BagMetadata.from_yaml(meta_path.read_text(encoding="utf-8"), str(meta_path))
        except ValueError as e:
            raise BagError(f"{e} (`mts bag recover {p}` rebuilds it from the .mcap files)") from e
        if meta.storage_identifier not in ("mcap", ""):
            raise BagError(f"{p}: storage {meta.storage_identifier!r} is not supported (only mcap)")
        files = [p / rel for rel in meta.relative_file_paths]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{p}: metadata.yaml lists files that do not exist: {', '.join(missing)}")
        if files:
            return files, meta
    files = sorted(p.glob("*.mcap"))
    if not files:
        raise BagError(f"{p}: no .mcap files in this directory")
    return files, meta


def check_mcap_file(path: Path) -> None:
    """Raise BagError unless the file starts and ends with the MCAP magic (is complete)."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise BagError(f"{path}: not an MCAP file (no MCAP magic at the start)")
        if size < 2 * len(MAGIC) + 29:
            raise BagError(f"{path}: truncated ({size} bytes, no footer); `mts bag recover` rebuilds it")
        f.seek(size - len(MAGIC))
        tail = f.read(len(MAGIC))
    if tail != MAGIC:
        raise BagError(
            f"{path}: truncated or still being written (no MCAP footer, {size} bytes); "
            f"`mts bag recover {path.parent if path.parent.name else path}` rebuilds a complete bag"
        )


@dataclass
class BagInfo:
    """What ``ros2 bag info`` shows about a bag."""

    path: Path
    files: list[Path]
    size_bytes: int
    storage_identifier: str
    ros_distro: str
    starting_time_ns: int
    duration_ns: int
    message_count: int
    topics: list[TopicInfo] = field(default_factory=list)
    compression: str = ""
    metadata_version: int | None = None

    @property
    def end_time_ns(self) -> int:
        return self.starting_time_ns + self.duration_ns


def _wrap(path: Path, e: Exception) -> BagError:
    return BagError(f"{path}: corrupt MCAP data ({type(e).__name__}: {e}); `mts bag recover` may salvage it")


class Bag:
    """An opened bag: files checked, summaries read."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.files, self.metadata = bag_files(self.path)
        for f in self.files:
            check_mcap_file(f)
        self._summaries: list[Any] = []
        self.rosbag2_records: list[str] = []  # serialized_metadata of the files' rosbag2 records
        from mcap.reader import make_reader

        for f in self.files:
            try:
                with open(f, "rb") as fh:
                    reader = make_reader(fh)
                    summary = reader.get_summary()
                    if summary is not None and summary.metadata_indexes:
                        for rec in reader.iter_metadata():
                            if rec.name == "rosbag2" and "serialized_metadata" in rec.metadata:
                                self.rosbag2_records.append(rec.metadata["serialized_metadata"])
            except Exception as e:
                raise _wrap(f, e) from e
            if summary is None:
                raise BagError(f"{f}: has no summary section; `mts bag recover` rebuilds an indexed bag")
            self._summaries.append(summary)

    def info(self, order: str = "name") -> BagInfo:
        """The bag's summary; ``topics`` sorted by name, or with ``order="rosbag2"`` in the
        order ``ros2 bag info`` lists them: metadata.yaml's, then (a file without one) the
        order the channels were recorded in."""
        if order not in ("name", "rosbag2"):
            raise ValueError(f"order {order!r}: one of name, rosbag2")
        topics: dict[str, TopicInfo] = {}
        start: int | None = None
        end = 0
        count = 0
        compressions: set[str] = set()
        distro = ""
        for summary in self._summaries:
            stats = summary.statistics
            counts = stats.channel_message_counts if stats else {}
            if stats and stats.message_count:
                start = stats.message_start_time if start is None else min(start, stats.message_start_time)
                end = max(end, stats.message_end_time)
                count += stats.message_count
            for ci in summary.chunk_indexes:
                if ci.compression:
                    compressions.add(ci.compression)
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                t = topics.get(ch.topic)
                if t is None:
                    try:
                        qos = parse_qos_profiles(ch.metadata.get("offered_qos_profiles", ""))
                    except Exception:
                        qos = []
                    t = topics[ch.topic] = TopicInfo(
                        name=ch.topic,
                        type=schema.name if schema else "",
                        serialization_format=ch.message_encoding,
                        offered_qos_profiles=qos,
                        type_description_hash=ch.metadata.get("topic_type_hash", ""),
                    )
                t.message_count += counts.get(cid, 0)
        if self.rosbag2_records:
            try:
                distro = BagMetadata.from_yaml(self.rosbag2_records[-1], "rosbag2 record").ros_distro
            except ValueError:
                distro = ""
        if self.metadata is not None:
            distro = self.metadata.ros_distro or distro
            # topics recorded with no message appear in metadata.yaml only for older writers
            for mt in self.metadata.topics:
                topics.setdefault(
                    mt.name,
                    TopicInfo(
                        mt.name,
                        mt.type,
                        mt.serialization_format,
                        mt.offered_qos_profiles,
                        mt.type_description_hash,
                        0,
                    ),
                )
        named = [mt.name for mt in self.metadata.topics] if self.metadata is not None else []
        in_metadata = set(named)
        listed = [topics[n] for n in named if n in topics]
        listed += [tp for n, tp in topics.items() if n not in in_metadata]
        return BagInfo(
            path=self.path,
            files=self.files,
            size_bytes=sum(f.stat().st_size for f in self.files),
            storage_identifier="mcap",
            ros_distro=distro,
            starting_time_ns=start or 0,
            duration_ns=(end - start) if start is not None else 0,
            message_count=count,
            topics=sorted(topics.values(), key=lambda t: t.name) if order == "name" else listed,
            compression=", ".join(sorted(compressions)),
            metadata_version=self.metadata.version if self.metadata else None,
        )

    def definitions(self) -> dict[str, tuple[str, str]]:
        """topic -> (schema encoding, schema text) as stored, for writing the topic again."""
        out: dict[str, tuple[str, str]] = {}
        for summary in self._summaries:
            for ch in summary.channels.values():
                schema = summary.schemas.get(ch.schema_id)
                if ch.topic not in out:
                    out[ch.topic] = (
                        (schema.encoding, schema.data.decode("utf-8", "replace")) if schema else ("", "")
                    )
        return out

    def topic_types(self) -> dict[str, str]:
        """topic -> type name as stored (schema name, e.g. 'pkg/msg/T' or 'pkg/T')."""
        return {t.name: t.type for t in self.info().topics}

    def _iter_file(
        self, f: Path, topics: set[str] | None, start_ns: int | None, end_ns: int | None, decoded: bool
    ) -> Iterator[tuple[int, int, tuple[Any, ...]]]:
        from mcap.reader import make_reader

        factories: list[Any] = []
        if decoded:
            from mcap_ros2.decoder import DecoderFactory

            factories = [DecoderFactory()]
        try:
            with open(f, "rb") as fh:
                reader = make_reader(fh, decoder_factories=factories)
                it: Iterable[Any]
                if decoded:
                    it = reader.iter_decoded_messages(
                        topics=sorted(topics) if topics is not None else None,
                        start_time=start_ns,
                        end_time=end_ns,
                        log_time_order=True,
                    )
                else:
                    it = reader.iter_messages(
                        topics=sorted(topics) if topics is not None else None,
                        start_time=start_ns,
                        end_time=end_ns,
                        log_time_order=True,
                    )
                for n, rec in enumerate(it):
                    item: Any = rec
                    schema, channel, message = item[0], item[1], item[2]
                    row = (
                        channel.topic,
                        schema.name if schema else "",
                        message.log_time,
                        message.publish_time,
                        item[3] if decoded else message.data,
                    )
                    yield message.log_time, n, row
        except BagError:
            raise
        except (Exception, struct.error) as e:
            raise _wrap(f, e) from e

    def _merged(
        self, topics: Iterable[str] | None, start_ns: int | None, end_ns: int | None, decoded: bool
    ) -> Iterator[tuple[Any, ...]]:
        wanted = set(topics) if topics is not None else None
        its = [self._iter_file(f, wanted, start_ns, end_ns, decoded) for f in self.files]
        if len(its) == 1:
            for _, _, row in its[0]:
                yield row
            return
        merged = heapq.merge(
            *[((t, i, n, row) for t, n, row in it) for i, it in enumerate(its)],
            key=lambda x: (x[0], x[1], x[2]),
        )
        for _, _, _, row in merged:
            yield row

    def messages(
        self, topics: Iterable[str] | None = None, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[RawMessage]:
        """(topic, msgtype, log_time_ns, publish_time_ns, raw_cdr) in log-time order."""
        for row in self._merged(topics, start_ns, end_ns, decoded=False):
            yield row[0], row[1], row[2], row[3], bytes(row[4])

    def decoded(
        self, topics: Iterable[str] | None = None, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[tuple[str, str, int, int, Any]]:
        """Like messages(), with each message decoded from its stored schema (mcap_ros2)."""
        yield from self._merged(topics, start_ns, end_ns, decoded=True)


def open_bag(path: str | os.PathLike[str]) -> Bag:
    return Bag(path)


def read_messages(
    bag_path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[RawMessage]:
    """Every message of a bag as (topic, msgtype, log_time_ns, publish_time_ns, raw_cdr).

    ``msgtype`` is normalized to ``pkg/msg/Type``. Raises BagError for unreadable bags.
    """
    for topic, msgtype, log_t, pub_t, data in Bag(bag_path).messages(topics):
        try:
            msgtype = normalize_type(msgtype)
        except ValueError:
            pass
        yield topic, msgtype, log_t, pub_t, data


def decode_messages(
    bag_path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[str, str, int, int, Any]]:
    """Like read_messages, with the CDR decoded by mcap_ros2 from the bag's own schemas."""
    yield from Bag(bag_path).decoded(topics)
