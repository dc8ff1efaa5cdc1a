"""A plug-in strategy that misbehaves: it is named as the culprit, the run stops cleanly, igps's output holds.

Every test drives the real CLI in a fresh process, with a plug-in package installed as real distribution
metadata on ``PYTHONPATH`` (``test_plugins.make_site``): exit codes, signals and stdout are what is tested.

- a plug-in that exits (``sys.exit(0)``) or raises ``KeyboardInterrupt`` or another ``BaseException``:
  exit 3 naming it, not a silent exit 0 or a Ctrl-C; a sweep keeps every other run's result;
- one that blocks (``time.sleep``, a busy loop): every stop signal ends the run within seconds, marked
  interrupted, its log finalised; in ``compare``'s and ``budget``'s pool workers too;
- one whose ``goal()`` returns NaN poses, or whose hooks return what igps cannot use: named;
- one that prints (``print``, ``os.write(1, ...)``): ``--json``'s stdout still parses;
- a plug-in package that does not import: the built-in strategies still work, with one warning;
- the hostile rest: ``os._exit`` in a pool worker, a thread left running, a stop it swallows, an input it
  writes to, counters that would overwrite igps's.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import write_yaml
from test_plugins import TINY, make_site

from igps_cli.io.readers import topic_counts

FAULTY = '''
"""A third-party package whose strategies misbehave, each in one way."""

import os
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from igps_cli.strategies import Strategy


def _mark():
    """Tell the test that the plug-in's code is running now (the file the test waits for)."""
    Path(os.environ["IGPS_TEST_MARK"]).touch()


class Quitter(Strategy):
    def setpoint(self, tick, q_d, qd_d):
        sys.exit(0)


class CtrlC(Strategy):
    def setpoint(self, tick, q_d, qd_d):
        raise KeyboardInterrupt


class Mine(BaseException):
    pass


class OwnBase(Strategy):
    def __init__(self, ctx, options=None):
        raise Mine("not an Exception")


class Sleeper(Strategy):
    def setpoint(self, tick, q_d, qd_d):
        _mark()
        time.sleep(1e6)


class Spinner(Strategy):
    def setpoint(self, tick, q_d, qd_d):
        _mark()
        while True:
            pass


class Swallower(Strategy):
    """Catches every stop igps raises in its code, for ever."""

    def setpoint(self, tick, q_d, qd_d):
        _mark()
        while True:
            try:
                time.sleep(1e6)
            except BaseException:
                pass


class NanGoal(Strategy):
    def goal(self, move):
        return replace(move, poses=[T * np.nan for T in move.poses])


class Chatty(Strategy):
    """Prints from its hook, and writes to file descriptor 1 from a thread of its own."""

    def __init__(self, ctx, options=None):
        super().__init__(ctx, options)
        def chatter():
            while True:
                os.write(1, b"chatter from a thread\\n")
                time.sleep(0.02)
        threading.Thread(target=chatter, daemon=True).start()

    def setpoint(self, tick, q_d, qd_d):
        if tick.index % 20 == 0:
            print("hello from setpoint")
        return q_d, qd_d


class Exiter(Strategy):
    def setpoint(self, tick, q_d, qd_d):
        os._exit(7)


class Lingerer(Strategy):
    """Starts a (non-daemon) thread that never ends."""

    def __init__(self, ctx, options=None):
        super().__init__(ctx, options)
        threading.Thread(target=time.sleep, args=(1e6,), name="lingering", daemon=False).start()


class NoMoves(Strategy):
    def moves(self, q_start, poses):
        return None


class InPlace(Strategy):
    def setpoint(self, tick, q_d, qd_d):
        q_d += 0.001
        return q_d, qd_d


class Impostor(Strategy):
    def counts(self):
        return {**super().counts(), "igps_readings": 0}


class LawQuits(Strategy):
    def control_law(self):
        class Law:
            def reset(self):
                sys.exit(2)

            def motor_setpoint(self, q_cmd, q_fb, q_enc):
                return q_cmd

        return Law()
