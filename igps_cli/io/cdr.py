"""ROS 2 CDR for the recorder's few message types: struct layouts built once, value checks made per message.

Why hand-written CDR: a run logs about ten topics at the control rate, and mcap-ros2's generic Python
encoder (about 30 k messages/s) would make logging cost more than simulating. The handful of message
types used here have fixed layouts, so each message is one ``struct.pack`` call, of its whole MCAP
Message record (record head and CDR payload), with a format string that is built here once per (type,
frame ids, names, array lengths) and cached on the channel by the recorder; float64 arrays go in as their
bytes.

CDR rules implemented (XCDR1, little endian, as ROS 2 / Fast-CDR write it):

* every payload starts with the encapsulation header ``00 01 00 00``; alignment is measured from the
  first byte *after* it;
* a primitive of size n is aligned to n (float64 to 8, int32/uint32 to 4);
* a string is a uint32 length that counts the NUL terminator, then the UTF-8 bytes and a NUL;
* a sequence is a uint32 count, then its elements, each aligned to its own size (an empty float64
  sequence therefore adds no padding).

The layout builders run once per cache miss, never per message; the checks (:func:`split_stamp`,
:func:`doubles`) run on every message and are written for that.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np

__all__ = [
    "ENCAPSULATION",
    "NS_PER_S",
    "check_joint_lengths",
    "doubles",
    "fixed",
    "floats",
    "joint_state_struct",
    "names_block",
    "prefixed",
    "split_stamp",
    "stamped_struct",
    "tf_struct",
]

# --------------------------------------------------------------------------------------------------
# Layouts: run once per cache miss, never per message.

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, options 0
NS_PER_S = 1_000_000_000
_MAX_STAMP_NS = (2**31) * NS_PER_S  # header.stamp.sec is an int32
_MAX_LOG_NS = 2**64  # MCAP log_time / publish_time are uint64
_CACHE_SIZE = 1024

#: the head of an MCAP Message record that a message struct packs in front of its CDR payload: the
#: constant opcode, record length and channel id (one argument, pre-packed per channel and layout by
#: ``igps_cli.io.mcap_writer.ChannelState``: 11 bytes), then sequence, log time and publish time
_RECORD_HEAD_FMT = "<11sIQQ"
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


def prefixed(text: str) -> bytes:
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
def names_block(frame_id: str, names: tuple[str, ...]) -> tuple[bytes, int]:
    """Encode the constant part of a JointState after the stamp: frame_id and the name sequence.

    Returns the bytes and the CDR offset at which they end, which fixes the alignment of the numeric
    arrays that follow.
    """
    frame = prefixed(frame_id)
    encoded = [prefixed(n) for n in names]
    lay = _header_layout(frame)
    lay.prim("I", 4)
    for e in encoded:
        lay.string(e)
    full = lay.payload().pack(ENCAPSULATION, 0, 0, frame, len(encoded), *encoded)
    return full[12:], lay.offset  # drop encapsulation (4) and stamp (8)


@lru_cache(maxsize=_CACHE_SIZE)
def joint_state_struct(block_len: int, block_end: int, n_pos: int, n_vel: int, n_eff: int) -> struct.Struct:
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
def stamped_struct(frame_id: str, runs: tuple[int, ...]) -> tuple[struct.Struct, bytes]:
    """Record struct for a Header and float64 runs (PoseStamped: 3 + 4, Vector3Stamped: 3), and the frame.

    The frame comes back as the prefixed string the struct takes.
    """
    frame = prefixed(frame_id)
    lay = _header_layout(frame)
    for n in runs:
        lay.doubles(n)
    return lay.record(), frame


@lru_cache(maxsize=_CACHE_SIZE)
def tf_struct(frames: tuple[tuple[str, str], ...]) -> tuple[struct.Struct, tuple[tuple[bytes, bytes], ...]]:
    """Record struct for a TFMessage with the given (parent, child) frame pairs, and their prefixed names."""
    encoded = tuple((prefixed(p), prefixed(c)) for p, c in frames)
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
# Input checks shared by the recorder's write methods.


def split_stamp(stamp_ns: Any, log_ns: Any) -> tuple[int, int, int]:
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
    sec, nanosec = divmod(stamp_ns, NS_PER_S)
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


def doubles(values: Any, what: str, n: int = -1) -> bytes:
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


def floats(values: Any, what: str) -> Sequence[Any]:
    """The checks ``doubles`` makes, without converting: to report the first of several problems."""
    if isinstance(values, np.ndarray):
        if values.ndim != 1:
            raise ValueError(f"{what} must be one-dimensional, got shape {values.shape}")
        return values.tolist()
    return values


def fixed(values: Any, n: int, what: str) -> Sequence[Any]:
    """The checks of :func:`floats` and the length: to say which of a pose's arrays is wrong, and how."""
    values = floats(values, what)
    if len(values) != n:
        raise ValueError(f"{what} must have {n} elements, got {len(values)}")
    return values


def check_joint_lengths(topic: str, k: int, n_pos: int, n_vel: int, n_eff: int) -> None:
    """Refuse a JointState whose arrays are neither empty nor one value per name, as ROS requires."""
    if (n_pos and n_pos != k) or (n_vel and n_vel != k) or (n_eff and n_eff != k):
        raise ValueError(
            f"{topic}: position/velocity/effort must be empty or have {k} elements (one per name), "
            f"got {n_pos}/{n_vel}/{n_eff}"
        )
