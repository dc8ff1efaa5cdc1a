"""What a user sees: exit codes and one clear message naming the file and the field, never a traceback."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import pytest
import yaml
from conftest import CONFIGS, SHORT, far_waypoint_scenario, invoke, run_cli, write_yaml
from typer.testing import CliRunner

from igps_cli.cli import app
from igps_cli.config import load_config

runner = CliRunner()


def _invoke(*args: str):
    return runner.invoke(app, list(args), catch_exceptions=False)


SCENARIOS = sorted(p for p in CONFIGS.glob("**/*.yaml") if not p.name.startswith("kf_"))  # kf_*: igps kf-test


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_every_shipped_config_validates(path):
    r = _invoke("validate", str(path))
    assert r.exit_code == 0, r.output
    assert "valid" in r.output


def _bad(tmp_path, data=None, text=None):
    path = tmp_path / "bad.yaml"
    if text is not None:
        path.write_text(text)
    else:
        write_yaml(path, data)
    return path


CASES = {
    "unknown key": ({**SHORT, "robot": {**SHORT["robot"], "payload": 1.0}}, r"robot\.payload: unknown key"),
    "wrong type": ({**SHORT, "seed": "seven"}, r"seed: Input should be a valid integer"),
    "negative rate": (
        {**SHORT, "sensors": {"igps": {"rate_hz": -40}}},
        r"sensors\.igps\.rate_hz: -40 is out of range: must be >= 0\.1",
    ),
    "faster than physics": (
        {**SHORT, "sensors": {"igps": {"rate_hz": 5000}}},
        r"sensors\.igps\.rate_hz = 5000 Hz is faster than the physics",
    ),
    "missing urdf": (
        {**SHORT, "robot": {**SHORT["robot"], "urdf": "nowhere/ur5.urdf"}},
        r"robot\.urdf: no such file",
    ),
    "bad name": ({**SHORT, "name": "../escape"}, r"name: name may hold letters"),
    "wrong length": (
        {**SHORT, "trajectory": {**SHORT["trajectory"], "start_joints": [0, 1]}},
        r"trajectory\.start_joints: List should have at least 6 items",
    ),
    "non-finite": ({**SHORT, "robot": {**SHORT["robot"], "payload_kg": float("nan")}}, r"robot\.payload_kg"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_scenario_exits_2_naming_file_and_field(tmp_path, case):
    data, pattern = CASES[case]
    path = _bad(tmp_path, data)
    r = _invoke("run", str(path), "--out", str(tmp_path / "runs"))
    assert r.exit_code == 2
    assert str(path) in r.output
    assert re.search(pattern, r.output), r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "runs").exists()  # nothing is written before the input is valid


def test_missing_and_malformed_files(tmp_path):
    r = _invoke("run", str(tmp_path / "nope.yaml"))
    assert r.exit_code == 2 and "no such file" in r.output
    bad = _bad(tmp_path, text="robot: [unclosed\n")
    r = _invoke("validate", str(bad))
    assert r.exit_code == 2 and "malformed YAML (line" in r.output
    not_utf8 = tmp_path / "latin1.yaml"
    not_utf8.write_bytes(b"name: caf\xe9\n")
    r = _invoke("validate", str(not_utf8))
    assert r.exit_code == 2 and "not UTF-8" in r.output
    top_list = _bad(tmp_path, text="- 1\n- 2\n")
    assert _invoke("validate", str(top_list)).exit_code == 2


def test_unreachable_waypoint_in_a_real_process(tmp_path):
    data = far_waypoint_scenario()
    r = run_cli(
        "run", str(write_yaml(tmp_path / "far.yaml", data)), "--quiet", "--out", str(tmp_path / "runs")
    )
    assert r.returncode == 2
    assert "trajectory.waypoints[1]: Cartesian path: waypoint 1 cannot be reached" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "runs").exists()  # refused before anything is written (issue 16)


def test_set_overrides_and_shortcuts(short_yaml):
    cfg = load_config(short_yaml, {"sensors.igps.rate_hz": 20, "sensors.igps.preset": "kinect"})
    assert cfg.sensors.igps.rate_hz == 20 and cfg.sensors.igps.position_noise_mm == 7.9
    r = _invoke("validate", str(short_yaml), "--set", "sensors.igps.rate_hz=abc")
    assert r.exit_code == 2 and "sensors.igps.rate_hz" in r.output
    r = _invoke("validate", str(short_yaml), "--set", "nokey")
    assert r.exit_code == 2 and "expected KEY=VALUE" in r.output


def test_a_geometry_error_names_the_layer_that_holds_the_field(tmp_path):
    """The checks against the robot (reach, limits, the work) name a field as validation does: a value
    given with --set as the command line's, one from an extends base as that base's, else the file's."""
    far = [[0.45, -0.10, 0.25, 1, 0, 0, 0], [1.5, 0.0, 0.25, 1, 0, 0, 0]]
    base = write_yaml(
        tmp_path / "base.yaml", {**SHORT, "trajectory": {**SHORT["trajectory"], "waypoints": far}}
    )
    child = write_yaml(tmp_path / "child.yaml", {"extends": "base.yaml", "seed": 4})
    good = write_yaml(tmp_path / "good.yaml", SHORT)
    unreachable = (
        "trajectory.waypoints[1]: Cartesian path: waypoint 1 cannot be reached along a straight line"
    )
    for path, sets, who in (
        (
            good,
            ["--set", f"trajectory.waypoints={json.dumps(far)}"],
            f"{good} (the value set on the command line)",
        ),
        (child, [], str(base)),
        (base, [], str(base)),
    ):
        r = _invoke("validate", str(path), *sets)
        assert r.exit_code == 2 and r.output.startswith(f"error: {who}: {unreachable}"), (path, r.output)
    slow = ["--set", "trajectory.max_tool_speed_m_s=0.001"]
    r = _invoke("validate", str(good), *slow)
    given = (
        f"error: {good} (the value set on the command line): trajectory.max_tool_speed_m_s: the motion takes"
    )
    assert r.exit_code == 2 and r.output.startswith(given), r.output
    r = _invoke("validate", str(good), "--set", "seed=5")
    assert r.exit_code == 0, r.output  # an unrelated --set blames nothing


