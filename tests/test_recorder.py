"""igps_cli.io.recorder and .readers against real MCAP files, decoded by mcap / mcap-ros2 independently."""

from __future__ import annotations

import inspect
import io
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import CompressionType
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from igps_cli.io.readers import (
    NotMcapError,
    log_contents,
    read_joint_states,
    read_metadata,
    read_poses,
    read_vector3,
    topic_counts,
)
from igps_cli.io.recorder import NullRecorder, Recorder, RecorderLike

NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
BIG_STAMP = 2**31 + 123_456_789  # > 2**31 ns: sec = 2, exercises the sec/nanosec split
MAGIC = b"\x89MCAP0\r\n"


def decoded(path: Path) -> list[tuple[Any, Any, Any, Any]]:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return list(reader.iter_decoded_messages(log_time_order=False))


def by_topic(path: Path) -> dict[str, list[tuple[Any, Any]]]:
    out: dict[str, list[tuple[Any, Any]]] = {}
    for _, channel, message, msg in decoded(path):
        out.setdefault(channel.topic, []).append((message, msg))
    return out


def stamp_of(msg: Any) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


# --------------------------------------------------------------------------------------------------
# Round trip through mcap-ros2's decoder


def test_round_trip_every_type(tmp_path: Path) -> None:
    path = tmp_path / "all.mcap"
    q = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])
    with Recorder(path) as rec:
        rec.joint_state("/joint_states/true", BIG_STAMP, BIG_STAMP + 7, NAMES, q, q * 2)
        rec.joint_state("/joint_states/true", 3_000_000_000, 3_000_000_001, list(NAMES), q + 1, [])
        rec.joint_state("/joint_states/encoder", 5, 6, NAMES, tuple(np.float64(v) for v in q), (), q * 3)
        rec.pose(
            "/igps/pose",
            BIG_STAMP,
            BIG_STAMP + 1_000_000,
            "igps",
            [1.0, 2.0, 3.0],
            np.array([0.1, 0.2, 0.3, 0.9]),
        )
        rec.vector3("/ee/error", 10, 12, "base", (np.float32(0.5), np.int64(-1), 2e-6))
        rec.tf(
            "/tf",
            20,
            21,
            [
                ("world", "base", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])),
                ("base", "tool0", [0.4, 0.1, 0.6], (0.0, 0.7071067811865476, 0.0, 0.7071067811865476)),
            ],
        )
        rec.string("/robot_description", 0, 0, "<robot name='ür5'>µ ✓ 機械</robot>")
    topics = by_topic(path)

    js = topics["/joint_states/true"]
    assert [m.sequence for m, _ in js] == [0, 1]
    (m0, j0), (m1, j1) = js
    assert (j0.header.stamp.sec, j0.header.stamp.nanosec) == (2, BIG_STAMP - 2 * 10**9)
    assert stamp_of(j0) == BIG_STAMP
    assert (m0.log_time, m0.publish_time) == (BIG_STAMP + 7, BIG_STAMP + 7)
    assert j0.header.frame_id == ""
    assert j0.name == list(NAMES)
    assert j0.position == q.tolist()
    assert j0.velocity == (q * 2).tolist()
    assert j0.effort == []
    assert (j1.header.stamp.sec, j1.header.stamp.nanosec) == (3, 0)
    assert (m1.log_time, m1.publish_time) == (3_000_000_001, 3_000_000_001)
    assert j1.position == (q + 1).tolist() and j1.velocity == [] and j1.effort == []

    ((me, je),) = topics["/joint_states/encoder"]
    assert me.sequence == 0  # sequence counts per channel
    assert je.position == q.tolist() and je.velocity == [] and je.effort == (q * 3).tolist()

    ((mp, p),) = topics["/igps/pose"]
    assert stamp_of(p) == BIG_STAMP and mp.log_time == BIG_STAMP + 1_000_000
    assert p.header.frame_id == "igps"
    assert (p.pose.position.x, p.pose.position.y, p.pose.position.z) == (1.0, 2.0, 3.0)
    o = p.pose.orientation
    assert (o.x, o.y, o.z, o.w) == (0.1, 0.2, 0.3, 0.9)

    ((mv, v),) = topics["/ee/error"]
    assert (stamp_of(v), mv.log_time, v.header.frame_id) == (10, 12, "base")
    assert (v.vector.x, v.vector.y, v.vector.z) == (0.5, -1.0, 2e-6)

    ((mt, tf),) = topics["/tf"]
    assert (mt.log_time, mt.publish_time) == (21, 21)
    assert len(tf.transforms) == 2
    t0, t1 = tf.transforms
    assert (t0.header.frame_id, t0.child_frame_id, stamp_of(t0)) == ("world", "base", 20)
    assert (t1.header.frame_id, t1.child_frame_id, stamp_of(t1)) == ("base", "tool0", 20)
    tr, rot = t1.transform.translation, t1.transform.rotation
    assert (tr.x, tr.y, tr.z) == (0.4, 0.1, 0.6)
    assert (rot.x, rot.y, rot.z, rot.w) == (0.0, 0.7071067811865476, 0.0, 0.7071067811865476)
    assert t0.transform.rotation.w == 1.0

    ((_, s),) = topics["/robot_description"]
    assert s.data == "<robot name='ür5'>µ ✓ 機械</robot>"


