"""What only a run finds is told like bad input: naming the scenario file, in every command that runs one.

Covers:
  * ``igps run``: a run-time error (the duration reached, a trajectory longer than the limit, a diverged
    simulation) is one ``error: <file>: ...`` line, exit 2, and summary.json keeps the same text;
  * ``compare``, ``batch``, ``tune-kf`` (its sweep and ``--measure-r``): each failed run's message names
    its file, once;
  * ``kf-test`` and ``calibrate``: a run-time error names the kf-test or scenario file, once; calibrate's
    own options are still named alone;
  * a scenario's URDF the kinematics cannot use (no chain to tool0, a joint type igps cannot drive) is
    named with the scenario file and the field, by ``run``, ``validate``, ``compare`` and ``batch``;
  * the zero-length-path warning in every trajectory mode, and not for a path that travels.

Every run goes through the CLI's app in this process (``conftest.invoke``), on the short scenario of
``conftest``.
"""

from __future__ import annotations

import json

import pytest
import yaml
from conftest import CONFIGS, SHORT, URDF, diverging_scenario, invoke, write_yaml

from igps_cli.config import HOME
from igps_cli.errors import OutputError, PlanningError, name_source, named

#: valid up front (its least duration, 2.9 s with the holds, fits), but the run needs a little more
TOO_SHORT = {**SHORT, "sim": {"max_duration_s": 3.0}}
#: no holds, so the 2.2 s limit is the motion's own: toppra's trajectory (2.21 s) is just longer
NO_HOLDS = {"start_settle_s": 0.0, "settle_s": 0.0}
SLOW_TRAJECTORY = {**SHORT, "trajectory": {**SHORT["trajectory"], **NO_HOLDS}, "sim": {"max_duration_s": 2.2}}
REACHED = "sim.max_duration_s = 3 s reached before the scenario ended"


def _error_line(r) -> str:
    """The one line a bad input gets on stderr (exit 2, nothing else)."""
    assert r.returncode == 2, r.stdout + r.stderr
    (line,) = r.stderr.strip().splitlines()
    return line


def test_a_failed_run_says_where_what_ran_is_kept(tmp_path):
    """A run that fails after its folder was made keeps its log and summary there: the user is told where,
    on stdout as a finished run's folder is, while stderr keeps its one error line (not with --quiet)."""
    path = write_yaml(tmp_path / "scenario.yaml", TOO_SHORT)
    r = invoke("run", str(path), "--out", str(tmp_path / "runs"), cwd=tmp_path)
    line = _error_line(r)
    (run_dir,) = (tmp_path / "runs").iterdir()
    kept = "its summary.json and log.mcap hold it up to where it stopped"
    assert " ".join(r.stdout.split()) == f"run folder: {run_dir} (the run failed: {kept})"
    assert json.loads((run_dir / "summary.json").read_text())["error"] == line.removeprefix("error: ")
    assert (run_dir / "log.mcap").stat().st_size > 0
    quiet = invoke("run", str(path), "--out", str(tmp_path / "quiet"), "--quiet", cwd=tmp_path)
    assert quiet.returncode == 2 and quiet.stdout == ""


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        (TOO_SHORT, REACHED),
        (
            SLOW_TRAJECTORY,
            "the trajectory takes 2.21 s, more than sim.max_duration_s = 2.2 s "
            "(trajectory.velocity_limits_rad_s, acceleration_limits_rad_s2, speed_scale, max_tool_speed_m_s)",
        ),
        (diverging_scenario(), "the simulation diverged at t = "),
    ],
    ids=["duration-reached", "trajectory-too-long", "diverged"],
)
def test_a_run_time_error_of_run_names_the_scenario_file(tmp_path, scenario, message):
    path = write_yaml(tmp_path / "scenario.yaml", scenario)
    r = invoke("run", str(path), "--out", str(tmp_path / "runs"), "--quiet", cwd=tmp_path)
    line = _error_line(r)
    assert line.startswith(f"error: {path}: {message}"), line
    (run_dir,) = (tmp_path / "runs").iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "failed" and f"error: {summary['error']}" == line


def test_a_value_set_on_the_command_line_names_the_file_too(tmp_path):
    # as the work estimate of the same field does (preflight names the file given, not the layer)
    path = write_yaml(tmp_path / "short.yaml", SHORT)
    sets = ["--set", "sim.max_duration_s=3.0"]
    r = invoke("run", str(path), *sets, "--out", str(tmp_path / "runs"), "--quiet", cwd=tmp_path)
    assert _error_line(r) == f"error: {path}: {REACHED}"


