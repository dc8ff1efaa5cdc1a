"""Readers for the logs ``igps_cli.io.recorder`` writes: one topic as arrays, counts, metadata.

Each takes a log.mcap or the run folder holding it. They deliberately decode with mcap-ros2's own
``DecoderFactory`` rather than with the inverse of the encoder, so that tests reading logs back double as
an independent check of the encoder. They also read files cut short by a crash (no summary, no footer) by
falling back to a streaming read that keeps every complete chunk.
"""

from __future__ import annotations

import errno
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import IO, Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from igps_cli.io.cdr import NS_PER_S
from igps_cli.io.ros2_messages import JOINT_STATE, POSE_STAMPED, VECTOR3_STAMPED
from igps_cli.io.run_folder import LOG_NAME

__all__ = [
    "JointStateSeries",
    "PoseSeries",
    "LogContents",
    "Vector3Series",
    "read_joint_states",
    "read_metadata",
    "read_poses",
    "read_vector3",
    "topic_counts",
    "log_contents",
    "log_integrity",
    "NotMcapError",
]


# What a stream cut short can raise while reading its last, partial record: the library's EndOfFile
# (an McapError), struct.error on a partially read length field, or ValueError-family decode errors.
_TRUNCATION_ERRORS = (McapError, struct.error, ValueError, EOFError)
_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True, eq=False)
class JointStateSeries:
    """All messages of one JointState topic, in log-time order.

    Attributes:
        stamp_ns: (N,) int64 header stamps.
        log_ns: (N,) int64 MCAP log times.
        names: Joint names (identical in every message).
        position: (N, k) float64.
        velocity: (N, k) float64, or (N, 0) when the messages carry no velocities.
        effort: (N, k) float64, or (N, 0).
    """

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass(frozen=True, eq=False)
class PoseSeries:
    """All messages of one PoseStamped topic, in log-time order.

    Attributes:
        stamp_ns: (N,) int64 header stamps.
        log_ns: (N,) int64 MCAP log times.
        frame_id: The (single) header.frame_id; empty when N == 0.
        position: (N, 3) float64.
        quat_xyzw: (N, 4) float64, ROS order x, y, z, w.
    """

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    frame_id: str
    position: np.ndarray
    quat_xyzw: np.ndarray

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass(frozen=True, eq=False)
class Vector3Series:
    """All messages of one Vector3Stamped topic, in log-time order.

    Attributes:
        stamp_ns: (N,) int64 header stamps.
        log_ns: (N,) int64 MCAP log times.
        frame_id: The (single) header.frame_id; empty when N == 0.
        xyz: (N, 3) float64.
    """

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    frame_id: str
    xyz: np.ndarray

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


_Decoded = tuple[Message, Any]


class NotMcapError(ValueError):
    """The file is not an MCAP file at all: empty, or it does not start with the MCAP magic."""


def _log_file(path: str | os.PathLike[str]) -> str | os.PathLike[str]:
    """The log itself: ``path``, or the log.mcap of the run folder ``path`` names.

    Every reader takes either, as ``igps report`` does: a user holds the run folder's name.

    Raises:
        FileNotFoundError: ``path`` is a folder without a log.mcap.
    """
    if not os.path.isdir(path):
        return path
    log = os.path.join(path, LOG_NAME)
    if not os.path.isfile(log):
        raise FileNotFoundError(
            errno.ENOENT, f"a folder with no {LOG_NAME} (a run folder holds its log there)", path
        )
    return log


def _check_magic(f: IO[bytes]) -> None:
    """Refuse a file that is no MCAP at all (empty, or another file's bytes); leave it at its start.

    A file cut short inside the magic itself still counts as MCAP, as ``log_integrity`` has it (truncated).

    Raises:
        NotMcapError: the file is empty or does not start with the MCAP magic.
    """
    head = f.read(len(_MAGIC))
    f.seek(0)
    if not head:
        raise NotMcapError("the file is empty")
    if head != _MAGIC[: len(head)]:
        raise NotMcapError("it does not start with the MCAP magic")


