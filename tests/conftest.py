"""Shared fixtures: short real scenarios (real PyBullet, toppra, MCAP; nothing mocked)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
URDF = ROOT / "robots" / "ur5.urdf"
IGPS = [sys.executable, "-m", "igps_cli"]

#: The iGPS with an idealised chain (time-synchronised stamps, exact frame and tool offset, no dynamic
#: lag): the strategies' mechanics are tested on it; the chain's own effects have tests of their own.
IDEAL_IGPS = {
    "stamp": "sampled",
    "dynamic_lag_s": 0.0,
    "calibration_sigma_mm": 0.0,
    "calibration_sigma_deg": 0.0,
    "tool_offset_sigma_mm": 0.0,
    "tool_offset_sigma_deg": 0.0,
}

#: A 0.2 m line at 0.1 m/s, the flexible robot with payload: a run takes about a second.
SHORT = {
    "name": "short",
    "seed": 3,
    "robot": {
        "urdf": str(URDF),
        "payload_kg": 1.0,
        "errors": {"stiffness_nm_per_rad": [2.0e4, 2.0e4, 1.0e4, 3.0e3, None, None]},
    },
    "trajectory": {
        "waypoints": [[0.45, -0.10, 0.25, 1.0, 0.0, 0.0, 0.0], [0.45, 0.10, 0.25, 1.0, 0.0, 0.0, 0.0]],
        "max_tool_speed_m_s": 0.1,
        "start_settle_s": 0.5,
        "settle_s": 0.3,
    },
    "sensors": {"igps": dict(IDEAL_IGPS)},
    "kf": {"model": "bias"},
}


#: Longest a load stays on (s): a spinner left behind by a test that died ends by itself by then.
LOAD_MAX_S = 60.0
#: One busy process: it says it is running, then spins until its end time or until its parent is gone.
_SPINNER = """
import os, sys, time
end, parent = float(sys.argv[1]), os.getppid()
print("spinning", flush=True)
while time.time() < end and os.getppid() == parent:
    pass
"""


class CoreLoad:
    """Busy processes, one per core this process may run on, that keep the machine saturated while on.

    Results must not depend on the machine's load (docs/DESIGN.md); a test proves it by computing the same
    thing with the load off and on. Each spinner ends by itself after :data:`LOAD_MAX_S` or when the test
    process dies, so a killed test leaves no load behind.
    """

    def __init__(self) -> None:
        self._procs: list[subprocess.Popen] = []

    def on(self) -> None:
        """Start the spinners and return once every one of them runs."""
        if self._procs:
            return
        end = time.time() + LOAD_MAX_S
        for _ in range(len(os.sched_getaffinity(0))):
            self._procs.append(
                subprocess.Popen(
                    [sys.executable, "-c", _SPINNER, repr(end)], stdout=subprocess.PIPE, text=True
                )
            )
        for proc in self._procs:
            assert proc.stdout is not None and proc.stdout.readline() == "spinning\n"

    def off(self) -> None:
        """Stop the spinners; fail when one had already ended (the load was not on all along)."""
        procs, self._procs = self._procs, []
        early = [proc.pid for proc in procs if proc.poll() is not None]
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        assert not early, (
            f"spinners {early} ended before the load was turned off (more than {LOAD_MAX_S:g} s)"
        )

    def __enter__(self) -> CoreLoad:
        self.on()
        return self

    def __exit__(self, *exc: object) -> None:
        self.off()


@pytest.fixture
def core_load():
    """A :class:`CoreLoad`, off until the test turns it on (``with core_load: ...``); off again afterwards."""
    load = CoreLoad()
    try:
        yield load
    finally:
        load.off()


def write_yaml(path: Path, data: dict) -> Path:
    """Write a scenario dict as YAML and return the path."""
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture
def short_yaml(tmp_path: Path) -> Path:
    """The short scenario as a file."""
    return write_yaml(tmp_path / "short.yaml", SHORT)


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the igps CLI in a fresh process (as a user would)."""
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    return subprocess.run([*IGPS, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env)


def far_waypoint_scenario() -> dict:
    """SHORT with a second waypoint out of the UR5's reach (1.5 m away)."""
    first = SHORT["trajectory"]["waypoints"][0]
    return {
        **SHORT,
        "trajectory": {**SHORT["trajectory"], "waypoints": [first, [1.5, 0.0, 0.25, 1, 0, 0, 0]]},
    }


def diverging_scenario() -> dict:
    """SHORT with a wrist spring too stiff for its rotor at 1 kHz: valid up front, it diverges when run.

    The run-time error of a batch or a sweep (an unreachable waypoint is refused before anything runs).
    """
    stiff = [2.0e4, 2.0e4, 1.0e4, 3.0e3, 3.0e3, 1.0e5]
    robot = {**SHORT["robot"], "errors": {"stiffness_nm_per_rad": stiff}}
    return {**SHORT, "name": "diverging", "robot": robot}


def invoke(
    *args: str, cwd: Path | None = None, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run the igps CLI in this process (typer's CliRunner), with the result ``run_cli`` gives.

    For what a command says and its exit code: the same ``app`` a process runs, without a process's second
    of imports. ``returncode`` is the command's exit code, stdout and stderr are kept apart. An exception
    the command lets out is raised here (a process would say ``internal error`` and exit 3), so a test
    written for exit 2 still fails on a bug. Signals, the exit of a process and fresh-process determinism
    need ``run_cli``.
    """
    from typer.testing import CliRunner

    from igps_cli.cli import app

    old = Path.cwd()
    if cwd is not None:
        os.chdir(cwd)
    try:
        r = CliRunner().invoke(app, list(args), env=env, catch_exceptions=False)
    finally:
        os.chdir(old)
    return subprocess.CompletedProcess(["igps", *args], r.exit_code, r.stdout, r.stderr)
