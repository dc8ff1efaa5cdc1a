"""The scenario schema's contract (docs/DESIGN.md "Scenario keys"), through the YAML / load_config surface.

No simulation runs here: every test loads and validates documents only.
"""

from __future__ import annotations

import copy
import re
import shutil
from pathlib import Path

import pytest
from conftest import CONFIGS, SHORT, URDF, write_yaml
from pydantic import ValidationError

from igps_cli.config import (
    ConfigError,
    ScenarioConfig,
    apply_overrides,
    load_config,
    override_paths,
    parse_value,
    read_poses_file,
    with_overrides,
)
from igps_cli.experiments.kftest import load_kf_test

SHIPPED = sorted([*CONFIGS.glob("*.yaml"), *(CONFIGS / "ci").glob("*.yaml")])
KF_TESTS = [p for p in SHIPPED if p.name.startswith("kf_")]
SCENARIOS = [p for p in SHIPPED if p not in KF_TESTS]


def _ids(p: Path) -> str:
    return str(p.relative_to(CONFIGS))


def _doc(**sections) -> dict:
    """SHORT with some sections replaced (deep-copied, so tests cannot leak into each other)."""
    return {**copy.deepcopy(SHORT), **sections}


def _errors(path: Path, dotted: str) -> str:
    """Pattern of a message naming the file and the dotted field."""
    return rf"{re.escape(str(path))}: {re.escape(dotted)}: "


# ------------------------------------------------------------------------------------- shipped files
def test_the_shipped_files_are_found():
    assert len(SCENARIOS) >= 10 and len(KF_TESTS) == 3
    assert any(p.parent.name == "ci" for p in SCENARIOS)


