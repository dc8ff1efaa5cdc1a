"""Hostile inputs: absurd counts, looping links, hand-edited URDFs and cache files, repeated options.

Each is refused (exit 2, one line naming the file and the field) or, for a cache file a user edited, run
again with a warning; none may end in a bug's exit 3 or in minutes of work before the refusal. Bad input is
refused before anything runs, so these tests take a second or less each, except where a run is the point.
"""

from __future__ import annotations

import json
import os
import resource
import shlex
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from conftest import IGPS, ROOT, SHORT, write_yaml
from typer.testing import CliRunner

from igps_cli.cli import app

runner = CliRunner()


def invoke(*args: str):
    """The CLI in this process: for what only the message and the exit code matter."""
    return runner.invoke(app, list(args), catch_exceptions=False)


def refused(result, *needles: str) -> None:
    """Exit 2 with one ``error:`` line holding every needle, and no traceback (CliRunner or a process)."""
    if isinstance(result, subprocess.CompletedProcess):
        code, out = result.returncode, result.stderr
    else:
        code, out = result.exit_code, result.output
    assert code == 2, out
    assert "Traceback" not in out and "internal error" not in out, out
    for needle in needles:
        assert needle in out, (needle, out)


def _limited_memory() -> None:
    # 2 GB of address space: the CLI and its imports need a few hundred MB; a list of 1e8 seeds does not fit
    resource.setrlimit(resource.RLIMIT_AS, (2_000_000_000, 2_000_000_000))


def run_limited(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """The CLI in its own process with bounded memory and time: a refusal must come before either runs out."""
    return subprocess.run(
        [*IGPS, *args], capture_output=True, text=True, timeout=timeout, preexec_fn=_limited_memory
    )


@pytest.fixture
def short(tmp_path: Path) -> Path:
    return write_yaml(tmp_path / "short.yaml", {**SHORT, "strategy": "joint_traj"})


# ------------------------------------------------------------------------------------ counts of runs
@pytest.mark.parametrize("command", ["budget", "compare"])
def test_a_hundred_million_seeds_are_refused_before_anything_is_allocated(short, tmp_path, command):
    out = tmp_path / "out"
    t0 = time.monotonic()
    r = run_limited(command, str(short), "--seeds", "100000000", "--out", str(out), "--quiet")
    refused(r, f"{short}: --seeds 100000000", "runs, more than 10000", "s a run", "years on one core")
    assert time.monotonic() - t0 < 30
    assert not out.exists()


def test_compare_sensors_counts_every_sensor(short, tmp_path):
    r = invoke("compare", str(short), "--sensors", "all", "--seeds", "1000", "--out", str(tmp_path / "o"))
    refused(r, "--seeds 1000 gives 20000 runs, more than 10000", "fewer --seeds, --sensors, or --strategies")
    assert not (tmp_path / "o").exists()


def test_seeds_past_the_largest_seed_are_refused_before_a_folder_is_made(short, tmp_path):
    for command in ("budget", "compare"):
        r = invoke(
            command, str(short), "--set", "seed=4294967295", "--seeds", "2", "--out", str(tmp_path / "o")
        )
        refused(r, "--seeds 2: seeds 4294967295 to 4294967296 pass the largest seed")
    assert not (tmp_path / "o").exists()


def test_a_batch_whose_files_and_matrices_multiply_past_the_bound_is_refused_before_validation(tmp_path):
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    batch = write_yaml(tmp_path / "b.yaml", {"scenarios": ["s.yaml"], "matrix": {"seed": list(range(5000))}})
    matrix = write_yaml(tmp_path / "m.yaml", {"set": {"robot.payload_kg": [0.5, 1.0, 1.5]}})
    t0 = time.monotonic()
    r = run_limited("batch", str(batch), str(scenario), "--matrix", str(matrix), "--out", str(tmp_path / "o"))
    refused(r, "the scenarios x matrix points give up to 15003 runs, more than 10000", "s a run")
    assert time.monotonic() - t0 < 30  # not 10 001 runs validated first
    assert not (tmp_path / "o").exists()


def test_a_search_of_a_hundred_million_trials_is_refused(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "joint_loop"})
    r = run_limited(
        "tune-kf", str(path), "--q", "1e-9:1e-3:5", "--search", "100000000", "--out", str(tmp_path / "t")
    )
    refused(r, "--search 100000000 x 1 seed(s) gives 100000000 runs, more than 10000")
    assert not (tmp_path / "t").exists()