def test_non_finite_values_are_written_as_is(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    with Recorder(path) as rec:
        rec.joint_state("/js", 1, 1, ("a", "b", "c"), [math.nan, math.inf, -math.inf])
    ((_, msg),) = by_topic(path)["/js"]
    assert math.isnan(msg.position[0]) and msg.position[1:] == [math.inf, -math.inf]


def _payloads(path: Path) -> list[bytes]:
    with open(path, "rb") as f:
        return [m.data for _, _, m in make_reader(f).iter_messages(log_time_order=False)]


def test_every_kind_of_array_writes_its_float64_values(tmp_path: Path) -> None:
    """A float64 ndarray's bytes are copied as they are, anything else converted value by value: the
    payloads must be the same whatever form the numbers come in (views, byte order, dtype, sequences)."""
    m = np.arange(16, dtype=float).reshape(4, 4) / 7 - 1
    forms = {
        "float64": lambda v: np.array(v, dtype=np.float64),
        "column view": lambda v: np.column_stack([v, v])[:, 1],  # not contiguous
        "big endian": lambda v: np.array(v, dtype=">f8"),
        "list": lambda v: list(v),
        "tuple of numpy floats": lambda v: tuple(np.float64(x) for x in v),
        "float32": lambda v: np.array(v, dtype=np.float32),
        "int64": lambda v: np.round(np.asarray(v) * 100).astype(np.int64),
    }

    def payloads(name: str, form: Any) -> list[bytes]:
        path = tmp_path / f"{name}.mcap"
        with Recorder(path) as rec:
            rec.joint_state("/js", 1, 2, NAMES[:4], form(m[0]), form(m[1]), form(m[2]))
            rec.pose("/p", 1, 2, "base", form(m[2][:3]), form(m[3]))
            rec.vector3("/v", 1, 2, "base", form(m[2][1:]))
            rec.tf("/tf", 1, 2, [("a", "b", form(m[2][:3]), form(m[3]))])
        return _payloads(path)

    exact = payloads("exact", lambda v: np.asarray(v, dtype=np.float64))
    for name, form in forms.items():
        # against the float64 values the form stands for (rounded for float32, int64)
        assert payloads(name, form) == payloads(f"{name}-twin", lambda v, f=form: np.asarray(f(v), float))
        if name not in ("float32", "int64"):
            assert payloads(name, form) == exact, name


def test_first_problem_is_reported_in_check_order(tmp_path: Path) -> None:
    """With several problems the message names the first in the order of the checks (names; shapes;
    lengths; numbers), whichever array the conversion happens to reach first."""
    with Recorder(tmp_path / "order.mcap") as rec:
        with pytest.raises(ValueError, match="expected a str"):
            rec.joint_state("/js", 0, 0, ("a", 1), None)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="effort must be one-dimensional"):
            rec.joint_state("/js", 0, 0, ("a",), None, [], np.zeros((1, 1)))  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="one per name"):
            rec.joint_state("/js", 0, 0, ("a", "b", "c"), ["x", 1.0])
        with pytest.raises(TypeError, match="len"):
            rec.joint_state("/js", 0, 0, ("a",), ["x"], None)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="xyz must have 3 elements"):
            rec.vector3("/v", 0, 0, "base", ["x", 1.0])
        with pytest.raises(ValueError, match="quat_xyzw must have 4 elements"):
            rec.pose("/p", 0, 0, "base", ["x", 0, 0], [0, 0, 1])
        with pytest.raises(ValueError, match="rotation must have 4 elements"):
            rec.tf("/tf", 0, 0, [("a", "b", ["x", 0, 0], [0, 0, 0, 1]), ("b", "c", [0, 0, 0], [1])])
        with pytest.raises(ValueError, match="/tf: transform values must be real numbers"):
            rec.tf("/tf", 0, 0, [("a", "b", ["x", 0, 0], [0, 0, 0, 1])])
        rec.joint_state("/js", 0, 0, ("a",), [1.0])  # still writes after all that
    assert topic_counts(tmp_path / "order.mcap") == {"/js": 1}


# --------------------------------------------------------------------------------------------------
# Byte-for-byte against mcap-ros2's own encoder


