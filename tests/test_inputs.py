"""Hostile inputs: absurd counts, looping links, hand-edited URDFs and cache files, repeated options.

Each is refused (exit 2, one line naming the file and the field) or, for a cache file a user edited, run
again with a warning; none may end in a bug's exit 3 or in minutes of work before the refusal. Bad input is
refused before anything runs, so these tests take a second or less each, except where a run is the point.
"""

from __future__ import annotations

import os
import resource
import subprocess
import time
from pathlib import Path

import pytest
from conftest import IGPS, SHORT, write_yaml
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
