"""Reliability, round 2 (issue 16): no hang, no lost summary, no false success, no traceback.

Signal tests drive the real CLI in a subprocess started in its own process group (as a shell pipeline or
``timeout`` does), signal it once the work has started, and check the exit code, that every run folder has a
readable summary.json and log, and that no process of the group is left. A bug's exit 3 (``main``'s) and
processes started together are real processes too; what a command answers to bad input is checked on its
app in this process (``conftest.invoke``).
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from conftest import IGPS, SHORT, diverging_scenario, invoke, write_yaml
from test_reliability import tiny_fs  # noqa: F401 - the fixture: a 400 KB tmpfs

from igps_cli.io.readers import topic_counts

LONG = {**SHORT, "trajectory": {**SHORT["trajectory"], "max_tool_speed_m_s": 0.01}}  # 20 s of motion
VERY_LONG = {**SHORT, "trajectory": {**SHORT["trajectory"], "max_tool_speed_m_s": 0.002}}  # 100 s
MCAP_MAGIC = b"\x89MCAP0\r\n"


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    """The CLI in its own process group (a new session), stdout and stderr on pipes."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [*IGPS, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=cwd,
        start_new_session=True,
    )


def _wait_for(predicate, timeout_s: float = 60.0) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def _group(pgid: int) -> list[int]:
    """The live (not zombie) processes of a process group, from /proc."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        fields = text.rsplit(")", 1)[1].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _logs_growing(root: Path, pattern: str, n: int) -> bool:
    """``n`` run logs under root past their first chunk: the runs are simulating."""
    return len([p for p in root.glob(pattern) if p.stat().st_size > 100_000]) >= n


def _workers_started(proc: subprocess.Popen, n: int) -> bool:
    """The parent, the resource tracker, the forkserver and ``n`` workers are up."""
    return len(_group(proc.pid)) >= 3 + n


def _stop(proc: subprocess.Popen, sig: int, *, group: bool, timeout_s: float = 30.0) -> tuple[str, str]:
    """Send ``sig`` (to the group as ``timeout`` does, or to the parent) and read both pipes to their end.

    Reading to the end is the point: a child left holding stdout would keep it open and this would hang.
    """
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    try:
        return proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError(
            f"the pipes were still open {timeout_s} s after {signal.Signals(sig).name}"
        ) from None


def _assert_group_gone(pgid: int, timeout_s: float = 10.0) -> None:
    def gone() -> bool:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        return not _group(pgid)  # only zombies left, which their (dead) parent no longer reaps

    assert _wait_for(gone, timeout_s), f"processes of the group still alive: {_group(pgid)}"


def _assert_run_folders_readable(root: Path) -> list[dict]:
    """Every run folder under root has a readable summary.json and a finalised, readable log."""
    logs = list(root.rglob("log.mcap"))
    assert logs, f"no run started under {root}"
    summaries = []
    for log in logs:
        summary = json.loads((log.parent / "summary.json").read_text())
        assert summary["status"] in ("complete", "interrupted", "running"), summary
        assert topic_counts(log).get("/joint_states/encoder", 0) > 0
        summaries.append(summary)
    return summaries


# ------------------------------------------------------------------------ High 1: pools and pipes
@pytest.mark.parametrize(
    ("executor", "group"),
    [("local", True), ("local", False), ("dask", True), ("dask", False)],
    ids=["local-group", "local-parent", "dask-group", "dask-parent"],
)
def test_sigterm_to_compare_with_a_pool_ends_the_pipeline(tmp_path, executor, group):
    path = write_yaml(tmp_path / "long.yaml", VERY_LONG)
    out = tmp_path / "out"
    args = ["compare", str(path), "--out", str(out), "--jobs", "2", "--strategies", "none,joint_traj"]
    proc = _start([*args, "--quiet", "--executor", executor], tmp_path)
    # (A LocalCluster's nannies live in the igps process: only the pool has a fork server to count.)
    pool_up = _workers_started if executor == "local" else lambda proc, n: True
    assert _wait_for(lambda: _logs_growing(out, "*/*/log.mcap", 2) and pool_up(proc, 2), 120)
    _, err = _stop(proc, signal.SIGTERM, group=group)
    assert proc.returncode == 143, err
    assert "interrupted (SIGTERM)" in err and "Traceback" not in err
    _assert_group_gone(proc.pid)
    # Each run stopped at a control tick and said so, on the pool's workers as on Dask's.
    assert {s["status"] for s in _assert_run_folders_readable(out)} == {"interrupted"}


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_sigkill_of_the_parent_stops_its_workers(tmp_path, executor):
    path = write_yaml(tmp_path / "long.yaml", VERY_LONG)
    out = tmp_path / "out"
    args = ["compare", str(path), "--out", str(out), "--jobs", "2", "--strategies", "none,joint_traj"]
    proc = _start([*args, "--quiet", "--executor", executor], tmp_path)
    assert _wait_for(lambda: _logs_growing(out, "*/*/log.mcap", 2), timeout_s=120)
    proc.kill()  # the parent only: no handler runs, nothing is passed on
    _, err = proc.communicate(timeout=30)  # EOF on both pipes: no child still holds them
    _assert_group_gone(proc.pid)
    assert "leaked semaphore" not in err
    statuses = {s["status"] for s in _assert_run_folders_readable(out)}
    if executor == "local":
        # The orphaned workers stopped their runs at a control tick: the summaries say so.
        assert statuses == {"interrupted"}
    else:
        # Dask's workers end with their nanny, at once: the summaries still say the runs never finished.
        assert statuses <= {"interrupted", "running"}


def test_sigterm_to_batch_matrix_ends_the_pipeline(tmp_path):
    path = write_yaml(tmp_path / "long.yaml", VERY_LONG)
    matrix = write_yaml(tmp_path / "m.yaml", {"strategy": ["none", "joint_traj", "joint_loop"]})
    out = tmp_path / "batch"
    args = ["batch", str(path), "--matrix", str(matrix), "--out", str(out), "--jobs", "2", "--quiet"]
    proc = _start(args, tmp_path)
    assert _wait_for(lambda: _logs_growing(out, "*/log.mcap", 2) and _workers_started(proc, 2))
    _, err = _stop(proc, signal.SIGTERM, group=True)
    assert proc.returncode == 143, err
    _assert_group_gone(proc.pid)
    assert {s["status"] for s in _assert_run_folders_readable(out)} == {"interrupted"}
    assert not (out / ".batch.lock").exists()


def test_sigterm_to_tune_kf_ends_the_pipeline(tmp_path):
    path = write_yaml(tmp_path / "t.yaml", {**VERY_LONG, "strategy": "joint_loop"})
    args = ["tune-kf", str(path), "--q-bias", "1e-10,1e-8,1e-6", "--jobs", "2", "--out", str(tmp_path)]
    proc = _start([*args, "--quiet"], tmp_path)
    assert _wait_for(lambda: _workers_started(proc, 2))
    time.sleep(1.0)  # the sweep runs no run folders: give the workers a moment to be inside a run
    _, err = _stop(proc, signal.SIGTERM, group=True)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    _assert_group_gone(proc.pid)


# ------------------------------------------------------------ High 2 and signals to a single run
def _log_finalised(root: Path) -> bool:
    return any(p.read_bytes()[-8:] == MCAP_MAGIC for p in root.glob("*/log.mcap"))


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_expectation_baseline_keeps_the_summary(tmp_path, sig, code):
    scenario = {**LONG, "strategy": "joint_traj", "expect": {"rms_ratio_to_baseline": {"max": 0.5}}}
    path = write_yaml(tmp_path / "e.yaml", scenario)
    runs = tmp_path / "runs"
    proc = _start(["run", str(path), "--out", str(runs), "--quiet"], tmp_path)
    # The main run's log is finalised (MCAP footer written): the baseline run it triggers is going now.
    assert _wait_for(lambda: _log_finalised(runs), timeout_s=120)
    _, err = _stop(proc, sig, group=True)
    assert proc.returncode == code, err
    (summary,) = _assert_run_folders_readable(runs)
    assert summary["status"] == "interrupted"
    assert summary["metrics"]["path_rms_mm"] > 0  # the run itself completed: its numbers are kept
    assert "expectations" in summary["error"] and "not checked" in summary["error"]
    _assert_group_gone(proc.pid)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGHUP, 129), (signal.SIGQUIT, 131)])
def test_sighup_and_sigquit_stop_a_run_with_a_summary(tmp_path, sig, code):
    path = write_yaml(tmp_path / "long.yaml", LONG)
    runs = tmp_path / "runs"
    proc = _start(["run", str(path), "--out", str(runs), "--quiet"], tmp_path)
    assert _wait_for(lambda: _logs_growing(runs, "*/log.mcap", 1))
    _, err = _stop(proc, sig, group=False)
    assert proc.returncode == code, err
    assert f"interrupted ({signal.Signals(sig).name})" in err and "Traceback" not in err
    (summary,) = _assert_run_folders_readable(runs)
    assert summary["status"] == "interrupted"
    _assert_group_gone(proc.pid)


# ------------------------------------------------------------------ High 3 and 4: no false success
def _strict_json(text: str):
    def refuse(constant: str):
        raise AssertionError(f"non-standard JSON constant {constant}")

    return json.loads(text, parse_constant=refuse)


def _run(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*IGPS, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def _invoke(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """The command in this process (``conftest.invoke``): for what it says, not for how a process ends."""
    return invoke(*args, cwd=cwd)


def test_compare_json_fails_like_compare_when_every_run_failed(tmp_path):
    # Runs that fail when they run (an unreachable waypoint is refused before anything runs: issue 16).
    path = write_yaml(tmp_path / "far.yaml", diverging_scenario())
    base = [
        "compare",
        str(path),
        "--out",
        str(tmp_path / "out"),
        "--strategies",
        "none,joint_traj",
        "--jobs",
        "1",
    ]
    plain = _invoke(base, tmp_path)
    as_json = _run([*base, "--json"], tmp_path)  # a process: its stdout is the JSON alone
    assert plain.returncode == as_json.returncode == 1, as_json.stderr
    data = _strict_json(as_json.stdout)
    assert all(row["runs"] == 0 and row["errors"] for row in data["rows"])
    assert data["nonfinite"]  # the NaN means are null, and the note says so
    assert "failed" in as_json.stderr and "Traceback" not in as_json.stderr + plain.stderr
    assert "UserWarning" not in as_json.stderr + plain.stderr  # no matplotlib noise before the messages
    for compare_json in (tmp_path / "out").glob("*/compare.json"):
        runs = _strict_json(compare_json.read_text())["runs"]
        # each failed run points to the folder that keeps what ran before it diverged
        assert runs and all(
            r["summary"] is None and (Path(r["run_dir"]) / "summary.json").is_file() for r in runs.values()
        ), runs


def test_tune_kf_fails_when_every_point_failed(tmp_path):
    path = write_yaml(tmp_path / "far.yaml", {**diverging_scenario(), "strategy": "joint_loop"})
    args = ["tune-kf", str(path), "--q", "1e-6,1e-8", "--out", str(tmp_path / "out"), "--jobs", "1"]
    r = _invoke(args, tmp_path)
    assert r.returncode == 1, r.stderr
    assert "best" not in r.stdout and "nan" not in r.stdout
    assert "every point of the sweep failed" in r.stderr and "diverged" in r.stderr
    assert "resumed" not in r.stdout  # nothing was resumed
    (tune_json,) = (tmp_path / "out").glob("*/tune.json")
    data = _strict_json(tune_json.read_text())
    assert data["best"] is None and data["failed_points"] == 2
    again = _invoke([*args, "--json"], tmp_path)  # resumed from the folder: the same verdict
    assert again.returncode == 1 and _strict_json(again.stdout)["best"] is None


def test_tune_kf_search_says_why_its_trials_failed(tmp_path):
    """Optuna keeps only a failed trial's state: the command must print each one's error, as a grid does."""
    pytest.importorskip("optuna")
    path = write_yaml(tmp_path / "far.yaml", {**diverging_scenario(), "strategy": "joint_loop"})
    args = ["tune-kf", str(path), "--q", "1e-8:1e-6:3", "--search", "2", "--jobs", "1"]
    r = _invoke([*args, "--out", str(tmp_path / "out")], tmp_path)
    assert r.returncode == 1, r.stderr
    lines = [line for line in r.stderr.splitlines() if " failed: " in line]
    assert [line.split(" (")[0] for line in lines] == ["trial 0", "trial 1"], r.stderr
    assert all("diverged" in line and "q=" in line for line in lines), lines
    assert "no trial of the search finished" in r.stderr and "Traceback" not in r.stderr
    as_json = _invoke([*args, "--out", str(tmp_path / "out2"), "--json"], tmp_path)
    assert as_json.returncode == 1, as_json.stderr
    data = _strict_json(as_json.stdout)
    assert data["best"] is None and data["trials"] == 0
    assert [t["trial"] for t in data["failed"]] == [0, 1]
    assert all("diverged" in t["error"] and set(t["params"]) == {"model", "q"} for t in data["failed"])


def test_interrupted_search_trial_is_marked_failed(tmp_path):
    optuna = pytest.importorskip("optuna")
    path = write_yaml(tmp_path / "t.yaml", {**LONG, "name": "srch", "strategy": "joint_loop"})
    out = tmp_path / "out"
    args = ["tune-kf", str(path), "--q", "1e-9:1e-5:3", "--search", "3", "--jobs", "1", "--out", str(out)]
    proc = _start([*args, "--quiet"], tmp_path)
    db = out / "tune-srch" / "optuna.db"

    def trial_asked() -> bool:
        try:
            with sqlite3.connect(db) as con:
                return con.execute("SELECT count(*) FROM trials").fetchone()[0] > 0
        except sqlite3.Error:
            return False

    assert _wait_for(trial_asked)
    time.sleep(1.0)  # inside the first trial's run (a run without a folder leaves no file to wait for)
    _, err = _stop(proc, signal.SIGINT, group=False)
    assert proc.returncode == 130, err
    study = optuna.load_study(study_name="srch", storage=f"sqlite:///{db}")
    states = [t.state for t in study.trials]
    # the trial the signal cut is FAIL: not left RUNNING, and not a COMPLETE one with a made-up value that
    # would become the study's best
    assert states and states[-1] == optuna.trial.TrialState.FAIL, states
    assert optuna.trial.TrialState.RUNNING not in states
    _assert_group_gone(proc.pid)


# ------------------------------------------------------------------- Medium 7: report on bad input
@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    """One finished short run folder (copied by each test before damaging it)."""
    tmp = tmp_path_factory.mktemp("short_run")
    path = write_yaml(tmp / "s.yaml", SHORT)
    r = _invoke(["run", str(path), "--out", str(tmp / "runs"), "--quiet"], tmp)
    assert r.returncode == 0, r.stderr
    (d,) = (tmp / "runs").iterdir()
    return d


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def _flip(path: Path, at: float, n: int = 40) -> None:
    data = bytearray(path.read_bytes())
    i0 = int(len(data) * at)
    for i in range(i0, i0 + n):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("at", [0.0, 0.33, 0.9, 0.999])
def test_report_on_a_damaged_log_is_a_clean_error(tmp_path, short_run, at):
    d = _copy(short_run, tmp_path / "run")
    _flip(d / "log.mcap", at)
    r = _invoke(["report", str(d)], tmp_path)
    assert "Traceback" not in r.stderr
    # A clean refusal naming the log, or (some flips hit bytes the metrics never read) the summary's own
    # numbers again; never exit 1, metrics that a damaged log silently changed.
    assert r.returncode in (0, 2), r.stdout + r.stderr
    if r.returncode == 2:
        assert _one_error_line(r).startswith(f"error: {d}/log.mcap: "), r.stderr
    else:
        assert "largest difference 0.00e+00" in r.stdout, r.stdout
    if at == 0.0:  # the magic at the start
        assert r.returncode == 2 and "log.mcap: not an MCAP file" in r.stderr, r.stderr
    if at == 0.33:  # inside a chunk: its CRC no longer matches
        assert r.returncode == 2 and "log.mcap: damaged" in r.stderr, r.stderr
    if at == 0.999:  # in the summary section: the chunks are whole, the metrics rebuilt, and said so
        assert r.returncode == 0, r.stderr
        assert f"warning: {d}/log.mcap: damaged (its summary or footer cannot be read)" in r.stderr, r.stderr


@pytest.mark.parametrize(
    "text",
    [
        "[]",
        "null",
        "{not json",
        '{"status": 3}',
        '{"status": "complete", "metrics": {"path_rms_mm": "x"}}',
        "",
    ],
)
def test_report_on_a_malformed_summary_is_a_clean_error(tmp_path, short_run, text):
    d = _copy(short_run, tmp_path / "run")
    (d / "summary.json").write_text(text)
    r = _invoke(["report", str(d), "--no-plot"], tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "summary.json: not a run summary" in r.stderr and "Traceback" not in r.stderr


def _one_error_line(r: subprocess.CompletedProcess) -> str:
    """The single ``error:`` line a bad input gets: exit 2, no traceback, nothing else on stderr."""
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("error: "), line
    return line


def _cut_before_summary(path: Path) -> None:
    """Drop the summary section and footer (as a run killed after its last chunk was written would)."""
    data = path.read_bytes()
    assert data[-8:] == b"\x89MCAP0\r\n"
    summary_start = int.from_bytes(data[-28:-20], "little")  # the footer's summary_start field
    assert 0 < summary_start < len(data) - 37
    path.write_bytes(data[:summary_start])


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        (lambda p: p.write_bytes(b""), "log.mcap: not an MCAP file (the file is empty)"),
        (lambda p: p.write_bytes(os.urandom(5000)), "log.mcap: not an MCAP file (it does not start with"),
        (lambda p: p.write_bytes(b"name: short\n" * 100), "log.mcap: not an MCAP file"),
        (lambda p: p.write_bytes(p.read_bytes()[:100]), "log.mcap: truncated"),
        (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "log.mcap: truncated"),
    ],
    ids=["empty", "random", "text", "100-bytes", "half"],
)
def test_report_names_what_is_wrong_with_the_log(tmp_path, short_run, damage, expected):
    d = _copy(short_run, tmp_path / "run")
    damage(d / "log.mcap")
    line = _one_error_line(_invoke(["report", str(d), "--no-plot"], tmp_path))
    assert f"{d}/{expected}" in line, line
    if "truncated" in expected:  # what the readable part lacks, on the same line
        assert "readable part" in line and "has no /ee/motion messages" in line, line
    assert "no motion was recorded" not in line, line


def test_report_rebuilds_a_log_cut_short_after_its_last_chunk(tmp_path, short_run):
    d = _copy(short_run, tmp_path / "run")
    _cut_before_summary(d / "log.mcap")
    r = _invoke(["report", str(d), "--no-plot"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "largest difference 0.00e+00" in r.stdout  # every message was in the complete chunks
    assert f"warning: {d}/log.mcap: truncated" in r.stderr and "rebuilt from its readable part" in r.stderr


def test_report_on_something_that_is_not_a_run_folder(tmp_path, short_run):
    d = _copy(short_run, tmp_path / "run")
    (d / "log.mcap").unlink()
    line = _one_error_line(_invoke(["report", str(d)], tmp_path))
    assert line == f"error: {d}: not a run folder (no log.mcap in it)"
    for f in (Path(__file__).parent.parent / "configs" / "joint_traj.yaml", d / "summary.json"):
        line = _one_error_line(_invoke(["report", str(f)], tmp_path))
        assert line.startswith(f"error: {f}: not a run folder (a file, and not an MCAP log"), line
    line = _one_error_line(_invoke(["report", str(tmp_path / "nothing")], tmp_path))
    assert "nothing: no such log" in line


def test_report_on_a_kf_test_run_says_it_is_one(tmp_path):
    config = Path(__file__).parent.parent / "configs" / "kf_single.yaml"
    r = _invoke(["kf-test", str(config), "--out", str(tmp_path / "kf")], tmp_path)
    assert r.returncode == 0, r.stderr
    (d,) = (tmp_path / "kf").iterdir()
    for target in (d, d / "log.mcap"):
        line = _one_error_line(_invoke(["report", str(target)], tmp_path))
        assert line == (
            f"error: {d}: a kf-test run; igps report rebuilds scenario runs "
            "(its summary.json is the kf-test's own)"
        ), line
    bare = tmp_path / "bare"  # its log alone: the log's topics tell
    bare.mkdir()
    (bare / "log.mcap").write_bytes((d / "log.mcap").read_bytes())
    line = _one_error_line(_invoke(["report", str(bare)], tmp_path))
    assert line.startswith(f"error: {bare}: a kf-test run; igps report rebuilds scenario runs"), line


def test_report_on_a_complete_log_without_motion_says_none_was_recorded(tmp_path, short_run):
    import io

    from mcap.reader import make_reader
    from mcap.writer import Writer

    d = _copy(short_run, tmp_path / "run")
    src = (short_run / "log.mcap").read_bytes()
    with open(d / "log.mcap", "wb") as out:  # the same log, complete and valid, without /ee/motion
        w = Writer(out)
        w.start(profile="ros2", library="test")
        schemas, channels = {}, {}
        for schema, channel, message in make_reader(io.BytesIO(src)).iter_messages():
            if channel.topic == "/ee/motion":
                continue
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        w.finish()
    assert topic_counts(d / "log.mcap").get("/ee/motion") is None
    line = _one_error_line(_invoke(["report", str(d), "--no-plot"], tmp_path))
    assert line == (
        f"error: {d}/log.mcap: the log has no /ee/motion messages (no scored motion was recorded; a run "
        "logs it when its motion ends)"
    )


def _read_only(d: Path) -> Path:
    """``d`` made read-only: a read-only bind mount as root (who ignores permission bits), else chmod."""
    if os.geteuid() != 0:
        d.chmod(0o500)
        return d
    ro = d.parent / "ro"
    ro.mkdir()
    if subprocess.run(["mount", "--bind", str(d), str(ro)], capture_output=True).returncode != 0:
        pytest.skip("cannot bind-mount here")
    if subprocess.run(["mount", "-o", "remount,ro,bind", str(ro)], capture_output=True).returncode != 0:
        subprocess.run(["umount", str(ro)], check=False)
        pytest.skip("cannot remount read-only here")
    return ro


def test_report_on_a_read_only_run_folder(tmp_path, short_run):
    d = _read_only(_copy(short_run, tmp_path / "run"))
    try:
        r = _invoke(["report", str(d)], tmp_path)
        assert r.returncode == 2 and "not writable" in r.stderr and "--no-plot" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
        ok = _invoke(["report", str(d), "--no-plot"], tmp_path)
        assert ok.returncode == 0, ok.stderr
        assert "largest difference 0.00e+00" in ok.stdout
    finally:
        if d.name == "ro":
            subprocess.run(["umount", str(d)], check=False)


def _edit_summary(d: Path, edit) -> None:
    """Rewrite ``d``'s summary.json after ``edit(data)`` (plain JSON: NaN stays a literal)."""
    data = json.loads((d / "summary.json").read_text())
    edit(data)
    (d / "summary.json").write_text(json.dumps(data))


