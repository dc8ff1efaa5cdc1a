"""The log's tf tree alone places every link of the true arm, the iGPS frame and its readings.

Foxglove draws the URDF in ``/robot_description`` on the frames ``/tf`` and ``/tf_static`` give; so a fresh
run's tree, rebuilt at several stamps the way a tf buffer does (per edge the newest transform at or before
the stamp, the static ones always), must hold every link of that URDF under one root, at the true robot's
forward kinematics of ``/joint_states/true`` (PyBullet's, of the world the run simulated), with tool0 at
``/ee/true``.
"""

from __future__ import annotations

import bisect
import xml.etree.ElementTree as ET
from collections import defaultdict

import numpy as np
import pytest
from conftest import SHORT, URDF, write_yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from igps_cli.config import load_config
from igps_cli.kinematics import JOINT_NAMES, fk, load_chain, matrix_from_quat, transform
from igps_cli.runner import STREAMS, run_scenario
from igps_cli.tf_tree import LinkTree, urdf_joints
from igps_cli.world import World, import_pybullet, sample_kinematic_errors

#: the log's positions against the truth's (m); PyBullet reports link states in float32, about 1e-7 off
TOL_M = 1e-6
#: the same for the rotation matrices' elements
TOL_ROT = 1e-6

#: SHORT's flexible, loaded arm with kinematic errors too: the true arm is millimetres off the nominal one
SCENARIO = {
    **SHORT,
    "robot": {
        **SHORT["robot"],
        "errors": {**SHORT["robot"]["errors"], "origin_sigma_mm": 1.0, "origin_sigma_deg": 0.1},
    },
}