@pytest.mark.parametrize("command", ["run", "validate"])
def test_a_cross_field_error_from_set_names_the_command_line(tmp_path, command):
    """controller.rate_hz given by --set broke a rule between fields, and the scenario file was blamed."""
    out = tmp_path / "runs"
    out_option = ["--out", str(out)] if command == "run" else []
    path = write_yaml(tmp_path / "good.yaml", SHORT)  # 125 Hz control, 1000 Hz physics: fine
    rule = "(top level): controller.rate_hz = 300 must divide sim.physics_hz = 1000"
    r = _invoke(command, str(path), "--set", "controller.rate_hz=300", *out_option)
    assert r.exit_code == 2
    assert r.output.strip() == f"error: {path} (the value set on the command line): {rule}", r.output
    r = _invoke(command, str(path), "--set", "sim.physics_hz=1000.5", *out_option)
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert f"{path} (the value set on the command line): (top level): sim.physics_hz must be" in r.output
    assert not out.exists()
    # The file's own cross-field mistake stays the file's, with or without an unrelated --set beside it.
    bad = write_yaml(tmp_path / "bad.yaml", {**SHORT, "controller": {"rate_hz": 300}})
    for extra in ([], ["--set", "sensors.igps.rate_hz=20"]):
        r = _invoke(command, str(bad), *extra, *out_option)
        assert r.exit_code == 2
        assert r.output.strip() == f"error: {bad}: {rule}", r.output


def test_relative_paths_resolve_against_the_config_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = load_config(CONFIGS / "joint_traj.yaml")
    assert cfg.robot.urdf == (CONFIGS.parent / "robots" / "ur5.urdf").resolve()


def test_a_path_set_on_the_command_line_is_kept_absolute_in_the_run_folder(short_yaml, tmp_path, monkeypatch):
    """``--set robot.urdf=robots/ur5.urdf`` is the shell's path: scenario.yaml reproduces from anywhere."""
    monkeypatch.chdir(CONFIGS.parent)
    out = str(tmp_path / "runs")
    r = _invoke("run", str(short_yaml), "--set", "robot.urdf=robots/ur5.urdf", "--out", out)
    assert r.exit_code == 0, r.output
    (d,) = (tmp_path / "runs").iterdir()
    urdf = (CONFIGS.parent / "robots" / "ur5.urdf").resolve()
    assert yaml.safe_load((d / "scenario.yaml").read_text())["robot"]["urdf"] == str(urdf)
    monkeypatch.chdir(tmp_path)
    assert load_config(d / "scenario.yaml").robot.urdf == urdf


