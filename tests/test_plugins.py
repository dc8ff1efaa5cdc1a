"""Out-of-tree strategies: a package that declares entry points in ``igps.strategies`` adds strategies that
every command accepts, exactly like the built-in ones. The package here is real distribution metadata
(a ``.dist-info`` with ``entry_points.txt``) on ``PYTHONPATH``, run through the CLI in fresh processes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from xml.etree import ElementTree

import pytest
import yaml
from conftest import SHORT, write_yaml

from igps_cli.config import load_config, validate_dict
from igps_cli.errors import first_line
from igps_cli.runner import run_scenario

PLUGIN = '''
"""A third-party package: strategies built on igps_cli.strategies only."""

import numpy as np

from igps_cli.schema import InputModel
from igps_cli.strategies import Strategy
from igps_cli.strategies.joint_loop import JointLoop


class Null(Strategy):
    """Overrides nothing: must behave exactly like `none`."""


class LoopClone(JointLoop):
    """A fusing strategy (reads the estimate), so tune-kf accepts it."""


class NudgeOptions(InputModel):
    shift_rad: float = 0.0


class Nudge(Strategy):
    """Shifts the shoulder-lift set-point: its own options section, validated by its own model."""

    Options = NudgeOptions

    def setpoint(self, tick, q_d, qd_d):
        self.corrections += 1
        return q_d + np.array([0, self.options.shift_rad, 0, 0, 0, 0]), qd_d
'''

ENTRY_POINTS = """
[igps.strategies]
null_sub = igps_plugin_demo:Null
loop_clone = igps_plugin_demo:LoopClone
nudge = igps_plugin_demo:Nudge
"""


#: a 5 cm line: the plug-in tests are about who runs the strategy, not what it achieves
TINY = {
    **SHORT,
    "trajectory": {
        **SHORT["trajectory"],
        "waypoints": [[0.45, -0.025, 0.25, 1.0, 0.0, 0.0, 0.0], [0.45, 0.025, 0.25, 1.0, 0.0, 0.0, 0.0]],
        "start_settle_s": 0.2,
        "settle_s": 0.2,
    },
}


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("site")
    (root / "igps_plugin_demo").mkdir()
    (root / "igps_plugin_demo" / "__init__.py").write_text(textwrap.dedent(PLUGIN))
    info = root / "igps_plugin_demo-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: igps-plugin-demo\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)
    return root


def igps(plugin_path: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_path), *sys.path])}
    return subprocess.run(
        [sys.executable, "-m", "igps_cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )


def test_a_null_subclass_runs_exactly_like_none(plugin_path, tmp_path):
    scenario = write_yaml(tmp_path / "short.yaml", TINY)
    r = igps(
        plugin_path,
        "run",
        str(scenario),
        "--strategy",
        "null_sub",
        "--json",
        "--quiet",
        "--out",
        "o",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    null = json.loads(r.stdout)["metrics"]
    none = run_scenario(load_config(scenario), write=False).metrics.to_dict()  # the built-in, in process
    assert null == json.loads(json.dumps(none))  # every metric, to the last bit


def test_plugin_strategies_in_compare_and_batch(plugin_path, tmp_path):
    scenario = write_yaml(tmp_path / "short.yaml", TINY)
    r = igps(
        plugin_path,
        "compare",
        str(scenario),
        "--strategies",
        "none,null_sub,nudge",
        "--json",
        "--quiet",
        "--out",
        "o",
        "--jobs",
        "2",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    rows = {row["strategy"]: row for row in json.loads(r.stdout)["rows"]}
    assert rows["null_sub"]["path_rms_mm"] == rows["none"]["path_rms_mm"]
    # nudge with its default options also changes nothing; with a shift it does (below, in a batch)
    matrix = write_yaml(tmp_path / "m.yaml", {"strategy": ["null_sub", "nudge"]})
    nudged = write_yaml(tmp_path / "nudged.yaml", {**TINY, "name": "nudged", "nudge": {"shift_rad": 0.002}})
    r = igps(
        plugin_path,
        "batch",
        str(nudged),
        "--matrix",
        str(matrix),
        "--json",
        "--quiet",
        "--out",
        "b",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    runs = {run["strategy"]: run for run in json.loads(r.stdout)["runs"]}
    assert set(runs) == {"null_sub", "nudge"}
    assert all(run["status"] == "passed" for run in runs.values())
    # 2 mrad at the shoulder lift, about 1 mm across the line at the tool: the nudge's own section acted
    assert runs["nudge"]["metrics"]["path_rms_mm"] > runs["null_sub"]["metrics"]["path_rms_mm"] + 0.3


def test_plugin_options_are_validated_by_its_own_model(plugin_path, tmp_path):
    bad = write_yaml(tmp_path / "bad.yaml", {**TINY, "strategy": "nudge", "nudge": {"shift_deg": 1.0}})
    r = igps(plugin_path, "validate", str(bad), cwd=tmp_path)
    assert r.returncode == 2
    assert "nudge.shift_deg: unknown key" in r.stderr and "Traceback" not in r.stderr
    # without the package, the strategy and its section are unknown: exit 2, named
    r = subprocess.run(
        [sys.executable, "-m", "igps_cli", "validate", str(bad)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 2 and "unknown strategy 'nudge'" in r.stderr


def test_tune_kf_accepts_a_fusing_plugin_strategy(plugin_path, tmp_path):
    data = {**TINY, "strategy": "loop_clone"}
    scenario = write_yaml(tmp_path / "loop.yaml", data)
    r = igps(
        plugin_path,
        "tune-kf",
        str(scenario),
        "--q-bias",
        "1e-9,1e-8",
        "--json",
        "--quiet",
        "--out",
        "t",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    # the swept points, each run with the plug-in strategy, and the scenario's own setting as the reference
    points = {p["params"]["q_bias"]: p for p in result["points"]}
    assert sorted(points) == [1e-9, 1e-8]
    assert all(p["runs"] == 1 and not p["errors"] for p in points.values())
    own = validate_dict({**TINY, "strategy": "none"}, "tiny").kf  # the file's filter (no strategy's override)
    assert result["reference"]["params"] == {"model": own.model, "q_bias": own.q_bias}
    # the swept q_bias reached the plug-in's filter: the two runs differ
    assert points[1e-9]["path_rms_mm"] != points[1e-8]["path_rms_mm"]
    assert yaml.safe_load(yaml.safe_dump(result)) == result  # plain data


BROKEN_OPTIONS = '''
from pydantic import BaseModel, model_validator

from igps_cli.schema import InputModel
from igps_cli.strategies import Strategy


class Loose(BaseModel):
    gain: float = 1.0


class LooseOptions(Strategy):
    """A plain pydantic model: a misspelt key would be dropped without a word."""

    Options = Loose


class DictOptions(Strategy):
    Options = {"gain": 1.0}


class Required(InputModel):
    gain: float


class RequiredOption(Strategy):
    Options = Required


class SelfRefusing(InputModel):
    gain: float = -1.0

    @model_validator(mode="after")
    def _positive(self):
        if self.gain <= 0:
            raise ValueError("gain must be positive")
        return self


class SelfRefusingOptions(Strategy):
    Options = SelfRefusing


class Raising(InputModel):
    gain: float = 1.0

    @model_validator(mode="before")
    @classmethod
    def _boom(cls, data):
        raise TypeError("no such thing")


class RaisingOptions(Strategy):
    Options = Raising
'''


def make_site(root: Path, package: str, code: str, entry_points: str) -> Path:
    """A one-module installed package (a dist-info on PYTHONPATH) declaring ``entry_points``."""
    (root / package).mkdir(parents=True)
    (root / package / "__init__.py").write_text(textwrap.dedent(code))
    info = root / f"{package}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {package}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[igps.strategies]\n{entry_points}\n")
    return root


NOT_INPUT_MODEL = "its Options is not a subclass of igps_cli.schema.InputModel"


@pytest.mark.parametrize(
    ("entry", "says"),
    [
        ("loose = igps_broken:LooseOptions", NOT_INPUT_MODEL),
        ("dict_opts = igps_broken:DictOptions", NOT_INPUT_MODEL),
        ("required = igps_broken:RequiredOption", "needs a default (a scenario without a 'required:'"),
        # defaults its own validator refuses said "needs a default ... none for: " (an empty list)
        ("refusing = igps_broken:SelfRefusingOptions", "defaults do not pass its own validation"),
        ("raising = igps_broken:RaisingOptions", "its Options() fails with TypeError: no such thing"),
    ],
)
def test_a_plugin_whose_options_cannot_validate_its_section_is_refused_by_name(tmp_path, entry, says):
    """Before: a plain pydantic model ran a misspelt key as the default (exit 0), a dict was an exit 3
    ``KeyError: 'type'`` and a field without a default was 'gain: Field required' without its section."""
    site = make_site(tmp_path / "site", "igps_broken", BROKEN_OPTIONS, entry)
    name = entry.split(" =")[0]
    scenario = write_yaml(tmp_path / "s.yaml", {**TINY, "strategy": name, name: {"gian": 1.0}})
    r = igps(site, "validate", str(scenario), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert f"entry point '{entry}'" in line and says in line, line


def test_schema_with_a_plugin_that_fails_to_import_warns_and_prints_the_rest(tmp_path):
    """Before: ``igps schema`` exited 2 (earlier 3) for a plug-in package that does not import: one broken
    third-party package took the schema of every built-in strategy with it."""
    site = make_site(
        tmp_path / "site", "igps_unimportable", "import igps_no_such_module\n", "gone = igps_unimportable:X"
    )
    r = igps(site, "schema", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line == (
        "warning: entry point 'gone = igps_unimportable:X' (package igps_unimportable 0.1, group "
        "igps.strategies): cannot load (ModuleNotFoundError: No module named 'igps_no_such_module'); "
        "strategy 'gone' left out"
    ), line
    properties = json.loads(r.stdout)["properties"]
    assert "joint_traj" in properties and "gone" not in properties


# ------------------------------------------------------------------ a plug-in's bug inside a sweep
CRASHING = '''
"""A third-party package whose strategies have bugs in their hooks."""

from igps_cli.strategies import Strategy


class Crash(Strategy):
    """Divides by zero at its first set-point."""

    def setpoint(self, tick, q_d, qd_d):
        return 1 // 0


class LoopCrash(Strategy):
    """Runs the filter (so tune-kf sweeps it), then fails at its first feedback."""

    uses_estimate = True

    def feedback(self, tick):
        return {}[tick.k]
'''

#: how a sweep's run line names the plug-in, as ``igps run``'s does; the saved traceback's path follows
CRASH_BUG = "(a bug in the plug-in strategy 'crash' (igps_crashing:Crash); traceback saved to "


@pytest.fixture(scope="module")
def crashing_site(tmp_path_factory) -> Path:
    return make_site(
        tmp_path_factory.mktemp("site"),
        "igps_crashing",
        CRASHING,
        "crash = igps_crashing:Crash\nloop_crash = igps_crashing:LoopCrash",
    )


def test_a_plugin_bug_in_a_compare_worker_names_the_plugin(crashing_site, tmp_path):
    """Before: 'internal error: ZeroDivisionError: ... (traceback saved to ...)', which reads as igps's bug:
    the worker, the only process with the exception's frames, did not look for a plug-in in them."""
    scenario = write_yaml(tmp_path / "short.yaml", TINY)
    out = tmp_path / "o"
    # two runs on --jobs 2: each in a pool worker, so the name must come back from another process
    args = ["--strategies", "none,crash", "--quiet", "--out", str(out), "--jobs", "2"]
    r = igps(crashing_site, "compare", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("crash failed: internal error: ZeroDivisionError"), line
    (saved,) = out.glob("compare-*/short-crash-*/traceback.txt")
    assert line.endswith(f"{CRASH_BUG}{saved})"), line
    assert "igps_crashing" in saved.read_text()
    (record,) = out.glob("compare-*/compare.json")
    errors = [run["error"] for run in json.loads(record.read_text())["runs"].values() if run["error"]]
    assert len(errors) == 1 and CRASH_BUG in first_line(errors[0])


def test_a_plugin_bug_in_a_batch_is_named_in_its_problems_json_and_junit(crashing_site, tmp_path):
    """Before: each of batch's reports of the run said 'internal error' without the plug-in's name."""
    scenario = write_yaml(tmp_path / "short.yaml", TINY)
    matrix = write_yaml(tmp_path / "m.yaml", {"strategy": ["none", "crash"]})
    out, junit = tmp_path / "b", tmp_path / "junit.xml"
    args = ["--matrix", str(matrix), "--out", str(out), "--junit", str(junit), "--jobs", "1"]
    r = igps(crashing_site, "batch", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 3, r.stderr  # one of its runs hit a bug
    (saved,) = out.glob("short-crash-*/traceback.txt")
    said = f"{CRASH_BUG}{saved})"
    (line,) = r.stderr.strip().splitlines()  # the problem line under the table
    assert line.startswith("run failed: short.yaml [crash s3]: internal error: ZeroDivisionError"), line
    assert line.endswith(said), line
    runs = {run["strategy"]: run for run in json.loads((out / "batch.json").read_text())["runs"]}
    assert runs["none"]["status"] == "passed" and runs["crash"]["status"] == "error"
    assert first_line(runs["crash"]["error"]).endswith(said)
    (error,) = ElementTree.parse(junit).iter("error")
    assert error.get("message").endswith(said) and "igps_crashing" in error.text


def test_a_plugin_bug_in_tune_kf_saves_each_points_traceback_in_the_sweep_folder(crashing_site, tmp_path):
    """Before: a point's bug was an 'internal error' line with no culprit and no traceback file (a tune
    point has no run folder); the traceback was only inside the point's JSON."""
    scenario = write_yaml(tmp_path / "loop.yaml", {**TINY, "strategy": "loop_crash"})
    out = tmp_path / "t"
    args = ["--q-bias", "1e-8,1e-7", "--quiet", "--out", str(out), "--jobs", "1"]
    r = igps(crashing_site, "tune-kf", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 1, r.stderr  # a failed sweep, not an igps bug
    *failed, last = r.stderr.strip().splitlines()
    assert last == "error: every point of the sweep failed; no setting to recommend"
    assert len(failed) == 3, failed  # the two points and the scenario's own setting
    bug = "(a bug in the plug-in strategy 'loop_crash' (igps_crashing:LoopCrash); traceback saved to "
    points = out / "tune-short" / "points"
    saved = set()
    for line in failed:
        assert " failed: internal error: KeyError" in line and bug in line, line
        path = Path(line.partition(bug)[2].removesuffix(")"))
        assert path.parent == points and path.name.endswith(".traceback.txt"), path
        assert "igps_crashing" in path.read_text()
        saved.add(path)
    assert len(saved) == 3  # one file each
    # named by the point's key, as its result file and tune.json's point are
    result = json.loads((out / "tune-short" / "tune.json").read_text())
    keys = {p["key"] for p in [*result["points"], result["reference"]]}
    assert {p.name.removesuffix(".traceback.txt") for p in saved} == keys


def test_a_plugin_bug_in_budget_exits_3_with_one_line_a_run_and_its_traceback_saved(crashing_site, tmp_path):
    """Before: a budget whose runs hit a bug printed every run's whole traceback on the terminal and exited 2,
    as for bad input; nothing was saved (a budget's run has no run folder)."""
    scenario = write_yaml(tmp_path / "short.yaml", {**TINY, "strategy": "crash"})
    out = tmp_path / "b"
    args = ["--sources", "payload", "--quiet", "--out", str(out), "--jobs", "1"]
    r = igps(crashing_site, "budget", str(scenario), *args, cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    head, *lines = r.stderr.strip().splitlines()
    assert head == "error: budget: some runs failed, nothing summarised:"
    assert len(lines) == 4, lines  # full, all removed, payload removed and payload alone
    bug = "(a bug in the plug-in strategy 'crash' (igps_crashing:Crash); traceback saved to "
    runs = out / "budget-short-crash" / "runs"
    for line in lines:
        key, _, said = line.partition(": ")
        assert said.startswith("internal error: ZeroDivisionError") and bug in said, line
        path = Path(said.partition(bug)[2].removesuffix(")"))
        assert path == runs / f"{key}.traceback.txt", path
        assert "igps_crashing" in path.read_text()


def test_strategy_help_lists_installed_plugins_without_importing_them(plugin_path, tmp_path):
    """--strategy's help named no strategy; the plug-ins' names come from their metadata, nothing loaded."""
    code = (
        "import sys\n"
        "sys.argv = ['igps', 'run', '--help']\n"
        "from igps_cli.cli import app\n"
        "try:\n    app()\nexcept SystemExit:\n    pass\n"
        "heavy = ('igps_plugin_demo', 'igps_cli.strategies', 'igps_cli.config', 'rich', 'numpy')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_path), *sys.path])}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stdout.split())
    listed = "installed plug-ins (igps.strategies): loop_clone, nudge, null_sub."
    assert f"S: none, pre_plan, joint_traj, joint_loop; {listed}" in text, text
    assert text.endswith("[]"), text  # help stays quick: no plug-in, registry, scenario model, rich or numpy