def _header(stamp_ns: int, frame_id: str) -> dict[str, Any]:
    return {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": frame_id}


def _case_list() -> list[tuple[str, str, dict[str, Any], Any]]:
    """(topic, method, kwargs for Recorder, message dict for mcap-ros2)."""
    cases: list[tuple[str, str, dict[str, Any], Any]] = []
    rng = np.random.default_rng(1)
    stamp = BIG_STAMP
    for n_names in (0, 1, 2, 3, 5, 6, 7):
        for frame_len in range(0, 9):
            for vel, eff in ((True, True), (False, True), (True, False), (False, False)):
                names = tuple("j" * (i % 4 + 1) + str(i) for i in range(n_names))
                frame = "fabcdefgh"[:frame_len]
                pos = rng.normal(size=n_names)
                v = rng.normal(size=n_names) if vel else np.zeros(0)
                e = rng.normal(size=n_names) if eff else np.zeros(0)
                stamp += 1_234_567
                kwargs = {
                    "stamp_ns": stamp,
                    "log_ns": stamp + 5,
                    "names": names,
                    "position": pos,
                    "velocity": v,
                    "effort": e,
                    "frame_id": frame,
                }
                msg = {
                    "header": _header(stamp, frame),
                    "name": list(names),
                    "position": pos.tolist(),
                    "velocity": v.tolist(),
                    "effort": e.tolist(),
                }
                cases.append((f"/js{n_names}", "joint_state", kwargs, msg))
    for names in (("a", "b"), ("cc", "dd"), ("eee", "f"), ("a", "b")):  # same count, other names
        pos = rng.normal(size=2)
        cases.append(
            (
                "/js_renamed",
                "joint_state",
                {"stamp_ns": stamp, "log_ns": stamp, "names": names, "position": pos},
                {"header": _header(stamp, ""), "name": list(names), "position": pos.tolist(),
                 "velocity": [], "effort": []},
            )
        )  # fmt: skip
    for frame_len in range(0, 10):
        frame = "igps_world"[:frame_len]
        p, qq = rng.normal(size=3), rng.normal(size=4)
        cases.append(
            (
                "/pose",
                "pose",
                {"stamp_ns": stamp, "log_ns": stamp, "frame_id": frame, "position": p, "quat_xyzw": qq},
                {
                    "header": _header(stamp, frame),
                    "pose": {
                        "position": dict(zip("xyz", p.tolist(), strict=True)),
                        "orientation": dict(zip("xyzw", qq.tolist(), strict=True)),
                    },
                },
            )
        )
        cases.append(
            (
                "/vec",
                "vector3",
                {"stamp_ns": stamp, "log_ns": stamp, "frame_id": frame, "xyz": p},
                {"header": _header(stamp, frame), "vector": dict(zip("xyz", p.tolist(), strict=True))},
            )
        )
    for frames in (
        [],
        [("w", "b")],
        [("world", "base"), ("base", "tool0")],
        [("abc", "d"), ("ef", "ghijklm")],
    ):
        transforms = [(pa, ch, rng.normal(size=3), rng.normal(size=4)) for pa, ch in frames]
        cases.append(
            (
                "/tf",
                "tf",
                {"stamp_ns": stamp, "log_ns": stamp, "transforms": transforms},
                {
                    "transforms": [
                        {
                            "header": _header(stamp, pa),
                            "child_frame_id": ch,
                            "transform": {
                                "translation": dict(zip("xyz", t.tolist(), strict=True)),
                                "rotation": dict(zip("xyzw", r.tolist(), strict=True)),
                            },
                        }
                        for pa, ch, t, r in transforms
                    ]
                },
            )
        )
    for text in ("", "a", "abcd", "héllo wörld ✓", "x" * 1001):
        cases.append(("/str", "string", {"stamp_ns": 0, "log_ns": 1, "text": text}, {"data": text}))
    return cases


def test_cdr_bytes_equal_mcap_ros2_encoder(tmp_path: Path) -> None:
    cases = _case_list()
    ours = tmp_path / "ours.mcap"
    with Recorder(ours) as rec:
        for topic, method, kwargs, _ in cases:
            getattr(rec, method)(topic, **kwargs)
    with open(ours, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    schemas = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}

    theirs = tmp_path / "theirs.mcap"
    with open(theirs, "wb") as f, Ros2Writer(f, compression=CompressionType.ZSTD) as w:
        registered = {}
        for topic, _, kwargs, msg in cases:
            schema = schemas[topic]
            if schema.name not in registered:
                registered[schema.name] = w.register_msgdef(schema.name, schema.data.decode())
            w.write_message(topic, registered[schema.name], msg, log_time=kwargs["log_ns"])

    def payloads(path: Path) -> list[bytes]:
        with open(path, "rb") as f:
            return [m.data for _, _, m in make_reader(f).iter_messages(log_time_order=False)]

    mine, ref = payloads(ours), payloads(theirs)
    assert len(mine) == len(ref) == len(cases)
    for (topic, _, kwargs, _), a, b in zip(cases, mine, ref, strict=True):
        assert a == b, f"{topic} {kwargs}"
        assert a[:4] == b"\x00\x01\x00\x00"


def _write_through(
    writer: Any, messages: list[tuple[int, int, bytes, int]], *, stop_at: int | None = None
) -> None:
    """Drive mcap's Writer interface: metadata and channels at the start and midway, many messages.

    Halfway a schema whose record alone exceeds the chunk size is registered (mcap ends the chunk on
    such a record too) with a channel on it; ``stop_at`` finishes the file that many messages in.
    """
    writer.start(profile="ros2", library="test")
    writer.add_metadata("m", {"k": "v"})
    schema = writer.register_schema(name="std_msgs/msg/String", encoding="ros2msg", data=b"string data\n")
    channels = [writer.register_channel(f"/t{i}", "cdr", schema, {"q": ""}) for i in range(3)]
    for i, (channel, log_ns, data, seq) in enumerate(messages[:stop_at]):
        if i == len(messages) // 3:
            writer.add_metadata("midway", {"a": "b", "c": ""})
        if i == len(messages) // 2:
            big = writer.register_schema(name="big", encoding="ros2msg", data=b"#" * 3000)
            channels.append(writer.register_channel("/late", "cdr", big, {}))
        writer.add_message(channels[channel % len(channels)], log_ns, data, log_ns + 1, seq)
    writer.finish()


@pytest.mark.parametrize("stop_at", [None, 333, 0])
def test_writer_writes_the_stock_writers_bytes(stop_at: int | None) -> None:
    """The recorder's MCAP writer against mcap's own, byte for byte.

    Several chunks, four channels (one registered late), metadata between chunks, log times out of order
    and payloads of many sizes: every record the summary and the indexes hold (statistics, chunk and
    message indexes, CRCs) must come out the same, also for a file finished in the middle of a chunk
    (333 messages) and for one with no message at all.
    """
    from mcap.writer import Writer

    from igps_cli.io.mcap_writer import McapWriter

    rng = np.random.default_rng(3)
    messages = [
        (int(rng.integers(4)), int(rng.integers(10**12)), rng.bytes(int(rng.integers(0, 300))), i)
        for i in range(400)
    ]
    stock, lean = io.BytesIO(), io.BytesIO()
    _write_through(
        Writer(stock, chunk_size=2048, compression=CompressionType.ZSTD), messages, stop_at=stop_at
    )
    _write_through(McapWriter(lean, chunk_size=2048), messages, stop_at=stop_at)
    with io.BytesIO(stock.getvalue()) as f:
        chunks = make_reader(f).get_summary().statistics.chunk_count
    assert chunks == 0 if stop_at == 0 else chunks > (5 if stop_at is None else 2)
    assert lean.getvalue() == stock.getvalue()


def _run_like_log(path: Path, ticks: int, *, raise_at: int | None = None) -> None:
    """A log with a run's mix, per 125 Hz control tick: four JointStates with one to three arrays, two
    poses from matrix columns, an iGPS pose logged on arrival (log time after the stamp) on every third
    tick, a TF on every fifth; after the motion, a pose and a vector per tick stamped back in time.

    ``raise_at`` raises RuntimeError inside the ``with`` block at that tick (the file is still finished).
    """
    rng = np.random.default_rng(5)
    dt = 8_000_000
    with Recorder(path, metadata={"scenario": {"yaml": "a: 1\n"}, "igps": {"seed": "5"}}) as rec:
        rec.string("/robot_description", 0, 0, "<robot name='ur5'/>" * 20)
        rec.tf("/tf_static", 0, 0, [("world", "base", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))])
        for k in range(ticks):
            if k == raise_at:
                raise RuntimeError("boom")
            ns = k * dt
            q, qd, qdd, tau = rng.normal(size=(4, 6))
            T = np.eye(4)
            T[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
            T[:3, 3] = rng.normal(size=3)
            quat = rng.normal(size=4)
            rec.joint_state("/joint_states/desired", ns, ns, NAMES, q, qd, qdd)
            rec.joint_state("/joint_states/command", ns, ns, NAMES, q, qd, tau)
            rec.joint_state("/joint_states/true", ns, ns, NAMES, q + 1e-3, qd)
            rec.joint_state("/joint_states/encoder", max(ns - dt, 0), ns, NAMES, q, qd)
            rec.joint_state("/joint_states/estimate", ns, ns, NAMES, q)
            rec.pose("/ee/desired", ns, ns, "base", T[:3, 3], quat)
            rec.pose("/ee/true", ns, ns, "base", T[:3, 3] + 1e-4, quat.tolist())
            if k % 3 == 0:
                rec.pose("/igps/pose", ns, ns + 3 * dt, "igps", T[:3, 3], quat)
            if k % 5 == 0:
                rec.tf("/tf", ns, ns, [("base", "tool0", T[:3, 3], quat)])
            if k == ticks // 2:
                rec.add_metadata("midway", {"tick": str(k)})
        for k in range(ticks):
            ns = k * dt
            rec.pose("/ee/motion", ns, ns, "base", rng.normal(size=3), rng.normal(size=4))
            rec.vector3("/ee/error", ns, ns, "base", rng.normal(size=3))


def _stock_copy(path: Path) -> bytes:
    """The same file written by mcap's own Writer: every record of the data section replayed in order."""
    from mcap.records import Channel, DataEnd, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer

    out = io.BytesIO()
    writer = Writer(out, chunk_size=Recorder.CHUNK_SIZE, compression=CompressionType.ZSTD)
    with open(path, "rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, Header):
                writer.start(profile=record.profile, library=record.library)
            elif isinstance(record, Schema):
                assert writer.register_schema(record.name, record.encoding, record.data) == record.id
            elif isinstance(record, Channel):
                channel_id = writer.register_channel(
                    record.topic, record.message_encoding, record.schema_id, record.metadata
                )
                assert channel_id == record.id
            elif isinstance(record, Message):
                writer.add_message(
                    record.channel_id, record.log_time, record.data, record.publish_time, record.sequence
                )
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, record.metadata)
            elif isinstance(record, DataEnd):
                break
    writer.finish()
    return out.getvalue()


@pytest.mark.parametrize("raise_at", [None, 700])
def test_recorder_file_equals_the_stock_writers(tmp_path: Path, raise_at: int | None) -> None:
    """A run-like log of many chunks, and one cut short by an exception mid-chunk, are the bytes mcap's
    Writer writes for the same records (the payloads themselves are checked against mcap-ros2 above)."""
    path = tmp_path / "run.mcap"
    if raise_at is None:
        _run_like_log(path, 1000)
    else:
        with pytest.raises(RuntimeError, match="boom"):
            _run_like_log(path, 1000, raise_at=raise_at)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.chunk_count >= 5
    assert summary.statistics.metadata_count == 3  # the midway one included
    last = summary.chunk_indexes[-1]
    assert last.uncompressed_size < Recorder.CHUNK_SIZE  # the last chunk was ended by finish()
    assert path.read_bytes() == _stock_copy(path)
    series = read_joint_states(path, "/joint_states/encoder")
    assert len(series) == (1000 if raise_at is None else raise_at)
    assert np.all(np.diff(series.log_ns) == 8_000_000)


# --------------------------------------------------------------------------------------------------
# File structure, schema text


def test_ros2_profile_encodings_and_indexes(tmp_path: Path) -> None:
    path = tmp_path / "p.mcap"
    with Recorder(path, metadata={"igps": {"version": "0.1.0", "seed": "7"}}) as rec:
        for i in range(3000):
            rec.joint_state(
                "/js", i * 8_000_000, i * 8_000_000, NAMES, np.full(6, i * 1e-3), np.ones(6), np.ones(6)
            )
        rec.pose("/p", 0, 0, "base", [0, 0, 0], [0, 0, 0, 1])
        rec.string("/s", 0, 0, "x")
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        assert sum(1 for _ in reader.iter_messages()) == 3002  # chunk CRCs validate
    assert header.profile == "ros2"
    assert "igps" in header.library and "mcap-python" in header.library
    assert summary is not None and summary.statistics is not None
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {s.name for s in summary.schemas.values()} == {
        "sensor_msgs/msg/JointState",
        "geometry_msgs/msg/PoseStamped",
        "std_msgs/msg/String",
    }
    assert len(summary.channels) == 3
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        # the ros2 profile's required key, as rosbag2 writes it: a YAML list of one reliable profile
        (qos,) = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert qos["reliability"] == 1 and qos["durability"] == (
            1 if channel.topic == "/robot_description" else 2
        )
    assert len(summary.chunk_indexes) > 1  # small chunks: a crash loses little
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
    assert all(ci.uncompressed_size <= Recorder.CHUNK_SIZE + 1024 for ci in summary.chunk_indexes)
    assert summary.metadata_indexes and summary.metadata_indexes[0].name == "igps"
    assert summary.statistics.message_count == 3002


_PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
}  # fmt: skip