def test_schema_is_json_schema_of_the_scenario():
    r = _invoke("schema")
    schema = json.loads(r.output)
    assert {"robot", "trajectory", "sensors", "strategy", "kf", "controller", "sim", "output", "seed"} <= set(
        schema["properties"]
    )
    assert schema["additionalProperties"] is False


KF = "kf_test"


def test_schema_kf_test_is_the_schema_of_the_shipped_kf_test_files():
    """The scenario schema refuses every kf-test file (an editor pointed at configs/ flagged all three)."""
    scenario, kf = json.loads(_invoke("schema").output), json.loads(_invoke("schema", "--kf-test").output)
    files = [f for f in sorted(CONFIGS.glob("*.yaml")) if yaml.safe_load(f.read_text()).get("kind") == KF]
    assert len(files) == 3
    for f in files:
        keys = set(yaml.safe_load(f.read_text()))
        assert keys <= set(kf["properties"]), f
        assert not keys <= set(scenario["properties"]), f
    assert kf["additionalProperties"] is False and kf["properties"]["kind"]["const"] == "kf_test"


def test_run_prints_the_table_and_the_folder(short_yaml, tmp_path):
    r = _invoke("run", str(short_yaml), "--out", str(tmp_path / "runs"))
    assert r.exit_code == 0, r.output
    assert "path error RMS (mm)" in r.output and "run folder:" in r.output
    (d,) = (tmp_path / "runs").iterdir()
    assert yaml.safe_load((d / "scenario.yaml").read_text())["name"] == "short"


def test_extends_merges_a_preset_and_reports_bad_links(tmp_path):
    child = write_yaml(
        tmp_path / "child.yaml",
        {"extends": str(CONFIGS / "physical_like.yaml"), "name": "child", "robot": {"payload_kg": 3.0}},
    )
    cfg = load_config(child)
    assert cfg.name == "child" and cfg.robot.payload_kg == 3.0
    assert cfg.robot.errors.origin_offset_mm[0] == [2.17, -1.34, 1.10]  # kept from the preset
    loop = write_yaml(tmp_path / "loop.yaml", {"extends": "loop.yaml"})
    r = _invoke("validate", str(loop))
    assert r.exit_code == 2 and "extends: a cycle (loop.yaml -> loop.yaml)" in r.output
    missing = write_yaml(tmp_path / "m.yaml", {"extends": "nope.yaml"})
    r = _invoke("validate", str(missing))
    assert r.exit_code == 2 and "extends: no such file" in r.output


def test_run_quiet_prints_nothing_but_errors(short_yaml, tmp_path):
    r = run_cli("run", str(short_yaml), "--quiet", "--out", str(tmp_path / "runs"))
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
    (d,) = (tmp_path / "runs").iterdir()  # it did run
    assert json.loads((d / "summary.json").read_text())["status"] == "complete"
    bad = _bad(tmp_path, {**SHORT, "seed": "seven"})
    r = run_cli("run", str(bad), "--quiet", "--out", str(tmp_path / "runs"))
    assert r.returncode == 2 and r.stdout == "" and "seed" in r.stderr


def test_version_and_readable_help():
    from importlib.metadata import version

    r = _invoke("--version")
    assert r.exit_code == 0 and r.output.strip() == f"igps {version('igps')}"
    for command in ("run", "compare", "batch", "tune-kf", "budget", "kf-test", "report", "validate"):
        text = _invoke(command, "--help").output
        usage = next(line for line in text.splitlines() if "Usage:" in line)
        assert "{" not in usage and "[OPTIONS]" in usage, usage
        assert "<bool>" not in text and "<list[str]>" not in text and "<int>" not in text, text
    assert "SCENARIO" in _invoke("run", "--help").output
    assert "--install-completion" in _invoke("--help").output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("compare", "--strategies", ""), "--strategies: empty"),  # "" is not "all": leave it out for all
        (("compare", "--strategies", "none,,joint_traj"), "--strategies none,,joint_traj: an empty item"),
        (("compare", "--strategies", "none,none"), "--strategies: none listed twice"),
        (("compare", "--sensors", "igps,"), "--sensors igps,: an empty item"),
        (("budget", "--sources", ""), "--sources: empty"),
        (("budget", "--sources", "tool_offset,tool_offset"), "--sources: tool_offset listed twice"),
        (("tune-kf", "--strategy", "joint_traj", "--q", "1e-9,,1e-8"), "--q 1e-9,,1e-8: an empty item"),
        (("tune-kf", "--strategy", "joint_traj", "--q", "1e-9,1e-9"), "--q: 1e-9 listed twice"),
        (("tune-kf", "--strategy", "joint_traj", "--model", ""), "--model: empty"),
    ],
)
def test_a_list_option_refuses_empty_items_and_repeats_before_any_run(short_yaml, tmp_path, args, message):
    out = tmp_path / "out"
    r = invoke(args[0], str(short_yaml), *args[1:], "--out", str(out))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()  # refused before a folder or a run