def test_compare_names_the_file_of_each_failed_run(tmp_path):
    path = write_yaml(tmp_path / "too_short.yaml", TOO_SHORT)
    args = ["compare", str(path), "--strategies", "none", "--jobs", "1", "--out", str(tmp_path / "out")]
    r = invoke(*args, cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert f"none failed: {path} (none, seed 3): {REACHED}" in r.stderr.splitlines(), r.stderr
    (record,) = (tmp_path / "out").glob("compare-*/compare.json")
    assert f"{path} (none, seed 3): {REACHED}" in record.read_text()


def test_batch_names_the_file_of_a_failed_run_once(tmp_path):
    path = write_yaml(tmp_path / "too_short.yaml", TOO_SHORT)
    r = invoke("batch", str(path), "--jobs", "1", "--out", str(tmp_path / "batch"), cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    # the line names the run (file and label) once, though the run's error names it too
    (line,) = [x for x in r.stderr.splitlines() if "failed" in x]
    assert line == f"run failed: too_short.yaml [none s3]: {REACHED}", r.stderr
    (run,) = json.loads((tmp_path / "batch" / "batch.json").read_text())["runs"]
    assert run["error"] == f"too_short.yaml [none s3]: {REACHED}"


def test_tune_kf_names_the_file_of_each_failed_point(tmp_path):
    path = write_yaml(tmp_path / "too_short.yaml", TOO_SHORT)
    args = ["tune-kf", str(path), "--strategy", "joint_loop", "--r-igps", "1e-6", "--jobs", "1"]
    r = invoke(*args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    failed = [x for x in r.stderr.splitlines() if " failed: " in x]
    assert failed and all(x.endswith(f" failed: {path} (seed 3): {REACHED}") for x in failed), r.stderr


def test_tune_kf_measure_r_names_the_file(tmp_path):
    # the 11 s hold does not fit in 5 s: found only while holding
    path = write_yaml(tmp_path / "short.yaml", {**SHORT, "sim": {"max_duration_s": 5.0}})
    args = ["tune-kf", str(path), "--strategy", "joint_loop", "--measure-r", "--out", str(tmp_path / "out")]
    r = invoke(*args, cwd=tmp_path)
    assert _error_line(r) == f"error: {path}: sim.max_duration_s = 5 s reached before the scenario ended"


def test_an_error_is_named_once_and_a_run_folder_error_not_at_all():
    assert named("sim.x: bad", "a.yaml") == "a.yaml: sim.x: bad"
    assert named("a.yaml: sim.x: bad", "a.yaml") == "a.yaml: sim.x: bad"
    planning = PlanningError("target 1: out of reach")
    name_source(planning, "a.yaml")
    name_source(planning, "a.yaml")
    assert str(planning) == "a.yaml: target 1: out of reach"
    output = OutputError("cannot write the run folder runs/x")
    name_source(output, "a.yaml")  # the folder is --out's, not the scenario's
    assert str(output) == "cannot write the run folder runs/x"


# ------------------------------------------------------------------------------------- kf-test, calibrate
SINGULAR = (
    "sensor 'sensor_0': innovation covariance S = H P H' + R is singular (R and P both degenerate); "
    "make q, p0 or the sensors' r positive definite"
)


def test_a_run_time_error_of_kf_test_names_its_file_not_its_name(tmp_path):
    # valid up front (every variance may be 0), singular once the filter meets its first reading
    single = yaml.safe_load((CONFIGS / "kf_single.yaml").read_text())
    degenerate = {
        **single,
        "name": "degenerate",
        "q": 0.0,
        "p0": 0.0,
        "sensors": [{"rate_hz": 100, "r": 0.0}],
    }
    path = write_yaml(tmp_path / "kf_degenerate.yaml", degenerate)
    r = invoke("kf-test", str(path), "--out", str(tmp_path / "runs"), cwd=tmp_path)
    line = _error_line(r)
    assert line == f"error: {path}: {SINGULAR}" and "Traceback" not in r.stderr, r.stderr
    assert "degenerate:" not in line  # the test's name no longer stands in for its file
    (run_dir,) = (tmp_path / "runs").iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "failed" and f"error: {summary['error']}" == line


#: the smallest calibration the options allow on the UR5 (7 poses for its 34 parameters), briefly held
SMALL_CALIBRATION = ["--poses", "7", "--holdout", "0", "--check-poses", "1", "--settle-s", "0.1"]
SMALL_CALIBRATION += ["--average-window-s", "0.1", "--quiet"]  # quiet: the progress line is on stderr too
#: the arm straight up (q3 = 0, the elbow singularity) on both targets: with --spread-rad 0 no pose of
#: its joint range is clear of the singularity, which only the pool drawn from that range finds
STRAIGHT_UP = [0.0, -1.57, 0.0, -1.57, -1.57, 0.0]
_JOINT_MOVE = {k: v for k, v in SHORT["trajectory"].items() if k != "waypoints"}
ELBOW_STRAIGHT = {
    **SHORT,
    "trajectory": {
        **_JOINT_MOVE,
        "mode": "joints",
        "start_joints": STRAIGHT_UP,
        "joints": [[0.3, *STRAIGHT_UP[1:]]],
    },
}


@pytest.mark.parametrize(
    ("scenario", "args", "message"),
    [
        (diverging_scenario(), [], "the simulation diverged at t = 0.008 s: wrist_3_joint turns at "),
        (
            ELBOW_STRAIGHT,
            ["--spread-rad", "0"],
            "only 0 reachable, collision-free poses found in the scenario's joint range widened by 0.0 rad "
            "(need 8): widen --spread-rad",
        ),
    ],
    ids=["diverged-while-measuring", "no-free-pose-in-its-range"],
)
def test_a_run_time_error_of_calibrate_names_the_scenario_file(tmp_path, scenario, args, message):
    path = write_yaml(tmp_path / "scenario.yaml", scenario)
    r = invoke(
        "calibrate", str(path), *SMALL_CALIBRATION, *args, "--out", str(tmp_path / "out"), cwd=tmp_path
    )
    line = _error_line(r)
    assert line.startswith(f"error: {path}: {message}") and line.count(str(path)) == 1, line
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_calibrate_refuses_a_model_without_a_fixed_tip_joint_before_measuring(tmp_path):
    """The calibrated tool offset is written into the fixed joint that holds tool0: a controller model
    whose tool0 is the wrist link itself cannot take it, and must be refused before minutes of measuring."""
    dropped = ('name="flange"', "wrist_3-flange", "flange-tool0", '<link name="tool0"')
    kept = [
        line for line in URDF.read_text().splitlines(keepends=True) if not any(d in line for d in dropped)
    ]
    model = tmp_path / "model.urdf"
    model.write_text("".join(kept).replace("wrist_3_link", "tool0"))
    robot = {**SHORT["robot"], "controller_urdf": "model.urdf"}
    path = write_yaml(tmp_path / "scenario.yaml", {**SHORT, "robot": robot})
    args = ["--poses", "7", "--holdout", "1", "--settle-s", "0.1", "--out", str(tmp_path / "cal")]
    r = invoke("calibrate", str(path), *args, cwd=tmp_path)
    line = _error_line(r)
    assert line == (
        f"error: {path}: robot.controller_urdf: {model}: the controller model's tip link 'tool0' is not "
        "behind a fixed joint"
    )
    assert "poses" not in r.stderr.replace(line, "") and not (tmp_path / "cal").exists()  # nothing measured


def test_calibrate_still_names_a_joints_file_alone(tmp_path):
    # found with the simulation built (its scene checks the pose), yet the --joints file is at fault
    path = write_yaml(tmp_path / "scenario.yaml", SHORT)
    joints = tmp_path / "joints.yaml"
    joints.write_text("- [0, -1.57, 1.57, -1.57, -1.57, 0]\n" * 7 + "- [0, 0, 0, 0, 0, 4.0]\n")
    r = invoke("calibrate", str(path), "--joints", str(joints), "--out", str(tmp_path / "out"), cwd=tmp_path)
    line = _error_line(r)
    assert line.startswith(
        f"error: --joints {joints}: pose 8 [0.0, 0.0, 0.0, 0.0, 0.0, 4.0] cannot be reached"
    ), line
    assert str(path) not in line


# ------------------------------------------------------------------------------------- the scenario's URDF
def _urdf_without_tool0(path) -> str:
    """The UR5 with its last fixed joint (flange -> tool0) removed: a URDF, but no chain to tool0."""
    kept = [x for x in URDF.read_text().splitlines(keepends=True) if 'name="flange-tool0"' not in x]
    path.write_text("".join(kept))
    return "no joint chain from 'base_link' to 'tool0' (stuck at 'tool0')"


def _urdf_with_a_prismatic_elbow(path) -> str:
    text = URDF.read_text().replace(
        'name="elbow_joint" type="revolute"', 'name="elbow_joint" type="prismatic"'
    )
    path.write_text(text)
    return "joint 'elbow_joint' of type prismatic is not supported"


@pytest.mark.parametrize(
    "broken", [_urdf_without_tool0, _urdf_with_a_prismatic_elbow], ids=["no-tool0", "prismatic"]
)
def test_a_scenario_urdf_the_kinematics_refuse_names_the_scenario_and_field(tmp_path, broken):
    urdf = tmp_path / "arm.urdf"
    what = broken(urdf)
    path = write_yaml(tmp_path / "scenario.yaml", {**SHORT, "robot": {**SHORT["robot"], "urdf": "arm.urdf"}})
    expected = f"{path}: robot.urdf: {urdf}: {what}"
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "runs")]):
        r = invoke(*command, cwd=tmp_path)
        assert _error_line(r) == f"error: {expected}" and "Traceback" not in r.stderr, (command, r.stderr)
    # a sweep refuses it the same way, before any run: compare on the file given, batch on its display name
    r = invoke("compare", str(path), "--jobs", "1", "--out", str(tmp_path / "cmp"), cwd=tmp_path)
    assert _error_line(r) == f"error: {expected}", r.stderr
    r = invoke("batch", "scenario.yaml", "--jobs", "1", "--out", str(tmp_path / "batch"), cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert f"invalid: scenario.yaml: robot.urdf: {urdf}: {what}" in r.stderr.splitlines(), r.stderr
    assert not any((tmp_path / d).exists() for d in ("runs", "cmp", "batch"))


@pytest.mark.parametrize("controller", [None, str(URDF)], ids=["alone", "beside-a-controller-model"])
def test_a_true_robot_urdf_with_renamed_arm_joints_is_refused_up_front(tmp_path, controller):
    """The world drives the arm's joints by name: a robot.urdf naming one otherwise is bad input before the
    run, also when the controller has a model of its own (before, the run stopped at its set-up)."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(URDF.read_text().replace("elbow_joint", "elbow"))
    robot = {**SHORT["robot"], "urdf": "arm.urdf", **({"controller_urdf": controller} if controller else {})}
    path = write_yaml(tmp_path / "scenario.yaml", {**SHORT, "robot": robot})
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "runs")]):
        line = _error_line(invoke(*command, cwd=tmp_path))
        assert line.startswith(f"error: {path}: robot.urdf: {urdf}: the chain base_link -> tool0 has joints ")
        assert "'elbow'" in line and "expected [" in line
    assert not (tmp_path / "runs").exists()


def test_a_scenario_urdf_pybullet_refuses_is_bad_input_at_the_run(tmp_path):
    """Two links of one name pass the kinematics' own reading (and ``validate``) but not PyBullet's parser:
    the run must say so as bad input (exit 2, the file and field), not as a bug of igps (exit 3)."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(URDF.read_text().replace("</robot>", '  <link name="wrist_1_link"/>\n</robot>'))
    path = write_yaml(tmp_path / "scenario.yaml", {**SHORT, "robot": {**SHORT["robot"], "urdf": "arm.urdf"}})
    r = invoke("run", str(path), "--out", str(tmp_path / "runs"), "--quiet", cwd=tmp_path)
    assert (
        _error_line(r)
        == f"error: {path}: robot.urdf: {urdf}: PyBullet cannot load this URDF (Cannot load URDF file.)"
    )
    assert "Traceback" not in r.stderr and not list((tmp_path / "runs").glob("*/traceback.txt"))


# ------------------------------------------------------------------------------------- zero-length path
SAME = SHORT["trajectory"]["waypoints"][0]
JOINTS = {k: v for k, v in SHORT["trajectory"].items() if k != "waypoints"}
MOVED = [HOME[0] + 0.2, *HOME[1:]]


@pytest.mark.parametrize(
    ("trajectory", "cause"),
    [
        (
            {**SHORT["trajectory"], "mode": "poses", "waypoints": [SAME, SAME]},
            "the poses are all at the same position",
        ),
        (
            {**JOINTS, "mode": "joints", "joints": [list(HOME)]},
            "the joint targets all leave the tool at its start position",
        ),
        ({**SHORT["trajectory"], "mode": "poses"}, None),
        ({**JOINTS, "mode": "joints", "joints": [MOVED]}, None),
    ],
    ids=["poses-in-one-place", "joints-at-the-start", "poses", "joints"],
)
def test_the_zero_length_warning_in_every_mode(tmp_path, trajectory, cause):
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "trajectory": trajectory})
    r = invoke("run", str(path), "--out", str(tmp_path / "runs"), "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    warnings = [w for w in json.loads(r.stdout)["warnings"] if "zero length" in w]
    if cause is None:
        assert not warnings and "zero length" not in r.stderr, r.stderr
        return
    assert warnings == [
        f"the path has zero length ({cause}): the tool's position did not travel (its orientation may have "
        "turned), so the path error measures only holding that position"
    ]
    assert f"warning: {warnings[0]}" in " ".join(r.stderr.split())  # rich wraps a warning at 80 columns