def test_report_names_the_metrics_that_disagree(tmp_path, short_run):
    d = _copy(short_run, tmp_path / "run")
    log = json.loads((short_run / "summary.json").read_text())["metrics"]

    def edit(data):
        data["metrics"]["path_rms_mm"] += 1e-3
        data["metrics"]["sensor_samples"] += 1

    _edit_summary(d, edit)
    r = _invoke(["report", str(d), "--no-plot"], tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines[0] == "the log and summary.json disagree:"
    rms, n = log["path_rms_mm"], log["sensor_samples"]
    assert lines[1:] == [
        f"  path_rms_mm: summary.json {rms + 1e-3!r}, the log {rms!r}",
        f"  sensor_samples: summary.json {n + 1}, the log {n}",
    ]
    assert "largest difference 1.00e-03 mm" in r.stdout  # the path's, in mm; the count is not in it
    j = _invoke(["report", str(d), "--no-plot", "--json"], tmp_path)
    assert j.returncode == 1
    out = json.loads(j.stdout)
    assert out["max_difference_mm"] == pytest.approx(1e-3, abs=1e-12)
    assert out["disagreeing"] == [
        {"metric": "path_rms_mm", "summary": log["path_rms_mm"] + 1e-3, "log": log["path_rms_mm"]},
        {"metric": "sensor_samples", "summary": log["sensor_samples"] + 1, "log": log["sensor_samples"]},
    ]
    ok = _invoke(["report", str(short_run), "--no-plot", "--json"], tmp_path)
    assert ok.returncode == 0 and json.loads(ok.stdout)["disagreeing"] == []


def test_report_compares_the_motion_samples(tmp_path, short_run):
    """The log gives ``samples`` exactly (the scored ticks of /ee/motion), so it is compared too."""
    d = _copy(short_run, tmp_path / "run")
    _edit_summary(d, lambda data: data["metrics"].update(samples=data["metrics"]["samples"] - 1))
    r = _invoke(["report", str(d), "--no-plot", "--json"], tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    ((entry),) = json.loads(r.stdout)["disagreeing"]
    assert entry["metric"] == "samples" and entry["summary"] == entry["log"] - 1


@pytest.mark.parametrize("value", ["NaN", "null", '"abc"', "true", "[1.0]"])
def test_report_counts_a_summary_metric_that_is_not_a_number_as_a_disagreement(tmp_path, short_run, value):
    d = _copy(short_run, tmp_path / "run")
    data = json.loads((d / "summary.json").read_text())
    data["metrics"]["path_rms_mm"] = "PLACEHOLDER"
    (d / "summary.json").write_text(json.dumps(data).replace('"PLACEHOLDER"', value))
    r = _invoke(["report", str(d), "--no-plot"], tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"  path_rms_mm: summary.json {value}, the log " in r.stderr, r.stderr


def test_report_agrees_when_neither_side_measured_a_metric():
    """The log's NaN (no samples) is the summary's NaN or null; its None (no targets) only null."""
    from igps_cli.metrics import ErrorMetrics
    from igps_cli.report import compare

    nan = float("nan")
    log = ErrorMetrics(1.0, 0.5, [0.1, 0.2, 0.3], 1.0, 0.5, sensor_path_max_mm=nan, sensor_path_rms_mm=nan)
    summary = log.to_dict() | {"sensor_path_max_mm": None, "sensor_path_rms_mm": nan}
    assert compare(log, summary) == ([], 0.0)
    theirs = summary | {"sensor_path_max_mm": 0.0, "target_error_max_mm": nan, "path_rms_axis_mm": [0.1]}
    found, largest = compare(log, theirs)
    assert [x.metric for x in found] == ["path_rms_axis_mm", "target_error_max_mm", "sensor_path_max_mm"]
    assert largest == float("inf")  # a millimetre list of another length: no difference to give


def test_report_names_a_metric_missing_from_the_summary(tmp_path, short_run):
    d = _copy(short_run, tmp_path / "run")
    _edit_summary(d, lambda data: data["metrics"].pop("path_rms_mm"))
    line = _one_error_line(_invoke(["report", str(d), "--no-plot"], tmp_path))
    assert line == f"error: {d}/summary.json: not a run summary (metrics: no 'path_rms_mm' field)"


@pytest.mark.parametrize("status", ["bogus", 3, None])
def test_report_accepts_only_the_statuses_a_run_writes(tmp_path, short_run, status):
    d = _copy(short_run, tmp_path / "run")
    _edit_summary(d, lambda data: data.update(status=status))
    line = _one_error_line(_invoke(["report", str(d), "--no-plot"], tmp_path))
    assert line == (
        f"error: {d}/summary.json: not a run summary (status: not one of running, complete, failed, "
        "interrupted)"
    )


def test_report_on_a_run_that_stopped_before_its_motion_ended(tmp_path):
    """A failed run's complete log has no scored motion: the runner logs it when the motion ends."""
    from igps_cli.errors import ConfigError
    from igps_cli.report import metrics_from_log

    path = write_yaml(tmp_path / "div.yaml", diverging_scenario())
    r = _invoke(["run", str(path), "--out", str(tmp_path / "runs"), "--quiet"], tmp_path)
    assert r.returncode == 2, r.stderr
    (d,) = (tmp_path / "runs").iterdir()
    assert json.loads((d / "summary.json").read_text())["status"] == "failed"
    line = _one_error_line(_invoke(["report", str(d), "--no-plot"], tmp_path))
    assert line == (
        f"error: {d}/log.mcap: the run failed before its motion ended (summary.json: status 'failed'); "
        "the scored motion (/ee/motion, /ee/reference) is logged only when the motion ends, so there is "
        "nothing to score"
    )
    with pytest.raises(ConfigError, match=r"the run was interrupted before its motion ended"):
        metrics_from_log(d / "log.mcap", status="interrupted")
    with pytest.raises(ConfigError, match=r"the run had not ended \(or was killed\) before its motion"):
        metrics_from_log(d / "log.mcap", status="running")


# --------------------------------------------------------------- Medium 11 and 12: output folders
def test_two_compares_started_together_get_their_own_folders(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    out = tmp_path / "out"
    args = ["compare", str(path), "--out", str(out), "--strategies", "none", "--jobs", "1", "--quiet"]
    procs = [_start(args, tmp_path) for _ in range(2)]
    results = [(p, *p.communicate(timeout=300)) for p in procs]
    assert all(p.returncode == 0 for p, _, _ in results), [e for _, _, e in results]
    folders = sorted(out.glob("compare-*"))
    assert len(folders) == 2  # the same second, the same name stem: a random id keeps them apart
    for f in folders:
        _strict_json((f / "compare.json").read_text())
        assert len(list(f.glob("*/summary.json"))) == 1


@pytest.mark.parametrize("option", ["--junit", "--markdown"])
def test_batch_refuses_an_unwritable_report_path_before_running(tmp_path, option):
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for target in (tmp_path / "a_folder", blocker / "report"):
        if target.name == "a_folder":
            target.mkdir()
        out = tmp_path / f"batch-{target.name}"
        t0 = time.monotonic()
        r = _invoke(["batch", str(path), "--out", str(out), option, str(target), "--quiet"], tmp_path)
        assert r.returncode == 2 and option in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not list(out.glob("*/log.mcap"))  # nothing ran
        assert time.monotonic() - t0 < 30


# ------------------------------------------------------------------------------ kf-test and signals
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_kf_test_says_so_and_keeps_a_summary(tmp_path, sig, code):
    from conftest import CONFIGS

    runs = tmp_path / "runs"
    args = ["kf-test", str(CONFIGS / "kf_single.yaml"), "--set", "duration_s=3000", "--out", str(runs)]
    proc = _start(args, tmp_path)
    assert _wait_for(lambda: _logs_growing(runs, "*/log.mcap", 1))
    _, err = _stop(proc, sig, group=True)
    assert proc.returncode == code, err
    assert f"interrupted ({signal.Signals(sig).name})" in err and "Traceback" not in err
    (log,) = runs.glob("*/log.mcap")
    summary = json.loads((log.parent / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["kind"] == "kf-test"
    assert topic_counts(log)["/kf/estimate"] > 0
    _assert_group_gone(proc.pid)


def test_sigint_during_slow_planning_acts_at_once(tmp_path):
    from conftest import CONFIGS

    runs = tmp_path / "runs"
    slow_planning = [
        "--set",
        "trajectory.planner.resolution_rad=1e-4",
        "--set",
        "trajectory.planner.time_limit_s=60",
    ]
    proc = _start(
        ["run", str(CONFIGS / "obstacle.yaml"), *slow_planning, "--out", str(runs), "--quiet"], tmp_path
    )
    assert _wait_for(lambda: any(runs.glob("*/log.mcap")))
    time.sleep(3.0)  # well inside the 60 s solve (without the fix the signal waited for it to end)
    t0 = time.monotonic()
    _, err = _stop(proc, signal.SIGINT, group=False, timeout_s=60)
    assert time.monotonic() - t0 < 10, "the planner did not see the stop"
    assert proc.returncode == 130, err
    (summary,) = [json.loads(p.read_text()) for p in runs.glob("*/summary.json")]
    assert summary["status"] == "interrupted"


def test_sigint_during_prm_planning_acts_at_once(tmp_path):
    """PRM's roadmap grows from Python, slice by slice (its own solve() runs only on the finished roadmap): a
    stop is seen at the next milestone."""
    from conftest import CONFIGS

    runs = tmp_path / "runs"
    prm = [
        "--set",
        "trajectory.planner.name=PRMstar",
        "--set",
        "trajectory.planner.budget_checks=10000000",
        "--set",
        "trajectory.planner.time_limit_s=60",
    ]
    proc = _start(["run", str(CONFIGS / "obstacle.yaml"), *prm, "--out", str(runs), "--quiet"], tmp_path)
    assert _wait_for(lambda: any(runs.glob("*/log.mcap")))
    time.sleep(3.0)  # a budget of minutes of checks: it plans for the whole 60 s unless stopped
    t0 = time.monotonic()
    _, err = _stop(proc, signal.SIGINT, group=False, timeout_s=90)
    assert time.monotonic() - t0 < 10, "PRM did not see the stop"
    assert proc.returncode == 130, err
    (summary,) = [json.loads(p.read_text()) for p in runs.glob("*/summary.json")]
    assert summary["status"] == "interrupted"


# ------------------------------------------------------------------ exit codes and missing pieces
BUGGY_PLUGIN = '''
from pydantic import field_validator

from igps_cli.schema import InputModel
from igps_cli.strategies import Strategy


class Crash(Strategy):
    """A strategy with a bug: it divides by zero at its first set-point."""

    def setpoint(self, tick, q_d, qd_d):
        return 1 // 0


class BadOptions(InputModel):
    gain: float = 1.0

    @field_validator("gain")
    @classmethod
    def check(cls, v):
        return {}[v]  # a bug in the validator: KeyError, which pydantic does not turn into a message


class BadCheck(Strategy):
    Options = BadOptions
'''


@pytest.fixture(scope="module")
def buggy_plugin(tmp_path_factory) -> dict:
    """An installed (dist-info on PYTHONPATH) third-party strategy with a bug: igps's code path for bugs."""
    import sys

    root = tmp_path_factory.mktemp("site")
    (root / "igps_buggy").mkdir()
    (root / "igps_buggy" / "__init__.py").write_text(BUGGY_PLUGIN)
    info = root / "igps_buggy-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: igps-buggy\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[igps.strategies]\ncrash = igps_buggy:Crash\nbad_check = igps_buggy:BadCheck\n"
    )
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), *sys.path])}


def test_a_bug_exits_3_with_one_line_and_a_saved_traceback(tmp_path, buggy_plugin):
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "crash"})
    runs = tmp_path / "runs"
    r = subprocess.run(
        [*IGPS, "run", str(path), "--out", str(runs), "--quiet"],
        capture_output=True, text=True, cwd=tmp_path, env=buggy_plugin, timeout=300,
    )  # fmt: skip
    assert r.returncode == 3, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("internal error: ZeroDivisionError") and "Traceback" not in r.stderr
    assert "(a bug in the plug-in strategy 'crash' (igps_buggy:Crash);" in line  # whose bug: the plug-in's
    (run_dir,) = runs.iterdir()
    saved = run_dir / "traceback.txt"
    assert str(saved) in line
    assert "ZeroDivisionError" in saved.read_text() and "igps_buggy" in saved.read_text()
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "failed"
    # The same bug in a batch: the run is an error result, and the batch exits 3, not 1.
    b = subprocess.run(
        [*IGPS, "batch", str(path), "--out", str(tmp_path / "batch"), "--quiet", "--jobs", "1"],
        capture_output=True, text=True, cwd=tmp_path, env=buggy_plugin, timeout=300,
    )  # fmt: skip
    assert b.returncode == 3, b.stderr
    assert "internal error: ZeroDivisionError" in b.stderr + b.stdout