@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("garbage", "expected tcp://HOST:PORT"),
        ("http://127.0.0.1:8786", "'http' is not an address scheme of Dask"),
        ("tcp://127.0.0.1", "expected tcp://HOST:PORT"),
        ("tcp://127.0.0.1:99999", "port 99999 is out of range (1 to 65535)"),
        (" ", "--scheduler: empty address"),
    ],
)
def test_a_malformed_scheduler_address_is_refused_at_once(short_yaml, tmp_path, address, message):
    """Before distributed is imported or a connection tried (it took 40 s, then exit 3 with a ValueError)."""
    out = tmp_path / "out"
    args = ("compare", str(short_yaml), "--executor", "dask", "--scheduler", address, "--out", str(out))
    r = invoke(*args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()


def test_a_well_formed_scheduler_address_passes_the_check():
    from igps_cli.experiments.executors import check_scheduler_address

    for address in ("tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://sched.lab:8786", "tcp://[::1]:8786"):
        check_scheduler_address(address)  # no exception: distributed's own connect takes it from here


def test_kf_test_help_gives_a_set_example_of_kf_test_files():
    """It offered sensors.igps.rate_hz=20, a scenario key no kf-test file has."""
    text = " ".join(_invoke("kf-test", "--help").output.split())
    assert "duration_s=10" in text and "sensors='[{rate_hz: 100, r: 0.01}]'" in text, text
    assert "sensors.igps" not in text


def test_compare_json_names_its_folder(short_yaml, tmp_path):
    """--json dropped the "compare folder:" line; the JSON named only each run's folder, not the plot's."""
    # a relative --out: the folder is still named absolutely (as run --json's run_dir), usable from anywhere
    args = ("--strategies", "none", "--jobs", "1", "--json", "--out", "cmp")
    r = run_cli("compare", str(short_yaml), *args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    folder = Path(json.loads(r.stdout)["folder"])
    assert folder.is_absolute() and folder.parent == (tmp_path / "cmp").resolve(), folder
    assert (folder / "compare.json").is_file() and (folder / "compare.png").is_file()


def test_compare_cuts_a_bugs_traceback_but_prints_a_users_errors_whole():
    """Its failed-run lines were cut to their first line whatever the error: a worker's validation lists its
    problems one a line, and only the first was shown."""
    from igps_cli.experiments.executors import INTERNAL_ERROR, error_text, is_bug

    head = f"{INTERNAL_ERROR} KeyError: 'x' (traceback saved to /r/traceback.txt)"
    assert error_text(f"{head}\nTraceback (most recent call last):\n  ...\n") == head
    problems = "s.yaml: sensors.igps.rate_hz: must be > 0\ns.yaml: controller.rate_hz: must be > 0\n"
    assert error_text(problems) == problems.strip()
    assert is_bug(head) and not is_bug(problems) and not is_bug(None) and error_text(None) == ""


def _compare_row(strategy: str, runs: int = 1):
    from igps_cli.experiments.comparison import StrategyStats

    value = (1.0, 0.0) if runs else (float("nan"), float("nan"))
    return StrategyStats(strategy, runs, value, value, None, None, None, 0.5, ())


def _printed(table) -> list[str]:
    from rich.console import Console

    console = Console(width=120, record=True, file=io.StringIO())  # 120: what igps prints into a pipe
    console.print(table)
    return console.export_text().splitlines()


def test_the_compare_table_keeps_calibrated_rows_apart_and_says_failed_at_120_columns(tmp_path):
    """Before: at 120 columns (a pipe, CI) 'calibrated+none' and 'calibrated+joint_traj' both printed as
    'calibrate…', and a strategy whose every run failed showed 'nan' for its path error."""
    from igps_cli.experiments.comparison import CompareResult
    from igps_cli.render import compare_table

    rows = (
        _compare_row("none"),
        _compare_row("calibrated+none"),
        _compare_row("calibrated+joint_traj"),
        _compare_row("joint_loop", runs=0),
    )
    lines = _printed(compare_table(CompareResult("x", (1,), rows, (), tmp_path)))
    cells = [line.split("│")[1:3] for line in lines if line.startswith("│")]
    assert [name.strip() for name, _ in cells] == [r.strategy for r in rows], lines
    assert [value.strip() for _, value in cells] == ["1.000", "1.000", "1.000", "failed"], lines
    assert not any("nan" in line for line in lines)


def test_validate_says_what_an_empty_file_holds(tmp_path):
    """It printed only "valid (waypoints, strategy none, seed 0)" though an empty file is a whole scenario."""
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    r = _invoke("validate", str(empty))
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())
    assert "every value below is the default" in text
    for held in (
        "ur5, ",  # the arm model, then its URDF
        "ur5.urdf",
        "waypoints: 2 tool poses",
        "strategy none",
        "encoder 125 Hz",
        "igps 40 Hz",
        "model thesis, q 1e-06, r_encoder 1e-09, r_igps 1e-06",
        "seed 0",
        "controller 125 Hz",
    ):
        assert held in text, (held, r.output)
    assert len(r.output.splitlines()) <= 8  # a few lines, not a dump of every field


def test_validate_names_another_arm_the_targets_and_the_strategys_filter_keys(tmp_path):
    """What a file sets shows: the model's own URDF, a joints mode's targets, joint_loop's kf over kf:."""
    data = {
        "robot": {"model": "ur10e"},
        "trajectory": {"mode": "joints", "joints": [[0.1, -1.2, 1.4, -1.7, -1.57, 0.0]]},
        "strategy": "joint_loop",
        "joint_loop": {"kf": {"q_bias": 3e-8}},
        "kf": {"model": "bias"},
    }
    r = _invoke("validate", str(write_yaml(tmp_path / "s.yaml", data)))
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())
    assert "ur10e, " in text and "ur10e.urdf" in text and "every value" not in text, r.output
    assert "joints: 1 joint target, starting at the home configuration" in text, r.output
    assert "q_bias 3e-08 (q_bias from joint_loop.kf)" in text, r.output


