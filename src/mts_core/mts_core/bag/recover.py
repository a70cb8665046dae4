"""``mts bag recover``: a truncated or crashed bag -> a complete, indexed bag with metadata.yaml.

Each .mcap file is scanned record by record (mcap_scan.scan): every complete chunk is kept
with the schemas, channels and ``rosbag2`` metadata records seen; the scan stops at the
first record cut off by the end of the file (what a SIGKILL leaves: the open chunk, at most
one flush interval of messages) or at the first corrupt chunk. The messages are rewritten
with their original channels (topic, type, schema text, QoS, type hash) and times into a
new bag directory, by default ``<bag>_recovered`` beside the original (never in place).
Each channel is registered once (its QoS parsed once), so a recover runs at the speed of
reading. An output holds a marker file while it is written: a recover interrupted (Ctrl-C,
a kill) leaves its partial output marked, and the next recover into it starts it again; an
output without the marker, a bag of somebody's, is never overwritten.
"""

from __future__ import annotations

import errno
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mts_core.bag.mcap_scan import McapFormatError, scan
from mts_core.bag.metadata import BagMetadata, parse_qos_profiles
from mts_core.bag.reader import BagError
from mts_core.bag.writer import BagWriter


@dataclass
class FileReport:
    path: Path
    complete: bool
    messages: int
    problem: str


@dataclass
class RecoverReport:
    output: Path
    messages: int
    files: list[FileReport] = field(default_factory=list)

    def summary(self) -> str:
        lines = [f"recovered {self.messages} messages into {self.output}"]
        for f in self.files:
            state = "complete" if f.complete else f"incomplete: {f.problem}"
            lines.append(f"  {f.path.name}: {f.messages} messages ({state})")
        return "\n".join(lines)


INCOMPLETE = ".mts-recover-incomplete"  # in an output being written; removed when it is complete


def _source_files(src: Path) -> list[Path]:
    if not src.exists():
        raise BagError(f"{src}: no such bag (directory or .mcap file)")
    if src.is_file():
        return [src]
    files = sorted(src.glob("*.mcap"), key=lambda p: (len(p.name), p.name))
    if not files:
        raise BagError(f"{src}: no .mcap files in this directory to recover")
    return files


def recover(
    src: str | os.PathLike[str], output: str | os.PathLike[str] | None = None, compression: str = "none"
) -> RecoverReport:
    """Rebuild ``src`` (bag directory or .mcap file) as a complete bag; returns what was kept."""
    src_p = Path(src)
    files = _source_files(src_p)
    out = Path(output) if output is not None else src_p.with_name(src_p.stem + "_recovered")
    if out.exists():
        if not (out / INCOMPLETE).is_file():
            raise BagError(f"{out}: output already exists; choose another with --output")
        shutil.rmtree(out)  # the partial output of an interrupted recover: start it again
    scans = []
    for f in files:
        try:
            scans.append((f, scan(str(f))))
        except (McapFormatError, OSError) as e:
            raise BagError(f"{f}: cannot be recovered: {e}") from e
    custom: dict[str, str] = {}
    distro: str | None = None
    for _, s in scans:
        for m in s.metadata:
            if m.name == "rosbag2" and "serialized_metadata" in m.metadata:
                try:
                    md = BagMetadata.from_yaml(m.metadata["serialized_metadata"], "rosbag2 record")
                except ValueError:
                    continue
                custom = md.custom_data or custom
                distro = md.ros_distro or distro
    report = RecoverReport(output=out, messages=0)
    w: BagWriter | None = None
    try:
        w = BagWriter(out, compression=compression, flush_interval=0.0, custom_data=custom, ros_distro=distro)
        (out / INCOMPLETE).write_text(f"mts bag recover of {src_p} in progress\n", encoding="utf-8")
        _copy(scans, w, report)
        w.close()
        (out / INCOMPLETE).unlink()
    except OSError as e:
        # the output cannot be written (disk full, read-only, permission): say so and
        # leave nothing half-written behind; the source is never touched
        if w is not None:
            w.abandon()
        shutil.rmtree(out, ignore_errors=True)  # it did not exist before: all of it is ours
        reason = e.strerror or str(e)
        if e.errno == errno.ENOSPC:
            reason += " (disk full)"
        raise BagError(
            f"{out}: cannot write the recovered bag: {reason}; {src_p} is unchanged: "
            "write it elsewhere with -o DIR"
        ) from None
    except BaseException:
        # interrupted (Ctrl-C) or failed otherwise: nothing half-written is left as if whole
        if w is not None:
            w.abandon()
        shutil.rmtree(out, ignore_errors=True)
        raise
    return report


def _register(s: Any, channel_id: int, w: BagWriter) -> str | None:
    """Register one scanned channel with the writer; its topic, or None without a channel."""
    ch = s.channels.get(channel_id)
    if ch is None:
        return None
    schema = s.schemas.get(ch.schema_id)
    try:
        qos = parse_qos_profiles(ch.metadata.get("offered_qos_profiles", ""))
    except Exception:
        qos = []
    w.add_topic(
        ch.topic,
        schema.name if schema else "",
        qos,
        ch.metadata.get("topic_type_hash", ""),
        ch.message_encoding,
        definition=(schema.encoding, schema.data.decode("utf-8", "replace")) if schema else ("", ""),
    )
    return str(ch.topic)


def _copy(scans: list[tuple[Path, Any]], w: BagWriter, report: RecoverReport) -> None:
    for f, s in scans:
        n = 0
        topics: dict[int, str | None] = {}  # this file's channel id -> topic (None: no channel)
        for msg in s.messages:
            if msg.channel_id not in topics:
                topics[msg.channel_id] = _register(s, msg.channel_id, w)
            topic = topics[msg.channel_id]
            if topic is None:
                continue
            w.write(topic, msg.log_time, msg.publish_time, msg.data, msg.sequence)
            n += 1
        report.files.append(FileReport(f, s.complete, n, s.problem))
        report.messages += n
