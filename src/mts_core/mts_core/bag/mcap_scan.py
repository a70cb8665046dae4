"""Scanning a possibly truncated or damaged MCAP file record by record (``mts bag recover``).

:func:`scan` reads it with ``mcap.stream_reader`` (chunks taken whole and broken up here, so a
cut or corrupt chunk stops the scan instead of raising out of it) and reports how far it got.

Reference: the MCAP specification, https://mcap.dev/spec.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import BinaryIO

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
_RECORD_LIMIT = 1 << 31  # a length beyond this in a damaged file is corruption, not data


class McapFormatError(ValueError):
    """The bytes are not a well-formed MCAP record stream."""


@dataclass
class SchemaRec:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class ChannelRec:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class MessageRec:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class MetadataRec:
    name: str
    metadata: dict[str, str]


# --- tolerant scanning ---------------------------------------------------------------------
@dataclass
class ScanResult:
    """What a linear scan of a (possibly truncated) MCAP file found."""

    profile: str = ""
    library: str = ""
    schemas: dict[int, SchemaRec] = field(default_factory=dict)
    channels: dict[int, ChannelRec] = field(default_factory=dict)
    messages: list[MessageRec] = field(default_factory=list)
    metadata: list[MetadataRec] = field(default_factory=list)
    complete: bool = False  # a footer was reached
    stopped_at: int = 0  # byte offset where reading stopped
    problem: str = ""  # why it stopped early ("" when complete)
    chunks_read: int = 0


def _take(out: ScanResult, rec: object) -> None:
    if isinstance(rec, Schema):
        out.schemas[rec.id] = SchemaRec(rec.id, rec.name, rec.encoding, bytes(rec.data))
    elif isinstance(rec, Channel):
        out.channels[rec.id] = ChannelRec(
            rec.id, rec.schema_id, rec.topic, rec.message_encoding, dict(rec.metadata)
        )
    elif isinstance(rec, Message):
        out.messages.append(
            MessageRec(rec.channel_id, rec.sequence, rec.log_time, rec.publish_time, bytes(rec.data))
        )
    elif isinstance(rec, Metadata):
        out.metadata.append(MetadataRec(rec.name, dict(rec.metadata)))


class _Exact:
    """A file whose short read is the end of the file: the stream reader takes a short read
    as data, so a record cut off by the end of the file would come back shortened."""

    def __init__(self, fh: BinaryIO) -> None:
        self._fh = fh

    def read(self, n: int = -1) -> bytes:
        data = self._fh.read(n)
        if n > 0 and len(data) < n:
            raise EndOfFile()
        return data

    def tell(self) -> int:
        return self._fh.tell()


def scan(path: str) -> ScanResult:
    """Read every complete record of an MCAP file in file order, tolerating truncation.

    Records inside chunks are expanded. Reading stops at the footer, at a record cut off by
    the end of the file, or at the first chunk that does not decompress, fails its CRC or
    whose records are cut short; ``problem`` says which. Raises McapFormatError when the
    file is not MCAP at all.
    """
    with open(path, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise McapFormatError(f"{path}: not an MCAP file (magic bytes missing)")
        size = fh.seek(0, 2)
        fh.seek(0)
        out = ScanResult()
        pos = len(MAGIC)  # end of the last record taken whole
        records = StreamReader(_Exact(fh), emit_chunks=True, record_size_limit=_RECORD_LIMIT).records  # type: ignore[arg-type]
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except EndOfFile:
                out.stopped_at = pos
                out.problem = (
                    f"file ends at byte {size} inside a record (truncated)"
                    if pos < size
                    else "file ends without a footer (truncated)"
                )
                return out
            except (McapError, ValueError, UnicodeDecodeError, struct.error) as e:
                out.stopped_at = pos
                out.problem = f"record at byte {pos} is corrupt: {e}"
                return out
            if isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except EndOfFile:
                    out.stopped_at = pos
                    out.problem = f"record at byte {pos} is corrupt: chunk records are cut short"
                    return out
                except Exception as e:  # zstd, lz4, CRC and record errors each have their own type
                    out.stopped_at = pos
                    out.problem = f"record at byte {pos} is corrupt: chunk does not decode ({rec.compression or 'none'}): {e}"
                    return out
                for r in inner:
                    _take(out, r)
                out.chunks_read += 1
            elif isinstance(rec, Header):
                out.profile = rec.profile
                out.library = rec.library
            elif isinstance(rec, Footer):
                out.complete = True
                out.stopped_at = fh.tell()
                return out
            else:
                _take(out, rec)
            pos = fh.tell()
    out.stopped_at = pos
    out.problem = "file ends without a footer (truncated)"
    return out