def _open_log(path: str | os.PathLike[str]) -> IO[bytes]:
    """The log (``path``, or its run folder's) opened for reading, refused if it is no MCAP file.

    Why: the readers stream what they can from a file cut short, and a stream of bytes that are not MCAP
    at all ends at once, so a scenario.yaml or an empty file read as a log gave empty series, no error.

    Raises:
        NotMcapError: the file is empty or not MCAP (its message names the file).
    """
    log = _log_file(path)
    f = open(log, "rb")  # the caller closes it (its ``with``)
    try:
        _check_magic(f)
    except NotMcapError as e:
        f.close()
        raise NotMcapError(f"{os.fspath(log)}: not an MCAP file ({e})") from None
    return f


def log_integrity(path: str | os.PathLike[str]) -> str:
    """How whole an MCAP file is: ``"complete"``, ``"truncated"`` or ``"damaged"``.

    Truncated: no trailing magic, the file was cut short (a crash, SIGKILL, a full disk). Damaged: it ends
    like an MCAP file but its footer or summary cannot be read. The readers read both from their complete
    chunks, so this only tells the caller what it has.

    Raises:
        NotMcapError: the file is empty or does not start with the MCAP magic.
    """
    with open(_log_file(path), "rb") as f:
        _check_magic(f)
        if _seeking_summary(f) is not None:
            return "complete"
        f.seek(0, os.SEEK_END)
        size = f.tell()
        if size < 2 * len(_MAGIC):
            return "truncated"
        f.seek(-len(_MAGIC), os.SEEK_END)
        return "damaged" if f.read(len(_MAGIC)) == _MAGIC else "truncated"


def _seeking_summary(f: IO[bytes]) -> SeekingReader | None:
    """Return a seeking reader when the file is complete (trailing magic and a readable summary).

    A crashed run leaves neither, and the seeking reader would then parse whatever bytes happen to sit
    where the footer should be, so the trailing magic is checked first.
    """
    f.seek(0, os.SEEK_END)
    if f.tell() < 8 + 8 + 8:
        return None
    f.seek(-8, os.SEEK_END)
    if f.read(8) != _MAGIC:
        return None
    if not _summary_crc_holds(f):
        return None  # a damaged index would send the seeking reader to the wrong bytes: stream instead
    f.seek(0)
    try:
        reader = SeekingReader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
    except (*_TRUNCATION_ERRORS, OSError):
        return None
    return reader if summary is not None else None


#: the footer record: opcode, record length, summary_start, summary_offset_start, summary_crc
_FOOTER = struct.Struct("<BQQQI")


def _summary_crc_holds(f: IO[bytes]) -> bool:
    """Whether the footer's CRC of the summary section matches its bytes (a CRC of 0 is not checked).

    mcap's seeking reader checks the chunks' CRCs but not the summary's: a flipped byte in a chunk index
    then pointed it at a channel or an offset that does not exist, and a whole log read as "not an igps
    log" although every chunk was intact.
    """
    f.seek(-(_FOOTER.size + len(_MAGIC)), os.SEEK_END)
    footer_at = f.tell()
    opcode, _, summary_start, summary_offset_start, crc = _FOOTER.unpack(f.read(_FOOTER.size))
    if opcode != 0x02 or summary_start > footer_at or summary_offset_start > footer_at:
        return False
    if crc == 0:
        return True
    start = summary_start or footer_at
    f.seek(start)
    summary = f.read(footer_at - start)
    fields = _FOOTER.pack(opcode, 8 + 8 + 4, summary_start, summary_offset_start, 0)[:-4]
    return zlib.crc32(fields, zlib.crc32(summary)) == crc


def _stream_records(f: IO[bytes]) -> Iterator[Any]:
    """Yield records in file order, stopping quietly at a truncated tail (complete chunks are kept)."""
    f.seek(0)
    records = StreamReader(f, validate_crcs=True).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except _TRUNCATION_ERRORS:
            return
        yield record


