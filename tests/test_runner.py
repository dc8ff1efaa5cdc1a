"""One run end to end: the run folder, the MCAP log read back field by field, determinism."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import yaml
from conftest import IDEAL_IGPS, SHORT, URDF, far_waypoint_scenario, invoke, run_cli, write_yaml

from igps_cli.config import load_config, validate_dict
from igps_cli.errors import PlanningError
from igps_cli.io.readers import read_joint_states, read_metadata, read_poses, read_vector3, topic_counts
from igps_cli.kinematics import fk_batch, load_chain
from igps_cli.runner import run_scenario

CHAIN = load_chain(URDF)
CONTRACT_TOPICS = (
    "/joint_states/desired",
    "/joint_states/command",
    "/joint_states/encoder",
    "/joint_states/true",
    "/joint_states/estimate",
    "/igps/pose",
    "/igps/joints",
    "/ee/desired",
    "/ee/true",
    "/ee/error",
    "/strategy/correction",
    "/planning/path",
    "/tf",
    "/tf_static",
    "/robot_description",
)


@pytest.fixture(scope="module")
def joint_traj_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("run")
    data = {**SHORT, "strategy": "joint_traj", "sensors": {"igps": {**IDEAL_IGPS, "latency_s": 0.02}}}
    cfg = load_config(write_yaml(tmp / "s.yaml", data))
    return run_scenario(cfg, out_dir=tmp / "runs")


def test_run_folder_holds_log_summary_and_resolved_scenario(joint_traj_run):
    d = joint_traj_run.run_dir
    assert d.parent.name == "runs" and d.name.startswith("short-joint_traj-")
    assert {p.name for p in d.iterdir()} == {"log.mcap", "summary.json", "scenario.yaml", "metadata.yaml"}
    summary = json.loads((d / "summary.json").read_text())
    assert summary["status"] == "complete"
    assert summary["metrics"]["path_rms_mm"] == joint_traj_run.metrics.path_rms_mm
    assert summary["seed"] == 3 and summary["versions"]["pybullet"] == "3.2.7"
    assert summary["trajectory"]["duration_s"] > 1.9  # 0.2 m at 0.1 m/s
    # The resolved scenario re-validates to the same configuration (paths are absolute).
    again = validate_dict(yaml.safe_load((d / "scenario.yaml").read_text()), "scenario.yaml")
    assert again == joint_traj_run.config


def test_log_topics_follow_the_contract(joint_traj_run):
    log = joint_traj_run.run_dir / "log.mcap"
    counts = topic_counts(log)
    s = joint_traj_run.summary
    for topic in CONTRACT_TOPICS:
        assert counts.get(topic, 0) > 0, topic
    assert counts["/joint_states/encoder"] == s.sensors.encoder_readings
    # Readings still in flight when the run ends (20 ms latency) are taken but never delivered.
    assert counts["/igps/pose"] == s.sensors.igps_readings - s.sensors.igps_in_flight_at_end
    assert s.sensors.igps_in_flight_at_end <= 1
    meta = read_metadata(log)
    assert yaml.safe_load(meta["scenario"]["yaml"])["name"] == "short"
    assert meta["igps"]["seed"] == "3"


def test_the_readers_take_the_run_folder_as_they_take_its_log(joint_traj_run, tmp_path):
    """A user holds the run folder's name; every reader finds log.mcap in it, and says so when it is not."""
    d = joint_traj_run.run_dir
    log = d / "log.mcap"
    assert topic_counts(d) == topic_counts(log)
    assert read_metadata(d) == read_metadata(log)
    poses, again = read_poses(d, "/ee/true"), read_poses(log, "/ee/true")
    assert len(poses.stamp_ns) > 0 and np.array_equal(poses.stamp_ns, again.stamp_ns)
    assert np.array_equal(poses.position, again.position)
    with pytest.raises(FileNotFoundError, match="a folder with no log.mcap") as e:
        topic_counts(tmp_path)
    assert e.value.filename == tmp_path


