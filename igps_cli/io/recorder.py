"""Fast MCAP logging in the ROS 2 profile (the readers of these logs are in ``igps_cli.io.readers``).

Why hand-written CDR: a run logs about ten topics at the control rate, and mcap-ros2's generic Python
encoder (about 30 k messages/s) would make logging cost more than simulating. The handful of message
types used here have fixed layouts, so each message is one ``struct.pack`` call, of its whole MCAP
Message record (record head and CDR payload), with a format string that is built once per (type, frame
ids, names, array lengths) and cached on the channel; float64 arrays go in as their bytes. The records
go to :class:`_McapWriter`, which writes what mcap's own ``Writer`` writes but does its statistics and
indexes once per chunk instead of once per message (a run's mix: 3.4 us a message with zstd, against
5.7 us through mcap's ``add_message``; ``make bench``).

CDR rules implemented (XCDR1, little endian, as ROS 2 / Fast-CDR write it):

* every payload starts with the encapsulation header ``00 01 00 00``; alignment is measured from the
  first byte *after* it;
* a primitive of size n is aligned to n (float64 to 8, int32/uint32 to 4);
* a string is a uint32 length that counts the NUL terminator, then the UTF-8 bytes and a NUL;
* a sequence is a uint32 count, then its elements, each aligned to its own size (an empty float64
  sequence therefore adds no padding).

Only this module and ``readers`` import ``mcap``; the rest of the package deals with :class:`Recorder`,
:class:`NullRecorder` and the ``read_*`` helpers.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from types import TracebackType
from typing import IO, Any, NoReturn

import numpy as np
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

__all__ = ["NullRecorder", "Recorder"]

# --------------------------------------------------------------------------------------------------
# Message definitions (ROS 2 Humble+ text, fields only) and the ros2msg schema texts built from them.

_SEPARATOR = "=" * 80

_MSG_TEXT: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/String": "string data\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/Vector3Stamped": "std_msgs/Header header\nVector3 vector\n",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    ),
}

# Dependencies in the depth-first, first-seen order rosbag2 uses when it concatenates definitions.
_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    "sensor_msgs/JointState": ("std_msgs/Header", "builtin_interfaces/Time"),
    "geometry_msgs/PoseStamped": (
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
    ),
    "geometry_msgs/Vector3Stamped": ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Vector3"),
    "tf2_msgs/TFMessage": (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3",
        "geometry_msgs/Quaternion",
    ),
    "std_msgs/String": (),
}


def _schema_text(short_name: str) -> str:
    """Concatenate a message definition with its dependencies in the rosbag2 ``ros2msg`` form.

    The ``MSG:`` lines use ``pkg/Type`` without ``/msg/``: Foxglove's parser rejects the ``/msg/`` form
    for fields declared as ``std_msgs/Header``, while mcap-ros2 accepts both.
    """
    parts = [_MSG_TEXT[short_name]]
    for dep in _DEPENDENCIES[short_name]:
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{_MSG_TEXT[dep]}")
    return "".join(parts)


_JOINT_STATE = "sensor_msgs/msg/JointState"
_POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
_VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
_TF_MESSAGE = "tf2_msgs/msg/TFMessage"
_STRING = "std_msgs/msg/String"

_SCHEMAS: dict[str, bytes] = {
    name: _schema_text(name.replace("/msg/", "/")).encode()
    for name in (_JOINT_STATE, _POSE_STAMPED, _VECTOR3_STAMPED, _TF_MESSAGE, _STRING)
}

#: Topics published once that a late subscriber must still get: offered transient-local, as
#: robot_state_publisher and tf2's static broadcaster offer them, so ``ros2 bag play`` latches them.
LATCHED_TOPICS = frozenset({"/tf_static", "/robot_description"})


@lru_cache(maxsize=2)
def _qos_text(latched: bool) -> str:
    # rosbag2's YAML-string form with rmw's enums as integers: history 1 = keep last, reliability 1 =
    # reliable, durability 1 = transient local / 2 = volatile, liveliness 1 = automatic; zero durations
    # are rmw's "unspecified" (the defaults).
    zero = "{sec: 0, nsec: 0}"
    return (
        f"- history: 1\n  depth: {1 if latched else 10}\n  reliability: 1\n"
        f"  durability: {1 if latched else 2}\n  deadline: {zero}\n  lifespan: {zero}\n"
        f"  liveliness: 1\n  liveliness_lease_duration: {zero}\n  avoid_ros_namespace_conventions: false\n"
    )


def offered_qos(topic: str) -> str:
    """The QoS profile a topic is offered with, as rosbag2 stores it (channel metadata, metadata.yaml)."""
    return _qos_text(topic in LATCHED_TOPICS)


# --------------------------------------------------------------------------------------------------
# CDR layout helpers: run once per cache miss, never per message.

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, options 0
_NS_PER_S = 1_000_000_000
_MAX_STAMP_NS = (2**31) * _NS_PER_S  # header.stamp.sec is an int32
_MAX_LOG_NS = 2**64  # MCAP log_time / publish_time are uint64
_CACHE_SIZE = 1024

#: the head of an MCAP Message record that a message struct packs in front of its CDR payload: the
#: constant opcode, record length and channel id (one pre-packed argument), then sequence, log time and
#: publish time
_RECORD_HEAD_FMT = "<11sIQQ"
_CONSTANT_HEAD = struct.Struct("<BQH")  # opcode, record length, channel id
_OPCODE_AND_LENGTH = 9  # what an MCAP record length does not count
_UINT32 = struct.Struct("<I")


class _Layout:
    """Accumulates a little-endian struct format while tracking the CDR offset for alignment.

    The offset starts at 0 right after the encapsulation header, which is where CDR alignment is
    measured from. The payload format begins with ``4s`` for that header. Strings and runs of float64
    are single ``Ns`` fields: a string is passed already prefixed with its length, a float64 run as the
    bytes of its little-endian values (an ndarray's ``tobytes()``), which is far cheaper than one
    argument per value.
    """

    __slots__ = ("fmt", "offset")

    def __init__(self) -> None:
        self.fmt = ["4s"]
        self.offset = 0

    def align(self, size: int) -> None:
        pad = -self.offset % size
        if pad:
            self.fmt.append(f"{pad}x")
            self.offset += pad

    def prim(self, code: str, size: int) -> None:
        """Append one primitive, aligned to its size."""
        self.align(size)
        self.fmt.append(code)
        self.offset += size

    def string(self, prefixed: bytes) -> None:
        """Append a CDR string passed as one argument: its uint32 length (aligned to 4), then the bytes."""
        self.align(4)
        self.raw(len(prefixed))

    def doubles(self, count: int) -> None:
        """Append ``count`` float64s passed as one bytes argument (no padding when count is 0)."""
        if count:
            self.align(8)
        self.raw(8 * count)

    def floats(self, count: int) -> None:
        """Append ``count`` float64s passed as as many number arguments (the same bytes as :meth:`doubles`).

        For the few values a caller computes as Python floats (a quaternion): packing them as arguments
        saves converting them to bytes first.
        """
        if count:
            self.align(8)
            self.fmt.append(f"{count}d")
            self.offset += 8 * count

    def raw(self, nbytes: int) -> None:
        """Append an opaque, already encoded run of bytes passed as one pack argument."""
        self.fmt.append(f"{nbytes}s")
        self.offset += nbytes

    def payload(self) -> struct.Struct:
        """The struct of the CDR payload alone (encapsulation header first)."""
        return struct.Struct("<" + "".join(self.fmt))

    def record(self) -> struct.Struct:
        """The struct of a whole MCAP Message record: the record head, then the CDR payload."""
        return struct.Struct(_RECORD_HEAD_FMT + "".join(self.fmt))


def _nul(text: str) -> bytes:
    """Encode a string for CDR: UTF-8 plus the NUL terminator that ROS 2 counts in the length."""
    if not isinstance(text, str):
        raise ValueError(f"expected a str, got {type(text).__name__}")
    return text.encode("utf-8") + b"\0"


def _prefixed(text: str) -> bytes:
    """A whole CDR string: the uint32 length (counting the NUL), the UTF-8 bytes and the NUL."""
    encoded = _nul(text)
    return _UINT32.pack(len(encoded)) + encoded


def _header_layout(frame: bytes) -> _Layout:
    """Layout of a std_msgs/Header at the start of a payload: int32 sec, uint32 nanosec, frame_id."""
    lay = _Layout()
    lay.prim("i", 4)
    lay.prim("I", 4)
    lay.string(frame)
    return lay


@lru_cache(maxsize=_CACHE_SIZE)
def _names_block(frame_id: str, names: tuple[str, ...]) -> tuple[bytes, int]:
    """Encode the constant part of a JointState after the stamp: frame_id and the name sequence.

    Returns the bytes and the CDR offset at which they end, which fixes the alignment of the numeric
    arrays that follow.
    """
    frame = _prefixed(frame_id)
    encoded = [_prefixed(n) for n in names]
    lay = _header_layout(frame)
    lay.prim("I", 4)
    for e in encoded:
        lay.string(e)
    full = lay.payload().pack(_ENCAPSULATION, 0, 0, frame, len(encoded), *encoded)
    return full[12:], lay.offset  # drop encapsulation (4) and stamp (8)


@lru_cache(maxsize=_CACHE_SIZE)
def _joint_state_struct(block_len: int, block_end: int, n_pos: int, n_vel: int, n_eff: int) -> struct.Struct:
    """Record struct for a JointState: header stamp, the pre-encoded names block, then three arrays."""
    lay = _Layout()
    lay.prim("i", 4)
    lay.prim("I", 4)
    lay.raw(block_len)
    assert lay.offset == block_end
    for n in (n_pos, n_vel, n_eff):
        lay.prim("I", 4)
        lay.doubles(n)
    return lay.record()


@lru_cache(maxsize=_CACHE_SIZE)
def _stamped_struct(frame_id: str, runs: tuple[int, ...]) -> tuple[struct.Struct, bytes]:
    """Record struct for a Header and float64 runs (PoseStamped: 3 + 4, Vector3Stamped: 3), and the frame.

    The frame comes back as the prefixed string the struct takes.
    """
    frame = _prefixed(frame_id)
    lay = _header_layout(frame)
    for n in runs:
        lay.doubles(n)
    return lay.record(), frame


@lru_cache(maxsize=_CACHE_SIZE)
def _tf_struct(frames: tuple[tuple[str, str], ...]) -> tuple[struct.Struct, tuple[tuple[bytes, bytes], ...]]:
    """Record struct for a TFMessage with the given (parent, child) frame pairs, and their prefixed names."""
    encoded = tuple((_prefixed(p), _prefixed(c)) for p, c in frames)
    lay = _Layout()
    lay.prim("I", 4)
    for parent, child in encoded:
        lay.prim("i", 4)
        lay.prim("I", 4)
        lay.string(parent)
        lay.string(child)
        lay.doubles(3)
        lay.floats(4)
    return lay.record(), encoded


# --------------------------------------------------------------------------------------------------
# Input checks shared by the write methods.


def _split_stamp(stamp_ns: Any, log_ns: Any) -> tuple[int, int, int]:
    """Validate both times and split the stamp into (sec, nanosec); returns (sec, nanosec, log_ns).

    Times must be integers (Python or numpy) because a float nanosecond count has already lost
    precision at run time scales; bools are refused as they are always a caller bug.
    """
    if type(stamp_ns) is not int:
        stamp_ns = _as_time(stamp_ns, "stamp_ns")
    if type(log_ns) is not int:
        log_ns = _as_time(log_ns, "log_ns")
    if not 0 <= stamp_ns < _MAX_STAMP_NS:
        raise ValueError(f"stamp_ns must be in [0, 2**31 s) to fit header.stamp, got {stamp_ns}")
    if not 0 <= log_ns < _MAX_LOG_NS:
        raise ValueError(f"log_ns must be a non-negative uint64, got {log_ns}")
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return sec, nanosec, log_ns


def _as_time(value: Any, what: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{what} must be an int number of nanoseconds, got {type(value).__name__}")
    return int(value)


_F64 = np.dtype("<f8")
_NDARRAY = np.ndarray


@lru_cache(maxsize=64)
def _doubles_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<{n}d")


def _doubles(values: Any, what: str, n: int = -1) -> bytes:
    """The little-endian float64 bytes of a 1-D array or a sequence of numbers (of ``n`` of them if given).

    A float64 ndarray is copied out as it is (bit for bit what packing its values one by one gives);
    anything else is packed value by value, which raises ``struct.error`` for what is not a real number.
    """
    if type(values) is _NDARRAY and values.dtype is _F64 and values.ndim == 1:
        data = values.tobytes()
    elif type(values) is tuple and not values:  # an absent velocity or effort
        data = b""
    else:
        data = _doubles_slow(values, what)
    if n >= 0 and len(data) != 8 * n:
        raise ValueError(f"{what} must have {n} elements, got {len(data) // 8}")
    return data


def _doubles_slow(values: Any, what: str) -> bytes:
    if isinstance(values, np.ndarray):
        if values.ndim != 1:
            raise ValueError(f"{what} must be one-dimensional, got shape {values.shape}")
        if values.dtype == _F64:
            return values.tobytes()
        values = values.tolist()
    return _doubles_struct(len(values)).pack(*values)


def _floats(values: Any, what: str) -> Sequence[Any]:
    """The checks ``_doubles`` makes, without converting: to report the first of several problems."""
    if isinstance(values, np.ndarray):
        if values.ndim != 1:
            raise ValueError(f"{what} must be one-dimensional, got shape {values.shape}")
        return values.tolist()
    return values


def _fixed(values: Any, n: int, what: str) -> Sequence[Any]:
    values = _floats(values, what)
    if len(values) != n:
        raise ValueError(f"{what} must have {n} elements, got {len(values)}")
    return values


def _check_joint_lengths(topic: str, k: int, n_pos: int, n_vel: int, n_eff: int) -> None:
    if (n_pos and n_pos != k) or (n_vel and n_vel != k) or (n_eff and n_eff != k):
        raise ValueError(
            f"{topic}: position/velocity/effort must be empty or have {k} elements (one per name), "
            f"got {n_pos}/{n_vel}/{n_eff}"
        )


# --------------------------------------------------------------------------------------------------
# Writer.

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


class _Channel:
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


class _McapWriter:
    """Writes the bytes ``mcap.writer.Writer(stream, chunk_size=..., compression=ZSTD)`` writes, cheaper.

    mcap's writer builds a Message object per message and writes every field, statistic and index entry
    one by one (5-6 us a message, as much as the simulation step it records). Here a message arrives as
    one finished record (:class:`Recorder` packs the record head with the payload) and costs a list append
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
        self._in_chunk: list[_Channel] = []

    # -- the Writer's interface, as used here ------------------------------------------------------

    def start(self, profile: str, library: str) -> None:
        self._stream.write(MCAP0_MAGIC)
        self._stream.write(_record_bytes(Header(profile, library)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a Metadata record at once (as mcap does: outside any chunk, the open one stays open)."""
        offset = self._stream.tell()
        record = _record_bytes(Metadata(name=name, metadata=data))
        self._stream.write(record)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._add_record(_record_bytes(schema))
        return schema.id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> _Channel:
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
        return _Channel(channel.id, schema_name)

    def add_message(
        self, channel: _Channel, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """As ``Writer.add_message`` (the record head is packed here): for the rare message."""
        head = _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, _MESSAGE_HEAD_LEN + len(data), channel.id, sequence, log_time, publish_time
        )
        channel.seq = sequence
        self.add_record(channel, log_time, head + data)

    def add_record(self, channel: _Channel, log_time: int, record: bytes) -> None:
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


class Recorder:
    """Writes one MCAP file in the ROS 2 profile; use as a context manager.

    ``__exit__`` always finishes the file, also when the body raises (KeyboardInterrupt included), so an
    aborted run still leaves a complete, indexed log. Chunks are small (256 KiB before zstd) so that a
    process killed outright loses at most about one chunk and the rest stays readable by a streaming
    reader.

    Every write method takes ``stamp_ns`` (when the sample was taken; becomes ``header.stamp``) and
    ``log_ns`` (when it became available; becomes the MCAP log_time and publish_time), both int
    nanoseconds. Channels are registered on the first write to a topic; reusing a topic with another
    message type raises ValueError. Non-finite floats are written as given. Arrays are cheapest as 1-D
    float64 ndarrays (their bytes are copied as they are); lists, tuples and other dtypes are converted.

    Args:
        path: File to create (overwritten if it exists).
        metadata: Metadata records written at the start of the file, name -> {key: value}.
    """

    CHUNK_SIZE = 256 * 1024

    def __init__(
        self, path: str | os.PathLike[str], *, metadata: dict[str, dict[str, str]] | None = None
    ) -> None:
        self.path = Path(path)
        self._file: IO[bytes] | None = open(self.path, "wb")  # closed in finish()
        try:
            self._writer = _McapWriter(self._file, chunk_size=self.CHUNK_SIZE)
            self._writer.start(profile="ros2", library=f"igps-recorder {LIBRARY_IDENTIFIER}")
            # The message path: the writer's add_record, swapped for _refuse_message by finish().
            self._add = self._writer.add_record
            self._schemas: dict[str, int] = {}
            self._channels: dict[str, _Channel] = {}
            for name, data in (metadata or {}).items():
                self.add_metadata(name, data)
        except BaseException:
            self._file.close()
            self._file = None
            raise

    # -- context manager ---------------------------------------------------------------------------

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.finish()

    # -- lifecycle ---------------------------------------------------------------------------------

    def finish(self) -> None:
        """Write the summary (schemas, channels, statistics, chunk and metadata indexes) and close.

        Idempotent, so ``finish()`` inside a ``with`` block is harmless.
        """
        if self._file is None:
            return
        self._add = self._refuse_message
        try:
            self._writer.finish()
        finally:
            self._file.close()
            self._file = None

    @property
    def finished(self) -> bool:
        """Whether the file has been finished (no more writes accepted)."""
        return self._file is None

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write an MCAP Metadata record (e.g. ``scenario``, ``igps``); keys and values must be str."""
        self._check_open()
        if not isinstance(name, str):
            raise ValueError(f"metadata name must be a str, got {type(name).__name__}")
        for key, value in data.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise ValueError(f"metadata {name!r}: keys and values must be str, got {key!r}: {value!r}")
        self._writer.add_metadata(name, dict(data))

    # -- messages ----------------------------------------------------------------------------------

    def joint_state(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        names: Sequence[str],
        position: Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray = (),
        effort: Sequence[float] | np.ndarray = (),
        *,
        frame_id: str = "",
    ) -> None:
        """Log a sensor_msgs/msg/JointState.

        Args:
            topic: MCAP channel topic.
            stamp_ns: Sample time, int ns (header.stamp).
            log_ns: Availability time, int ns (MCAP log_time and publish_time).
            names: Joint names; position/velocity/effort are each empty or of this length, as ROS
                requires.
            position: Joint positions (rad or m).
            velocity: Joint velocities, or empty.
            effort: Joint efforts, or empty.
            frame_id: header.frame_id, usually empty for joint states.
        """
        sec, nanosec, log_ns = _split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, _JOINT_STATE)
        names = names if type(names) is tuple else tuple(names)
        try:
            pos = _doubles(position, "position")
            vel = _doubles(velocity, "velocity")
            eff = _doubles(effort, "effort")
        except (struct.error, TypeError, ValueError) as err:
            _raise_joint_state_error(topic, names, frame_id, (position, velocity, effort), err)
        key = (names, frame_id, len(pos), len(vel), len(eff))
        if key != ch.key:
            _joint_state_layout(ch, topic, key)
        n_pos, n_vel, n_eff = ch.counts
        record = ch.st.pack(
            ch.head, ch.seq, log_ns, log_ns, _ENCAPSULATION, sec, nanosec, ch.extra,
            n_pos, pos, n_vel, vel, n_eff, eff,
        )  # fmt: skip
        self._add(ch, log_ns, record)

    def pose(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        frame_id: str,
        position: Sequence[float] | np.ndarray,
        quat_xyzw: Sequence[float] | np.ndarray,
    ) -> None:
        """Log a geometry_msgs/msg/PoseStamped.

        Args:
            topic: MCAP channel topic.
            stamp_ns: Sample time, int ns (header.stamp).
            log_ns: Availability time, int ns (MCAP log_time and publish_time).
            frame_id: Frame the pose is expressed in.
            position: x, y, z in metres.
            quat_xyzw: Orientation quaternion in ROS order x, y, z, w (not normalised here).
        """
        sec, nanosec, log_ns = _split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, _POSE_STAMPED)
        if frame_id != ch.key:
            ch.set_layout(frame_id, *_stamped_struct(frame_id, (3, 4)))
        try:
            p = _doubles(position, "position", 3)
            q = _doubles(quat_xyzw, "quat_xyzw", 4)
        except struct.error as err:
            _fixed(position, 3, "position")
            _fixed(quat_xyzw, 4, "quat_xyzw")
            raise ValueError(f"{topic}: pose values must be real numbers ({err})") from err
        record = ch.st.pack(ch.head, ch.seq, log_ns, log_ns, _ENCAPSULATION, sec, nanosec, ch.extra, p, q)
        self._add(ch, log_ns, record)

    def vector3(
        self, topic: str, stamp_ns: int, log_ns: int, frame_id: str, xyz: Sequence[float] | np.ndarray
    ) -> None:
        """Log a geometry_msgs/msg/Vector3Stamped.

        Args:
            topic: MCAP channel topic.
            stamp_ns: Sample time, int ns (header.stamp).
            log_ns: Availability time, int ns (MCAP log_time and publish_time).
            frame_id: Frame the vector is expressed in.
            xyz: The vector's x, y, z.
        """
        sec, nanosec, log_ns = _split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, _VECTOR3_STAMPED)
        if frame_id != ch.key:
            ch.set_layout(frame_id, *_stamped_struct(frame_id, (3,)))
        try:
            v = _doubles(xyz, "xyz", 3)
        except struct.error as err:
            _fixed(xyz, 3, "xyz")
            raise ValueError(f"{topic}: vector values must be real numbers ({err})") from err
        record = ch.st.pack(ch.head, ch.seq, log_ns, log_ns, _ENCAPSULATION, sec, nanosec, ch.extra, v)
        self._add(ch, log_ns, record)

    def tf(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        transforms: Sequence[tuple[str, str, Sequence[float] | np.ndarray, Sequence[float] | np.ndarray]],
    ) -> None:
        """Log a tf2_msgs/msg/TFMessage whose transforms all share one stamp.

        Args:
            topic: MCAP channel topic (``/tf`` or ``/tf_static``).
            stamp_ns: Sample time, int ns (every transform's header.stamp).
            log_ns: Availability time, int ns (MCAP log_time and publish_time).
            transforms: (parent frame, child frame, translation (3,), rotation quaternion xyzw (4,)).
        """
        sec, nanosec, log_ns = _split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, _TF_MESSAGE)
        frames = tuple([(parent, child) for parent, child, _, _ in transforms])
        if frames != ch.key:
            ch.set_layout(frames, *_tf_struct(frames))
        args: list[Any] = [ch.head, ch.seq, log_ns, log_ns, _ENCAPSULATION, len(frames)]
        try:
            for (parent, child), (_, _, translation, rotation) in zip(ch.extra, transforms, strict=True):
                if len(rotation) != 4:
                    raise struct.error("rotation length")  # said below, in the order of the checks
                args += (sec, nanosec, parent, child, _doubles(translation, "translation", 3), *rotation)
            record = ch.st.pack(*args)
        except struct.error as err:
            for _, _, translation, rotation in transforms:
                _fixed(translation, 3, "translation")
                _fixed(rotation, 4, "rotation")
            raise ValueError(f"{topic}: transform values must be real numbers ({err})") from err
        self._add(ch, log_ns, record)

    def string(self, topic: str, stamp_ns: int, log_ns: int, text: str) -> None:
        """Log a std_msgs/msg/String (e.g. the URDF on ``/robot_description``).

        std_msgs/String has no header, so ``stamp_ns`` is only validated; ``log_ns`` is the log time.
        """
        _, _, log_ns = _split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, _STRING)
        data = _ENCAPSULATION + _prefixed(text)
        self._check_open()
        self._writer.add_message(ch, log_ns, data, log_ns, ch.seq)

    # -- internals ---------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._file is None:
            raise RuntimeError(f"recorder for {self.path} is already finished")

    def _channel(self, topic: str, schema: str) -> _Channel:
        ch = self._channels.get(topic)
        if ch is None:
            return self._register(topic, schema)
        if ch.schema != schema:
            raise ValueError(f"topic {topic!r} already carries {ch.schema}, cannot log {schema} on it")
        return ch

    def _register(self, topic: str, schema: str) -> _Channel:
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise ValueError(f"topic must be a non-empty str, got {topic!r}")
        schema_id = self._schemas.get(schema)
        if schema_id is None:
            schema_id = self._writer.register_schema(name=schema, encoding="ros2msg", data=_SCHEMAS[schema])
            self._schemas[schema] = schema_id
        # The ros2 profile lists offered_qos_profiles as required channel metadata (rosbag2 writes it).
        ch = self._channels[topic] = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=schema_id,
            metadata={"offered_qos_profiles": offered_qos(topic)},
        )
        return ch

    def _refuse_message(self, channel: _Channel, log_ns: int, record: bytes) -> None:
        """What ``_add`` becomes when the file is finished."""
        raise RuntimeError(f"recorder for {self.path} is already finished")