def test_calibrate_says_a_count_as_the_integer_it_is(short):
    refused(invoke("calibrate", str(short), "--poses", "1000000"), "--poses 1000000: more than 1000 poses")
    refused(invoke("calibrate", str(short), "--holdout", "100000000"), "--holdout 100000000: more than 1000")


@pytest.mark.parametrize("option", ["--settle-s", "--average-window-s", "--spread-rad", "--drive-rad-s"])
def test_calibrate_says_nan_is_not_a_number(short, option):
    refused(invoke("calibrate", str(short), option, "nan"), f"{option} nan: not a number")


# ------------------------------------------------------------------------------- links, FIFOs, folders
def _loop(folder: Path, name: str) -> Path:
    """``name`` -> ``name.other`` -> ``name``: a loop of symbolic links."""
    a, b = folder / name, folder / f"{name}.other"
    a.symlink_to(b.name)
    b.symlink_to(a.name)
    return a


@pytest.mark.parametrize(
    ("field", "name", "value"),
    [
        ("robot.urdf", "loop.urdf", lambda p: {"robot": {**SHORT["robot"], "urdf": p}}),
        ("robot.controller_urdf", "loop.urdf", lambda p: {"robot": {**SHORT["robot"], "controller_urdf": p}}),
        (
            "trajectory.poses_file",
            "poses.txt",
            lambda p: {"trajectory": {**SHORT["trajectory"], "poses_file": p}},
        ),
        ("extends", "base.yaml", lambda p: {"extends": p}),
    ],
)
def test_a_loop_of_symbolic_links_is_bad_input_naming_file_and_field(tmp_path, field, name, value):
    loop = _loop(tmp_path, name)
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, **value(loop.name)})
    for command in ("validate", "run"):
        refused(invoke(command, str(path)), f"{path}: {field}: a loop of symbolic links: {loop}")


def test_a_looping_scenario_in_a_batch_folder_is_named(tmp_path):
    folder = tmp_path / "suite"
    folder.mkdir()
    write_yaml(folder / "fine.yaml", SHORT)
    loop = _loop(folder, "bad.yaml")
    r = invoke("batch", str(folder), "--out", str(tmp_path / "o"))
    refused(r, f"{loop}: a loop of symbolic links", "1 problem(s) in the batch")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("kind", ["fifo", "folder"])
@pytest.mark.parametrize("field", ["robot.controller_urdf", "extends"])
def test_a_fifo_or_a_folder_is_not_a_regular_file(tmp_path, kind, field):
    target = tmp_path / ("model.urdf" if field != "extends" else "base.yaml")
    os.mkfifo(target) if kind == "fifo" else target.mkdir()
    value = (
        {"extends": target.name}
        if field == "extends"
        else {"robot": {**SHORT["robot"], "controller_urdf": target.name}}
    )
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, **value})
    t0 = time.monotonic()
    refused(invoke("validate", str(path)), f"{path}: {field}: not a regular file", str(target))
    assert time.monotonic() - t0 < 10  # a FIFO is never opened


# -------------------------------------------------------------------------------- hand-edited URDFs
UR5 = (ROOT / "robots" / "ur5.urdf").read_text()
ELBOW_ORIGIN = '<origin xyz="-0.425 0 0" rpy="0 0 0"/>'
PAN_LIMIT = 'lower="-3.14159265358979" upper="3.14159265358979" effort="150" velocity="3.15"'
EXTRA_JOINT = (
    '<link name="extra"><inertial><mass value="0.1"/></inertial></link><joint name="extra_joint" '
    'type="revolute"><parent link="tool0"/><child link="extra"/><axis xyz="1 0 0"/>'
    '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>'
)


