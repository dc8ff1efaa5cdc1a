"""Issue 16, input validation: every defect class through the CLI (its app, in this process: conftest.invoke).

Each refused input must exit 2 with one message naming the file and the field, no traceback, and (for
``run``) no run folder: nothing is written before the input is known to be good.
"""

from __future__ import annotations

import copy
import json
import shutil
import time
from pathlib import Path

import pytest
import yaml
from conftest import CONFIGS, SHORT, invoke, write_yaml

from igps_cli.experiments import batch as B


def _short(**sections) -> dict:
    doc = copy.deepcopy(SHORT)
    for key, value in sections.items():
        doc[key] = {**doc[key], **value} if isinstance(value, dict) and key in doc else value
    return doc


def _refused(r, *needles: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    for needle in needles:
        assert needle in r.stderr, (needle, r.stderr)


# One scenario per defect class of issue 16 (items 5, 6, 8): the field the message must name.
def _cases(tmp: Path) -> dict[str, tuple[dict, list[str], str]]:
    (tmp / "binary.txt").write_bytes(bytes(range(256)) * 4)
    wp = SHORT["trajectory"]["waypoints"]
    joints = {"mode": "joints", "start_joints": [-1.2, -1.3, 1.7, -1.97, -1.57, 0.0], "waypoints": []}
    pillar = {"kind": "box", "name": "pillar", "position_m": [0.45, 0.0, 0.2], "size_m": [0.1, 0.1, 0.4]}
    return {
        "unreachable waypoint": (
            _short(trajectory={"waypoints": [wp[0], [1.5, 0.0, 0.25, 1, 0, 0, 0]]}),
            [],
            "trajectory.waypoints[1]: Cartesian path: waypoint 1 cannot be reached",
        ),
        "non-unit quaternion": (
            _short(trajectory={"waypoints": [wp[0], [0.45, 0.1, 0.25, 2, 0, 0, 0]]}),
            [],
            "trajectory.waypoints: waypoint 1: the quaternion [2.0, 0.0, 0.0, 0.0] has norm 2",
        ),
        "joint target beyond its limits": (
            _short(trajectory={**joints, "joints": [[1.2, -1.3, 4.0, -1.97, -1.57, 0.0]]}),
            [],
            "trajectory.joints[0][2]: 4 rad is outside the limits of elbow_joint",
        ),
        "poses_file that is not one": (
            _short(trajectory={"waypoints": [], "poses_file": "/etc/passwd"}),
            [],
            "trajectory.poses_file: /etc/passwd: line 1: expected 7 numbers",
        ),
        "joint target inside an obstacle": (
            _short(
                trajectory={
                    **joints,
                    "joints": [[0.0, -1.3, 1.7, -1.97, -1.57, 0.0]],
                    "obstacles": [pillar],
                }
            ),
            [],
            "trajectory.joints[0]: the robot collides there",
        ),
        "a single waypoint": (
            _short(trajectory={"waypoints": [wp[0]]}),
            [],
            "trajectory: 1 pose(s) and no start_joints is no motion",
        ),
        "obstacle quaternion of zeros": (
            _short(trajectory={"obstacles": [{**pillar, "quat_xyzw": [0, 0, 0, 0]}]}),
            [],
            "trajectory.obstacles[0].quat_xyzw: the quaternion [0.0, 0.0, 0.0, 0.0] has norm 0",
        ),
        "binary poses_file": (
            _short(trajectory={"waypoints": [], "poses_file": str(tmp / "binary.txt")}),
            [],
            "trajectory.poses_file:",
        ),
        "rate of 1e-9 Hz": (SHORT, ["--set", "sensors.igps.rate_hz=1e-9"], "sensors.igps.rate_hz: 1e-09"),
        "ik delay of 1e300 s": (SHORT, ["--set", "sensors.igps.ik_delay_s=1e300"], "sensors.igps.ik_delay_s"),
        "orientation noise of 1e300 deg": (
            SHORT,
            ["--set", "sensors.igps.orientation_noise_deg=1e300"],
            "sensors.igps.orientation_noise_deg",
        ),
        "tool speed of 1e-9 m/s": (
            SHORT,
            ["--set", "trajectory.max_tool_speed_m_s=1e-9"],
            "trajectory.max_tool_speed_m_s: the motion takes at least",
        ),
        "velocity limits of 1e-9 rad/s": (
            _short(trajectory={"max_tool_speed_m_s": None, "velocity_limits_rad_s": [1e-9] * 6}),
            [],
            "trajectory.velocity_limits_rad_s x trajectory.speed_scale: the motion takes at least",
        ),
        "speed scale of 1e-6": (
            SHORT,
            ["--set", "trajectory.speed_scale=1e-6", "--set", "trajectory.max_tool_speed_m_s=null"],
            "trajectory.speed_scale: the motion takes at least",
        ),
        "planner resolution of 1e-9 rad": (
            SHORT,
            ["--set", "trajectory.planner.resolution_rad=1e-9"],
            "trajectory.planner.resolution_rad: 1e-09 is out of range",
        ),
        "a planner budget of no checks": (
            SHORT,
            ["--set", "trajectory.planner.budget_checks=0"],
            "trajectory.planner.budget_checks: 0 is out of range: must be >= 1",
        ),
        "encoder latency of 1000 s": (
            SHORT,
            ["--set", "sensors.encoder.latency_s=1000"],
            "sensors.encoder.latency_s: 1000 is out of range",
        ),
        "a run that needs 4 GB": (
            _short(sim={"max_duration_s": 3600}, controller={"rate_hz": 1000}),
            [],
            "sim.max_duration_s: 3600 s at controller.rate_hz = 1000",
        ),
        "a misspelt planner": (
            SHORT,
            ["--set", "trajectory.planner.name=RRTconect"],
            "trajectory.planner.name: unknown planner 'RRTconect'; did you mean 'RRTConnect'?",
        ),
        "expectation min above max": (
            _short(expect={"path_rms_mm": {"min": 3.0, "max": 1.0}}),
            [],
            "expect.path_rms_mm: min = 3 is above max = 1",
        ),
    }


CASES = list(_cases(Path("/tmp")))


@pytest.mark.parametrize("case", CASES)
def test_run_refuses_before_writing_anything(tmp_path, case):
    doc, extra, needle = _cases(tmp_path)[case]
    path = write_yaml(tmp_path / "bad.yaml", doc)
    t0 = time.monotonic()
    r = invoke("run", str(path), *extra, "--quiet", "--out", str(tmp_path / "runs"))
    _refused(r, str(path), needle)
    assert not (tmp_path / "runs").exists()  # no run folder, not even a "failed" one
    assert time.monotonic() - t0 < 60  # refused up front, not after a simulation


def test_validate_and_batch_prevalidation_name_every_problem(tmp_path):
    cases = _cases(tmp_path)
    suite = tmp_path / "suite"
    suite.mkdir()
    files = {}
    for i, (case, (doc, extra, _)) in enumerate(cases.items()):
        sets = dict(s.split("=", 1) for s in extra[1::2])
        doc = copy.deepcopy(doc)
        for key, value in sets.items():  # a --set as the file's own value
            node = doc
            *head, last = key.split(".")
            for k in head:
                node = node.setdefault(k, {})
            node[last] = yaml.safe_load(value)
        files[case] = write_yaml(suite / f"bad{i:02d}.yaml", {**doc, "name": f"bad{i:02d}"})
    some = files["joint target inside an obstacle"]
    _refused(invoke("validate", str(some)), str(some), "trajectory.joints[0]: the robot collides there")
    r = invoke("batch", str(suite), "--out", str(tmp_path / "out"), "--quiet")
    _refused(r, f"{len(cases)} problem(s) in the batch; nothing was run")
    for case, path in files.items():
        assert path.name in r.stderr, (case, r.stderr)
    assert not (tmp_path / "out").exists()


def test_validate_checks_type_and_size_before_reading(tmp_path):
    t0 = time.monotonic()
    _refused(invoke("validate", "/dev/zero"), "/dev/zero: not a regular file")
    _refused(invoke("validate", str(tmp_path)), "a folder")
    assert time.monotonic() - t0 < 30


def test_tune_kf_grid_is_bounded_before_anything_runs(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "joint_loop"})
    t0 = time.monotonic()
    r = invoke("tune-kf", str(path), "--q", "1e-9:1e-3:1000000000", "--out", str(tmp_path / "t"))
    _refused(r, "--q: 1000000000 values, more than 1000")
    r = invoke("tune-kf", str(path), "--q", "1e-9:1e-3:100", "--r-igps", "1e-9:1e-3:200")
    _refused(r, "the grid has up to 20000 runs")
    assert time.monotonic() - t0 < 60 and not (tmp_path / "t").exists()