def test_a_bug_in_a_compare_run_is_one_line_with_the_run_folders_saved_traceback(tmp_path, buggy_plugin):
    """Before: compare printed the worker's whole traceback on stderr and saved none in the run folder."""
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    out = tmp_path / "cmp"
    r = subprocess.run(
        [*IGPS, "compare", str(path), "--strategies", "none,crash", "--out", str(out), "--quiet",
         "--jobs", "1"],
        capture_output=True, text=True, cwd=tmp_path, env=buggy_plugin, timeout=300,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr  # a run of compare failed (README's exit-code table)
    assert "Traceback" not in r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("crash failed: internal error: ZeroDivisionError"), line
    (saved,) = out.glob("compare-*/short-crash-*/traceback.txt")
    assert f"(a bug in the plug-in strategy 'crash' (igps_buggy:Crash); traceback saved to {saved})" in line
    assert "igps_buggy" in saved.read_text()
    (record,) = out.glob("compare-*/compare.json")
    runs = json.loads(record.read_text())["runs"]
    assert any("Traceback" in (run["error"] or "") for run in runs.values()), runs  # kept in the record


def test_a_bug_before_any_run_folder_saves_its_traceback_in_a_temp_file(tmp_path, buggy_plugin):

    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "bad_check", "bad_check": {"gain": 2.0}})
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    r = subprocess.run(
        [*IGPS, "validate", str(path)],
        capture_output=True, text=True, cwd=tmp_path, env={**buggy_plugin, "TMPDIR": str(tmp)}, timeout=60,
    )  # fmt: skip
    assert r.returncode == 3, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("internal error: KeyError") and "Traceback" not in r.stderr
    assert "(a bug in the plug-in strategy 'bad_check' (igps_buggy:BadCheck);" in line
    (saved,) = tmp.glob("igps-traceback-*.txt")
    assert str(saved) in line and "igps_buggy" in saved.read_text()
    r = _invoke(["report", str(tmp_path / "nothing")], tmp_path)
    assert r.returncode == 2 and "no such log" in r.stderr  # bad input stays exit 2