@pytest.mark.parametrize("path", SCENARIOS, ids=_ids)
def test_every_shipped_scenario_loads_with_absolute_existing_paths(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may depend on the working directory
    cfg = load_config(path)
    assert isinstance(cfg, ScenarioConfig)
    assert cfg.robot.urdf.is_absolute() and cfg.robot.urdf.is_file()
    assert "extends" not in cfg.model_dump()


@pytest.mark.parametrize("path", KF_TESTS, ids=_ids)
def test_kf_test_files_are_not_scenarios(path):
    load_kf_test(path)  # they are kf-test documents ...
    with pytest.raises(ConfigError, match=re.escape(str(path))):  # ... and no scenario
        load_config(path)


def test_an_empty_file_is_the_default_scenario(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("")
    assert load_config(path) == ScenarioConfig()


# ------------------------------------------------------------------------------------- relative paths
def _tree(root: Path) -> dict[str, Path]:
    """root/robot/ur5.urdf, root/scn/poses.csv, root/scn/s.yaml naming both relatively; root/else/where."""
    (root / "robot").mkdir()
    (root / "scn").mkdir()
    (root / "else" / "where").mkdir(parents=True)
    urdf = root / "robot" / "ur5.urdf"
    shutil.copy(URDF, urdf)
    poses = root / "scn" / "poses.csv"
    poses.write_text("0.4,0.0,0.3,1,0,0,0\n")
    doc = _doc(
        robot={"urdf": "../robot/ur5.urdf"},
        trajectory={"mode": "poses", "poses_file": "poses.csv"},
    )
    return {"urdf": urdf, "poses": poses, "yaml": write_yaml(root / "scn" / "s.yaml", doc)}


def test_relative_urdf_and_poses_file_resolve_against_the_yaml_folder(tmp_path, monkeypatch):
    t = _tree(tmp_path)
    monkeypatch.chdir(tmp_path / "else" / "where")  # from here neither ../robot/ur5.urdf nor poses.csv exist
    cfg = load_config(Path("../../scn/s.yaml"))
    assert cfg.robot.urdf == t["urdf"].resolve()
    assert cfg.trajectory.poses_file == t["poses"].resolve()


def test_files_a_windows_editor_saved_with_a_byte_order_mark_are_read(tmp_path):
    """A poses file starting with a UTF-8 BOM was refused: "line 1: expected 7 numbers"."""
    t = _tree(tmp_path)
    t["poses"].write_bytes(b"\xef\xbb\xbf0.4,0.0,0.3,1,0,0,0\n")
    t["yaml"].write_bytes(b"\xef\xbb\xbf" + t["yaml"].read_bytes())  # the scenario too
    cfg = load_config(t["yaml"])
    assert read_poses_file(cfg.trajectory.poses_file) == [[0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0]]


def test_a_missing_relative_file_is_reported_at_its_resolved_place(tmp_path, monkeypatch):
    t = _tree(tmp_path)
    t["poses"].unlink()
    monkeypatch.chdir(tmp_path / "else" / "where")
    (tmp_path / "else" / "where" / "poses.csv").write_text("decoy\n")  # a CWD-relative file must not count
    with pytest.raises(ConfigError, match=_errors(t["yaml"], "trajectory.poses_file") + "no such file"):
        load_config(t["yaml"])


def test_command_line_paths_resolve_against_the_given_folder_in_any_form(tmp_path):
    given = {
        "robot.urdf": "arm.urdf",
        "robot": {"controller_urdf": "cal/c.urdf", "payload_kg": 1.0},
        "trajectory.poses_file": str(tmp_path / "abs.txt"),
        "sensors.igps.rate_hz": 20,
        "name": "arm.urdf",
    }
    out = override_paths(given, tmp_path)
    assert out["robot.urdf"] == str(tmp_path / "arm.urdf")
    assert out["robot"] == {"controller_urdf": str(tmp_path / "cal" / "c.urdf"), "payload_kg": 1.0}
    assert out["trajectory.poses_file"] == str(tmp_path / "abs.txt")
    assert out["sensors.igps.rate_hz"] == 20 and out["name"] == "arm.urdf"
    assert given["robot"]["controller_urdf"] == "cal/c.urdf"  # the caller's values are not changed


def test_paths_in_an_extended_base_resolve_against_the_base_not_the_child(tmp_path, monkeypatch):
    (tmp_path / "base").mkdir()
    (tmp_path / "child").mkdir()
    shutil.copy(URDF, tmp_path / "base" / "arm.urdf")
    write_yaml(tmp_path / "base" / "base.yaml", _doc(robot={"urdf": "arm.urdf"}))
    child = write_yaml(tmp_path / "child" / "c.yaml", {"extends": "../base/base.yaml", "seed": 9})
    monkeypatch.chdir(tmp_path)
    cfg = load_config(child)
    assert cfg.robot.urdf == (tmp_path / "base" / "arm.urdf").resolve() and cfg.seed == 9


def test_a_missing_file_is_named_where_its_path_was_given(tmp_path, monkeypatch):
    """A --set path was blamed on the scenario file (the README says the command line is named), and a base's
    path on the child."""
    (tmp_path / "base").mkdir()
    base = write_yaml(tmp_path / "base" / "base.yaml", _doc(robot={"urdf": "gone.urdf"}))
    child = write_yaml(tmp_path / "c.yaml", {"extends": "base/base.yaml", "seed": 9})
    with pytest.raises(ConfigError, match=re.escape(f"{base}: robot.urdf: no such file: ")):
        load_config(child)
    monkeypatch.chdir(tmp_path)
    given = re.escape(f"{child} (the value set on the command line): robot.urdf: no such file: ")
    with pytest.raises(ConfigError, match=given):
        load_config(child, {"robot.urdf": str(tmp_path / "nope.urdf")})


# ------------------------------------------------------------------------------------------- extends
def test_extends_merges_section_by_section(tmp_path):
    base = _doc(
        sensors={"igps": {"rate_hz": 50, "position_noise_mm": 0.5}, "encoder": {"noise_rad": 1e-4}},
        controller={"rate_hz": 250, "servo_bandwidth_hz": 20},
        sim={"physics_hz": 1000, "max_duration_s": 30},
    )
    write_yaml(tmp_path / "base.yaml", base)
    child = write_yaml(
        tmp_path / "child.yaml",
        {
            "extends": "base.yaml",
            "name": "child",
            "sensors": {"igps": {"position_noise_mm": 0.1}},
            "controller": {"servo_bandwidth_hz": 10},
            "trajectory": {"waypoints": [[0.4, 0.0, 0.3, 1, 0, 0, 0]]},
        },
    )
    cfg = load_config(child)
    assert cfg.name == "child"
    assert cfg.sensors.igps.position_noise_mm == 0.1  # the child's key ...
    assert cfg.sensors.igps.rate_hz == 50  # ... next to the base's sibling
    assert cfg.sensors.encoder.noise_rad == 1e-4  # a sibling section the child did not name
    assert (cfg.controller.rate_hz, cfg.controller.servo_bandwidth_hz) == (250, 10)
    assert cfg.sim.max_duration_s == 30
    # lists are replaced, not merged; the base's other trajectory keys stay
    assert cfg.trajectory.waypoints == [[0.4, 0.0, 0.3, 1, 0, 0, 0]]
    assert cfg.trajectory.max_tool_speed_m_s == SHORT["trajectory"]["max_tool_speed_m_s"]
    assert cfg.seed == SHORT["seed"] and cfg.kf.model == "bias"


def test_extends_chains_over_two_levels(tmp_path):
    write_yaml(tmp_path / "a.yaml", _doc(sensors={"igps": {"rate_hz": 50, "latency_s": 0.01}}))
    write_yaml(tmp_path / "b.yaml", {"extends": "a.yaml", "sensors": {"igps": {"latency_s": 0.02}}})
    c = write_yaml(tmp_path / "c.yaml", {"extends": "b.yaml", "seed": 11})
    cfg = load_config(c)
    assert (cfg.sensors.igps.rate_hz, cfg.sensors.igps.latency_s, cfg.seed) == (50, 0.02, 11)


def test_extends_a_missing_base_names_the_child_and_the_base(tmp_path):
    child = write_yaml(tmp_path / "child.yaml", {"extends": "nope/base.yaml"})
    missing = (tmp_path / "nope" / "base.yaml").resolve()
    with pytest.raises(ConfigError, match=rf"{re.escape(str(child))}: extends: no such file: {missing}"):
        load_config(child)


def test_extends_must_be_a_file_name(tmp_path):
    child = write_yaml(tmp_path / "child.yaml", {"extends": ["a.yaml", "b.yaml"]})
    with pytest.raises(ConfigError, match=rf"{re.escape(str(child))}: extends: expected a file name"):
        load_config(child)


def test_an_error_in_the_child_of_an_extends_names_the_child(tmp_path):
    write_yaml(tmp_path / "base.yaml", _doc())
    child = write_yaml(tmp_path / "child.yaml", {"extends": "base.yaml", "kf": {"r_igpss": 1e-6}})
    with pytest.raises(ConfigError, match=_errors(child, "kf.r_igpss") + "unknown key"):
        load_config(child)


# --------------------------------------------------------------------------------------- unknown keys
UNKNOWN = {
    "bogus": {"bogus": 1},
    "robot.errors.stifness_nm_per_rad": {"robot": {"errors": {"stifness_nm_per_rad": None}}},
    "trajectory.planner.nme": {"trajectory": {**SHORT["trajectory"], "planner": {"nme": "RRT"}}},
    "trajectory.obstacles[0].colour": {
        "trajectory": {
            **SHORT["trajectory"],
            "obstacles": [{"kind": "box", "position_m": [1, 1, 1], "size_m": [0.1, 0.1, 0.1], "colour": 1}],
        }
    },
    "sensors.igps.rate_hzz": {"sensors": {"igps": {"rate_hzz": 40}}},
    "sensors.igps.faults.stuck[0].until_s": {
        "sensors": {"igps": {"faults": {"stuck": [{"start_s": 0, "end_s": 1, "until_s": 2}]}}}
    },
    "kf.r_gps": {"kf": {"r_gps": 1e-6}},
    "expect.path_rms_mm.below": {"expect": {"path_rms_mm": {"below": 1.0}}},
}


@pytest.mark.parametrize("dotted", list(UNKNOWN))
def test_unknown_keys_at_any_depth_name_the_file_and_the_dotted_field(tmp_path, dotted):
    path = write_yaml(tmp_path / "typo.yaml", _doc(**UNKNOWN[dotted]))
    with pytest.raises(ConfigError, match=_errors(path, dotted) + "unknown key"):
        load_config(path)


def test_unknown_key_starting_with_int_is_named(tmp_path):
    path = write_yaml(tmp_path / "typo.yaml", _doc(controller={"integral_time": 0.3}))
    with pytest.raises(ConfigError, match=_errors(path, "controller.integral_time") + "unknown key"):
        load_config(path)


# ------------------------------------------------------------------------------------- rate checks
RATES = {
    "controller not dividing physics": (
        {"controller": {"rate_hz": 300}},
        r"controller\.rate_hz = 300 must divide sim\.physics_hz = 1000",
    ),
    "encoder not dividing controller": (
        {"sensors": {"encoder": {"rate_hz": 50}}},
        r"sensors\.encoder\.rate_hz must divide controller\.rate_hz",
    ),
    "encoder faster than controller": (
        {"sensors": {"encoder": {"rate_hz": 250}}},
        r"sensors\.encoder\.rate_hz must divide controller\.rate_hz",
    ),
    "controller faster than physics": (
        {"sim": {"physics_hz": 100}},
        r"controller\.rate_hz = 125 Hz is faster than the physics \(sim\.physics_hz = 100\)",
    ),
    "encoder faster than physics": (
        {
            "sim": {"physics_hz": 250},
            "controller": {"rate_hz": 250},
            "sensors": {"encoder": {"rate_hz": 500}},
        },
        r"sensors\.encoder\.rate_hz = 500 Hz is faster than the physics",
    ),
    "igps faster than physics": (
        {"sensors": {"igps": {"rate_hz": 1500}}},
        r"sensors\.igps\.rate_hz = 1500 Hz is faster than the physics",
    ),
    "fractional physics rate": ({"sim": {"physics_hz": 1000.5}}, r"sim\.physics_hz must be a whole number"),
}


@pytest.mark.parametrize("case", list(RATES))
def test_rate_cross_checks_name_the_field(tmp_path, case):
    sections, pattern = RATES[case]
    path = write_yaml(tmp_path / "rates.yaml", _doc(**sections))
    with pytest.raises(ConfigError, match=re.escape(str(path)) + ".*" + pattern):
        load_config(path)


def test_consistent_non_default_rates_are_accepted(tmp_path):
    doc = _doc(
        sim={"physics_hz": 500},
        controller={"rate_hz": 250},
        sensors={"encoder": {"rate_hz": 125}, "igps": {"rate_hz": 45}},
    )
    cfg = load_config(write_yaml(tmp_path / "ok.yaml", doc))
    assert (cfg.sim.physics_hz, cfg.controller.rate_hz, cfg.sensors.encoder.rate_hz) == (500, 250, 125)
    assert cfg.sensors.igps.rate_hz == 45


# -------------------------------------------------------------------------------- overrides, parsing
@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("20", 20),
        ("2.5", 2.5),
        ("1.0e-6", 1.0e-6),
        ("[1, 2]", [1, 2]),
        ("true", True),
        ("bias", "bias"),
        ("none", "none"),  # the strategy name, not YAML's null
        ("None", "None"),
        ("null", None),
        ("~", None),
        ("", ""),  # an empty value stays empty text (the schema then refuses it where a number is due)
        ("[unclosed", "[unclosed"),  # not YAML: kept as text for the schema to judge
    ],
)
def test_parse_value(text, value):
    got = parse_value(text)
    assert got == value and type(got) is type(value)