def _compliance(value: str) -> tuple[str, str]:
    """The first joint's dynamics with a calibrated compliance, as ``igps calibrate`` writes it."""
    dyn = '<dynamics damping="0" friction="0"/>'
    return dyn, f'{dyn}<compliance rad_per_nm="{value}"/>'


#: (case, text replaced, its replacement, what the message must say: element and value)
BAD_URDFS = [
    (
        "origin nan",
        ELBOW_ORIGIN,
        '<origin xyz="nan 0 0" rpy="0 0 0"/>',
        "joint 'elbow_joint' <origin xyz=\"nan 0 0\">",
    ),
    ("origin inf", ELBOW_ORIGIN, '<origin xyz="0 inf 0" rpy="0 0 0"/>', "inf is not a finite number"),
    ("origin abc", ELBOW_ORIGIN, '<origin xyz="abc 0 0" rpy="0 0 0"/>', "'abc' is not a number"),
    ("origin 1e300", ELBOW_ORIGIN, '<origin xyz="1e300 0 0" rpy="0 0 0"/>', "1e+300 m is beyond +-10 m"),
    ("rpy nan", ELBOW_ORIGIN, '<origin xyz="-0.425 0 0" rpy="0 nan 0"/>', '<origin rpy="0 nan 0">'),
    (
        "zero axis",
        '<axis xyz="0 0 1"/>',
        '<axis xyz="0 0 0"/>',
        '<axis xyz="0 0 0">: the zero vector is no axis',
    ),
    (
        "mass nan",
        '<mass value="8.393"/>',
        '<mass value="nan"/>',
        "link 'upper_arm_link' <mass value=\"nan\">",
    ),
    ("mass -8", '<mass value="8.393"/>', '<mass value="-8"/>', "-8 kg must be at least 0"),
    (
        "limits swapped",
        PAN_LIMIT,
        PAN_LIMIT.replace('lower="-3.', 'lower="3.').replace('upper="3.', 'upper="-3.'),
        "lower is above upper",
    ),
    ("velocity nan", 'velocity="3.15"', 'velocity="nan"', '<limit velocity="nan">'),
    ("compliance nan", *_compliance("nan"), '<compliance rad_per_nm="nan">: nan is not a finite number'),
    ("compliance inf", *_compliance("inf"), "inf is not a finite number"),
    ("compliance -1e-5", *_compliance("-1e-5"), "-1e-05 rad/N m must be at least 0"),
    ("compliance 1e3", *_compliance("1e3"), "1000 rad/N m is beyond +-1 rad/N m"),
    ("joint after tool0", "</robot>", EXTRA_JOINT, "joint 'extra_joint' (revolute) is not on the chain"),
    ("3 MB", "</robot>", "<!--" + "x" * 3_000_000 + "--></robot>", "larger than 2000000 bytes"),
]


@pytest.fixture(params=BAD_URDFS, ids=[case[0] for case in BAD_URDFS])
def bad_urdf(request, tmp_path) -> tuple[Path, str]:
    _, old, new, needle = request.param
    assert old in UR5
    path = tmp_path / "edited.urdf"
    path.write_text(UR5.replace(old, new, 1))
    return path, needle


@pytest.mark.parametrize("field", ["robot.controller_urdf", "robot.urdf"])
def test_validate_refuses_every_hand_edited_urdf_naming_file_element_and_value(tmp_path, bad_urdf, field):
    urdf, needle = bad_urdf
    key = field.split(".")[1]
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "robot": {**SHORT["robot"], key: urdf.name}})
    refused(invoke("validate", str(path)), f"{path}: {field}", str(urdf), needle)


@pytest.mark.parametrize("command", ["run", "budget", "calibrate"])
def test_run_budget_and_calibrate_refuse_a_hand_edited_calibrated_urdf(tmp_path, bad_urdf, command):
    urdf, needle = bad_urdf
    path = write_yaml(
        tmp_path / "s.yaml", {**SHORT, "robot": {**SHORT["robot"], "controller_urdf": str(urdf)}}
    )
    extra = ["--jobs", "1"] if command == "budget" else []
    r = invoke(command, str(path), *extra, "--out", str(tmp_path / "o"))
    refused(r, f"{path}: robot.controller_urdf", str(urdf), needle)
    assert not (tmp_path / "o").exists()


