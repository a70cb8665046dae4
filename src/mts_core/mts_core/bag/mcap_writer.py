"""One MCAP file written through the ``mcap`` library (the design's named dependency), with
the rules a recorder needs on top.

``mcap.writer.Writer`` lays the file out (magic, Header, chunks with their MessageIndex
records, DataEnd, the summary section with Schema, Channel, Statistics, ChunkIndex and
MetadataIndex groups, SummaryOffset records, Footer); :class:`McapWriter` decides when a
chunk closes. A chunk is closed (compressed, written with its message indexes, the file
flushed to the kernel, ``Writer.flush()``) when it holds ``chunk_size`` bytes of records or
when ``flush_interval`` seconds have passed since its first record, whichever comes first. A
process killed with SIGKILL therefore loses at most the open chunk;
:attr:`McapWriter.flushed_count` says how many messages are in closed chunks. Chunk CRCs
are written.

Reference: the MCAP specification, https://mcap.dev/spec.
"""

from __future__ import annotations

import time
from typing import Any, BinaryIO

from mcap.writer import CompressionType, IndexType, Writer

COMPRESSIONS = ("none", "zstd", "lz4")
_COMPRESSION = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}
# The library closes a chunk by itself once it holds more than its chunk_size; McapWriter
# applies both rules itself (so it knows what reached the file), so the library's is set
# out of reach.
_LIBRARY_CHUNK_SIZE = 1 << 62
_MESSAGE_OVERHEAD = 9 + 2 + 4 + 8 + 8  # record header + Message fixed fields, bytes
# The layout the module docstring describes, named in full rather than left to the library's
# defaults: chunked, every index and summary group, Statistics, SummaryOffsets, CRCs. A
# reader (rosbag2's MCAP plugin, Foxglove, `mts bag info`) seeks through the summary.
_LAYOUT: dict[str, Any] = {
    "use_chunking": True,
    "index_types": IndexType.ALL,
    "repeat_channels": True,
    "repeat_schemas": True,
    "use_statistics": True,
    "use_summary_offsets": True,
    "enable_crcs": True,
}


class McapWriter:
    """Writes one chunked MCAP file through ``mcap.writer.Writer``; not thread-safe (one
    writer thread owns it).

    ``chunk_size``: bytes of records after which a chunk is closed. ``flush_interval``:
    seconds (monotonic) after a chunk's first record at which it is closed at the next
    write or :meth:`tick`; 0 disables the time rule. Chunk CRCs are written.
    """

    def __init__(
        self,
        path: str,
        compression: str = "none",
        chunk_size: int = 768 * 1024,
        flush_interval: float = 0.5,
        library: str = "mts_core.bag",
        profile: str = "ros2",
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r} is not one of {', '.join(COMPRESSIONS)}")
        if chunk_size < 1024:
            raise ValueError(f"chunk_size {chunk_size} B is below the minimum 1024 B")
        self.path = path
        self._f: BinaryIO = open(path, "wb")  # noqa: SIM115 - closed in finish() or abandon()
        self._w = Writer(
            self._f, chunk_size=_LIBRARY_CHUNK_SIZE, compression=_COMPRESSION[compression], **_LAYOUT
        )
        self._w.start(profile=profile, library=library)
        self._chunk_size = chunk_size
        self._flush_interval = flush_interval
        self.message_count = 0
        self.flushed_count = 0  # messages in chunks handed to the kernel whole
        self._c_bytes = 0  # records in the open chunk, bytes
        self._c_msgs = 0
        self._c_opened = 0.0
        self._closed = False

    @property
    def size(self) -> int:
        """Bytes written so far plus the open chunk's records."""
        return self._f.tell() + self._c_bytes

    def _chunk_add(self, nbytes: int) -> None:
        if self._c_bytes == 0:
            self._c_opened = time.monotonic()
        self._c_bytes += nbytes

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id in this file."""
        self._chunk_add(9 + 2 + 12 + len(name) + len(encoding) + len(data))
        return self._w.register_schema(name=name, encoding=encoding, data=data)

    def add_channel(self, schema_id: int, topic: str, encoding: str, metadata: dict[str, str]) -> int:
        """Register a channel; returns its id in this file."""
        self._chunk_add(
            9 + 4 + 12 + len(topic) + len(encoding) + sum(8 + len(k) + len(v) for k, v in metadata.items())
        )
        return self._w.register_channel(
            topic=topic, message_encoding=encoding, schema_id=schema_id, metadata=metadata
        )

    def add_message(
        self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0
    ) -> None:
        if self._c_bytes == 0:
            self._c_opened = time.monotonic()
        self._c_bytes += _MESSAGE_OVERHEAD + len(data)
        self._w.add_message(channel_id, log_time, data, publish_time, sequence)
        self._c_msgs += 1
        self.message_count += 1
        if self._c_bytes >= self._chunk_size or (
            self._flush_interval > 0 and time.monotonic() - self._c_opened >= self._flush_interval
        ):
            self.close_chunk()

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """A Metadata record between chunks (the open chunk is closed first), indexed."""
        self.close_chunk()
        self._w.add_metadata(name, metadata)
        self._f.flush()

    def tick(self) -> None:
        """Close the open chunk if it is older than the flush interval (call when idle)."""
        if (
            self._c_msgs
            and self._flush_interval > 0
            and time.monotonic() - self._c_opened >= self._flush_interval
        ):
            self.close_chunk()

    def close_chunk(self) -> None:
        """Write the open chunk and its message indexes, then flush the file to the kernel."""
        if self._c_msgs:
            self._w.flush()
            self.flushed_count += self._c_msgs
        self._c_bytes = 0
        self._c_msgs = 0

    def finish(self) -> None:
        """Close the last chunk and write DataEnd, the summary, offsets and the footer."""
        if self._closed:
            return
        self.close_chunk()
        self._w.finish()
        self._f.close()
        self._closed = True

    def abandon(self) -> None:
        """Close the file as it is (no summary): what a crash leaves, and what a writer
        does after a write failed (disk full), so the bag stays recoverable."""
        if not self._closed:
            self._closed = True
            try:
                self._f.close()
            except OSError:
                pass  # the buffered tail could not be written either