def test_the_command_list_gives_every_description_whole():
    """click cut each description at the width beside the names: "...seed; one table...", "...closed..."."""
    import typer.main

    text = _invoke("--help").output
    listing = text.split("Commands:", 1)[1]
    described: dict[str, str] = {}
    name = ""
    for line in listing.splitlines():
        if line.startswith("  ") and not line.startswith("   "):  # a command's first line
            name, _, rest = line.strip().partition(" ")
            described[name] = rest.strip()
        elif line.strip() and name:  # the description wrapped onto the next line
            described[name] += " " + line.strip()
    group = typer.main.get_group(app)
    assert set(described) == set(group.commands), described
    for name, shown in described.items():
        first = group.commands[name].help.partition("\n\n")[0]
        assert shown == " ".join(first.split()), (name, shown)
        assert not shown.endswith("..."), shown


def test_strategy_help_lists_the_strategies_each_command_takes():
    """--strategy S said only "Shortcut for --set strategy=S": a user had to read the README for S."""
    from igps_cli.strategies import BUILTIN
    from igps_cli.strategy_names import FUSING_NAMES

    for command in ("run", "budget"):
        text = " ".join(_invoke(command, "--help").output.split())
        assert "S: none, pre_plan, joint_traj, joint_loop." in text, text
    text = " ".join(_invoke("tune-kf", "--help").output.split())
    assert "one that runs the filter: joint_traj, joint_loop." in text, text
    assert FUSING_NAMES == tuple(name for name, cls in BUILTIN.items() if cls.uses_estimate)


@pytest.mark.parametrize(
    ("where", "key", "meant"),
    [
        ("trajectory", "wayponts", "waypoints"),
        ("", "sensor", "sensors"),  # a section's name
        ("sensors.igps.faults", "outlier_rat", "outlier_rate"),  # deep
        ("joint_traj", "setpoint_hx", "setpoint_hz"),  # a strategy's own section
    ],
)
def test_a_misspelt_key_gets_a_did_you_mean_in_a_file_and_with_set(tmp_path, short_yaml, where, key, meant):
    """ "trajectory.wayponts: unknown key" left the user to find the right spelling in the README."""
    dotted = f"{where}.{key}" if where else key
    data: dict = {**SHORT}
    if where:
        section = data
        for part in where.split("."):
            section[part] = dict(section.get(part, {}))
            section = section[part]
        section[key] = 1
    else:
        data[key] = 1
    path = _bad(tmp_path, data)
    r = _invoke("validate", str(path))
    assert r.exit_code == 2
    assert f"{path}: {dotted}: unknown key; did you mean '{meant}'?" in r.output, r.output
    r = _invoke("validate", str(short_yaml), "--set", f"{dotted}=1")
    expected = f"(the value set on the command line): {dotted}: unknown key; did you mean '{meant}'?"
    assert r.exit_code == 2 and expected in r.output, r.output