def test_run_json_names_the_run_folder_and_warns_of_a_zero_length_path(tmp_path):
    same = SHORT["trajectory"]["waypoints"][0]
    scenario = {**SHORT, "trajectory": {**SHORT["trajectory"], "waypoints": [same, same]}}
    path = write_yaml(tmp_path / "s.yaml", scenario)
    # Not --quiet: that prints nothing but errors, so the warning would be in the JSON only.
    # A path of one point is a valid scenario (holding still, scored): it runs, with the warning.
    r = _invoke(["run", str(path), "--out", str(tmp_path / "runs"), "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    data = _strict_json(r.stdout)
    run_dir = Path(data["run_dir"])
    assert run_dir.is_absolute() and (run_dir / "summary.json").is_file()
    (warning,) = [w for w in data["warnings"] if "zero length" in w]
    # not "the tool did not travel": a path that only turns the tool has zero length too
    assert "the tool's position did not travel (its orientation may have turned)" in warning, warning
    assert "warning:" in r.stderr and "zero length" in r.stderr


# ----------------------------------------------------------------------------------------- messages
def test_history_warning_says_what_happened(tmp_path):
    # iGPS delay 0.031 s against a 0.025 s history: some readings are lost to it, most are applied.
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "joint_loop"})
    sets = ["--set", "sensors.igps.latency_s=0.029", "--set", "kf.history_s=0.025"]
    r = _invoke(["run", str(path), *sets, "--out", str(tmp_path / "runs"), "--quiet", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    data = _strict_json(r.stdout)
    rejected, applied = data["sensors"]["kf_igps_rejected_old"], data["sensors"]["kf_igps_applied"]
    assert rejected > 0 and applied > 0
    assert "will be rejected" not in r.stderr
    assert any(
        f"{rejected} readings of igps were rejected" in w and f"{applied} were applied" in w
        for w in data["warnings"]
    )
    # The default history (0.5 s) holds every reading: no warning at all.
    ok = _invoke(["run", str(path), "--out", str(tmp_path / "runs"), "--quiet", "--json"], tmp_path)
    assert ok.returncode == 0 and not _strict_json(ok.stdout)["warnings"]


def test_a_swept_parameter_no_model_uses_is_refused(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", {**SHORT, "strategy": "joint_loop"})
    r = _invoke(
        ["tune-kf", str(path), "--model", "thesis", "--q-bias", "1e-9,1e-8", "--out", str(tmp_path)], tmp_path
    )
    assert r.returncode == 2 and "--q-bias" in r.stderr and "thesis" in r.stderr, r.stderr
    assert not list(tmp_path.glob("tune-*/points/*.json"))


def test_a_strategy_listed_twice_is_refused(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", SHORT)
    r = _invoke(
        ["compare", str(path), "--strategies", "none,joint_traj,joint_traj", "--out", str(tmp_path / "o")],
        tmp_path,
    )
    assert r.returncode == 2 and "joint_traj listed twice" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()  # refused before a folder or a run


# ---------------------------------------------------------------------------------------- leftovers
def test_a_fresh_batch_does_not_keep_stale_results_and_leaves_no_lock(tmp_path):
    a = write_yaml(tmp_path / "a.yaml", {**SHORT, "name": "a"})
    b = write_yaml(tmp_path / "b.yaml", {**SHORT, "name": "b"})
    out = tmp_path / "batch"
    first = _invoke(["batch", str(a), str(b), "--out", str(out), "--quiet", "--jobs", "1"], tmp_path)
    assert first.returncode == 0, first.stderr
    assert len(list((out / "results").glob("*.json"))) == 2
    again = _invoke(["batch", str(a), "--out", str(out), "--quiet", "--jobs", "1"], tmp_path)
    assert again.returncode == 0, again.stderr
    assert len(list((out / "results").glob("*.json"))) == 1  # b's result is not left beside a's
    assert not (out / ".batch.lock").exists()


def test_a_full_disk_leaves_no_temporary_file(tiny_fs):  # noqa: F811 - the imported fixture
    import shutil

    from igps_cli.errors import OutputError
    from igps_cli.io.run_folder import write_json

    (tiny_fs / "filler").write_bytes(b"x" * (shutil.disk_usage(tiny_fs).free - 4096))
    with pytest.raises(OutputError, match="No space left"):
        write_json(tiny_fs / "summary.json", {"x": "y" * 20_000})
    assert sorted(p.name for p in tiny_fs.iterdir()) == ["filler"]  # no summary.json, no .tmp
