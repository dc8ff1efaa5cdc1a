"""An MCAP writer that writes what mcap's own ``Writer`` writes, with its bookkeeping done once per chunk.

The recorder hands it finished Message records (one ``struct.pack`` each, ``igps_cli.io.cdr``); this module
owns everything else of the file: the magic, header and metadata records, the schema and channel records,
zstd chunks with their message indexes, and the summary (statistics, chunk and metadata indexes, summary
offsets, the footer's CRC). Why not mcap's writer itself: its per-message bookkeeping cost more than
packing the message (the recorder's cost per message is a ``make bench`` figure).

With ``igps_cli.io.readers``, the only module that imports ``mcap`` (and here ``zstandard``).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from typing import IO, Any

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC

# LIBRARY_IDENTIFIER: mcap's own name and version, which the recorder puts in the Header's library field
__all__ = ["LIBRARY_IDENTIFIER", "ChannelState", "McapWriter"]

#: the part of a Message record's head that is constant per channel and layout: opcode, record length,
#: channel id (the 11 bytes a record struct of ``igps_cli.io.cdr`` takes first)
_CONSTANT_HEAD = struct.Struct("<BQH")
_OPCODE_AND_LENGTH = 9  # what an MCAP record length does not count

#: a Message record's head: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_HEAD_LEN = 22  # what the record length counts besides the payload: 2 + 4 + 8 + 8
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, entries length
_ZSTD_LEVEL = 3  # zstandard.compress's default, which mcap's writer uses


def _record_bytes(record: Any) -> bytes:
    """An mcap.records record as bytes (for the records written once or once a chunk)."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


_UNSET = object()  # a layout key no call matches


class ChannelState:
    """Per-channel state: id, message type, next sequence number, message index and encode caches.

    ``index`` is the open chunk's message index of the channel, flat (log time, offset in the chunk)
    pairs.

    ``key`` is what the cached record struct ``st`` and record head ``head`` were built for (the frame,
    the names and array lengths, the frame pairs: whatever fixes the layout of this topic's type).
    """

    __slots__ = ("id", "schema", "seq", "index", "key", "st", "head", "extra", "counts")

    def __init__(self, channel_id: int, schema: str) -> None:
        self.id = channel_id
        self.schema = schema
        self.seq = 0
        self.index: list[int] = []
        self.key: Any = _UNSET
        self.st: struct.Struct | None = None
        self.head = b""
        # the constant pack arguments of `key`: the prefixed frame (poses, vectors), the frame pairs
        # (tf) or the frame and names block (joint states, with the array lengths in `counts`)
        self.extra: Any = None
        self.counts = (0, 0, 0)

    def set_layout(self, key: Any, st: struct.Struct, extra: Any = None) -> None:
        """Cache the record struct for ``key`` and the constant record head it goes with."""
        self.key = key
        self.st = st
        self.head = _CONSTANT_HEAD.pack(Opcode.MESSAGE, st.size - _OPCODE_AND_LENGTH, self.id)
        self.extra = extra