def _stamp(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _pose(msg_pose) -> np.ndarray:
    p, q = msg_pose.position, msg_pose.orientation
    return transform(matrix_from_quat(np.array([q.x, q.y, q.z, q.w])), np.array([p.x, p.y, p.z]))


def _transform(tf) -> np.ndarray:
    t, q = tf.translation, tf.rotation
    return transform(matrix_from_quat(np.array([q.x, q.y, q.z, q.w])), np.array([t.x, t.y, t.z]))


class Log:
    """What a fresh run's log says: its URDF, its tf edges, true joint states, true and measured poses."""

    def __init__(self, path) -> None:
        self.static: dict[str, tuple[str, np.ndarray]] = {}  # child -> (parent, transform)
        #: child -> (parent, stamps, transforms), in stamp order
        self.moving: dict[str, tuple[str, list[int], list[np.ndarray]]] = {}
        edges: dict[tuple[str, str], list[tuple[int, np.ndarray]]] = defaultdict(list)
        self.tf_stamps: dict[str, set[int]] = defaultdict(set)
        self.true: list[tuple[int, np.ndarray]] = []
        self.ee_true: dict[int, np.ndarray] = {}
        self.igps: list[tuple[int, int, np.ndarray]] = []  # (stamp, log time, pose in the igps frame)
        self.parents: dict[str, set[str]] = defaultdict(set)
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
                topic = channel.topic
                if topic == "/robot_description":
                    self.urdf = msg.data
                elif topic in ("/tf", "/tf_static"):
                    for t in msg.transforms:
                        parent, child = t.header.frame_id, t.child_frame_id
                        self.parents[child].add(parent)
                        if topic == "/tf_static":
                            self.static[child] = (parent, _transform(t.transform))
                        else:
                            edges[(parent, child)].append((_stamp(t.header), _transform(t.transform)))
                            self.tf_stamps[child].add(_stamp(t.header))
                elif topic == "/joint_states/true":
                    self.true.append((_stamp(msg.header), np.array(msg.position)))
                elif topic == "/ee/true":
                    assert msg.header.frame_id == "base_link"
                    self.ee_true[_stamp(msg.header)] = _pose(msg.pose)
                elif topic == "/igps/pose":
                    assert msg.header.frame_id == "igps"
                    self.igps.append((_stamp(msg.header), message.log_time, _pose(msg.pose)))
        for (parent, child), samples in edges.items():
            samples.sort(key=lambda s: s[0])
            self.moving[child] = (parent, [s[0] for s in samples], [s[1] for s in samples])

    def links(self) -> set[str]:
        """The links of the URDF the log carries for the 3D panel."""
        return {link.get("name") for link in ET.fromstring(self.urdf).findall("link")}

    def tree_at(self, t_ns: int) -> dict[str, np.ndarray]:
        """Every frame's pose in the root frame at ``t_ns``, as a tf buffer would look it up."""
        parent_of: dict[str, tuple[str, np.ndarray]] = dict(self.static)
        for child, (parent, stamps, transforms) in self.moving.items():
            i = bisect.bisect_right(stamps, t_ns) - 1
            if i >= 0:
                parent_of[child] = (parent, transforms[i])
        poses: dict[str, np.ndarray] = {}

        def pose(frame: str) -> np.ndarray:
            if frame not in poses:
                if frame not in parent_of:
                    poses[frame] = np.eye(4)  # a root
                else:
                    parent, T = parent_of[frame]
                    poses[frame] = pose(parent) @ T
            return poses[frame]

        for frame in list(parent_of):
            pose(frame)
        return poses


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tf")
    cfg = load_config(write_yaml(tmp / "s.yaml", SCENARIO))
    result = run_scenario(cfg, out_dir=tmp / "runs")
    return cfg, Log(result.run_dir / "log.mcap")


@pytest.fixture(scope="module")
def truth(run):
    """The run's true robot (its kinematic errors drawn from the run's own stream) in PyBullet."""
    cfg, _ = run
    stream = np.random.SeedSequence(cfg.seed).spawn(len(STREAMS))[STREAMS.index("errors")]
    errors = sample_kinematic_errors(cfg.robot.errors, np.random.default_rng(stream))
    world = World(cfg.robot.urdf, cfg.robot, errors, cfg.sim.physics_hz)
    yield world
    world.close()


def _true_link_poses(world: World, q: np.ndarray) -> dict[str, np.ndarray]:
    """Every link's pose in the world at link-side angles q: the motors there, the springs at rest."""
    p = import_pybullet()
    world.reset(q, np.zeros(6))
    out = {p.getBodyInfo(world.body, physicsClientId=world.client)[0].decode(): np.eye(4)}
    for j in range(p.getNumJoints(world.body, physicsClientId=world.client)):
        name = p.getJointInfo(world.body, j, physicsClientId=world.client)[12].decode()
        ls = p.getLinkState(world.body, j, computeForwardKinematics=1, physicsClientId=world.client)
        out[name] = transform(matrix_from_quat(np.array(ls[5])), np.array(ls[4]))
    return out


def _stamps(log: Log) -> list[int]:
    """Control ticks spread over the run: the first, the motion's, the last."""
    ticks = [t for t, _ in log.true]
    return [ticks[i] for i in np.linspace(0, len(ticks) - 1, 7).round().astype(int)]


def test_the_tree_has_one_root_and_every_link_of_the_logged_urdf(run):
    _, log = run
    assert all(len(parents) == 1 for parents in log.parents.values()), dict(log.parents)
    children = set(log.parents)
    roots = {p for parents in log.parents.values() for p in parents} - children
    assert roots == {"world"}
    missing = log.links() - children
    assert not missing, f"links of /robot_description without a frame: {sorted(missing)}"
    assert {"igps", "igps_tool0"} <= children
    # the URDF's frame names, the URDF's parents: tool0 under flange, the URDF's own base under base_link
    assert log.parents["tool0"] == {"flange"} and log.parents["base"] == {"base_link"}
    assert log.parents["base_link"] == {"world"} and log.parents["igps"] == {"world"}


def test_the_moving_links_are_logged_at_every_true_joint_state(run):
    _, log = run
    ticks = {t for t, _ in log.true}
    for child in ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link"):
        assert log.tf_stamps[child] == ticks, child
    assert "wrist_3_link" in log.moving and "tool0" in log.static  # a fixed joint is static


def test_every_link_is_where_the_true_robot_has_it(run, truth):
    cfg, log = run
    true = dict(log.true)
    nominal = load_chain(cfg.robot.urdf)
    for t in _stamps(log):
        tree = log.tree_at(t)
        expected = _true_link_poses(truth, true[t])
        for link in log.links():
            off = np.abs(tree[link][:3, 3] - expected[link][:3, 3]).max()
            assert off <= TOL_M, f"t = {t} ns: {link} is {off:.2e} m from the true robot's"
            assert np.abs(tree[link][:3, :3] - expected[link][:3, :3]).max() <= TOL_ROT, (t, link)
        # and the tree is the true robot's, not the nominal model's at the same angles
        assert np.linalg.norm(tree["tool0"][:3, 3] - fk(nominal, true[t])[:3, 3]) > 1e-4


def test_tool0_in_the_tree_is_the_logged_true_tool_pose(run):
    _, log = run
    for t in _stamps(log):
        tool = log.tree_at(t)["tool0"]
        # world is base_link (identity), the frame /ee/true is given in
        assert np.abs(tool[:3, 3] - log.ee_true[t][:3, 3]).max() <= TOL_M
        assert np.abs(tool[:3, :3] - log.ee_true[t][:3, :3]).max() <= TOL_ROT


def test_the_measured_tool_frame_is_each_igps_reading_from_its_arrival(run):
    _, log = run
    assert len(log.igps) > 10
    for taken, arrived, T_reading in log.igps[:: len(log.igps) // 5]:
        tree = log.tree_at(arrived)
        in_sensor = np.linalg.inv(tree["igps"]) @ tree["igps_tool0"]
        np.testing.assert_allclose(in_sensor, T_reading, atol=1e-12)
        # through the logged iGPS frame the reading lands on the true tool (the ideal chain: noise only)
        assert np.linalg.norm(tree["igps_tool0"][:3, 3] - log.ee_true[taken][:3, 3]) < 2e-3
    first = min(arrived for _, arrived, _ in log.igps)
    assert "igps_tool0" not in log.tree_at(first - 1)  # nothing measured before the first arrival


def test_the_nominal_urdf_tree_is_the_nominal_forward_kinematics():
    """LinkTree's quaternion arithmetic against the FK the controller uses, on the nominal URDF."""
    tree = LinkTree(urdf_joints(ET.parse(URDF).getroot()), JOINT_NAMES)
    chain = load_chain(URDF)
    for q in np.random.default_rng(5).uniform(-np.pi, np.pi, (20, 6)):
        parent_of = {c: (p, transform(matrix_from_quat(np.array(r)), t)) for p, c, t, r in tree.static}
        parent_of |= {c: (p, transform(matrix_from_quat(np.array(r)), t)) for p, c, t, r in tree.moving(q)}
        T, frame = np.eye(4), "tool0"
        while frame in parent_of:
            parent, A = parent_of[frame]
            T, frame = A @ T, parent
        assert frame == "world"
        np.testing.assert_allclose(T, fk(chain, q), atol=1e-12)


def test_a_link_tree_refuses_what_is_not_one_tree():
    joints = urdf_joints(ET.parse(URDF).getroot())
    with pytest.raises(ValueError, match="one root link"):
        LinkTree([j for j in joints if j.child != "shoulder_link"], ())
    with pytest.raises(ValueError, match="not among the tree's joints"):
        LinkTree(joints, ("shoulder_pan_joint", "no_such_joint"))
