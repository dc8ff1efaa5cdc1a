"""Stop signals at every moment of a command: one line on stderr, exit 128 + N, nothing left running.

Every test drives the real CLI in its own process group and signals it when an observable sign of the
moment it aims at is there (never a fixed sleep alone):
  * start-up: from the moment the process has its stop handlers (``/proc/PID/status`` shows SIGTERM
    caught), or has imported typer without them, through the imports, validation and set-up of every
    command (run, compare, budget, tune-kf, batch, calibrate, kf-test, report), SIGTERM, SIGHUP, SIGINT
    and SIGQUIT, to the parent or to its group;
  * a sweep's process pool starting: its fork server importing, its workers being forked, the first run
    folders (a Ctrl-C there printed a fork server's KeyboardInterrupt or a worker's
    ``SemLock._rebuild … FileNotFoundError`` traceback after the right line);
  * the same for a LocalCluster igps starts (``--executor dask``): its workers spawning, the runs;
  * a second signal while the first one's stop is under way: the first is the one line and exit code;
  * calibrate stopped while it writes its files (or its disk full then): the one line, and no folder
    that lacks one of them;
    ``compare --calibrated`` and ``robot.controller_urdf`` refuse a calibrate folder that lacks one;
  * a plot (compare.png, report.png, …) cut short by a signal: the old plot stays, no cut PNG;
  * stdout closed by its reader (``igps compare … | head -1``): 128 + SIGPIPE, not a failed expectation.
The window before any of igps's code runs (the interpreter's own start-up: site and its ``.pth`` files,
a few tens of milliseconds) is CPython's, and not tested.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import CONFIGS, IGPS, SHORT, URDF, run_cli, write_yaml
from test_reliability2 import LONG, _assert_group_gone, _group, _wait_for

from igps_cli.errors import OutputError
from igps_cli.io.run_folder import CALIBRATION_FILES, save_figure, write_whole_folder
from igps_cli.signals import Interrupted

#: the signals a start-up test sends in turn, to the parent and to its group in turn
STOPS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGQUIT)


class _Cli:
    """The CLI in its own process group (as a shell pipeline or ``timeout`` starts it), both pipes read as
    it writes them, so that a test can wait for a line, and so that a child left holding a pipe is seen."""

    def __init__(self, args: list[str], cwd: Path, env: dict[str, str] | None = None) -> None:
        self.proc = subprocess.Popen(
            [*IGPS, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
            cwd=cwd,
            start_new_session=True,
        )
        self.err: list[str] = []
        self._readers = [
            threading.Thread(target=self._read, args=(stream, lines), daemon=True)
            for stream, lines in ((self.proc.stdout, []), (self.proc.stderr, self.err))
        ]
        for t in self._readers:
            t.start()

    @staticmethod
    def _read(stream, lines: list[str]) -> None:
        for line in stream:
            lines.append(line)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def wait_for(self, sign, timeout_s: float = 120.0) -> None:
        """Until ``sign(self)`` holds, or the process ended (the caller's checks then say what it did)."""
        assert _wait_for(lambda: sign(self) or self.proc.poll() is not None, timeout_s), f"no sign {sign}"

    def stop(self, sig: int, *, group: bool, timeout_s: float = 90.0) -> str:
        """Send ``sig``, wait for the exit and both pipes' end; stderr without import-time lines."""
        try:
            (os.killpg if group else os.kill)(self.pid, sig)
        except ProcessLookupError:
            pass
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(self.pid, signal.SIGKILL)
            raise AssertionError(f"still running {timeout_s} s after {signal.Signals(sig).name}") from None
        for t in self._readers:
            t.join(timeout=30)
            assert not t.is_alive(), "a pipe was still open after the process ended (a child holds it)"
        return "".join(line for line in self.err if not line.startswith("import time:"))


def _imported(module: str):
    """A sign: the process has imported ``module`` (``PYTHONPROFILEIMPORTTIME`` prints each import)."""
    return lambda cli: any(line.rsplit("|", 1)[-1].strip() == module for line in list(cli.err))


def _catches_sigterm(cli: _Cli) -> bool:
    """Whether the process has a handler for SIGTERM (Python installs none of its own: igps's is it)."""
    try:
        status = Path(f"/proc/{cli.pid}/status").read_text()
    except OSError:
        return False
    mask = next(int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(mask & (1 << (signal.SIGTERM - 1)))


def _assert_one_line(cli: _Cli, err: str, sig: int, what: str) -> None:
    name = signal.Signals(sig).name
    assert cli.proc.returncode == 128 + sig, f"{what}: exit {cli.proc.returncode}, stderr:\n{err}"
    assert "Traceback" not in err, f"{what}:\n{err}"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: interrupted ({name})"), f"{what}:\n{err}"


@pytest.fixture(scope="module")
def long_run(tmp_path_factory) -> Path:
    """A finished run folder whose report takes seconds (20 s of motion, its plot drawn)."""
    tmp = tmp_path_factory.mktemp("long_run")
    r = subprocess.run(
        [*IGPS, "run", str(write_yaml(tmp / "long.yaml", LONG)), "--out", str(tmp / "runs"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    (d,) = (tmp / "runs").iterdir()
    return d


def _command_line(command: str, tmp_path: Path, long_run: Path, out_dir: Path | None = None) -> list[str]:
    """A command line of ``command`` that takes many seconds, writing to ``out_dir`` (default: out/)."""
    scenario = str(write_yaml(tmp_path / "long.yaml", LONG))
    out = ["--out", str(out_dir or tmp_path / "out")]
    pool = ["--jobs", "2", "--quiet"]
    return {
        "run": ["run", scenario, *out, "--quiet"],
        "compare": ["compare", scenario, "--strategies", "none,joint_traj", *pool, *out],
        "budget": ["budget", scenario, "--sources", "payload", *pool, *out],
        "tune-kf": ["tune-kf", scenario, "--strategy", "joint_loop", "--q", "1e-6,1e-8", *pool, *out],
        "batch": ["batch", scenario, str(write_yaml(tmp_path / "short.yaml", SHORT)), *pool, *out],
        "calibrate": ["calibrate", scenario, "--poses", "12", "--quiet", *out],
        "kf-test": ["kf-test", str(CONFIGS / "kf_single.yaml"), "--set", "duration_s=3000", *out],
        "report": ["report", str(long_run)],
    }[command]


@pytest.mark.parametrize(
    "command", ["run", "compare", "budget", "tune-kf", "batch", "calibrate", "kf-test", "report"]
)
def test_a_signal_at_start_up_is_one_line_and_its_exit_code(tmp_path, long_run, command):
    """From the first moment to 0.6 s later: before, SIGTERM killed silently (exit -15), SIGHUP too (-1),
    and Ctrl-C printed a KeyboardInterrupt traceback or nothing at all.

    The first moment: the handlers are installed, or (if they are not yet) typer, the first heavy module,
    has been imported: a handler installed only after that is a window where a signal kills.
    """
    args = _command_line(command, tmp_path, long_run)
    for i, delay_s in enumerate((0.0, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6)):
        sig, group = STOPS[i % len(STOPS)], i % 2 == 1
        cli = _Cli(args, tmp_path, env={"PYTHONPROFILEIMPORTTIME": "1"})
        cli.wait_for(lambda cli: _catches_sigterm(cli) or _imported("typer")(cli))
        time.sleep(delay_s)
        err = cli.stop(sig, group=group)
        if cli.proc.returncode == 0 and not err.strip():
            # A quick command (report reads a log in well under a second) may have ended before the signal
            # came: done, with nothing left to stop, which is no window where a signal kills.
            _assert_group_gone(cli.pid)
            continue
        _assert_one_line(cli, err, sig, f"{command}, {signal.Signals(sig).name} {delay_s} s after start-up")
        _assert_group_gone(cli.pid)


SWALLOWED = """
import os, signal, sys
from igps_cli import signals
signals.install(signals.raise_interrupted)
try:  # where CPython loses the handler's exception: an import that fails, under `except ImportError`
    os.kill(os.getpid(), signal.SIGTERM)
    sum(range(1000))
except BaseException:
    pass
from igps_cli.__main__ import main
sys.argv = ["igps", "validate", sys.argv[1]]
main()
"""


def test_a_signal_whose_interrupted_was_swallowed_still_ends_the_command_as_itself(tmp_path):
    """The command ran on to its end (exit 0, nothing said) when a library swallowed the handler's raise."""
    scenario = str(write_yaml(tmp_path / "s.yaml", SHORT))
    r = subprocess.run(
        [sys.executable, "-c", SWALLOWED, scenario], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert r.returncode == 128 + signal.SIGTERM, r.stdout + r.stderr
    assert r.stderr == "error: interrupted (SIGTERM)\n", r.stderr


# ------------------------------------------------------------------------------------ a sweep's pool starting
def _fork_server_of(pid: int) -> int | None:
    """The pid of ``pid``'s multiprocessing fork server, once it exists."""
    for p in _group(pid):
        try:
            if b"forkserver" in Path(f"/proc/{p}/cmdline").read_bytes():
                return p
        except OSError:
            continue
    return None


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


#: the moments of a pool's start-up, each as a sign to wait for (the igps process, its --out folder)
POOL_MOMENTS = {
    "fork server importing": lambda pid, out: _fork_server_of(pid) is not None,
    "output folder made": lambda pid, out: any(out.glob("*/")),
    "first worker forked": lambda pid, out: len(_children(_fork_server_of(pid) or 0)) >= 1,
    "both workers forked": lambda pid, out: len(_children(_fork_server_of(pid) or 0)) >= 2,
}
#: and those of a sweep whose runs have folders (compare's; a budget's runs write none)
RUN_MOMENTS = {
    "run folders made": lambda pid, out: any(out.rglob("scenario.yaml")),
    "runs logging": lambda pid, out: any(p.stat().st_size > 0 for p in out.rglob("log.mcap")),
}


@pytest.mark.parametrize(
    ("command", "group"),
    [("compare", False), ("compare", True), ("budget", False)],
    ids=["compare-parent", "compare-group", "budget-parent"],
)
def test_ctrl_c_while_the_pool_starts_is_one_line(tmp_path, long_run, command, group):
    """Before: the right line, then a worker's ``SemLock._rebuild … FileNotFoundError`` traceback (the pool's
    semaphores unlinked while the fork server's new worker still opened them), or the fork server's own
    KeyboardInterrupt in its imports when the whole group got the Ctrl-C."""
    moments = {**POOL_MOMENTS, **(RUN_MOMENTS if command == "compare" else {})}
    for moment, sign in moments.items():
        for extra_s in (0.0, 0.15):
            out = tmp_path / f"out-{len(list(tmp_path.glob('out-*')))}"
            cli = _Cli(_command_line(command, tmp_path, long_run, out), tmp_path)
            cli.wait_for(lambda cli, sign=sign, out=out: sign(cli.pid, out))
            time.sleep(extra_s)
            err = cli.stop(signal.SIGINT, group=group)
            _assert_one_line(cli, err, signal.SIGINT, f"{command}, Ctrl-C at {moment} + {extra_s} s")
            _assert_group_gone(cli.pid)


def _dask_workers_spawning(pid: int, out: Path) -> bool:
    """A LocalCluster's nanny has spawned a worker process (multiprocessing's spawn, in the group)."""
    return any(b"multiprocessing.spawn" in _cmdline(p) for p in _group(pid))


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


DASK_MOMENTS = {"workers spawning": _dask_workers_spawning, **RUN_MOMENTS}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_group_signal_while_a_local_dask_cluster_starts_is_one_line(tmp_path, long_run, sig):
    """Before: each spawned worker's KeyboardInterrupt in its imports, the cluster's INFO lines as it was
    closed half made, a worker's "Failed to communicate with scheduler" ERROR, or asyncio's "Future
    exception was never retrieved", after the right line."""
    temp = tmp_path / "temp"  # where distributed's log goes while igps's client runs
    temp.mkdir()
    for moment, sign in DASK_MOMENTS.items():
        out = tmp_path / f"out-{len(list(tmp_path.glob('out-*')))}"
        args = [*_command_line("compare", tmp_path, long_run, out), "--executor", "dask"]
        cli = _Cli(args, tmp_path, env={"TMPDIR": str(temp)})
        cli.wait_for(lambda cli, sign=sign, out=out: sign(cli.pid, out))
        err = cli.stop(sig, group=True)
        _assert_one_line(cli, err, sig, f"compare --executor dask, {signal.Signals(sig).name} at {moment}")
        _assert_group_gone(cli.pid)
        assert not list(temp.glob("igps-dask-*.log")), "a log no message names was left in the temp folder"


# ------------------------------------------------------------------------------------------ two in a row
@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_second_signal_does_not_cut_the_first_ones_stop_short(tmp_path, long_run, command):
    """Ctrl-C, then SIGTERM (``timeout`` after a user, a supervisor's escalation): the first stop finishes
    its clean-up and is the one line and exit code. Before: SIGTERM in the exit was -15 instead of 130."""
    for gap_s in (0.0, 0.3, 1.0):
        out = tmp_path / f"out-{gap_s}"
        cli = _Cli(_command_line(command, tmp_path, long_run, out), tmp_path)
        cli.wait_for(lambda cli, out=out: any(p.stat().st_size > 100_000 for p in out.rglob("log.mcap")))
        os.killpg(cli.pid, signal.SIGINT)
        time.sleep(gap_s)
        err = cli.stop(signal.SIGTERM, group=False)
        # sent at once, the two race to the interpreter (another thread's C handler may take the Ctrl-C):
        # either may be first, and then it alone is the line and the exit code
        first = signal.SIGTERM if gap_s == 0.0 and "(SIGTERM)" in err else signal.SIGINT
        _assert_one_line(cli, err, first, f"{command}, SIGTERM {gap_s} s after Ctrl-C")
        statuses = {json.loads(p.read_text())["status"] for p in out.rglob("summary.json")}
        assert statuses == {"interrupted"}, statuses  # every run finalised its log and said so
        _assert_group_gone(cli.pid)


# ------------------------------------------------------------------------- calibrate's folder, whole or none
FAST_CALIBRATE = ["--poses", "7", "--holdout", "1", "--settle-s", "0.1", "--average-window-s", "0.1"]


def _folders_left(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.is_dir()) if out.is_dir() else []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_calibrate_stopped_while_writing_is_one_line_and_leaves_no_half_folder(tmp_path, sig):
    """Before: SIGTERM exited -15 and SIGHUP -1 without a word, leaving a folder with only calibrated.urdf
    (or that and calibration.json), which ``compare --calibrated`` then took as it was."""
    scenario = write_yaml(tmp_path / "s.yaml", SHORT)
    out = tmp_path / "cal"
    args = ["calibrate", str(scenario), *FAST_CALIBRATE, "--check-poses", "5", "--quiet", "--out", str(out)]
    cli = _Cli(args, tmp_path)
    # the first file written, wherever it is written (the plot, last, takes a second more)
    cli.wait_for(lambda cli: any(out.rglob("calibrated.urdf")), timeout_s=300)
    err = cli.stop(sig, group=False)
    _assert_one_line(cli, err, sig, "calibrate stopped while writing")
    for folder in _folders_left(out):  # none, or (the signal came after the rename) a whole one
        assert sorted(p.name for p in folder.iterdir()) == sorted(CALIBRATION_FILES), folder
        assert not folder.name.startswith("."), folder
    _assert_group_gone(cli.pid)


def _calibrate_folder(
    parent: Path, files: tuple[str, ...], name: str = "short-calibrate-20260101-000000-ab12"
):
    """A calibrate folder holding only ``files`` (the URDF a copy of the nominal one)."""
    folder = parent / name
    folder.mkdir()
    for f in files:
        (folder / f).write_text(
            {"calibrated.urdf": URDF.read_text(), "calibration.json": "{}", "calibration.png": "png"}[f]
        )
    return folder


def test_an_incomplete_calibrate_folder_is_refused_naming_what_is_missing(tmp_path):
    """``compare --calibrated`` and ``--set robot.controller_urdf=`` into such a folder: exit 2, one line."""
    scenario = str(write_yaml(tmp_path / "s.yaml", SHORT))
    urdf_only = _calibrate_folder(tmp_path, ("calibrated.urdf",))
    r = run_cli(
        "compare", scenario, "--calibrated", str(urdf_only), "--out", str(tmp_path / "o"), cwd=tmp_path
    )
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"error: --calibrated {urdf_only}: an incomplete calibrate folder"), line
    assert "no calibration.json, calibration.png" in line, line
    assert not (tmp_path / "o").exists()  # refused before a folder or a run
    no_plot = _calibrate_folder(
        tmp_path, ("calibrated.urdf", "calibration.json"), "x-calibrate-20260101-000000-cd34"
    )
    partial = _calibrate_folder(tmp_path, CALIBRATION_FILES, ".short-calibrate-0a1b2c3d.partial")
    for folder, said in ((no_plot, "no calibration.png"), (partial, "still being written")):
        model = f"robot.controller_urdf={folder / 'calibrated.urdf'}"
        r = run_cli("validate", scenario, "--set", model, cwd=tmp_path)
        assert r.returncode == 2, r.stderr
        (line,) = r.stderr.strip().splitlines()
        assert "robot.controller_urdf" in line and str(folder) in line and said in line, line
    # whole, it is taken; and a calibrated.urdf copied out of its folder is a URDF like any other
    (no_plot / "calibration.png").write_text("png")
    copied = tmp_path / "models"
    copied.mkdir()
    (copied / "calibrated.urdf").write_text(URDF.read_text())
    for urdf in (no_plot / "calibrated.urdf", copied / "calibrated.urdf"):
        r = run_cli("validate", scenario, "--set", f"robot.controller_urdf={urdf}", cwd=tmp_path)
        assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(
    ("failure", "expected"),
    [
        (OSError(errno.ENOSPC, "No space left on device", "x/calibration.png"), OutputError),
        (Interrupted(signal.SIGTERM), Interrupted),
    ],
    ids=["disk-full", "signal"],
)
def test_a_folder_written_whole_leaves_nothing_when_its_writing_fails(tmp_path, failure, expected):
    """A disk that fills while the plot is saved, or a signal then: no folder, hidden or not, is left."""

    def write(folder: Path) -> None:
        (folder / "calibrated.urdf").write_text("<robot/>")
        raise failure

    with pytest.raises(expected) as info:
        write_whole_folder(tmp_path, "short-calibrate", write)
    assert list(tmp_path.iterdir()) == []
    if expected is OutputError:  # named by the file, not by the hidden folder that is gone
        assert (
            str(info.value)
            == f"output folder {tmp_path}: calibration.png: cannot write (No space left on device)"
        )
    made = write_whole_folder(tmp_path, "short-calibrate", lambda d: (d / "a").write_text("a"))
    assert [p.name for p in tmp_path.iterdir()] == [made.name] and (made / "a").read_text() == "a"


def test_a_plot_cut_short_by_a_signal_leaves_the_old_plot(tmp_path):
    """compare.png, tune.png, report.png: saved straight to their name, a stop while saving left a cut PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure()
    FigureCanvasAgg(fig)
    fig.subplots().plot([0, 1], [1, 0])
    path = tmp_path / "compare.png"
    save_figure(fig, path)
    old = path.read_bytes()
    assert old[:4] == b"\x89PNG"

    def cut(fh, **kw) -> None:
        fh.write(old[:100])
        raise Interrupted(signal.SIGTERM)

    fig.savefig = cut
    with pytest.raises(Interrupted):
        save_figure(fig, path)
    assert path.read_bytes() == old and [p.name for p in tmp_path.iterdir()] == ["compare.png"]


# ------------------------------------------------------------------------------------------ a closed stdout
@pytest.mark.parametrize("output", ["table", "json"])
def test_a_closed_stdout_exits_as_sigpipe_not_as_a_failed_expectation(tmp_path, output):
    """``igps compare … | head -1``: rich (a table) and typer (``print``) answered the closed pipe with a
    silent exit 1, igps's exit code of a failed expectation. Now 128 + SIGPIPE, silently, as a Unix tool."""
    scenario = str(write_yaml(tmp_path / "s.yaml", SHORT))
    args = ["compare", scenario, "--strategies", "none", "--jobs", "1", "--out", str(tmp_path / "o")]
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first line: every write to stdout fails
    proc = subprocess.Popen(
        [*IGPS, *args, *(["--json"] if output == "json" else [])],
        stdout=write_end,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    os.close(write_end)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signal.SIGPIPE, err
    assert err == "", err  # no BrokenPipeError, no "Exception ignored" at the exit's flush