'''

ENTRY_POINTS = "\n".join(
    f"{name} = igps_faulty:{cls}"
    for name, cls in {
        "quitter": "Quitter",
        "ctrl_c": "CtrlC",
        "own_base": "OwnBase",
        "sleeper": "Sleeper",
        "spinner": "Spinner",
        "swallower": "Swallower",
        "nan_goal": "NanGoal",
        "chatty": "Chatty",
        "exiter": "Exiter",
        "lingerer": "Lingerer",
        "no_moves": "NoMoves",
        "in_place": "InPlace",
        "impostor": "Impostor",
        "law_quits": "LawQuits",
    }.items()
)


@pytest.fixture(scope="module")
def faulty_site(tmp_path_factory) -> Path:
    return make_site(tmp_path_factory.mktemp("site"), "igps_faulty", FAULTY, ENTRY_POINTS)


def _env(site: Path, mark: Path | None = None) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), *sys.path]), "PYTHONUNBUFFERED": "1"}
    if mark is not None:
        env["IGPS_TEST_MARK"] = str(mark)
    return env


def igps(site: Path, *args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "igps_cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=_env(site),
        timeout=timeout,
    )


def _bug(name: str, cls: str) -> str:
    """How a bug line names the plug-in, up to the saved traceback's path."""
    return f"(a bug in the plug-in strategy '{name}' (igps_faulty:{cls}); traceback saved to "


def _summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


# ----------------------------------------------------------------- exiting and interrupting is a bug
@pytest.mark.parametrize(
    ("name", "cls", "raised"),
    [
        ("quitter", "Quitter", "setpoint() raised SystemExit(0)"),
        ("ctrl_c", "CtrlC", "setpoint() raised KeyboardInterrupt()"),
        ("own_base", "OwnBase", "OwnBase() raised Mine('not an Exception')"),
    ],
)
def test_a_plugin_that_exits_or_interrupts_is_its_bug(faulty_site, tmp_path, name, cls, raised):
    """Before: ``sys.exit(0)`` in a hook exited 0 with nothing on stdout (summary.json: failed, error "0"),
    a ``KeyboardInterrupt`` it raised itself was exit 130 "interrupted", another BaseException a traceback."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    args = ["run", str(scenario), "--strategy", name, "--json", "--quiet", "--out", "o"]
    r = igps(faulty_site, *args, cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert r.stdout == ""
    (line,) = r.stderr.strip().splitlines()
    (run_dir,) = (tmp_path / "o").iterdir()
    assert line == (
        f"internal error: PluginAbort: {raised}, which would end igps: plug-in code must fail with an "
        f"Exception {_bug(name, cls)}{Path('o') / run_dir.name / 'traceback.txt'})"
    ), line
    summary = _summary(run_dir)
    assert summary["status"] == "failed" and summary["error"].startswith(raised)
    assert "igps_faulty" in (run_dir / "traceback.txt").read_text()  # the plug-in's own frames


def test_a_plugin_that_exits_in_a_sweep_loses_no_other_result(faulty_site, tmp_path):
    """Before: compare (--json too), budget and batch exited 0 without a word; the batch's finished run of
    ``none`` stayed ``pending`` in batch.json, its result lost."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    args = ["--strategies", "none,quitter", "--json", "--quiet", "--out", "c", "--jobs", "2"]
    r = igps(faulty_site, "compare", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 1, r.stderr  # a run of compare failed (a bug's line, as for any plug-in bug)
    rows = {row["strategy"]: row for row in json.loads(r.stdout)["rows"]}
    assert rows["none"]["runs"] == 1 and rows["none"]["path_rms_mm"][0] > 0
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("quitter failed: internal error: PluginAbort: setpoint() raised SystemExit(0)")
    assert _bug("quitter", "Quitter") in line, line

    matrix = write_yaml(tmp_path / "m.yaml", {"strategy": ["none", "quitter"]})
    args = ["--matrix", str(matrix), "--out", "b", "--jobs", "2", "--quiet"]
    r = igps(faulty_site, "batch", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 3, r.stderr  # a run hit a bug
    runs = {run["strategy"]: run for run in json.loads((tmp_path / "b" / "batch.json").read_text())["runs"]}
    assert runs["none"]["status"] == "passed" and runs["quitter"]["status"] == "error"
    assert _bug("quitter", "Quitter") in runs["quitter"]["error"]

    args = ["--strategy", "quitter", "--sources", "payload", "--quiet", "--out", "g", "--jobs", "1"]
    r = igps(faulty_site, "budget", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    head, *lines = r.stderr.strip().splitlines()
    assert head == "error: budget: some runs failed, nothing summarised:"
    assert len(lines) == 4 and all(_bug("quitter", "Quitter") in line for line in lines), lines


# ---------------------------------------------------------------------------- a plug-in that blocks
def _start(site: Path, mark: Path, args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "igps_cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=_env(site, mark),
        start_new_session=True,
    )


def _wait_for(predicate, timeout_s: float = 120.0) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def _stopped(proc: subprocess.Popen, sig: int, within_s: float) -> tuple[float, str]:
    """Send ``sig``; the seconds until the process ended and its stderr (it is killed after ``within_s``)."""
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=within_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError(f"still running {within_s} s after {signal.Signals(sig).name}") from None
    return time.monotonic() - t0, err


@pytest.mark.parametrize(
    ("name", "sig"),
    [("sleeper", signal.SIGINT), ("spinner", signal.SIGTERM), ("sleeper", signal.SIGHUP)],
    ids=["sleep-SIGINT", "busy-SIGTERM", "sleep-SIGHUP"],
)
def test_a_blocked_plugin_is_stopped_by_a_signal(faulty_site, tmp_path, name, sig):
    """Before: SIGINT, SIGINT, SIGTERM, SIGHUP left the run alive after 120 s, summary.json 'running': the
    stop was a request for the next control tick, which the plug-in never gave back."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    mark = tmp_path / "in-plugin"
    proc = _start(faulty_site, mark, ["run", str(scenario), "--strategy", name, "--out", "o"], tmp_path)
    assert _wait_for(mark.exists), proc.communicate(timeout=30)
    took, err = _stopped(proc, sig, within_s=20)
    assert proc.returncode == 128 + sig, err
    assert took < 10, took
    assert f"interrupted ({signal.Signals(sig).name})" in err and "Traceback" not in err, err
    (run_dir,) = (tmp_path / "o").iterdir()
    assert _summary(run_dir)["status"] == "interrupted"
    assert topic_counts(run_dir / "log.mcap")["/joint_states/encoder"] > 0  # finalised: it reads


def test_a_blocked_plugin_in_compare_and_budget_workers_is_stopped(faulty_site, tmp_path):
    """Before: compare and budget waited on a worker that never came back to a tick, for ever."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    mark = tmp_path / "in-plugin"
    args = ["compare", str(scenario), "--strategies", "none,sleeper", "--jobs", "2", "--quiet", "--out", "c"]
    proc = _start(faulty_site, mark, args, tmp_path)
    assert _wait_for(mark.exists), proc.communicate(timeout=30)
    took, err = _stopped(proc, signal.SIGINT, within_s=30)
    assert proc.returncode == 130 and took < 15, (took, err)
    assert "interrupted (SIGINT); finished runs are kept" in err, err
    runs = {d.name.split("-")[1]: d for d in (tmp_path / "c").glob("*/short-*")}
    assert _summary(runs["sleeper"])["status"] == "interrupted"
    for run_dir in runs.values():  # none too: finished, or stopped at a tick beside it; never 'running'
        assert _summary(run_dir)["status"] in ("complete", "interrupted")
        assert topic_counts(run_dir / "log.mcap")["/joint_states/encoder"] > 0

    mark.unlink()
    args = ["budget", str(scenario), "--strategy", "sleeper", "--sources", "payload", "--jobs", "2"]
    proc = _start(faulty_site, mark, [*args, "--quiet", "--out", "g"], tmp_path)
    assert _wait_for(mark.exists), proc.communicate(timeout=30)
    took, err = _stopped(proc, signal.SIGTERM, within_s=30)
    assert proc.returncode == 143 and took < 15, (took, err)
    assert "interrupted (SIGTERM)" in err, err


# ------------------------------------------------------------------------- what it returns, prints
def test_a_goal_with_nan_poses_is_the_plugins_not_igps(faulty_site, tmp_path):
    """Before: 'internal error: ValueError: cannot convert float NaN to integer (a bug in igps; ...)', from
    deep inside the Cartesian interpolation."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    r = igps(
        faulty_site, "run", str(scenario), "--strategy", "nan_goal", "--quiet", "--out", "o", cwd=tmp_path
    )
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line == (
        f"error: {scenario}: strategy nan_goal (igps_faulty:NanGoal) returned a move from goal() for "
        "move 1 whose poses are not finite 4x4 transforms (NaN?)"
    ), line


def test_what_a_plugin_prints_leaves_json_on_stdout(faulty_site, tmp_path):
    """Before: its lines came before the JSON on stdout, and ``json.loads`` failed: ``run --json`` in the
    CLI's own process, ``compare --json`` from its pool workers."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    r = igps(
        faulty_site,
        "run",
        str(scenario),
        "--strategy",
        "chatty",
        "--json",
        "--quiet",
        "--out",
        "o",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["strategy"] == "chatty"
    assert "hello from setpoint" in r.stderr and "chatter from a thread" in r.stderr
    args = ["--strategies", "none,chatty", "--json", "--quiet", "--out", "c", "--jobs", "2"]
    r = igps(faulty_site, "compare", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert [row["strategy"] for row in json.loads(r.stdout)["rows"]] == ["none", "chatty"]
    assert "hello from setpoint" in r.stderr and "chatter from a thread" in r.stderr


# --------------------------------------------------------------------- a plug-in that does not load
BROKEN = {
    "ctrl_c": ("igps_ctrl_c", "raise KeyboardInterrupt\n", "(KeyboardInterrupt: )"),
    "gone": ("igps_gone", "import igps_no_such_module\n", "No module named 'igps_no_such_module'"),
    "quits": ("igps_quits", "import sys\nsys.exit(0)\n", "SystemExit: 0"),
}


def test_a_broken_plugin_package_leaves_the_builtin_strategies_usable(tmp_path):
    """Before: ``compare --strategies none`` and ``igps schema`` exited 2 for a plug-in that does not import
    (one that calls sys.exit at import: exit 0, nothing done; one that raises KeyboardInterrupt: exit 130),
    whichever strategies were asked for."""
    site = tmp_path / "site"
    for name, (package, code, _) in BROKEN.items():
        make_site(site, package, code, f"{name} = {package}:X")
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    args = ["--strategies", "none", "--json", "--quiet", "--out", "c", "--jobs", "1"]
    r = igps(site, "compare", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert [row["strategy"] for row in json.loads(r.stdout)["rows"]] == ["none"]
    warnings = r.stderr.strip().splitlines()
    assert len(warnings) == len(BROKEN), warnings  # one each, once
    for line, (name, (package, _, error)) in zip(warnings, sorted(BROKEN.items()), strict=True):
        assert line.startswith(f"warning: entry point '{name} = {package}:X' (package {package} 0.1, "), line
        assert error in line and line.endswith(f"; strategy '{name}' left out"), line
    # a command that asks for one fails, naming it and why, in one line
    r = igps(site, "run", str(scenario), "--strategy", "quits", "--out", "o", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    (line, *others) = r.stderr.strip().splitlines()
    assert "the plug-in strategy 'quits' cannot be used: entry point 'quits = igps_quits:X'" in line, line
    assert "cannot load (SystemExit: 0)" in line, line
    assert [w.split("'")[1] for w in others] == ["ctrl_c = igps_ctrl_c:X", "gone = igps_gone:X"], others


def test_a_ctrl_c_while_a_plugin_imports_is_still_a_stop(tmp_path):
    """A plug-in's own KeyboardInterrupt at import leaves it out; a real Ctrl-C meanwhile stops igps."""
    slow = "import os, pathlib, time\npathlib.Path(os.environ['IGPS_TEST_MARK']).touch()\ntime.sleep(60)\n"
    site = make_site(tmp_path / "site", "igps_slow", slow, "slow = igps_slow:X")
    scenario = write_yaml(tmp_path / "s.yaml", {**TINY, "strategy": "slow"})
    mark = tmp_path / "importing"
    proc = _start(site, mark, ["validate", str(scenario)], tmp_path)
    assert _wait_for(mark.exists), proc.communicate(timeout=30)
    took, err = _stopped(proc, signal.SIGINT, within_s=20)
    assert proc.returncode == 130 and took < 10, (took, err)
    assert "cannot load" not in err, err


# ------------------------------------------------------------------------------- the hostile rest
def test_os_exit_in_a_pool_worker_fails_that_run_alone_and_says_how(faulty_site, tmp_path):
    """Before: 'worker died while running this run (3 attempts; killed or out of memory?)', and the run
    beside it, in the same pool each time it broke, could be lost the same way."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    args = ["--strategies", "none,exiter", "--json", "--quiet", "--out", "c", "--jobs", "2"]
    r = igps(faulty_site, "compare", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    rows = {row["strategy"]: row for row in json.loads(r.stdout)["rows"]}
    assert rows["none"]["runs"] == 1 and rows["exiter"]["runs"] == 0
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(
        "exiter failed: worker died while running this run (its process exited with code 7 mid-run: the "
        "run's own code ended it (a plug-in's os._exit?); "
    ), line


def test_a_thread_the_plugin_leaves_running_does_not_keep_igps_alive(faulty_site, tmp_path):
    """Before: ``run`` printed its result and never exited (Python waits for non-daemon threads); in a pool
    worker the whole ``compare`` waited for ever."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    args = ["run", str(scenario), "--strategy", "lingerer", "--json", "--quiet", "--out", "o"]
    r = igps(faulty_site, *args, cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["status"] == "complete"
    assert r.stderr == "warning: not waiting for the thread(s) 'lingering', still running (a plug-in's?)\n"
    args = ["compare", str(scenario), "--strategies", "none,lingerer", "--quiet", "--json", "--out", "c"]
    r = igps(faulty_site, *args, "--jobs", "2", cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "not waiting for the thread(s) 'lingering'" in r.stderr


def test_a_plugin_that_swallows_the_stop_ends_at_the_third_signal(faulty_site, tmp_path):
    """The first signal raises in its code, the second again; the third ends the process without clean-up.

    (Signals within ``signals.STUCK_S`` of a stop still to be acted on are that same stop.)"""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    mark = tmp_path / "in-plugin"
    proc = _start(
        faulty_site, mark, ["run", str(scenario), "--strategy", "swallower", "--out", "o"], tmp_path
    )
    assert _wait_for(mark.exists), proc.communicate(timeout=30)
    for _ in range(2):
        proc.send_signal(signal.SIGINT)
        time.sleep(1.0)  # more than signals.STUCK_S: each one finds the stop before it not acted on
    took, err = _stopped(proc, signal.SIGINT, within_s=20)
    assert proc.returncode == 130 and took < 5, (took, err)
    assert err.strip().endswith("error: interrupted (SIGINT) again; exiting without clean-up"), err


def test_a_pool_worker_whose_plugin_swallows_the_stop_is_killed(faulty_site, tmp_path):
    """Before: the parent sent SIGTERM once and then waited for the pool's shutdown, for ever."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    mark = tmp_path / "in-plugin"
    args = [
        "compare",
        str(scenario),
        "--strategies",
        "none,swallower",
        "--jobs",
        "2",
        "--quiet",
        "--out",
        "c",
    ]
    proc = _start(faulty_site, mark, args, tmp_path)
    assert _wait_for(mark.exists), proc.communicate(timeout=30)
    took, err = _stopped(proc, signal.SIGTERM, within_s=40)
    assert proc.returncode == 143 and took < 20, (took, err)  # the grace of 10 s, then SIGKILL
    assert "interrupted (SIGTERM); finished runs are kept" in err, err


@pytest.mark.parametrize(
    ("name", "code", "says"),
    [
        ("no_moves", 2, "strategy no_moves (igps_faulty:NoMoves) returned NoneType from moves(), not a list"),
        (
            "in_place",
            3,
            "internal error: ValueError: output array is read-only (a bug in the plug-in strategy",
        ),
        ("impostor", 2, "strategy impostor: its counts() names igps's own counters (igps_readings)"),
        ("law_quits", 3, "internal error: PluginAbort: its control law's reset() raised SystemExit(2)"),
    ],
)
def test_a_plugin_hook_that_returns_or_does_what_it_must_not_is_named(
    faulty_site, tmp_path, name, code, says
):
    """Before: moves() returning None was "TypeError ... (a bug in igps)"; writing into the set-point it is
    handed drifted igps's own trajectory (8.8 mm instead of 1.6 mm, exit 0); counts() overwrote summary.json's
    count of iGPS readings (exit 0); a control law's sys.exit(2) was exit 2 with nothing said."""
    scenario = write_yaml(tmp_path / "s.yaml", TINY)
    r = igps(faulty_site, "run", str(scenario), "--strategy", name, "--quiet", "--out", "o", cwd=tmp_path)
    assert r.returncode == code, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert says in line, line