def test_a_set_string_value_still_validates_to_the_field_type(short_yaml):
    # parse_value("1e-6") is the string "1e-6" (YAML 1.1 wants a dot); the schema still makes it a float
    cfg = load_config(short_yaml, {"kf.q": parse_value("1e-6"), "strategy": parse_value("none")})
    assert cfg.kf.q == 1e-6 and cfg.strategy == "none"


def test_apply_overrides_sets_dotted_keys_in_a_copy():
    data = {"sensors": {"igps": {"rate_hz": 40, "latency_s": 0.0}}, "seed": 1}
    out = apply_overrides(data, {"sensors.igps.rate_hz": 20, "controller.rate_hz": 250})
    assert out == {
        "sensors": {"igps": {"rate_hz": 20, "latency_s": 0.0}},
        "seed": 1,
        "controller": {"rate_hz": 250},
    }
    assert data["sensors"]["igps"]["rate_hz"] == 40 and "controller" not in data  # the input is untouched


@pytest.mark.parametrize(
    ("dotted", "pattern"),
    [
        ("seed.x", r"'seed' is not a section"),
        ("sensors..rate_hz", r"empty key"),
        # a kf-test file's sensors: the message said "not a section" and no way on
        (
            "sensors.0.rate_hz",
            r"'sensors' is a list, not a section; set it whole \(--set sensors='\[\.\.\.\]'",
        ),
        # a list below the top level is set whole by its own dotted path, not by its last key
        (
            "trajectory.waypoints.0",
            r"'trajectory.waypoints' is a list, not a section; set it whole "
            r"\(--set trajectory.waypoints='\[\.\.\.\]'",
        ),
    ],
)
def test_apply_overrides_refuses_bad_paths(dotted, pattern):
    data = {"seed": 1, "sensors": [{"rate_hz": 100}], "trajectory": {"waypoints": [[0.4, 0, 0.3, 0, 0, 0]]}}
    with pytest.raises(ConfigError, match=rf"--set {re.escape(dotted)}: {pattern}"):
        apply_overrides(data, {dotted: 2})