def test_log_values_read_back_field_by_field(joint_traj_run):
    log = joint_traj_run.run_dir / "log.mcap"
    desired = read_joint_states(log, "/joint_states/desired")
    assert desired.names == (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )
    assert np.all(np.diff(desired.stamp_ns) == 8_000_000)  # the 125 Hz controller clock, exact integers
    np.testing.assert_array_equal(desired.stamp_ns, desired.log_ns)
    ee = read_poses(log, "/ee/desired")
    assert ee.frame_id == "base_link"
    # /ee/desired is the nominal FK of /joint_states/desired, sample by sample.
    np.testing.assert_allclose(ee.position, fk_batch(CHAIN, desired.position)[:, :3, 3], atol=1e-12)
    # Encoders read the motor side: close to the truth, off by noise and the deflection the springs take.
    enc = read_joint_states(log, "/joint_states/encoder")
    true = read_joint_states(log, "/joint_states/true")
    diff = np.abs(enc.position - true.position)
    assert diff.max() < 5e-3 and diff[:, 1].mean() > 1e-4  # shoulder sag is invisible to the encoders
    # iGPS readings: stamped when taken, logged when they arrived (20 ms latency in this scenario).
    igps = read_poses(log, "/igps/pose")
    assert igps.frame_id == "igps"
    np.testing.assert_array_equal(igps.log_ns - igps.stamp_ns, 20_000_000)
    assert np.all(np.diff(igps.stamp_ns) == 25_000_000)  # 40 Hz on the 1 kHz physics clock
    ikj = read_joint_states(log, "/igps/joints")
    assert np.all(ikj.log_ns - ikj.stamp_ns == 22_000_000)  # + 2 ms IK delay
    np.testing.assert_allclose(np.linalg.norm(igps.quat_xyzw, axis=1), 1.0, atol=1e-12)
    # /ee/error: the path-error vectors, one per motion tick; their RMS norm is the summary's path RMS.
    err = read_vector3(log, "/ee/error")
    assert len(err.stamp_ns) == joint_traj_run.metrics.samples and err.frame_id == "base_link"
    rms = np.sqrt(np.mean(np.sum(err.xyz**2, axis=1))) * 1e3
    assert rms == pytest.approx(joint_traj_run.metrics.path_rms_mm, rel=1e-12)


def test_joint_traj_beats_the_baseline_on_the_same_robot(joint_traj_run, tmp_path):
    cfg = joint_traj_run.config
    base = run_scenario(
        load_config(write_yaml(tmp_path / "b.yaml", {**SHORT, "strategy": "none"})), write=False
    )
    assert base.metrics.path_rms_mm > 0.8
    assert joint_traj_run.metrics.path_rms_mm < 0.25 * base.metrics.path_rms_mm
    assert cfg.strategy == "joint_traj"


def test_same_seed_same_numbers_in_new_processes(short_yaml, tmp_path, core_load):
    """Two fresh processes, the second with every core kept busy: no number may follow the machine's load."""
    outs = []
    for i in range(2):
        args = ("run", str(short_yaml), "--json", "--quiet", "--out", str(tmp_path / f"r{i}"))
        if i == 0:
            r = run_cli(*args)
        else:
            with core_load:
                r = run_cli(*args)
        assert r.returncode == 0, r.stderr
        assert "pybullet build time" not in r.stderr  # no library banner in a command's output
        outs.append(json.loads(r.stdout))
    assert outs[0]["metrics"] == outs[1]["metrics"]
    assert outs[0]["sensors"] == outs[1]["sensors"]
    # another seed, other numbers: no fresh process needed for that
    other = invoke("run", str(short_yaml), "--json", "--quiet", "--seed", "4", "--out", str(tmp_path / "r2"))
    assert json.loads(other.stdout)["metrics"] != outs[0]["metrics"]


def test_failed_run_is_marked_and_its_log_stays_readable(tmp_path):
    data = far_waypoint_scenario()
    cfg = load_config(write_yaml(tmp_path / "bad.yaml", data))
    with pytest.raises(PlanningError, match="waypoint 1 cannot be reached"):
        run_scenario(cfg, out_dir=tmp_path / "runs")
    (d,) = (tmp_path / "runs").iterdir()
    summary = json.loads((d / "summary.json").read_text())
    assert summary["status"] == "failed" and "waypoint 1" in summary["error"]
    assert "metrics" not in summary
    assert topic_counts(d / "log.mcap")["/robot_description"] == 1


