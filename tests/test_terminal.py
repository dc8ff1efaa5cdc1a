"""Every long command at a real terminal: a pseudo-terminal, as a user types them, with progress bars on.

calibrate's bar at a terminal is tested by ``tests/test_calibrate.py``.

Piped output, ``--quiet`` and ``--json`` switch the progress bars off, so tests that capture output never
see what a person at a terminal sees. These run each command with its stdin, stdout and stderr on a
pseudo-terminal (the standard library's ``pty``) and read the screen's bytes.
"""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import signal
import struct
import subprocess
import termios
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import IGPS, SHORT, write_yaml

#: rich's Live hides the cursor while it draws a progress bar, and shows it again after
HIDE_CURSOR = b"\x1b[?25l"
#: an SGR sequence that sets a colour (foreground 30-37/90-97, 256 or true colour)
COLOUR = re.compile(rb"\x1b\[(?:[0-9;]*;)?(?:3[0-7]|9[0-7]|38;[25])[;m]")


@dataclass(frozen=True)
class Screen:
    """What one command wrote to its terminal, and how it ended."""

    returncode: int
    raw: bytes

    @property
    def text(self) -> str:
        """The output without escape sequences or carriage returns."""
        plain = re.sub(rb"\x1b\[[0-9;?]*[A-Za-z]", b"", self.raw).replace(b"\r", b"")
        return plain.decode("utf-8", "replace")


def at_terminal(
    args: list[str], cwd: Path, env: dict[str, str] | None = None, timeout_s: float = 240
) -> Screen:
    """Run ``igps ARGS`` with stdin, stdout and stderr on one 120 x 40 pseudo-terminal."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    base = {k: v for k, v in os.environ.items() if k not in ("NO_COLOR", "FORCE_COLOR", "COLUMNS", "LINES")}
    full_env = {**base, "TERM": "xterm-256color", "PYTHONHASHSEED": "0", **(env or {})}
    proc = subprocess.Popen(
        [*IGPS, *args], stdin=slave, stdout=slave, stderr=slave, cwd=cwd, env=full_env, start_new_session=True
    )
    os.close(slave)
    chunks: list[bytes] = []
    end = time.monotonic() + timeout_s
    try:
        while True:
            if time.monotonic() > end:
                os.killpg(proc.pid, signal.SIGKILL)
                raise AssertionError(f"igps {' '.join(args)} did not end within {timeout_s} s")
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: every writer closed the terminal
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        rc = proc.wait(timeout=30)
    finally:
        os.close(master)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return Screen(rc, b"".join(chunks))


def assert_ok(screen: Screen, *expected: str) -> None:
    """Exit 0, no traceback, a progress bar drawn, and the result's lines on the screen."""
    assert screen.returncode == 0, screen.text[-3000:]
    assert "Traceback" not in screen.text and "internal error" not in screen.text, screen.text[-3000:]
    assert HIDE_CURSOR in screen.raw, "no progress bar was drawn:\n" + screen.text[-2000:]
    for line in expected:
        assert line in screen.text, f"{line!r} not on the screen:\n{screen.text[-3000:]}"


@pytest.fixture(scope="module")
def place(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the short scenario, and a batch folder holding it."""
    tmp = tmp_path_factory.mktemp("terminal")
    write_yaml(tmp / "short.yaml", SHORT)
    (tmp / "batch").mkdir()
    write_yaml(tmp / "batch" / "short.yaml", SHORT)
    return tmp


@pytest.fixture(scope="module")
def run_screen(place: Path) -> Screen:
    """``igps run`` of the short scenario at a terminal."""
    return at_terminal(["run", "short.yaml", "--out", "runs"], place)


def test_run_draws_its_progress_and_prints_the_table(run_screen: Screen):
    assert_ok(run_screen, "path error RMS (mm)", "run folder:")
    assert re.search(r"sim \d+\.\d s", run_screen.text), "the simulated time was never shown"
    assert COLOUR.search(run_screen.raw), "a terminal gets colours"


def test_report_at_a_terminal(place: Path, run_screen: Screen):
    folder = next((place / "runs").glob("short-*"))
    screen = at_terminal(["report", str(folder)], place)
    assert screen.returncode == 0, screen.text
    assert "Traceback" not in screen.text
    assert "path error RMS" in screen.text and "largest difference" in screen.text


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["compare", "short.yaml", "--out", "c"], ["joint_traj", "joint_loop", "compare folder:"]),
        (["tune-kf", "short.yaml", "--strategy", "joint_traj", "--q", "1e-6,1e-5", "--out", "t"], ["best"]),
        (["batch", "batch", "--out", "b"], ["short"]),
        (["budget", "short.yaml", "--sources", "payload", "--out", "g"], ["payload", "budget folder:"]),
    ],  # fmt: skip
    ids=["compare", "tune-kf", "batch", "budget"],
)
def test_sweeps_draw_their_progress_and_print_their_tables(place: Path, args: list[str], expected: list[str]):
    assert_ok(at_terminal(args, place), *expected)


def test_no_color_is_respected(place: Path):
    screen = at_terminal(["run", "short.yaml", "--out", "nc"], place, env={"NO_COLOR": "1"})
    assert_ok(screen, "path error RMS (mm)")
    assert not COLOUR.search(screen.raw), "NO_COLOR is set, yet colours were printed"


def test_a_dumb_terminal_gets_no_cursor_movement(place: Path):
    screen = at_terminal(["run", "short.yaml", "--out", "dumb"], place, env={"TERM": "dumb"})
    assert screen.returncode == 0, screen.text
    assert "path error RMS (mm)" in screen.text
    live = HIDE_CURSOR in screen.raw or b"\x1b[2K" in screen.raw
    assert not live, "a dumb terminal got a live display"