# ------------------------------------------------------------------------------------- extends (9)
def test_extends_names_the_file_that_holds_the_key(tmp_path):
    base = write_yaml(tmp_path / "base.yaml", {**SHORT, "controller": {"integral_time": 0.3}})
    child = write_yaml(tmp_path / "child.yaml", {"extends": "base.yaml", "name": "child"})
    r = invoke("validate", str(child))
    _refused(r, f"{base}: controller.integral_time: unknown key")
    assert str(child) not in r.stderr
    # The child's own wrong value is the child's, a --set value is the command line's (the named file).
    write_yaml(child, {"extends": "base.yaml", "name": "child", "seed": -1})
    _refused(invoke("validate", str(child)), f"{child}: seed:")


def test_extends_never_echoes_a_file_that_is_not_a_scenario(tmp_path):
    child = write_yaml(tmp_path / "child.yaml", {"extends": "/etc/shadow"})
    _refused(invoke("validate", str(child)), "extends: /etc/shadow is not a scenario file")
    secret = "root:$6$s3cr3tHash:19000:0:99999:7:::"
    (tmp_path / "stolen.yaml").write_text(secret + "\n")
    write_yaml(child, {"extends": "stolen.yaml"})
    r = invoke("validate", str(child))
    _refused(r, "stolen.yaml: <a key that is no field name>: unknown key")
    assert "s3cr3t" not in r.stderr and "s3cr3t" not in r.stdout
    # Nor a line of a poses file that is not one.
    write_yaml(child, _short(trajectory={"waypoints": [], "poses_file": "stolen.yaml"}))
    r = invoke("validate", str(child))
    _refused(r, "line 1: expected 7 numbers")
    assert "s3cr3t" not in r.stderr