class McapWriter:
    """Writes the bytes ``mcap.writer.Writer(stream, chunk_size=..., compression=ZSTD)`` writes, cheaper.

    mcap's writer builds a Message object per message and writes every field, statistic and index entry
    one by one (5-6 us a message, as much as the simulation step it records). Here a message arrives as
    one finished record (the recorder packs the record head with the payload) and costs a list append
    or three: the chunk's records are joined, its statistics (message counts, start and end times) and its
    message indexes built once per chunk. Chunks end where mcap ends them, on the first record after which
    the chunk's uncompressed size exceeds ``chunk_size``, so no more than one chunk is ever held unwritten.

    Only mcap's public record classes are used (for the records written once or once a chunk); mcap is
    pinned (pyproject.toml) and tests/test_recorder.py checks byte for byte that files written through this
    class equal the stock writer's, over many chunks, late channels, metadata and an unfinished chunk.
    """

    __slots__ = (
        "_stream", "_chunk_size", "_compressor", "_schemas", "_channels", "_chunk_indexes",
        "_metadata_indexes", "_message_counts", "_message_count", "_start_time", "_end_time",
        "_records", "_size", "_in_chunk",
    )  # fmt: skip

    def __init__(self, stream: IO[bytes], *, chunk_size: int) -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._compressor = zstandard.ZstdCompressor(level=_ZSTD_LEVEL)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._message_counts: dict[int, int] = {}  # channel id -> messages, in first-message order
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        # The open chunk: its records, their total size, and the channels with a message in it in
        # first-message order, which is the order mcap writes the message indexes in.
        self._records: list[bytes] = []
        self._size = 0
        self._in_chunk: list[ChannelState] = []

    # -- the Writer's interface, as used here ------------------------------------------------------

    def start(self, profile: str, library: str) -> None:
        """Write the magic and the Header record, as ``Writer.start``."""
        self._stream.write(MCAP0_MAGIC)
        self._stream.write(_record_bytes(Header(profile, library)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a Metadata record at once (as mcap does: outside any chunk, the open one stays open)."""
        offset = self._stream.tell()
        record = _record_bytes(Metadata(name=name, metadata=data))
        self._stream.write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """As ``Writer.register_schema``: the Schema record goes into the open chunk; returns its id."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._add_record(_record_bytes(schema))
        return schema.id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> ChannelState:
        """As ``Writer.register_channel``, but the channel's state comes back, to be passed to messages."""
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )
        self._channels.append(channel)
        self._add_record(_record_bytes(channel))
        schema_name = self._schemas[schema_id - 1].name if schema_id else ""
        return ChannelState(channel.id, schema_name)

    def add_message(
        self, channel: ChannelState, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """As ``Writer.add_message`` (the record head is packed here): for the rare message."""
        head = _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, _MESSAGE_HEAD_LEN + len(data), channel.id, sequence, log_time, publish_time
        )
        channel.seq = sequence
        self.add_record(channel, log_time, head + data)

    def add_record(self, channel: ChannelState, log_time: int, record: bytes) -> None:
        """Add a finished Message record (head and payload) to the open chunk; advance ``channel.seq``.

        The record was packed with ``channel.seq`` as its sequence number.
        """
        index = channel.index
        if not index:
            self._in_chunk.append(channel)
        size = self._size
        index += (log_time, size)
        self._records.append(record)
        self._size = size = size + len(record)
        channel.seq = (channel.seq + 1) & 0xFFFFFFFF  # MCAP sequence is a uint32
        if size > self._chunk_size:
            self._end_chunk()

    def finish(self) -> None:
        """Write the last chunk, the data end and the summary, as ``Writer.finish``; the stream stays open."""
        self._end_chunk()
        stream = self._stream
        stream.write(_record_bytes(DataEnd(0)))  # data section CRCs are off, as in mcap's default
        summary_start = stream.tell()
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []
        statistics = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts=self._message_counts,
            chunk_count=len(self._chunk_indexes),
            message_count=self._message_count,
            message_end_time=self._end_time,
            message_start_time=self._start_time,
            metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas),
        )
        groups: tuple[tuple[Opcode, Sequence[Any]], ...] = (
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, (statistics,)),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, ()),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        )
        for opcode, records in groups:
            group_start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=builder.count - group_start,
                )
            )
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        summary_start_field = summary_start if summary else 0
        # The footer's CRC covers the summary and the footer's own fields up to the CRC.
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start_field, summary_offset_start),
            zlib.crc32(summary),
        )
        stream.write(summary)
        footer = Footer(
            summary_start=summary_start_field, summary_offset_start=summary_offset_start, summary_crc=crc
        )
        stream.write(_record_bytes(footer))
        stream.write(MCAP0_MAGIC)

    # -- chunks ------------------------------------------------------------------------------------

    def _add_record(self, record: bytes) -> None:
        """A schema or channel record: it goes into the open chunk, as mcap puts it."""
        self._records.append(record)
        self._size += len(record)
        if self._size > self._chunk_size:
            self._end_chunk()

    def _end_chunk(self) -> None:
        """Compress and write the open chunk and its message indexes; a chunk without messages waits."""
        if not self._in_chunk:
            return
        data = b"".join(self._records)
        compressed = self._compressor.compress(data)
        indexes = [channel.index for channel in self._in_chunk]
        start_time = min(min(index[0::2]) for index in indexes)
        end_time = max(max(index[0::2]) for index in indexes)
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=start_time,
            message_end_time=end_time,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        stream = self._stream
        chunk_start = stream.tell()
        chunk_record = _record_bytes(chunk)
        stream.write(chunk_record)
        index_start = stream.tell()
        index_offsets: dict[int, int] = {}
        index_records: list[bytes] = []
        index_length = 0
        for channel in self._in_chunk:
            index = channel.index
            n = len(index)
            index_offsets[channel.id] = index_start + index_length
            head = _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + 8 * n, channel.id, 8 * n)
            index_records += (head, struct.pack(f"<{n}Q", *index))
            index_length += len(head) + 8 * n
            self._message_counts[channel.id] = self._message_counts.get(channel.id, 0) + n // 2
            self._message_count += n // 2
            index.clear()
        stream.write(b"".join(index_records))
        if not self._chunk_indexes:
            self._start_time = start_time
        self._start_time = min(self._start_time, start_time)
        self._end_time = max(self._end_time, end_time)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start_time,
                message_end_time=end_time,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk_record),
                message_index_offsets=index_offsets,
                message_index_length=index_length,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        self._records = []
        self._size = 0
        self._in_chunk = []