def test_load_config_overrides_are_validated(short_yaml):
    # a wrong --set value is named as the command line's, on the file it was set on (the file is fine)
    given = re.escape(f"{short_yaml} (the value set on the command line): ")
    with pytest.raises(ConfigError, match=given + r"controller\.bogus: unknown key"):
        load_config(short_yaml, {"controller.bogus": 1})
    with pytest.raises(ConfigError, match=given + r"seed: -3 is out of range"):
        load_config(short_yaml, {"seed": -3})
    # the file's own mistake is still the file's, with or without --set values beside it
    bad = write_yaml(short_yaml.parent / "bad.yaml", {**SHORT, "seed": -1})
    with pytest.raises(ConfigError, match=_errors(bad, "seed") + "-1 is out of range"):
        load_config(bad, {"sensors.igps.rate_hz": 40})


def test_with_overrides_revalidates(short_yaml):
    cfg = load_config(short_yaml)
    with pytest.raises(ConfigError, match=r"batch: sensors\.igps\.rate_hz: -5 is out of range: must be >="):
        with_overrides(cfg, {"sensors.igps.rate_hz": -5}, source="batch")
    with pytest.raises(ConfigError, match=r"override: sensors\.igps\.rate_hzz: unknown key"):
        with_overrides(cfg, {"sensors.igps.rate_hzz": 5})
    with pytest.raises(ConfigError, match=r"controller\.rate_hz = 300 must divide"):
        with_overrides(cfg, {"controller.rate_hz": 300})  # the cross-checks run again too