# ---------------------------------------------------------------------------------- kf-test files (10)
def test_kf_test_files_are_recognised(tmp_path):
    r = invoke("validate", str(CONFIGS / "kf_single.yaml"))
    assert r.returncode == 0 and "valid kf-test file" in r.stdout, r.stderr
    _refused(invoke("run", str(CONFIGS / "kf_single.yaml"), "--out", str(tmp_path / "r")), "igps kf-test")
    r = invoke("batch", str(CONFIGS / "kf_single.yaml"), "--out", str(tmp_path / "b"))
    _refused(r, "a kf-test file (kind: kf_test): run it with `igps kf-test")


def test_a_folder_with_kf_test_files_batches_its_scenarios(tmp_path):
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(CONFIGS / "kf_single.yaml", suite / "kf_single.yaml")
    quick = _short(trajectory={"start_settle_s": 0.1, "settle_s": 0.1, "max_tool_speed_m_s": 0.4})
    write_yaml(suite / "short.yaml", quick)
    r = invoke("batch", str(suite), "--out", str(tmp_path / "out"), "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert [run["source"].rsplit("/", 1)[-1] for run in data["runs"]] == ["short.yaml"]


def test_the_shipped_configs_folder_plans_as_a_batch():
    # `igps batch configs` pre-validates every shipped scenario (geometry and work too) and skips the
    # kf-test files; running them all is CI's job, planning them is this test's.
    plan = B.plan_batch([CONFIGS])
    sources = {run.source.rsplit("/", 1)[-1] for run in plan}
    assert "joint_traj.yaml" in sources and not any(s.startswith("kf_") for s in sources)


# ---------------------------------------------------------------------------------- types and keys
@pytest.mark.parametrize(
    ("setting", "field"),
    [("seed=true", "seed"), ("sensors.igps.rate_hz=true", "sensors.igps.rate_hz"), ("kf.q=[true]", "kf.q")],
)
def test_booleans_are_not_numbers(short_yaml, setting, field):
    r = invoke("validate", str(short_yaml), "--set", setting)
    _refused(r, f"{field}: expected a number, not a boolean")


def test_booleans_in_yaml_are_not_numbers_either(tmp_path):
    path = write_yaml(tmp_path / "b.yaml", {**SHORT, "seed": True})
    _refused(invoke("validate", str(path)), f"{path}: seed: expected a number, not a boolean")
    # A real bool field still takes one.
    path = write_yaml(tmp_path / "ok.yaml", {**SHORT, "output": {"log": False}})
    assert invoke("validate", str(path)).returncode == 0


def test_duplicate_yaml_keys_are_an_error(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text(yaml.safe_dump(SHORT, sort_keys=False) + "seed: 4\n")
    _refused(invoke("validate", str(path)), str(path), "duplicate key 'seed' (first given on line 2)")
    nested = tmp_path / "nested.yaml"
    nested.write_text("sensors:\n  igps:\n    rate_hz: 40\n    rate_hz: 20\n")
    _refused(invoke("validate", str(nested)), "duplicate key 'rate_hz'")


# -------------------------------------------------------------------------------------------- paths
def test_output_dir_is_relative_to_the_working_folder(tmp_path):
    # As --out: what a scenario reads resolves against its folder, what a run writes goes where the user is.
    cfg_dir, work = tmp_path / "cfg", tmp_path / "work"
    cfg_dir.mkdir()
    work.mkdir()
    quick = _short(
        trajectory={"start_settle_s": 0.1, "settle_s": 0.1, "max_tool_speed_m_s": 0.4},
        output={"dir": "out", "log": False},
    )
    path = write_yaml(cfg_dir / "s.yaml", quick)
    r = invoke("run", str(path), "--quiet", "--json", cwd=work)
    assert r.returncode == 0, r.stderr
    assert len(list((work / "out").iterdir())) == 1 and not (cfg_dir / "out").exists()


def test_an_empty_output_folder_is_refused(tmp_path, short_yaml):
    for cmd in ("run", "batch"):
        r = invoke(cmd, str(short_yaml), "--out", "", cwd=tmp_path)
        assert r.returncode == 2 and "an empty folder name" in r.stderr, r.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["short.yaml"]  # nothing written
    path = write_yaml(tmp_path / "e.yaml", {**SHORT, "output": {"dir": ""}})
    _refused(invoke("validate", str(path)), "output.dir: an empty folder name")


# -------------------------------------------------------------------------------- schema, messages
def test_schema_has_extends():
    r = invoke("schema")
    assert r.returncode == 0
    assert json.loads(r.stdout)["properties"]["extends"]["type"] == "string"


def test_messages_name_fields_not_pydantic_types(short_yaml):
    r = invoke("validate", str(short_yaml), "--set", "kf.q=-1", "--set", "controller.integral_time_s=-1")
    _refused(r, "kf.q: -1 is out of range: must be >= 1e-20", "controller.integral_time_s: -1 is out of")
    assert "constrained" not in r.stderr and "list[" not in r.stderr
    assert "Input should be a valid list" not in r.stderr  # the other branch of the union is noise