def test_compare_refuses_a_hand_edited_calibrated_urdf(tmp_path, bad_urdf):
    urdf, needle = bad_urdf
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    r = invoke("compare", str(path), "--calibrated", str(urdf), "--jobs", "1", "--out", str(tmp_path / "o"))
    refused(r, "--calibrated", str(urdf), needle)
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------ edited cache files
def _edit(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _metrics(data: dict) -> dict:
    """The metrics of a budget run's file (a summary) or of a batch result or tune-kf point (a record)."""
    return data["metrics"] if "metrics" in data else data["summary"]["metrics"]


#: (case, the edit of a stored summary's metrics, what the warning says)
EDITS = [
    (
        "metrics null",
        lambda d: d.update(metrics=None) if "metrics" in d else d["summary"].update(metrics=None),
        "metrics is null",
    ),
    (
        "a string metric",
        lambda d: _metrics(d).update(path_rms_mm="abc"),
        "path_rms_mm is 'abc', not a number",
    ),
    ("a negative distance", lambda d: _metrics(d).update(path_rms_mm=-5), "a distance is never negative"),
]


@pytest.fixture(scope="module")
def budget_done(tmp_path_factory) -> tuple[Path, Path, dict]:
    """A finished budget of one source (four runs), its folder and its budget.json."""
    tmp = tmp_path_factory.mktemp("budget")
    path = write_yaml(tmp / "s.yaml", {**SHORT, "strategy": "none"})
    r = invoke("budget", str(path), "--sources", "payload", "--jobs", "1", "--json", "--out", str(tmp / "o"))
    assert r.exit_code == 0, r.output
    return path, tmp / "o", json.loads(r.stdout)


@pytest.mark.parametrize(("case", "edit", "said"), EDITS, ids=[e[0] for e in EDITS])
def test_budget_reruns_an_edited_cache_file_with_a_warning(budget_done, tmp_path, case, edit, said):
    path, done, first = budget_done
    out = tmp_path / "o"
    shutil.copytree(done, out)
    edited = sorted((out / "budget-short-none" / "runs").glob("full-*.json"))[0]
    _edit(edited, edit)
    r = invoke("budget", str(path), "--sources", "payload", "--jobs", "1", "--json", "--out", str(out))
    assert r.exit_code == 0, r.output
    assert f"warning: {edited}: " in r.stderr and said in r.stderr and "run again" in r.stderr, r.stderr
    assert json.loads(r.stdout)["full"] == first["full"]  # the run again, not the edit
    assert json.loads(edited.read_text())["metrics"]["path_rms_mm"] == first["full"]["path_rms_mm"]


@pytest.fixture(scope="module")
def batch_done(tmp_path_factory) -> tuple[Path, Path, dict]:
    """A finished batch of one run, its folder and its --json output."""
    tmp = tmp_path_factory.mktemp("batch")
    path = write_yaml(tmp / "s.yaml", SHORT)
    r = invoke("batch", str(path), "--jobs", "1", "--json", "--out", str(tmp / "o"))
    assert r.exit_code == 0, r.output
    return path, tmp / "o", json.loads(r.stdout)


@pytest.mark.parametrize(("case", "edit", "said"), EDITS, ids=[e[0] for e in EDITS])
def test_batch_resume_reruns_an_edited_result_with_a_warning(batch_done, tmp_path, case, edit, said):
    path, done, first = batch_done
    out = tmp_path / "o"
    shutil.copytree(done, out)
    (edited,) = (out / "results").glob("*.json")
    _edit(edited, edit)
    r = invoke("batch", str(path), "--jobs", "1", "--json", "--resume", "--out", str(out))
    assert r.exit_code == 0, r.output
    assert f"warning: {edited}: " in r.stderr and said in r.stderr, r.stderr
    (run,) = json.loads(r.stdout)["runs"]
    assert run["reused"] is False and run["metrics"] == first["runs"][0]["metrics"]


@pytest.fixture(scope="module")
def tune_done(tmp_path_factory) -> tuple[Path, Path, dict]:
    """A finished two-point tune-kf grid (three runs with the reference), its folder and tune.json."""
    tmp = tmp_path_factory.mktemp("tune")
    path = write_yaml(tmp / "s.yaml", {**SHORT, "strategy": "joint_loop"})
    r = invoke("tune-kf", str(path), "--q", "1e-7,1e-5", "--jobs", "1", "--json", "--out", str(tmp / "o"))
    assert r.exit_code == 0, r.output
    return path, tmp / "o", json.loads(r.stdout)


@pytest.mark.parametrize(("case", "edit", "said"), EDITS, ids=[e[0] for e in EDITS])
def test_tune_kf_reruns_an_edited_point_with_a_warning(tune_done, tmp_path, case, edit, said):
    path, done, first = tune_done
    out = tmp_path / "o"
    shutil.copytree(done, out)
    points = out / "tune-short" / "points"
    edited = next(p for p in sorted(points.glob("*.json")) if not p.name.startswith("filter-"))
    _edit(edited, edit)
    r = invoke("tune-kf", str(path), "--q", "1e-7,1e-5", "--jobs", "1", "--json", "--out", str(out))
    assert r.exit_code == 0, r.output
    assert f"warning: {edited}: " in r.stderr and said in r.stderr, r.stderr
    assert json.loads(r.stdout)["points"] == first["points"]


def test_tune_kf_recomputes_an_edited_properties_file(tune_done, tmp_path):
    path, done, first = tune_done
    out = tmp_path / "o"
    shutil.copytree(done, out)
    edited = sorted((out / "tune-short" / "points").glob("filter-*.json"))[0]
    _edit(edited, lambda d: d.update(output_std_rad="x"))
    r = invoke("tune-kf", str(path), "--q", "1e-7,1e-5", "--jobs", "1", "--json", "--out", str(out))
    assert r.exit_code == 0, r.output
    assert f"warning: {edited}: output_std_rad is 'x'" in r.stderr, r.stderr
    assert json.loads(r.stdout)["points"] == first["points"]


# ------------------------------------------------------------------------ calibrating a calibrated model
def test_calibrate_from_a_calibrated_model_checks_it_against_the_true_robot(tmp_path):
    scenario = str(ROOT / "configs" / "ci" / "joint_traj.yaml")  # thesis_ur5's kinematic errors
    fast = ["--poses", "8", "--holdout", "2", "--check-poses", "20", "--settle-s", "0.3"]
    fast += ["--average-window-s", "0.1", "--json"]
    first = invoke("calibrate", scenario, *fast, "--out", str(tmp_path / "a"))
    assert first.exit_code == 0, first.output
    one = json.loads(first.stdout)
    again = invoke(
        "calibrate",
        scenario,
        *fast,
        "--set",
        f"robot.controller_urdf={one['calibrated_urdf']}",
        "--out",
        str(tmp_path / "b"),
    )
    assert again.exit_code == 0, again.output
    two = json.loads(again.stdout)
    # the robot's structure identifies 34, not the 36 a calibrated model's tilted base and tool pass
    assert len(one["parameters"]) == len(two["parameters"]) == 34
    g1, g2 = one["geometry_check"], two["geometry_check"]
    assert g2["start_model"] == "controller_urdf"
    # the model it started from is the first calibration's: as far off the true robot as that one said
    assert g2["nominal_rms_mm"] < g1["nominal_rms_mm"] / 4, (g1, g2)
    assert abs(g2["nominal_rms_mm"] - g1["calibrated_rms_mm"]) < 0.5 * g1["calibrated_rms_mm"], (g1, g2)


# ------------------------------------------------------------------------ budget with a controller model
def test_a_budget_with_a_controller_model_removes_its_error_with_the_source(tmp_path):
    """The controller's model 1 mm off at the elbow, on a true robot without kinematic errors.

    Its joint origins are kinematic_errors' part of the model: without that source the controller has the
    nominal robot's geometry, exactly as the scenario without the model; and the floor is the same floor.
    """
    model = tmp_path / "model.urdf"
    model.write_text(UR5.replace(ELBOW_ORIGIN, '<origin xyz="-0.424 0 0" rpy="0 0 0"/>', 1))
    plain = write_yaml(tmp_path / "plain.yaml", SHORT)
    with_model = write_yaml(
        tmp_path / "model.yaml", {**SHORT, "robot": {**SHORT["robot"], "controller_urdf": str(model)}}
    )
    args = ["--jobs", "1", "--json", "--quiet"]
    r = invoke(
        "budget", str(with_model), "--sources", "kinematic_errors", *args, "--out", str(tmp_path / "m")
    )
    assert r.exit_code == 0, r.output
    mine = json.loads(r.stdout)
    r = invoke("budget", str(plain), "--sources", "payload", *args, "--out", str(tmp_path / "p"))
    assert r.exit_code == 0, r.output
    nominal = json.loads(r.stdout)
    (kinematic,) = mine["sources"]
    assert kinematic["active"] and kinematic["removed"] == nominal["full"]
    assert mine["all_removed"] == nominal["all_removed"]
    assert mine["full"] != nominal["full"]  # the model's millimetre is in the full run


# ----------------------------------------------------------------------------- report's run folder
@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("run")
    path = write_yaml(tmp / "s.yaml", SHORT)
    r = invoke("run", str(path), "--quiet", "--out", str(tmp / "o"))
    assert r.exit_code == 0, r.output
    (folder,) = (tmp / "o").iterdir()
    return folder


def _metadata_count(folder: Path) -> None:
    path = folder / "metadata.yaml"
    path.write_text(path.read_text().replace("message_count:", "message_count: 1 #", 1))


@pytest.mark.parametrize(
    ("case", "edit", "said"),
    [
        ("corrupt metadata.yaml", lambda f: (f / "metadata.yaml").write_text("a: [b\n"), "malformed YAML"),
        ("not rosbag2", lambda f: (f / "metadata.yaml").write_text("a: 1\n"), "not rosbag2 metadata"),
        ("another log's", _metadata_count, "does not describe log.mcap (message_count differ"),
        (
            "still running",
            lambda f: _edit(f / "summary.json", lambda d: d.update(status="running")),
            "status 'running': the run never wrote how it ended",
        ),
    ],
)
def test_report_warns_of_a_run_folder_that_is_not_as_the_run_left_it(run_folder, tmp_path, case, edit, said):
    folder = tmp_path / run_folder.name
    shutil.copytree(run_folder, folder)
    edit(folder)
    r = invoke("report", str(folder), "--no-plot")
    assert r.exit_code == 0, r.output
    assert "warning:" in r.stderr and said in r.stderr, r.stderr
    file = "summary.json" if case == "still running" else "metadata.yaml"
    assert str(folder / file) in r.stderr, r.stderr


def test_report_of_an_untouched_run_folder_says_nothing_more(run_folder):
    r = invoke("report", str(run_folder), "--no-plot")
    assert r.exit_code == 0 and "warning" not in r.stderr, r.output


# ------------------------------------------------------------------------------------- low items
def test_extends_says_its_limit_and_names_a_cycle(tmp_path):
    for i in range(7):
        write_yaml(tmp_path / f"d{i}.yaml", {"extends": f"d{i + 1}.yaml"} if i < 6 else SHORT)
    refused(
        invoke("validate", str(tmp_path / "d0.yaml")), "extends: more than 5 bases in the chain (at most 5"
    )
    assert invoke("validate", str(tmp_path / "d1.yaml")).exit_code == 0  # five bases: the limit itself
    write_yaml(tmp_path / "a.yaml", {"extends": "b.yaml"})
    write_yaml(tmp_path / "b.yaml", {"extends": "a.yaml"})
    refused(
        invoke("validate", str(tmp_path / "a.yaml")), "b.yaml: extends: a cycle (a.yaml -> b.yaml -> a.yaml)"
    )
    schema = json.loads(invoke("schema").stdout)
    assert "at most 5" in schema["properties"]["extends"]["description"]


def test_the_calibrated_model_hint_is_quoted_for_a_shell(tmp_path):
    out = tmp_path / "with space $HOME"
    scenario = str(ROOT / "configs" / "ci" / "joint_traj.yaml")
    fast = ["--poses", "8", "--holdout", "0", "--check-poses", "5", "--settle-s", "0.2"]
    r = invoke("calibrate", scenario, *fast, "--average-window-s", "0.05", "--out", str(out))
    assert r.exit_code == 0, r.output
    (folder,) = out.iterdir()
    hint = shlex.split(r.stdout.split("use it with ", 1)[1])
    assert hint == ["--set", f"robot.controller_urdf={folder / 'calibrated.urdf'}"]


def test_a_list_option_given_twice_is_one_list(short, tmp_path):
    out = ["--jobs", "1", "--out", str(tmp_path / "o")]
    # the first list is read too (the parser kept only the last: this ran the payload alone)
    refused(
        invoke("budget", str(short), "--sources", "wind", "--sources", "payload", *out),
        "unknown source 'wind'",
    )
    refused(
        invoke("compare", str(short), "--strategies", "none", "--strategies=none", *out), "none listed twice"
    )
    refused(
        invoke("compare", str(short), "--sensors", "igps", "--sensors", "rope", *out), "unknown sensor preset"
    )
    assert not (tmp_path / "o").exists()


def test_a_sweep_given_twice_is_refused(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "joint_loop"})
    r = invoke("tune-kf", str(path), "--q", "1e-9:1e-3:3", "--q", "1e-2", "--out", str(tmp_path / "o"))
    assert r.exit_code == 2 and "--q: given twice ('1e-9:1e-3:3' and '1e-2')" in r.output, r.output
    r = invoke("tune-kf", str(path), "--model", "thesis", "--model", "thesis", "--out", str(tmp_path / "o"))
    refused(r, "--model: thesis listed twice")
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------------ hostile round
@pytest.mark.parametrize(
    ("field", "value", "said"),
    [
        ("robot.urdf", "a\x00b.urdf", "robot.urdf: a file name cannot hold a NUL byte"),
        ("trajectory.poses_file", "a\x00b.txt", "trajectory.poses_file: a file name cannot hold a NUL byte"),
        ("extends", "a\x00b.yaml", "extends: a file name cannot hold a NUL byte"),
        ("robot.controller_urdf", " ", "robot.controller_urdf: an empty file name"),
        ("trajectory.poses_file", "", "trajectory.poses_file: an empty file name"),
        ("extends", "", "extends: an empty file name"),
    ],
)
def test_a_nul_byte_or_an_empty_file_name_is_named_as_such(tmp_path, field, value, said):
    section, _, key = field.partition(".")
    data = {"extends": value} if field == "extends" else {section: {**SHORT[section], key: value}}
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, **data})
    refused(invoke("validate", str(path)), f"{path}: {said}")