def _messages(path: str | os.PathLike[str], topic: str, schema_name: str) -> list[_Decoded]:
    """Decode every message of ``topic`` in file order, checking that it carries ``schema_name``."""
    with _open_log(path) as f:
        reader = _seeking_summary(f)
        if reader is not None:
            items = [
                (schema, message, decoded)
                for schema, _, message, decoded in reader.iter_decoded_messages(
                    topics=[topic], log_time_order=False
                )
            ]
        else:
            items = list(_stream_decoded(_stream_records(f), topic))
    for schema, _, _ in items[:1]:
        got = schema.name if schema is not None else "no schema"
        if got != schema_name:
            raise ValueError(f"topic {topic!r} carries {got}, not {schema_name}")
    return [(message, decoded) for _, message, decoded in items]


def _stream_decoded(records: Iterator[Any], topic: str) -> Iterator[tuple[Schema | None, Message, Any]]:
    """Decode the messages of one topic from a record stream, as the seeking reader would."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Callable[[bytes], Any]] = {}
    factory = DecoderFactory()
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None or channel.topic != topic:
                continue
            schema = schemas.get(channel.schema_id)
            decoder = decoders.get(channel.id)
            if decoder is None:
                decoder = factory.decoder_for(channel.message_encoding, schema)
                if decoder is None:
                    raise ValueError(f"topic {topic!r}: no ROS 2 decoder for its encoding/schema")
                decoders[channel.id] = decoder
            yield schema, record, decoder(record.data)


def _order(log_ns: np.ndarray) -> np.ndarray:
    """Stable log-time order, the same whether the file was read by index or streamed."""
    return np.argsort(log_ns, kind="stable")


def _times(msgs: list[_Decoded]) -> tuple[np.ndarray, np.ndarray]:
    stamp = np.array(
        [m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for _, m in msgs], dtype=np.int64
    )
    log = np.array([message.log_time for message, _ in msgs], dtype=np.int64)
    return stamp, log


def _single_frame(msgs: list[_Decoded], topic: str) -> str:
    frames = {m.header.frame_id for _, m in msgs}
    if len(frames) > 1:
        raise ValueError(f"topic {topic!r} mixes frame ids {sorted(frames)}")
    return frames.pop() if frames else ""


def _stack(rows: list[Any], width: int, what: str, topic: str) -> np.ndarray:
    if not rows:
        return np.zeros((0, width))
    lengths = {len(r) for r in rows}
    if lengths == {0}:
        return np.zeros((len(rows), 0))
    if lengths != {width}:
        raise ValueError(f"topic {topic!r}: {what} lengths {sorted(lengths)} do not all match {width} names")
    return np.array(rows, dtype=np.float64).reshape(len(rows), width)


def read_joint_states(path: str | os.PathLike[str], topic: str) -> JointStateSeries:
    """Read every JointState of ``topic`` into arrays (also from a file cut short by a crash).

    Raises:
        ValueError: if the joint names or array lengths change between messages, or the topic holds
            another message type.
    """
    msgs = _messages(path, topic, JOINT_STATE)
    names = tuple(msgs[0][1].name) if msgs else ()
    for _, m in msgs:
        if tuple(m.name) != names:
            raise ValueError(f"topic {topic!r}: joint names change from {names} to {tuple(m.name)}")
    stamp, log = _times(msgs)
    k = len(names)
    position = _stack([m.position for _, m in msgs], k, "position", topic)
    velocity = _stack([m.velocity for _, m in msgs], k, "velocity", topic)
    effort = _stack([m.effort for _, m in msgs], k, "effort", topic)
    idx = _order(log)
    return JointStateSeries(stamp[idx], log[idx], names, position[idx], velocity[idx], effort[idx])


def read_poses(path: str | os.PathLike[str], topic: str) -> PoseSeries:
    """Read every PoseStamped of ``topic`` into arrays (also from a file cut short by a crash).

    Raises:
        ValueError: if the messages use more than one frame_id, or the topic holds another type.
    """
    msgs = _messages(path, topic, POSE_STAMPED)
    stamp, log = _times(msgs)
    position = np.array(
        [[p.position.x, p.position.y, p.position.z] for p in (m.pose for _, m in msgs)], dtype=np.float64
    )
    quat = np.array([[o.x, o.y, o.z, o.w] for o in (m.pose.orientation for _, m in msgs)], dtype=np.float64)
    idx = _order(log)
    return PoseSeries(
        stamp[idx],
        log[idx],
        _single_frame(msgs, topic),
        position.reshape(-1, 3)[idx],
        quat.reshape(-1, 4)[idx],
    )


def read_vector3(path: str | os.PathLike[str], topic: str) -> Vector3Series:
    """Read every Vector3Stamped of ``topic`` into arrays (also from a file cut short by a crash).

    Raises:
        ValueError: if the messages use more than one frame_id, or the topic holds another type.
    """
    msgs = _messages(path, topic, VECTOR3_STAMPED)
    stamp, log = _times(msgs)
    xyz = np.array([[m.vector.x, m.vector.y, m.vector.z] for _, m in msgs], dtype=np.float64)
    idx = _order(log)
    return Vector3Series(stamp[idx], log[idx], _single_frame(msgs, topic), xyz.reshape(-1, 3)[idx])


def topic_counts(path: str | os.PathLike[str]) -> dict[str, int]:
    """Number of messages per topic, from the summary statistics or, if absent, by streaming."""
    counts: dict[str, int] = {}
    with _open_log(path) as f:
        reader = _seeking_summary(f)
        summary = reader.get_summary() if reader is not None else None
        if summary is not None and summary.statistics is not None:
            for channel_id, n in summary.statistics.channel_message_counts.items():
                topic = summary.channels[channel_id].topic
                counts[topic] = counts.get(topic, 0) + n
            return counts
        channels: dict[int, str] = {}
        for record in _stream_records(f):
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                topic = channels[record.channel_id]
                counts[topic] = counts.get(topic, 0) + 1
    return counts


@dataclass(frozen=True)
class LogContents:
    """What a log holds: per topic (in channel order) its ROS 2 type, message count and offered QoS.

    ``start_ns`` and ``end_ns`` are the first and last message log times (int ns; both 0 when empty).
    """

    topics: dict[str, tuple[str, int, str]]
    start_ns: int
    end_ns: int

    @property
    def message_count(self) -> int:
        """Messages on every topic."""
        return sum(n for _, n, _ in self.topics.values())


def log_contents(path: str | os.PathLike[str]) -> LogContents:
    """Topics, types, counts and time span from the summary of a complete file, else by streaming it."""
    with _open_log(path) as f:
        reader = _seeking_summary(f)
        summary = reader.get_summary() if reader is not None else None
        if summary is not None and summary.statistics is not None:
            st = summary.statistics
            topics = {}
            for cid in sorted(summary.channels):
                channel = summary.channels[cid]
                schema = summary.schemas.get(channel.schema_id)
                topics[channel.topic] = (
                    schema.name if schema is not None else "",
                    st.channel_message_counts.get(cid, 0),
                    channel.metadata.get("offered_qos_profiles", ""),
                )
            empty = st.message_count == 0
            return LogContents(
                topics, 0 if empty else st.message_start_time, 0 if empty else st.message_end_time
            )
        schemas: dict[int, str] = {}
        channels: dict[int, str] = {}
        types: dict[str, str] = {}
        qos: dict[str, str] = {}
        counts: dict[str, int] = {}
        start, end = None, 0
        for record in _stream_records(f):
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = record.topic
                types[record.topic] = schemas.get(record.schema_id, "")
                qos[record.topic] = record.metadata.get("offered_qos_profiles", "")
                counts.setdefault(record.topic, 0)
            elif isinstance(record, Message):
                counts[channels[record.channel_id]] += 1
                start = record.log_time if start is None else min(start, record.log_time)
                end = max(end, record.log_time)
    return LogContents({t: (types[t], counts[t], qos[t]) for t in types}, start or 0, end)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """All Metadata records, name -> {key: value} (a later record of the same name wins)."""
    out: dict[str, dict[str, str]] = {}
    with _open_log(path) as f:
        reader = _seeking_summary(f)
        records = reader.iter_metadata() if reader is not None else _stream_records(f)
        for record in records:
            if isinstance(record, Metadata):
                out[record.name] = dict(record.metadata)
    return out