def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


VARIANT_BASES = [CONFIGS / "physical_like.yaml", CONFIGS / "ci" / "joint_traj.yaml"]


@pytest.mark.parametrize("path", VARIANT_BASES, ids=_ids)
def test_with_overrides_changes_only_that_key(path):
    cfg = load_config(path)
    new = with_overrides(cfg, {"kf.r_igps": 3e-6, "controller.integral_time_s": None})
    before, after = _flatten(cfg.model_dump(mode="json")), _flatten(new.model_dump(mode="json"))
    changed = {k for k in before if before[k] != after[k]}
    assert changed == {"kf.r_igps", "controller.integral_time_s"}
    assert after["kf.r_igps"] == 3e-6 and after["controller.integral_time_s"] is None
    assert cfg.kf.r_igps != 3e-6  # the original is not modified
    assert with_overrides(cfg, {}) == cfg  # no override: the same scenario


def test_with_overrides_derives_the_preset_again(short_yaml):
    cfg = load_config(short_yaml)  # SHORT names no sensor section: iGPS preset defaults
    kinect = with_overrides(cfg, {"sensors.igps.preset": "kinect"})
    igps = kinect.sensors.igps
    # the kinect preset (thesis Table 5.1): 20 Hz, 7.9 mm, 1 deg, 50 ms
    assert (igps.rate_hz, igps.position_noise_mm, igps.orientation_noise_deg, igps.latency_s) == (
        20.0,
        7.9,
        1.0,
        0.05,
    )
    # a value set explicitly wins over the preset
    slow = with_overrides(cfg, {"sensors.igps.preset": "kinect", "sensors.igps.rate_hz": 10})
    assert slow.sensors.igps.rate_hz == 10 and slow.sensors.igps.position_noise_mm == 7.9


