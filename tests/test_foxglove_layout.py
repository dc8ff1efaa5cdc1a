"""docs/foxglove-layout.json names topics and fields a fresh run's log really has."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import pytest
from conftest import ROOT, SHORT, write_yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from igps_cli.config import load_config
from igps_cli.runner import run_scenario

LAYOUT = ROOT / "docs" / "foxglove-layout.json"
#: /strategy/correction is a JointState (joint_traj, joint_loop) or a PoseStamped (pre_plan): the layout
#: plots both forms, and a run has one, so each path must resolve in one of the two strategies' logs
STRATEGIES = ("joint_traj", "pre_plan")


def _paths(layout: dict) -> list[str]:
    return [s["value"] for c in layout["configById"].values() for s in c.get("paths", [])]


def _resolve(msg, field: str):
    """Follow ``pose.position.x`` or ``position[2]`` on a decoded message (AttributeError if absent)."""
    for part in field.split("."):
        name, index = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", part).groups()
        msg = getattr(msg, name)
        if index is not None:
            msg = msg[int(index)]
    return msg


def _first_messages(run_dir) -> tuple[dict, set[str]]:
    """The first decoded message of every topic of a log, and every frame its tf tree names."""
    out: dict = {}
    frames: set[str] = set()
    with open(run_dir / "log.mcap", "rb") as f:
        for _, channel, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            out.setdefault(channel.topic, msg)
            if channel.topic in ("/tf", "/tf_static"):
                frames |= {n for t in msg.transforms for n in (t.header.frame_id, t.child_frame_id)}
    return out, frames


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, tuple[dict, set[str]]]:
    """Per strategy, the first message of every topic of a fresh run and its tf frames."""
    tmp = tmp_path_factory.mktemp("fox")
    out = {}
    for strategy in STRATEGIES:
        data = {**SHORT, "strategy": strategy}
        cfg = load_config(write_yaml(tmp / f"{strategy}.yaml", data))
        out[strategy] = _first_messages(run_scenario(cfg, out_dir=tmp / "runs").run_dir)
    return out


@pytest.fixture(scope="module")
def first_messages(logs) -> dict:
    """The first decoded message of every topic of a fresh joint_traj run."""
    return logs["joint_traj"][0]


def test_every_plotted_field_is_in_the_log(logs):
    layout = json.loads(LAYOUT.read_text())
    paths = _paths(layout)
    assert paths, "the layout plots nothing"
    for path in paths:
        topic, _, field = path.partition(".")
        found = []
        for strategy, (messages, _) in logs.items():
            if topic not in messages:
                continue
            try:
                value = _resolve(messages[topic], field)
            except (AttributeError, IndexError):
                continue
            assert isinstance(value, float), f"{path} ({strategy}'s log): not a number"
            found.append(strategy)
        assert found, f"{path}: no field {field} on {topic} in any of the logs of {', '.join(STRATEGIES)}"
    # the correction panel's two forms are each the form of one strategy
    correction = [p for p in paths if p.startswith("/strategy/correction.")]
    assert any(".position[" in p for p in correction) and any(".pose." in p for p in correction)


def test_the_3d_panel_draws_the_urdf_and_tf(first_messages, logs):
    layout = json.loads(LAYOUT.read_text())
    (panel,) = [c for key, c in layout["configById"].items() if key.startswith("3D!")]
    urdf = [layer for layer in panel["layers"].values() if layer["layerId"] == "foxglove.Urdf"]
    assert urdf and urdf[0]["topic"] == "/robot_description" and urdf[0]["sourceType"] == "topic"
    # Foxglove draws /robot_description by itself when its topic entry is visible: once is enough
    assert not panel["topics"]["/robot_description"]["visible"]
    for topic in panel["topics"]:
        assert topic in first_messages, topic
    assert {"/tf", "/tf_static", "/robot_description"} <= set(panel["topics"])
    frames = logs["joint_traj"][1]
    # the frame the camera follows (the display frame) is one the log's tf tree has
    assert panel["followTf"] in frames, panel["followTf"]
    # the URDF layer places each link on the frame of its name: the log's tree must have every one
    urdf_root = ET.fromstring(first_messages["/robot_description"].data)
    links = {link.get("name") for link in urdf_root.findall("link")}
    assert links - frames == set()
    # a shown topic is drawn in its header's frame, which the tree must hold too
    for topic, settings in panel["topics"].items():
        header = getattr(first_messages[topic], "header", None)
        if settings.get("visible") and header is not None:
            assert header.frame_id in frames, (topic, header.frame_id)
    for key in panel["transforms"]:  # per-frame settings name frames of the tree
        assert key.removeprefix("frame:") in frames, key
    # every panel the layout tree names is configured, and every configured panel is placed
    placed = set(re.findall(r'"((?:3D|Plot)![^"]+)"', json.dumps(layout["layout"])))
    assert placed == set(layout["configById"])