def _joint_state_layout(ch: _Channel, topic: str, key: tuple[Any, ...]) -> None:
    """Check a JointState's names and array lengths (``key``) and cache its record struct on ``ch``."""
    names, frame_id, pos_bytes, vel_bytes, eff_bytes = key
    block, block_end = _names_block(frame_id, names)
    counts = (pos_bytes // 8, vel_bytes // 8, eff_bytes // 8)
    _check_joint_lengths(topic, len(names), *counts)
    ch.set_layout(key, _joint_state_struct(len(block), block_end, *counts), block)
    ch.counts = counts


def _raise_joint_state_error(
    topic: str, names: tuple[Any, ...], frame_id: Any, arrays: tuple[Any, Any, Any], err: Exception
) -> NoReturn:
    """Raise the first problem of a JointState in the order the checks are made: names, shapes, lengths.

    The values' conversion failed (``err``); the checks are made again here in that order so that the
    message does not depend on which array happened to be converted first.
    """
    _names_block(frame_id, names)
    checked = [_floats(v, w) for v, w in zip(arrays, ("position", "velocity", "effort"), strict=True)]
    _check_joint_lengths(topic, len(names), *(len(v) for v in checked))
    if isinstance(err, struct.error):
        raise ValueError(f"{topic}: joint values must be real numbers ({err})") from err
    raise err


class NullRecorder:
    """Drop-in for :class:`Recorder` that writes nothing, for sweeps that do not keep logs."""

    path: Path | None = None

    def __enter__(self) -> NullRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        return None

    @property
    def finished(self) -> bool:
        """Always False: there is nothing to finish."""
        return False

    def finish(self) -> None:
        """Do nothing."""

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Do nothing."""

    def joint_state(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        names: Sequence[str],
        position: Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray = (),
        effort: Sequence[float] | np.ndarray = (),
        *,
        frame_id: str = "",
    ) -> None:
        """Do nothing."""

    def pose(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        frame_id: str,
        position: Sequence[float] | np.ndarray,
        quat_xyzw: Sequence[float] | np.ndarray,
    ) -> None:
        """Do nothing."""

    def vector3(
        self, topic: str, stamp_ns: int, log_ns: int, frame_id: str, xyz: Sequence[float] | np.ndarray
    ) -> None:
        """Do nothing."""

    def tf(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        transforms: Sequence[tuple[str, str, Sequence[float] | np.ndarray, Sequence[float] | np.ndarray]],
    ) -> None:
        """Do nothing."""

    def string(self, topic: str, stamp_ns: int, log_ns: int, text: str) -> None:
        """Do nothing."""