def test_with_overrides_derives_the_preset_again_when_the_yaml_names_the_sensor():
    cfg = load_config(CONFIGS / "physical_like.yaml")  # sensors: {igps: {preset: igps}}
    kinect = with_overrides(cfg, {"sensors.igps.preset": "kinect"})
    assert kinect.sensors.igps.position_noise_mm == 7.9  # as load_config with the same override gives
    assert load_config(CONFIGS / "physical_like.yaml", {"sensors.igps.preset": "kinect"}) == kinect


def test_load_config_preset_override_keeps_an_explicit_yaml_value(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", _doc(sensors={"igps": {"latency_s": 0.001}}))
    cfg = load_config(path, {"sensors.igps.preset": "kinect"})
    assert cfg.sensors.igps.latency_s == 0.001  # the file's own value
    assert cfg.sensors.igps.rate_hz == 20.0 and cfg.sensors.igps.position_noise_mm == 7.9  # the preset's


# --------------------------------------------------------------------------------- frozen, defaults
def test_models_are_frozen(short_yaml):
    cfg = load_config(short_yaml)
    with pytest.raises(ValidationError, match="frozen"):
        cfg.seed = 5
    with pytest.raises(ValidationError, match="frozen"):
        cfg.sensors.igps.rate_hz = 10.0
    with pytest.raises(ValidationError, match="frozen"):
        cfg.kf.q = 1.0
    assert cfg.seed == SHORT["seed"] and cfg.sensors.igps.rate_hz == 40.0


def test_defaults_are_the_thesis_set_up(tmp_path):
    path = tmp_path / "minimal.yaml"
    path.write_text("name: minimal\n")
    cfg = load_config(path)
    # docs/DESIGN.md / config docstring: encoder 125 Hz, iGPS 40 Hz, joint control 125 Hz,
    # R_encoder 1e-9, R_igps 1e-6, Q 1e-6
    assert cfg.sensors.encoder.rate_hz == 125.0
    assert cfg.sensors.igps.preset == "igps" and cfg.sensors.igps.rate_hz == 40.0
    assert cfg.sensors.igps.position_noise_mm == 0.2  # iGPS static accuracy (thesis Table 5.1)
    assert cfg.controller.rate_hz == 125.0
    assert (cfg.kf.r_encoder, cfg.kf.r_igps, cfg.kf.q) == (1e-9, 1e-6, 1e-6)
    assert cfg.sim.physics_hz == 1000.0 and cfg.strategy == "none"
    assert cfg.output.dir == Path("runs")


def test_a_robot_urdf_that_is_not_a_urdf_is_named_with_its_field(tmp_path):
    not_xml = write_yaml(tmp_path / "scenario.yaml", SHORT)  # a YAML file given as the robot
    other_root = tmp_path / "world.urdf"
    other_root.write_text('<?xml version="1.0"?><sdf version="1.6"/>')
    for urdf, why in ((not_xml, "line 1"), (other_root, "its root element is <sdf>")):
        path = write_yaml(tmp_path / "s.yaml", {**SHORT, "robot": {**SHORT["robot"], "urdf": str(urdf)}})
        with pytest.raises(ConfigError) as e:
            load_config(path)
        assert f"{path}: robot.urdf: {urdf}: not a URDF" in str(e.value) and why in str(e.value), str(e.value)


_DOWN = [1.0, 0.0, 0.0, 0.0]
#: a pose the IK reaches only with the wrist folded into the upper arm (from the line's first point)
_SELF_COLLIDING = [0.15, 0.15, 0.02, *_DOWN]
_LINE = [[0.45, y, 0.25, *_DOWN] for y in (-0.25, 0.0, 0.25)]


def _ball_at(x: float, y: float, z: float) -> dict:
    return {"kind": "sphere", "position_m": [x, y, z], "size_m": [0.05]}


@pytest.mark.parametrize(
    ("trajectory", "poses_file", "field"),
    [
        # the run starts at waypoint 0 (no start_joints): the colliding target is waypoint 1, not "pose 0"
        ({"mode": "poses", "waypoints": [_LINE[0], _SELF_COLLIDING]}, None, "waypoints[1]"),
        # the start is the first pose, not an unset trajectory.start_joints
        ({"mode": "poses", "obstacles": [_ball_at(0.45, -0.10, 0.25)]}, None, "waypoints[0]"),
        # the third pose of a poses file, counted from its first pose as the file's other messages are
        (
            {"mode": "poses", "waypoints": [], "obstacles": [_ball_at(0.45, 0.25, 0.25)]},
            _LINE,
            "poses_file pose 2",
        ),
        # a Cartesian path whose start is in the obstacle: "trajectory.start" is no field
        ({"obstacles": [_ball_at(0.45, -0.10, 0.25)]}, None, "waypoints[0]"),
        # a line through it is named by the waypoint it leads to
        ({"obstacles": [_ball_at(0.45, 0.0, 0.25)]}, None, "waypoints[1]"),
        # an unreachable line of a poses file in waypoints mode is not "trajectory.waypoints"
        ({"waypoints": []}, [*_LINE[::2], [1.2, 0.25, 0.25, *_DOWN]], "poses_file pose 2"),
    ],
)
def test_the_geometry_check_names_the_pose_at_fault(tmp_path, trajectory, poses_file, field):
    from igps_cli.preflight import check_scenario

    traj = {**SHORT["trajectory"], "max_tool_speed_m_s": None, **trajectory}
    if poses_file is not None:
        (tmp_path / "poses.txt").write_text("".join(" ".join(map(str, r)) + "\n" for r in poses_file))
        traj["poses_file"] = "poses.txt"
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "trajectory": traj})
    with pytest.raises(ConfigError) as e:
        check_scenario(load_config(path), str(path))
    assert str(e.value).startswith(f"{path}: trajectory.{field}: "), str(e.value)


