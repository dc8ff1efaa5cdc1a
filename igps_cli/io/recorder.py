"""The recorder: a run's log as one MCAP file in the ROS 2 profile, written topic by topic.

:class:`Recorder` is what the rest of the package writes through (and :class:`NullRecorder` where no log is
kept; both satisfy :class:`RecorderLike`, which callers type against). The rest of the log comes from:

* ``igps_cli.io.ros2_messages``: the message definitions, schema texts and offered QoS (pure text);
* ``igps_cli.io.cdr``: the CDR layouts (one ``struct`` per message type, frame ids, names and array
  lengths, cached) and the checks of the values;
* ``igps_cli.io.mcap_writer``: the MCAP file itself (chunks, indexes, summary), byte for byte mcap's.

Each write method costs one ``struct.pack`` of the whole Message record and one call into the writer; the
names it uses are this module's globals and the writer's ``add_record`` is bound once, so keep new work out
of them. The readers of these logs are in ``igps_cli.io.readers``.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any, NoReturn, Protocol

import numpy as np

from igps_cli.io.cdr import (
    ENCAPSULATION,
    NS_PER_S,
    check_joint_lengths,
    doubles,
    fixed,
    floats,
    joint_state_struct,
    names_block,
    prefixed,
    split_stamp,
    stamped_struct,
    tf_struct,
)
from igps_cli.io.mcap_writer import LIBRARY_IDENTIFIER, ChannelState, McapWriter
from igps_cli.io.ros2_messages import (
    JOINT_STATE,
    LATCHED_TOPICS,
    POSE_STAMPED,
    SCHEMAS,
    STRING,
    TF_MESSAGE,
    VECTOR3_STAMPED,
    offered_qos,
)

__all__ = ["LATCHED_TOPICS", "NullRecorder", "Recorder", "RecorderLike", "offered_qos"]

#: one transform as the write methods take it: parent frame, child frame, translation (3,), quaternion xyzw
Transform = tuple[str, str, Sequence[float] | np.ndarray, Sequence[float] | np.ndarray]


class RecorderLike(Protocol):
    """What a run writes its log through: a :class:`Recorder`, or a :class:`NullRecorder` that keeps nothing.

    Type a parameter with this rather than with either class, so that a sweep's null recorder and a real
    log are interchangeable; the methods' arguments are documented on :class:`Recorder`.
    """

    @property
    def path(self) -> Path | None:
        """The file written, or None when nothing is."""

    @property
    def finished(self) -> bool:
        """Whether the log takes no more writes."""

    def __enter__(self) -> RecorderLike: ...

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None: ...

    def finish(self) -> None:
        """Complete the log; idempotent."""

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """An MCAP Metadata record, name -> {key: value}."""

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
        """A sensor_msgs/msg/JointState."""

    def pose(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        frame_id: str,
        position: Sequence[float] | np.ndarray,
        quat_xyzw: Sequence[float] | np.ndarray,
    ) -> None:
        """A geometry_msgs/msg/PoseStamped."""

    def vector3(
        self, topic: str, stamp_ns: int, log_ns: int, frame_id: str, xyz: Sequence[float] | np.ndarray
    ) -> None:
        """A geometry_msgs/msg/Vector3Stamped."""

    def tf(self, topic: str, stamp_ns: int, log_ns: int, transforms: Sequence[Transform]) -> None:
        """A tf2_msgs/msg/TFMessage whose transforms share one stamp."""

    def string(self, topic: str, stamp_ns: int, log_ns: int, text: str) -> None:
        """A std_msgs/msg/String."""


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
            self._writer = McapWriter(self._file, chunk_size=self.CHUNK_SIZE)
            self._writer.start(profile="ros2", library=f"igps-recorder {LIBRARY_IDENTIFIER}")
            # The message path: the writer's add_record, swapped for _refuse_message by finish().
            self._add = self._writer.add_record
            self._schemas: dict[str, int] = {}
            self._channels: dict[str, ChannelState] = {}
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
        sec, nanosec, log_ns = split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, JOINT_STATE)
        names = names if type(names) is tuple else tuple(names)
        try:
            pos = doubles(position, "position")
            vel = doubles(velocity, "velocity")
            eff = doubles(effort, "effort")
        except (struct.error, TypeError, ValueError) as err:
            _raise_joint_state_error(topic, names, frame_id, (position, velocity, effort), err)
        key = (names, frame_id, len(pos), len(vel), len(eff))
        if key != ch.key:
            _joint_state_layout(ch, topic, key)
        n_pos, n_vel, n_eff = ch.counts
        record = ch.st.pack(
            ch.head, ch.seq, log_ns, log_ns, ENCAPSULATION, sec, nanosec, ch.extra,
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
        sec, nanosec, log_ns = split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, POSE_STAMPED)
        if frame_id != ch.key:
            ch.set_layout(frame_id, *stamped_struct(frame_id, (3, 4)))
        try:
            p = doubles(position, "position", 3)
            q = doubles(quat_xyzw, "quat_xyzw", 4)
        except struct.error as err:
            fixed(position, 3, "position")
            fixed(quat_xyzw, 4, "quat_xyzw")
            raise ValueError(f"{topic}: pose values must be real numbers ({err})") from err
        record = ch.st.pack(ch.head, ch.seq, log_ns, log_ns, ENCAPSULATION, sec, nanosec, ch.extra, p, q)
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
        sec, nanosec, log_ns = split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, VECTOR3_STAMPED)
        if frame_id != ch.key:
            ch.set_layout(frame_id, *stamped_struct(frame_id, (3,)))
        try:
            v = doubles(xyz, "xyz", 3)
        except struct.error as err:
            fixed(xyz, 3, "xyz")
            raise ValueError(f"{topic}: vector values must be real numbers ({err})") from err
        record = ch.st.pack(ch.head, ch.seq, log_ns, log_ns, ENCAPSULATION, sec, nanosec, ch.extra, v)
        self._add(ch, log_ns, record)

    def tf(
        self,
        topic: str,
        stamp_ns: int,
        log_ns: int,
        transforms: Sequence[Transform],
    ) -> None:
        """Log a tf2_msgs/msg/TFMessage whose transforms all share one stamp.

        Args:
            topic: MCAP channel topic (``/tf`` or ``/tf_static``).
            stamp_ns: Sample time, int ns (every transform's header.stamp).
            log_ns: Availability time, int ns (MCAP log_time and publish_time).
            transforms: (parent frame, child frame, translation (3,), rotation quaternion xyzw (4,)).
        """
        sec, nanosec, log_ns = split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, TF_MESSAGE)
        frames = tuple([(parent, child) for parent, child, _, _ in transforms])
        if frames != ch.key:
            ch.set_layout(frames, *tf_struct(frames))
        args: list[Any] = [ch.head, ch.seq, log_ns, log_ns, ENCAPSULATION, len(frames)]
        try:
            for (parent, child), (_, _, translation, rotation) in zip(ch.extra, transforms, strict=True):
                if len(rotation) != 4:
                    raise struct.error("rotation length")  # said below, in the order of the checks
                args += (sec, nanosec, parent, child, doubles(translation, "translation", 3), *rotation)
            record = ch.st.pack(*args)
        except struct.error as err:
            for _, _, translation, rotation in transforms:
                fixed(translation, 3, "translation")
                fixed(rotation, 4, "rotation")
            raise ValueError(f"{topic}: transform values must be real numbers ({err})") from err
        self._add(ch, log_ns, record)

    def string(self, topic: str, stamp_ns: int, log_ns: int, text: str) -> None:
        """Log a std_msgs/msg/String (e.g. the URDF on ``/robot_description``).

        std_msgs/String has no header, so ``stamp_ns`` is only validated; ``log_ns`` is the log time.
        """
        _, _, log_ns = split_stamp(stamp_ns, log_ns)
        ch = self._channel(topic, STRING)
        data = ENCAPSULATION + prefixed(text)
        self._check_open()
        self._writer.add_message(ch, log_ns, data, log_ns, ch.seq)

    # -- internals ---------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._file is None:
            raise RuntimeError(f"recorder for {self.path} is already finished")

    def _channel(self, topic: str, schema: str) -> ChannelState:
        ch = self._channels.get(topic)
        if ch is None:
            return self._register(topic, schema)
        if ch.schema != schema:
            raise ValueError(f"topic {topic!r} already carries {ch.schema}, cannot log {schema} on it")
        return ch

    def _register(self, topic: str, schema: str) -> ChannelState:
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise ValueError(f"topic must be a non-empty str, got {topic!r}")
        schema_id = self._schemas.get(schema)
        if schema_id is None:
            schema_id = self._writer.register_schema(name=schema, encoding="ros2msg", data=SCHEMAS[schema])
            self._schemas[schema] = schema_id
        # The ros2 profile lists offered_qos_profiles as required channel metadata (rosbag2 writes it).
        ch = self._channels[topic] = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=schema_id,
            metadata={"offered_qos_profiles": offered_qos(topic)},
        )
        return ch

    def _refuse_message(self, channel: ChannelState, log_ns: int, record: bytes) -> None:
        """What ``_add`` becomes when the file is finished."""
        raise RuntimeError(f"recorder for {self.path} is already finished")


def _joint_state_layout(ch: ChannelState, topic: str, key: tuple[Any, ...]) -> None:
    """Check a JointState's names and array lengths (``key``) and cache its record struct on ``ch``."""
    names, frame_id, pos_bytes, vel_bytes, eff_bytes = key
    block, block_end = names_block(frame_id, names)
    counts = (pos_bytes // 8, vel_bytes // 8, eff_bytes // 8)
    check_joint_lengths(topic, len(names), *counts)
    ch.set_layout(key, joint_state_struct(len(block), block_end, *counts), block)
    ch.counts = counts


def _raise_joint_state_error(
    topic: str, names: tuple[Any, ...], frame_id: Any, arrays: tuple[Any, Any, Any], err: Exception
) -> NoReturn:
    """Raise the first problem of a JointState in the order the checks are made: names, shapes, lengths.

    The values' conversion failed (``err``); the checks are made again here in that order so that the
    message does not depend on which array happened to be converted first.
    """
    names_block(frame_id, names)
    checked = [floats(v, w) for v, w in zip(arrays, ("position", "velocity", "effort"), strict=True)]
    check_joint_lengths(topic, len(names), *(len(v) for v in checked))
    if isinstance(err, struct.error):
        raise ValueError(f"{topic}: joint values must be real numbers ({err})") from err
    raise err


def _ignore(self: object, *args: object, **kwargs: object) -> None:
    """Write nothing."""


class NullRecorder:
    """A :class:`RecorderLike` that writes nothing, for sweeps that keep no logs.

    Every write method is the one no-op :func:`_ignore` (the arguments are not even checked: the runs that
    record check them), so a new method of :class:`Recorder` needs only its name added here;
    ``tests/test_recorder.py`` checks that the two classes offer the same methods.
    """

    path: Path | None = None
    #: never: there is nothing to finish, and writing after ``finish()`` is harmless
    finished = False

    def __enter__(self) -> NullRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        return None

    finish = add_metadata = joint_state = pose = vector3 = tf = string = _ignore


# The names this module held before the message texts, the CDR codec and the MCAP writer moved out of it,
# for code that still imports them from here.
_JOINT_STATE, _POSE_STAMPED, _VECTOR3_STAMPED = JOINT_STATE, POSE_STAMPED, VECTOR3_STAMPED
_NS_PER_S, _McapWriter, _Channel = NS_PER_S, McapWriter, ChannelState