def test_a_noted_signal_stops_one_run_not_every_later_one(tmp_path):
    # A signal noted while a run simulates stops that run at its next tick; the next run of the same
    # process (a pool worker runs many) must not inherit it.
    import signal

    from igps_cli import signals

    cfg = validate_dict({**SHORT, "trajectory": {**SHORT["trajectory"], "start_settle_s": 0.1}}, "short")
    signals.request_stop(signal.SIGTERM, None)
    with pytest.raises(signals.Interrupted) as info:
        run_scenario(cfg, write=False)
    assert info.value.signum == signal.SIGTERM
    again = run_scenario(cfg, write=False)
    assert again.status == "complete" and again.metrics.samples > 0


def test_a_run_whose_igps_readings_never_arrive_says_the_igps_corrected_nothing(tmp_path):
    """Latency beyond the run: the table still counted the readings taken. An uncorrected run, told so."""
    late = {**SHORT, "strategy": "joint_traj", "sensors": {"igps": {**IDEAL_IGPS, "latency_s": 8.0}}}
    cfg = validate_dict(late, "late.yaml")
    s = run_scenario(cfg, out_dir=tmp_path).summary
    assert s.sensors.igps_readings > 0 and s.sensors.extra["kf_igps_applied"] == 0
    n = s.sensors.igps_readings
    assert [w for w in s.warnings if w.startswith("no iGPS reading")] == [
        f"no iGPS reading was applied by the filter: of {n} taken, {n} still in flight at the end "
        "(sensors.igps.latency_s = 8 s); the iGPS corrected nothing"
    ]
    on_time = {**late, "sensors": SHORT["sensors"]}
    assert not any(
        "no iGPS reading" in w
        for w in run_scenario(validate_dict(on_time, "s"), write=False).summary.warnings
    )
    # every reading arrives and is gated out: said too, with its own reason
    gated = run_scenario(
        validate_dict({**on_time, "kf": {"model": "bias", "gate_igps": 1e-12}}, "g"), write=False
    )
    (warning,) = [w for w in gated.summary.warnings if w.startswith("no iGPS reading")]
    assert "gated out by the filter (kf.gate_igps)" in warning, warning


@pytest.mark.parametrize("payload_kg, warned", [(5.0, False), (6.0, True)])
def test_a_payload_above_the_arms_rating_is_warned(payload_kg, warned):
    """The UR5 is rated for 5 kg: above it a real controller would not run; the errors forecast nothing."""
    data = {**SHORT, "robot": {**SHORT["robot"], "payload_kg": payload_kg}}
    s = run_scenario(validate_dict(data, "p.yaml"), write=False).summary
    said = [w for w in s.warnings if w.startswith("robot.payload_kg")]
    assert said == ([f"robot.payload_kg = {payload_kg:g} kg is above the UR5's rated payload of 5 kg "
                     "(UR's specification sheet): a real arm would not run it, so these errors are an "
                     "overloaded arm's, not a forecast"] if warned else [])  # fmt: skip


@pytest.mark.parametrize(
    ("bad", "says"),
    [
        (lambda q: q[:3], "returned a set-point of shape (3,), not an array of the 6 joints, at t = "),
        (list, "returned a set-point of list, not an array of the 6 joints, at t = "),
        (lambda q: q * np.nan, "produced a non-finite set-point or feedback at t = "),
    ],
    ids=["three joints", "a list", "NaN"],
)
def test_a_strategys_unusable_setpoint_stops_the_run_naming_the_strategy(bad, says):
    """A plug-in returning three joints failed deep in the controller (numpy's broadcast error, exit 3 'a bug
    in igps'); a NaN is never handed to the drives."""
    from igps_cli.errors import SimulationError
    from igps_cli.io.recorder import NullRecorder
    from igps_cli.runner import Simulation
    from igps_cli.strategies import strategy_class

    class Slipping(strategy_class("joint_traj")):
        def setpoint(self, tick, q_d, qd_d):
            q, qd = super().setpoint(tick, q_d, qd_d)
            return bad(q), qd

    sim = Simulation(
        validate_dict({**SHORT, "strategy": "joint_traj"}, "s"), NullRecorder(), strategy_factory=Slipping
    )
    try:
        with pytest.raises(SimulationError, match=re.escape(f"strategy joint_traj {says}")):
            sim.run()
    finally:
        sim.close()
