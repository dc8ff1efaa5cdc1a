"""Shared fixtures: short real scenarios (real PyBullet, toppra, MCAP; nothing mocked)."""

from __future__ import annotations

import os
import subprocess
import sys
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