def test_schema_text_is_in_rosbag2_form_and_self_contained(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    with Recorder(path) as rec:
        rec.joint_state("/js", 0, 0, ("a",), [1.0])
        rec.pose("/p", 0, 0, "base", [0, 0, 0], [0, 0, 0, 1])
        rec.vector3("/v", 0, 0, "base", [0, 0, 0])
        rec.tf("/tf", 0, 0, [("a", "b", [0, 0, 0], [0, 0, 0, 1])])
        rec.string("/s", 0, 0, "x")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    texts = {s.name: s.data.decode() for s in summary.schemas.values()}
    assert "MSG: std_msgs/Header" in texts["sensor_msgs/msg/JointState"].splitlines()
    assert "int32 sec" in texts["geometry_msgs/msg/PoseStamped"].splitlines()
    for name, text in texts.items():
        lines = text.splitlines()
        assert "/msg/" not in text, name  # Foxglove's parser rejects `MSG: pkg/msg/Type`
        seps = [ln for ln in lines if set(ln) == {"="}]
        assert all(ln == "=" * 80 for ln in seps), name
        if name != "std_msgs/msg/String":
            assert seps, name
        # Strict reading: each complex field type is defined exactly once, by full or package-relative name.
        blocks = re.split(r"^=+$\n", text, flags=re.MULTILINE)
        defined = {name.replace("/msg/", "/"): blocks[0]}
        for block in blocks[1:]:
            first, _, body = block.partition("\n")
            assert first.startswith("MSG: ")
            defined[first[5:]] = body
        assert len(defined) == len(blocks)
        for type_name, body in defined.items():
            own_pkg = type_name.split("/")[0]
            for line in body.splitlines():
                ftype = line.split()[0].removesuffix("[]")
                if ftype in _PRIMITIVES:
                    continue
                full = ftype if "/" in ftype else f"{own_pkg}/{ftype}"
                assert full in defined, (name, type_name, ftype)


# --------------------------------------------------------------------------------------------------
# Crashes, exceptions


def _write_many(path: Path, n: int) -> np.ndarray:
    q = np.random.default_rng(2).normal(size=(n, 6))
    with Recorder(path, metadata={"scenario": {"yaml": "a: 1"}}) as rec:
        rec.string("/robot_description", 0, 0, "<robot/>")
        for i in range(n):
            rec.joint_state("/js", i * 2_000_000, i * 2_000_000 + 1, NAMES, q[i], q[i] * 0.5)
    return q


def _check_prefix(series: Any, q: np.ndarray) -> int:
    n = len(series)
    assert series.names == NAMES
    np.testing.assert_array_equal(series.position, q[:n])
    np.testing.assert_array_equal(series.velocity, q[:n] * 0.5)
    assert series.effort.shape == (n, 0)
    np.testing.assert_array_equal(series.stamp_ns, np.arange(n) * 2_000_000)
    np.testing.assert_array_equal(series.log_ns, np.arange(n) * 2_000_000 + 1)
    return n


@pytest.mark.parametrize("cut", ["minus_2000_bytes", "inside_last_chunk"])
def test_truncated_file_keeps_complete_chunks(tmp_path: Path, cut: str) -> None:
    full = tmp_path / "full.mcap"
    n_written = 4000
    q = _write_many(full, n_written)
    data = full.read_bytes()
    with open(full, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 3
    last = summary.chunk_indexes[-1]
    end = len(data) - 2000 if cut == "minus_2000_bytes" else last.chunk_start_offset + last.chunk_length // 2
    cut_path = tmp_path / "cut.mcap"
    cut_path.write_bytes(data[:end])
    with open(cut_path, "rb") as f, pytest.raises(McapError):  # footer and summary are gone
        make_reader(f).get_summary()

    series = read_joint_states(cut_path, "/js")
    n = _check_prefix(series, q)
    assert 0 < n <= n_written
    if cut == "inside_last_chunk":
        assert n < n_written  # the partial chunk is dropped, the complete ones are kept
    else:
        assert n == n_written  # 2000 bytes only reach into the summary and the last message index
    counts = topic_counts(cut_path)
    assert counts == {"/robot_description": 1, "/js": n}
    assert read_metadata(cut_path) == {"scenario": {"yaml": "a: 1"}}


def test_file_of_a_killed_process_is_readable(tmp_path: Path) -> None:
    """What is on disk while the recorder is still open is what a SIGKILL would leave behind."""
    path = tmp_path / "live.mcap"
    q = np.random.default_rng(3).normal(size=(4000, 6))
    with Recorder(path) as rec:
        for i in range(4000):
            rec.joint_state("/js", i * 2_000_000, i * 2_000_000 + 1, NAMES, q[i], q[i] * 0.5)
        snapshot = tmp_path / "killed.mcap"
        shutil.copyfile(path, snapshot)
    n = _check_prefix(read_joint_states(snapshot, "/js"), q)
    assert 0 < n < 4000
    assert len(read_joint_states(path, "/js")) == 4000


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_exception_inside_with_still_finishes_file(tmp_path: Path, exc: type[BaseException]) -> None:
    path = tmp_path / "exc.mcap"
    with pytest.raises(exc), Recorder(path, metadata={"igps": {"seed": "1"}}) as rec:
        for i in range(10):
            rec.pose("/ee/true", i, i, "base", [i, 0, 0], [0, 0, 0, 1])
        raise exc("boom")
    assert rec.finished
    assert path.read_bytes()[-8:] == MAGIC
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 10
    np.testing.assert_array_equal(read_poses(path, "/ee/true").position[:, 0], np.arange(10))
    assert read_metadata(path) == {"igps": {"seed": "1"}}


def test_non_seekable_stream_reads_a_complete_file(tmp_path: Path) -> None:
    path = tmp_path / "ns.mcap"
    _write_many(path, 1500)

    class Pipe(io.RawIOBase):
        def __init__(self, data: bytes) -> None:
            self._buf = io.BytesIO(data)

        def readable(self) -> bool:
            return True

        def seekable(self) -> bool:
            return False

        def readinto(self, b: Any) -> int:
            chunk = self._buf.read(len(b))
            b[: len(chunk)] = chunk
            return len(chunk)

    reader = make_reader(io.BufferedReader(Pipe(path.read_bytes())), decoder_factories=[DecoderFactory()])
    assert isinstance(reader, NonSeekingReader)
    msgs = [m for _, ch, _, m in reader.iter_decoded_messages(log_time_order=False) if ch.topic == "/js"]
    assert len(msgs) == 1500


# --------------------------------------------------------------------------------------------------
# Input checking, lifecycle


def test_bad_input_is_rejected(tmp_path: Path) -> None:
    with Recorder(tmp_path / "bad.mcap") as rec:
        rec.joint_state("/js", 0, 0, ("a",), [0.0])
        with pytest.raises(ValueError, match="already carries"):
            rec.pose("/js", 0, 0, "base", [0, 0, 0], [0, 0, 0, 1])
        with pytest.raises(ValueError, match="log_ns"):
            rec.joint_state("/js", 0, 1.0, ("a",), [0.0])  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="stamp_ns"):
            rec.pose("/p", 0.5, 0, "base", [0, 0, 0], [0, 0, 0, 1])  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="stamp_ns"):
            rec.vector3("/v", -1, 0, "base", [0, 0, 0])
        with pytest.raises(ValueError, match="log_ns"):
            rec.vector3("/v", 0, -5, "base", [0, 0, 0])
        with pytest.raises(ValueError):
            rec.vector3("/v", 0, True, "base", [0, 0, 0])
        with pytest.raises(ValueError, match="stamp_ns"):
            rec.vector3("/v", 2**31 * 10**9, 0, "base", [0, 0, 0])  # sec would overflow int32
        with pytest.raises(ValueError, match="one per name"):
            rec.joint_state("/js", 0, 0, ("a", "b"), [0.0, 1.0], [1.0])
        with pytest.raises(ValueError, match="4 elements"):
            rec.pose("/p", 0, 0, "base", [0, 0, 0], [0, 0, 1])
        with pytest.raises(ValueError, match="one-dimensional"):
            rec.joint_state("/js", 0, 0, ("a", "b"), np.zeros((2, 1)))
        with pytest.raises(ValueError, match="real numbers"):
            rec.vector3("/v", 0, 0, "base", ["x", 0, 0])
        with pytest.raises(ValueError, match="must be str"):
            rec.add_metadata("m", {"k": 1})  # type: ignore[dict-item]
        # numpy integer times are fine
        rec.joint_state("/js", np.int64(5), np.uint64(6), ("a",), np.array([1.0]))
    rec.finish()  # idempotent
    with pytest.raises(RuntimeError, match="finished"):
        rec.joint_state("/js", 0, 0, ("a",), [0.0])
    with pytest.raises(RuntimeError, match="finished"):
        rec.string("/new", 0, 0, "x")
    s = read_joint_states(tmp_path / "bad.mcap", "/js")
    np.testing.assert_array_equal(s.stamp_ns, [0, 5])
    np.testing.assert_array_equal(s.position, [[0.0], [1.0]])


