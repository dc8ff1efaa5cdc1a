"""What `igps run` loads before its first physics step: nothing a run does not need by then.

Start-up is import-bound (issue 17: launch to first step <= 0.5 s); these modules each cost tens of
milliseconds and are needed, if at all, only after the simulation has started (toppra's scipy at the first
retiming) or after it has ended (rich's tables). The time itself is a `make bench` figure, not a test.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

#: modules a run must not have imported at its first physics step, and why each would cost
NOT_BEFORE_FIRST_STEP = (
    "scipy",  # scipy.linalg alone is 0.17 s (numpy.f2py and numpy.testing through scipy's array-API layer)
    "matplotlib",  # toppra imports pyplot at module level; igps draws no plot during a run
    "rich",  # the tables and the console print after the run
    "torch",  # pytorch-kinematics only for non-UR chains
    "ompl",  # planning happens after the start hold has begun stepping
)


def test_the_first_physics_step_comes_before_heavy_imports(short_yaml: Path, tmp_path: Path) -> None:
    """A real `igps run` in a fresh process, its modules listed at the first physics step."""
    seen = tmp_path / "modules.json"
    code = f"""
import json, sys
from igps_cli import runner

step = runner.Simulation._step_physics

def first_step(self, k, probe):
    if k == 0:
        with open({str(seen)!r}, "w") as f:
            json.dump(sorted(sys.modules), f)
    return step(self, k, probe)

runner.Simulation._step_physics = first_step
from igps_cli.cli import main
sys.argv = ["igps", "run", {str(short_yaml)!r}, "--out", {str(tmp_path / "out")!r}]
main()
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    modules = json.loads(seen.read_text())
    assert "pybullet" in modules and "igps_cli.estimation.filter" in modules  # it did reach the loop
    early = {m for m in modules if m.split(".")[0] in NOT_BEFORE_FIRST_STEP}
    assert not early, f"imported before the first physics step: {sorted({m.split('.')[0] for m in early})}"
    # and the run still prints its table with rich afterwards
    assert "run folder:" in proc.stdout