def test_a_self_colliding_start_of_a_cartesian_path_is_refused_before_the_run(tmp_path):
    # The run refuses a start that is not free ("the start state is not free", after making its folder);
    # without obstacles the geometry check looked at nothing in waypoints mode and called it valid.
    from igps_cli.preflight import check_scenario

    folded = [-1.258, -0.486, -2.964, -2.361, 1.072, 0.925]  # wrist inside the upper arm, tool at the base
    traj = {**SHORT["trajectory"], "start_joints": folded}
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "trajectory": traj})
    with pytest.raises(
        ConfigError, match=r"trajectory\.start_joints: the tool path collides .*upper_arm_link"
    ):
        check_scenario(load_config(path), str(path))


@pytest.mark.parametrize(
    ("trajectory", "field"),
    [
        # five poses: the run settles 3 s after each of the four moves, 12 s, beyond the 10 s allowed (the
        # estimate counted one settle and called it valid; the run stopped at sim.max_duration_s)
        (
            {"mode": "poses", "waypoints": _LINE + _LINE[1::-1], "settle_s": 3.0, "max_tool_speed_m_s": None},
            "trajectory.settle_s (3 s after each of 4 moves): the motion takes at least",
        ),
        # the start hold alone is too long: it is named, not the tool-speed limit
        ({"start_settle_s": 12.0}, "trajectory.start_settle_s: "),
    ],
)
def test_the_work_estimate_counts_every_hold_and_names_the_one_too_long(tmp_path, trajectory, field):
    from igps_cli.preflight import check_scenario

    traj = {**SHORT["trajectory"], **trajectory}
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "trajectory": traj, "sim": {"max_duration_s": 10.0}})
    with pytest.raises(ConfigError, match="more than sim.max_duration_s = 10 s") as e:
        check_scenario(load_config(path), str(path))
    assert str(e.value).startswith(f"{path}: {field}"), str(e.value)