def test_null_recorder_offers_what_recorder_and_its_protocol_offer(tmp_path: Path) -> None:
    """The null recorder's methods are one shared no-op: each of Recorder's must be there by name, and the
    protocol callers type against must declare them with Recorder's own signatures."""

    def public(cls: type) -> set[str]:
        return {n for n, _ in inspect.getmembers(cls, callable) if not n.startswith("_")}

    assert public(Recorder) == public(NullRecorder) == public(RecorderLike)
    for name in public(Recorder):
        assert inspect.signature(getattr(RecorderLike, name)) == inspect.signature(getattr(Recorder, name)), (
            name
        )
    assert {"path", "finished"} <= set(vars(RecorderLike)) and NullRecorder.finished is False
    with NullRecorder() as rec:
        rec.joint_state("/js", 0, 0, NAMES, np.zeros(6))
        rec.pose("/p", 0, 0, "base", [0, 0, 0], [0, 0, 0, 1])
        rec.vector3("/v", 0, 0, "base", [0, 0, 0])
        rec.tf("/tf", 0, 0, [])
        rec.string("/s", 0, 0, "x")
        rec.add_metadata("m", {})
    rec.finish()
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------------
# Reader helpers


def test_reader_helpers(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    q = np.arange(5 * 6, dtype=float).reshape(5, 6)
    with Recorder(path, metadata={"scenario": {"yaml": "x: 1\n"}}) as rec:
        rec.add_metadata("igps", {"version": "0.1.0", "seed": "42"})
        # logged out of order: the series comes back in log-time order
        for i in (0, 2, 1, 3, 4):
            rec.joint_state("/kf/sensor_0", i * 10, i * 10 + 3, NAMES, q[i])
            rec.pose("/ee/true", i * 10, i * 10, "base", q[i, :3], q[i, 2:])
            rec.vector3("/ee/error", i * 10, i * 10, "base", q[i, 3:])
        rec.tf("/tf_static", 0, 0, [("world", "base", [0, 0, 0], [0, 0, 0, 1])])
    js = read_joint_states(path, "/kf/sensor_0")
    assert len(js) == 5 and js.names == NAMES
    assert js.stamp_ns.dtype == np.int64 and js.log_ns.dtype == np.int64
    np.testing.assert_array_equal(js.stamp_ns, np.arange(5) * 10)
    np.testing.assert_array_equal(js.log_ns, np.arange(5) * 10 + 3)
    np.testing.assert_array_equal(js.position, q)
    assert js.position.dtype == np.float64
    assert js.velocity.shape == (5, 0) and js.effort.shape == (5, 0)

    poses = read_poses(path, "/ee/true")
    assert poses.frame_id == "base"
    np.testing.assert_array_equal(poses.position, q[:, :3])
    np.testing.assert_array_equal(poses.quat_xyzw, q[:, 2:6])
    np.testing.assert_array_equal(poses.stamp_ns, np.arange(5) * 10)

    vec = read_vector3(path, "/ee/error")
    assert vec.frame_id == "base"
    np.testing.assert_array_equal(vec.xyz, q[:, 3:])

    assert topic_counts(path) == {"/kf/sensor_0": 5, "/ee/true": 5, "/ee/error": 5, "/tf_static": 1}
    assert read_metadata(path) == {"scenario": {"yaml": "x: 1\n"}, "igps": {"version": "0.1.0", "seed": "42"}}

    empty = read_joint_states(path, "/nothing")
    assert len(empty) == 0 and empty.position.shape == (0, 0) and empty.names == ()
    assert read_poses(path, "/nothing").position.shape == (0, 3)
    with pytest.raises(ValueError, match="carries"):
        read_poses(path, "/kf/sensor_0")


@pytest.mark.parametrize("content", [b"", b"name: short\nseed: 3\n", b"\x89PNG\r\n\x1a\n" + bytes(64)])
def test_readers_refuse_a_file_that_is_not_mcap(tmp_path: Path, content: bytes) -> None:
    """A scenario.yaml or an empty file given as the log is an error, not a log with no messages."""
    path = tmp_path / "not.mcap"
    path.write_bytes(content)
    why = "the file is empty" if not content else "it does not start with the MCAP magic"
    for read in (
        lambda: read_poses(path, "/ee/true"),
        lambda: read_joint_states(path, "/joint_states/true"),
        lambda: read_vector3(path, "/ee/error"),
        lambda: topic_counts(path),
        lambda: log_contents(path),
        lambda: read_metadata(path),
    ):
        with pytest.raises(NotMcapError, match=re.escape(f"{path}: not an MCAP file ({why})")):
            read()


def test_readers_still_read_a_log_cut_short_inside_its_magic(tmp_path: Path) -> None:
    path = tmp_path / "cut.mcap"
    path.write_bytes(b"\x89MCA")
    assert len(read_poses(path, "/ee/true")) == 0 and topic_counts(path) == {}


def test_recorder_bench_runs() -> None:
    """``make bench``'s recorder figure runs on the recorder as it is (the mix of a run, counted)."""
    from benchmarks.bench import bench_recorder

    result = bench_recorder(ticks=30, repeats=1)
    assert result["messages"] == 30 * 8 + 10 * 3 + 30 * 2  # per tick, every 3rd, after
    assert result["per_message_us"] > 0


def test_the_names_the_recorder_module_held_before_its_split_still_import_from_it() -> None:
    from igps_cli.io import cdr, mcap_writer, ros2_messages
    from igps_cli.io.recorder import (
        _JOINT_STATE,
        _NS_PER_S,
        _POSE_STAMPED,
        _VECTOR3_STAMPED,
        LATCHED_TOPICS,
        _McapWriter,
        offered_qos,
    )

    assert (_JOINT_STATE, _POSE_STAMPED, _VECTOR3_STAMPED) == (
        ros2_messages.JOINT_STATE,
        ros2_messages.POSE_STAMPED,
        ros2_messages.VECTOR3_STAMPED,
    )
    assert _NS_PER_S == cdr.NS_PER_S and _McapWriter is mcap_writer.McapWriter
    assert LATCHED_TOPICS is ros2_messages.LATCHED_TOPICS and offered_qos is ros2_messages.offered_qos
