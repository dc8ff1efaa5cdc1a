"""Reliability: the log is the record, interruption loses nothing, concurrent runs never collide."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from conftest import IGPS, SHORT, invoke, write_yaml

from igps_cli.config import load_config
from igps_cli.io.readers import read_joint_states, topic_counts
from igps_cli.report import report
from igps_cli.runner import run_scenario

LONG = {**SHORT, "trajectory": {**SHORT["trajectory"], "max_tool_speed_m_s": 0.01}}  # 20 s of motion


@pytest.mark.parametrize("strategy", ["none", "pre_plan", "joint_traj", "joint_loop"])
def test_report_rebuilds_the_summary_metrics_from_the_log(tmp_path, strategy):
    cfg = load_config(write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": strategy}))
    run = run_scenario(cfg, out_dir=tmp_path / "runs")
    rep = report(run.run_dir)
    assert rep.max_difference_mm is not None and rep.max_difference_mm <= 1e-9
    assert rep.metrics.path_rms_mm == pytest.approx(run.metrics.path_rms_mm, abs=1e-9)
    assert rep.metrics.target_position_mm == pytest.approx(run.metrics.target_position_mm, abs=1e-9)
    assert rep.plot is not None and rep.plot.stat().st_size > 10_000


def _start(args, tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [*IGPS, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path
    )


def _wait_for(predicate, timeout_s=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if predicate():
            return True
        time.sleep(0.1)
    return False


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_run_finalizes_its_log_and_marks_the_folder(tmp_path, sig, code):
    path = write_yaml(tmp_path / "long.yaml", LONG)
    runs = tmp_path / "runs"
    proc = _start(["run", str(path), "--out", str(runs)], tmp_path)
    try:
        # Wait until the simulation is well under way (the log has grown past its first chunk).
        assert _wait_for(lambda: any(p.stat().st_size > 300_000 for p in runs.glob("*/log.mcap")))
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == code, err
    assert "interrupted" in err and "Traceback" not in err
    (d,) = runs.iterdir()
    assert f"run folder: {d} (the run was interrupted: " in " ".join(out.split())  # where what ran is kept
    summary = json.loads((d / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0 < summary["sim_time_reached_s"] < 20
    enc = read_joint_states(d / "log.mcap", "/joint_states/encoder")  # finalized: the seeking reader works
    assert len(enc) > 100
    assert topic_counts(d / "log.mcap")["/joint_states/encoder"] == len(enc)
    # still a rosbag2 bag, its counts the log's
    bag = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert bag["message_count"] == sum(topic_counts(d / "log.mcap").values())


def test_interrupted_compare_keeps_finished_runs(tmp_path):
    """SIGTERM after the first strategy's run has finished and during the second: the first stays whole."""
    slow = write_yaml(tmp_path / "slow.yaml", {**LONG, "name": "cmp"})
    out = tmp_path / "out"
    strategies = ["--strategies", "none,joint_traj"]
    proc = _start(["compare", str(slow), "--out", str(out), "--jobs", "1", "--quiet", *strategies], tmp_path)

    def status(summary: Path) -> str | None:
        try:
            return json.loads(summary.read_text())["status"]
        except (OSError, ValueError, KeyError):  # not written yet, or being replaced
            return None

    try:
        # one run complete and the next one under way (its folder made), then the signal
        assert _wait_for(
            lambda: (
                any(status(s) == "complete" for s in out.glob("*/*/summary.json"))
                and len(list(out.glob("*/*/log.mcap"))) >= 2
            ),
            timeout_s=120,
        )
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=90)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert "finished runs are kept" in err
    by_status = {status(s): s.parent for s in out.glob("*/*/summary.json")}
    assert set(by_status) == {"complete", "interrupted"}, by_status
    done = by_status["complete"]
    assert "-none-" in done.name  # the first strategy, run to its end
    # the finished run is whole: its log reads back with every topic a run writes, and its metrics
    assert json.loads((done / "summary.json").read_text())["metrics"]["samples"] > 0
    assert topic_counts(done / "log.mcap")["/ee/true"] > 0