def test_an_empty_scenario_argument_or_set_path_is_an_empty_file_name(short):
    for command in ("run", "validate", "kf-test"):
        r = invoke(command, "")
        assert r.exit_code == 2 and "an empty file name" in r.output, r.output
    refused(invoke("validate", str(short), "--set", "robot.urdf="), "robot.urdf: an empty file name")


def test_numbers_in_messages_are_the_numbers_given(short):
    r = invoke("validate", str(short), "--set", "seed=4294967296")
    refused(r, "seed: 4294967296 is out of range: must be <= 4294967295")
    refused(invoke("validate", str(short), "--set", "sim.max_duration_s=.nan"), "nan is not a number")
    kf = str(ROOT / "configs" / "kf_single.yaml")
    refused(invoke("kf-test", kf, "--set", "duration_s=1e300"), "duration_s: 1e+302 steps is more than")


@pytest.mark.parametrize("command", ["compare", "budget", "batch", "tune-kf"])
def test_a_hundred_million_jobs_are_refused(tmp_path, command):
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "joint_loop"})
    extra = ["--q", "1e-9,1e-8"] if command == "tune-kf" else []
    r = invoke(command, str(path), *extra, "--jobs", "100000000", "--out", str(tmp_path / "o"))
    refused(r, "--jobs 100000000: more than 1024 worker processes")
    assert not (tmp_path / "o").exists()