def test_an_unknown_key_like_nothing_gets_no_guess(tmp_path):
    r = _invoke("validate", str(_bad(tmp_path, {**SHORT, "zzzz": 1})))
    assert r.exit_code == 2 and "zzzz: unknown key\n" in r.output and "did you mean" not in r.output


def test_compare_png_names_the_seeds_it_spans_and_the_arm(tmp_path):
    """Its title said "seed 1" over a table of 3 seeds, and a UR10e's plot looked like a UR5's."""
    from igps_cli.config import arm_label, validate_dict
    from igps_cli.experiments.comparison import CompareResult, compare_figure

    ur10e = validate_dict({"robot": {"model": "ur10e"}}, "x.yaml")
    assert arm_label(ur10e.robot) == "UR10e"
    assert arm_label(validate_dict({}, "x.yaml").robot) == "UR5"
    rows = (_compare_row("none"),)
    title = compare_figure(CompareResult("jt", (1, 2, 3), rows, (), tmp_path, arm="UR10e")).get_suptitle()
    assert title == "igps compare: jt on a UR10e, curves of seed 1; the table averages seeds 1..3", title
    title = compare_figure(CompareResult("jt", (4,), rows, (), tmp_path, arm="UR5")).get_suptitle()
    assert title == "igps compare: jt on a UR5, seed 4", title
    from igps_cli.render import compare_table

    table = compare_table(CompareResult("jt", (4,), rows, (), tmp_path, arm="UR10e"))
    assert table.title == "jt on a UR10e: path error by strategy (seed 4)", table.title
    true, sensor = compare_table(CompareResult("jt", (1, 2, 3), rows, (), tmp_path, arm="UR10e")).renderables
    assert true.title == "jt on a UR10e: true path error by strategy (seeds 1..3)", true.title
    assert sensor.title == "jt on a UR10e: as the sensor saw it, and at the targets (seeds 1..3)"


def test_another_arms_urdf_is_named_beside_its_model(tmp_path):
    import shutil

    from conftest import ROOT

    from igps_cli.config import arm_label, validate_dict

    arm = tmp_path / "cell_arm.urdf"
    shutil.copy(ROOT / "robots" / "ur10.urdf", arm)
    cfg = validate_dict({"robot": {"model": "ur10", "urdf": str(arm)}}, "x.yaml")
    assert arm_label(cfg.robot) == "UR10 (cell_arm.urdf)"


def test_compare_with_several_seeds_keeps_each_mean_and_spread_on_one_line_at_120_columns(tmp_path):
    """rich wrapped every "x ± y" of --seeds 3 onto two lines at 120 columns: a row read as two."""
    from igps_cli.experiments.comparison import CompareResult, StrategyStats
    from igps_cli.render import compare_table

    def row(name: str, k: float) -> StrategyStats:
        v = (3.003 * k, 0.123)
        pct = (100.0 * k, 10.5)
        return StrategyStats(name, 3, v, v, pct, v, pct, 7.5, (), v, v, pct)

    names = ("none", "pre_plan", "joint_traj", "joint_loop", "calibrated+none", "calibrated+joint_traj")
    rows = tuple(row(name, 1.0 - 0.1 * i) for i, name in enumerate(names))
    lines = _printed(compare_table(CompareResult("x", (1, 2, 3), rows, (), tmp_path, arm="UR5")))
    body = [line for line in lines if line.startswith("│")]
    assert [line.split("│")[1].strip() for line in body] == [*names, *names], lines  # one line a row, twice
    assert all(line.count("±") == (3 if i < len(names) else 5) for i, line in enumerate(body)), lines
    assert not any("…" in line for line in lines) and all(len(line) <= 120 for line in lines)
    text = " ".join(lines)
    assert "3.003 ± 0.123" in text and "100.0 ± 10.5" in text
    caption = " ".join(text.split())
    assert (
        "±: standard deviation over the 3 seeds 1..3; each seed draws its own sensor and encoder noise"
        in caption
    )
