"""What the headline numbers measure: the path the user asked for, from the moment any correction acts.

Every check recomputes the score from the log alone (the true tool at the scored ticks, the waypoints of
the resolved scenario in the log's metadata), never from the runner's own arrays.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import IDEAL_IGPS, SHORT, write_yaml

from igps_cli.config import load_config
from igps_cli.io.readers import read_joint_states, read_metadata, read_poses
from igps_cli.kinematics import fk, load_chain, pose_from_list
from igps_cli.metrics import nearest_on_polyline
from igps_cli.runner import run_scenario

#: a line no preset uses: diagonal in x and y, lower, and slower than the presets
UNSEEN = {
    **SHORT,
    "trajectory": {
        **SHORT["trajectory"],
        "waypoints": [[0.40, -0.08, 0.20, 1, 0, 0, 0], [0.50, 0.04, 0.20, 1, 0, 0, 0]],
        "max_tool_speed_m_s": 0.08,
    },
    # the iGPS as the thesis had it: arrival stamps, calibration and tool-offset errors, dynamic lag
    "sensors": {"igps": {"preset": "igps"}},
}


def _user_line(log) -> np.ndarray:
    """The user's path, from the log alone: nominal FK of the start, then the scenario's waypoints."""
    cfg = yaml.safe_load(read_metadata(log)["scenario"]["yaml"])
    chain = load_chain(cfg["robot"]["urdf"])
    start = (
        fk(chain, np.array(cfg["trajectory"]["start_joints"])) if cfg["trajectory"]["start_joints"] else None
    )
    points = [pose_from_list(w)[:3, 3] for w in cfg["trajectory"]["waypoints"]]
    return np.array(([start[:3, 3]] if start is not None else []) + points)


def _scored_distance_mm(log) -> np.ndarray:
    true, motion = read_poses(log, "/ee/true"), read_poses(log, "/ee/motion")
    p = true.position[np.isin(true.stamp_ns, motion.stamp_ns)]
    _, v = nearest_on_polyline(p, _user_line(log))
    return np.linalg.norm(v, axis=1) * 1e3


@pytest.fixture(scope="module")
def unseen_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("unseen")
    out = {}
    for strategy in ("none", "pre_plan", "joint_traj", "joint_loop"):
        path = write_yaml(tmp / f"{strategy}.yaml", {**UNSEEN, "strategy": strategy})
        out[strategy] = run_scenario(load_config(path), out_dir=tmp / "runs")
    return out


@pytest.mark.parametrize("strategy", ["none", "pre_plan", "joint_traj", "joint_loop"])
def test_the_summary_is_the_distance_to_the_users_line_from_the_log_alone(unseen_runs, strategy):
    r = unseen_runs[strategy]
    d = _scored_distance_mm(r.run_dir / "log.mcap")
    rms = float(np.sqrt(np.mean(d**2)))
    assert len(d) == r.metrics.samples
    assert abs(rms - r.metrics.path_rms_mm) <= max(0.05 * rms, 0.02)
    assert abs(d.max() - r.metrics.path_max_mm) <= max(0.05 * d.max(), 0.02)


@pytest.mark.parametrize("strategy", ["pre_plan", "joint_traj", "joint_loop"])
def test_no_correction_acts_before_scoring_starts(unseen_runs, strategy):
    r = unseen_runs[strategy]
    sc = r.summary.scoring
    assert sc.first_correction_s is not None and sc.scoring_start_s <= sc.first_correction_s
    # a control tick is a whole number of ms: summary.json says 1.2, not 1.2000000000000002
    assert sc.first_correction_s == round(sc.first_correction_s, 3)
    assert sc.correction_start_s == sc.scoring_start_s  # the hold before is neither corrected nor scored
    assert sc.scoring_start_s == pytest.approx(SHORT["trajectory"]["start_settle_s"], abs=0.008)
    log = r.run_dir / "log.mcap"
    start_ns = round(sc.scoring_start_s * 1e9)
    if strategy == "pre_plan":
        corr = read_poses(log, "/strategy/correction")
        changed = np.any(corr.position != 0, axis=1) | np.any(corr.quat_xyzw != [0, 0, 0, 1], axis=1)
    else:
        corr = read_joint_states(log, "/strategy/correction")
        changed = np.any(corr.position != 0, axis=1)
    assert len(corr.stamp_ns) and np.all(corr.stamp_ns[changed] >= start_ns)
    # and the set-points are the plan's until then: nothing was corrected during the start hold
    cmd = read_joint_states(log, "/joint_states/command")
    des = read_joint_states(log, "/joint_states/desired")
    before = cmd.stamp_ns < start_ns
    np.testing.assert_array_equal(cmd.position[before], des.position[before])


def test_pre_plan_is_scored_where_the_uncorrected_robot_waits(unseen_runs):
    # pre_plan's first target is uncorrected: the robot lands off the user's line by its error and waits
    # there to be measured. That wait is scored against the user's line (about the baseline's error),
    # not against the corrected command, whose traced path would pass through where the robot waits.
    r = unseen_runs["pre_plan"]
    log = r.run_dir / "log.mcap"
    first_fix = r.summary.scoring.first_correction_s
    true, motion = read_poses(log, "/ee/true"), read_poses(log, "/ee/motion")
    scored = np.isin(true.stamp_ns, motion.stamp_ns)
    t = true.stamp_ns[scored] * 1e-9
    d = _scored_distance_mm(log)
    waiting = d[(t > first_fix - 0.3) & (t < first_fix)]  # the end of the first target's settle
    base = unseen_runs["none"].metrics.path_rms_mm
    assert len(waiting) > 10 and waiting.mean() > 0.5 * base
    err = read_poses(log, "/ee/motion")  # the reference point the score used lies on the user's line
    _, off_line = nearest_on_polyline(err.position, _user_line(log))
    assert np.abs(off_line).max() < 1e-9


def test_a_stamp_the_filter_takes_for_the_sampling_time_costs_accuracy(tmp_path):
    # The same 50 ms latency: told to the filter (stamped at sampling) or not (stamped on arrival, as
    # the thesis's tf did). The unknown latency moves the result; the known one barely does.
    igps = {**IDEAL_IGPS, "latency_s": 0.05}
    runs = {}
    for stamp in ("sampled", "arrival"):
        data = {**SHORT, "strategy": "joint_traj", "sensors": {"igps": {**igps, "stamp": stamp}}}
        runs[stamp] = run_scenario(load_config(write_yaml(tmp_path / f"{stamp}.yaml", data)), write=False)
    known, unknown = runs["sampled"].metrics.path_rms_mm, runs["arrival"].metrics.path_rms_mm
    assert unknown > 1.3 * known


def test_the_opt_in_correction_hold_is_scored_apart(tmp_path):
    data = {**SHORT, "strategy": "joint_traj"}
    data["trajectory"] = {**SHORT["trajectory"], "correction_hold_s": 1.0}
    r = run_scenario(load_config(write_yaml(tmp_path / "h.yaml", data)), write=False)
    sc = r.summary.scoring
    assert sc.scoring_start_s == pytest.approx(sc.correction_start_s + 1.0)
    assert r.summary.hold_metrics is not None and r.summary.hold_metrics.samples == 125  # 1 s at 125 Hz
    # the hold's transient is reported on its own: the first correction happens in the hold
    assert sc.correction_start_s <= sc.first_correction_s < sc.scoring_start_s


def test_in_poses_mode_the_reference_is_the_uncorrected_plan(tmp_path):
    # poses: each target reached by a joint move; the user's path is the nominal FK of the plan the
    # uncorrected robot follows. pre_plan plans corrected targets, but is scored against that same path.
    data = {**SHORT, "trajectory": {**SHORT["trajectory"], "mode": "poses"}}
    refs = {}
    for strategy in ("none", "pre_plan"):
        path = write_yaml(tmp_path / f"{strategy}.yaml", {**data, "strategy": strategy})
        r = run_scenario(load_config(path), out_dir=tmp_path / "runs")
        refs[strategy] = read_poses(r.run_dir / "log.mcap", "/ee/reference").position
        if strategy == "none":
            desired = read_poses(r.run_dir / "log.mcap", "/ee/desired")
            motion = read_poses(r.run_dir / "log.mcap", "/ee/motion")
            planned = desired.position[np.isin(desired.stamp_ns, motion.stamp_ns)]
            _, v = nearest_on_polyline(planned, refs["none"])
            assert np.abs(v).max() < 1e-12  # none's reference is its own (uncorrected) plan
        else:
            assert r.summary.scoring.first_correction_s is not None  # it did correct its targets
    np.testing.assert_allclose(refs["pre_plan"], refs["none"], atol=1e-12)