def test_concurrent_runs_get_distinct_folders(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    procs = [
        _start(["run", str(path), "--out", str(tmp_path / "runs"), "--quiet", "--json"], tmp_path)
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    dirs = sorted((tmp_path / "runs").iterdir())
    assert len(dirs) == 3
    metrics = [json.loads((d / "summary.json").read_text())["metrics"] for d in dirs]
    assert metrics[0] == metrics[1] == metrics[2]  # same scenario, same numbers, own files
    for d in dirs:
        assert report(d, plot=False).max_difference_mm == 0.0


def test_unwritable_output_is_reported_before_simulating(tmp_path):
    if os.geteuid() == 0:
        # root ignores permission bits: a path under a regular file cannot be created by anyone.
        blocker = tmp_path / "file"
        blocker.write_text("x")
        out = blocker / "runs"
    else:
        out = tmp_path / "ro"
        out.mkdir()
        out.chmod(0o500)
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    t0 = time.monotonic()
    r = invoke("run", str(path), "--out", str(out))
    assert r.returncode == 2
    assert "cannot create" in r.stderr or "not writable" in r.stderr
    assert "Traceback" not in r.stderr
    assert time.monotonic() - t0 < 30


def test_name_cannot_escape_the_output_folder(tmp_path):
    for name in ("../escape", "/abs", "a/b", ".hidden"):
        path = write_yaml(tmp_path / "n.yaml", {**SHORT, "name": name})
        r = invoke("validate", str(path))
        assert r.returncode == 2 and "name" in r.stderr, name


@pytest.fixture
def tiny_fs(tmp_path):
    """A 400 KB tmpfs (root only; CI and the developers' machines run as root)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


def test_a_nearly_full_disk_is_refused_before_simulating(tmp_path, tiny_fs):
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    mine = tiny_fs / "mine"
    mine.mkdir()  # a folder the user had: kept, and no half-made run folder left in it
    for out in (tiny_fs / "runs", tiny_fs / "new" / "deeper", mine):
        r = invoke("run", str(path), "--out", str(out))
        assert r.returncode == 2 and "MB free" in r.stderr and "Traceback" not in r.stderr
    # The --out folders the refused runs made are gone again: they would only hold an empty folder.
    assert sorted(p.name for p in tiny_fs.iterdir()) == ["mine"]
    assert list(mine.iterdir()) == []


@pytest.mark.parametrize(
    "command",
    [
        ["compare", "--strategies", "none,joint_traj"],
        ["compare", "--sensors", "igps,kinect", "--strategies", "none"],
        ["batch"],
        ["tune-kf", "--strategy", "joint_traj", "--q", "1e-9,1e-8"],
        ["budget", "--strategy", "joint_traj"],
    ],
    ids=lambda c: " ".join(c[:3]),
)
def test_a_sweep_on_a_nearly_full_disk_is_one_refusal_not_a_failed_run_each(tmp_path, tiny_fs, command):
    """As igps run: exit 2 and one message before any run, not exit 1 with every run failed."""
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    had = tiny_fs / "had"
    had.mkdir()
    for out in (tiny_fs / "out", had):
        args = [command[0], str(path), *command[1:], "--out", str(out), "--quiet", "--jobs", "1"]
        r = invoke(*args)
        assert r.returncode == 2 and r.stderr.count("MB free") == 1 and "Traceback" not in r.stderr, r.stderr
    # Nothing simulated; the --out it made is not left behind, the user's stays, with nothing made in it.
    assert not (tiny_fs / "out").exists()
    assert had.is_dir() and list(had.iterdir()) == []


def test_calibrate_on_a_nearly_full_disk_is_refused_before_measuring(tmp_path, tiny_fs):
    """calibrate wrote its folder only after minutes of measuring, with no free-space check at all."""
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    for out in (tiny_fs / "cal", tiny_fs):
        t0 = time.monotonic()
        r = invoke("calibrate", str(path), "--poses", "7", "--out", str(out))
        assert r.returncode == 2 and "MB free" in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert f"--out {out}: only" in r.stderr, r.stderr
        assert "poses, " not in r.stderr  # refused before the pose set was even chosen
        assert time.monotonic() - t0 < 30
    assert list(tiny_fs.iterdir()) == []


def test_a_disk_that_fills_during_the_run_is_reported(tmp_path, tiny_fs, monkeypatch):
    import igps_cli.runner as runner
    from igps_cli.errors import OutputError

    monkeypatch.setattr(runner, "MIN_FREE_BYTES", 0)  # pretend the estimate said yes
    cfg = load_config(write_yaml(tmp_path / "s.yaml", LONG))
    with pytest.raises(OutputError, match=r"No space left on device\); the run stopped at t = \d+\.\d+ s"):
        run_scenario(cfg, out_dir=tiny_fs / "runs")
    (d,) = (tiny_fs / "runs").iterdir()
    # What was recorded before the disk filled stays readable (complete chunks, streaming reader).
    assert len(read_joint_states(d / "log.mcap", "/joint_states/encoder")) > 50


def test_interrupted_tune_kf_keeps_points_and_resumes(tmp_path):
    slow = {
        **LONG,
        "name": "tune",
        "strategy": "joint_loop",
        "kf": {"model": "bias"},
        "trajectory": {**LONG["trajectory"], "max_tool_speed_m_s": 0.05},
    }
    path = write_yaml(tmp_path / "t.yaml", slow)
    args = [
        "tune-kf",
        str(path),
        "--q-bias",
        "1e-10:1e-7:4",
        "--jobs",
        "2",
        "--out",
        str(tmp_path / "out"),
        "--quiet",
    ]
    points = tmp_path / "out" / "tune-tune" / "points"
    proc = _start(args, tmp_path)
    try:
        assert _wait_for(
            lambda: len([p for p in points.glob("*.json") if not p.name.startswith("filter")]) >= 1,
            timeout_s=120,
        )
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    kept = [p for p in points.glob("*.json") if not p.name.startswith("filter")]
    assert 1 <= len(kept) < 4
    stamps = {p: p.stat().st_mtime_ns for p in kept}
    r = invoke(*args, "--json", cwd=tmp_path)  # the resume needs no process of its own
    assert r.returncode == 0, r.stderr
    assert len(json.loads(r.stdout)["points"]) == 4
    done = [p for p in points.glob("*.json") if not p.name.startswith("filter")]
    assert len(done) == 4
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())  # finished points were not run again
