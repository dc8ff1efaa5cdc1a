"""``igps batch``: many scenarios (and a matrix of variants) in parallel, checked against their ``expect:``.

The steps are separate so that nothing runs before everything is known to be valid:

1. ``plan_batch`` expands the paths (files, folders searched recursively, globs, batch files) and the matrix
   into runs, validates every one of them and raises ``InvalidBatch`` listing *all* problems, so CI shows
   every broken file at once and no run folder is made.
2. ``run_batch`` executes the plan on any ``execute(jobs, workers)`` callable (``executors.make_executor``)
   and writes each result as it arrives: ``results/<id>.json`` per run, ``batch.json`` rewritten atomically
   after every result, so an interrupted batch loses nothing and ``resume=True`` continues it.
3. ``junit_xml`` and ``markdown_summary`` render the finished batch for CI (JUnit for the test tabs of
   GitHub Actions, GitLab and Jenkins; Markdown for ``$GITHUB_STEP_SUMMARY``).

A run's identity is a hash of its resolved scenario (every default filled in, paths absolute, the output
folder left out): the same scenario gives the same id in every invocation, so ``--resume`` recognizes it,
and a changed default or bound makes a new id, so a stale result is never reused.

The library never prints; the CLI renders ``BatchResult`` (``table_rows``) and picks the exit code.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import itertools
import json
import math
import os
import platform
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal
from xml.etree import ElementTree as ET

from igps_cli import config as C
from igps_cli import preflight
from igps_cli.errors import ConfigError, InvalidBatch, OutputError, first_line, runs_text
from igps_cli.experiments.executors import (
    Execute,
    Job,
    JobResult,
    is_bug,
    make_executor,
)
from igps_cli.experiments.pool_server import default_jobs
from igps_cli.io.run_folder import (
    check_free_space,
    ensure_folder,
    folder_removed_on_refusal,
    prepare_output_file,
    read_json,
    write_json,
    write_text,
)
from igps_cli.summary import CacheProblem, Expectation, Summary, cache_warning, cached_summary
from igps_cli.textfile import resolved

#: Bump when the meaning of a stored result changes, so old results are not reused by ``--resume``.
RESULT_FORMAT = "igps-batch-result/1"
BATCH_FORMAT = "igps-batch/1"
SCENARIO_SUFFIXES = (".yaml", ".yml")
BATCH_KEYS = ("scenarios", "matrix")
MATRIX_KEYS = ("strategy", "seed", "set")
#: runs in one batch, every command's bound on its runs (``preflight.check_run_count``)
MAX_RUNS = preflight.MAX_RUNS

Status = Literal["passed", "failed", "error"]


# ------------------------------------------------------------------------------------------- matrix
@dataclass(frozen=True)
class Matrix:
    """Axes of variants; every run is one point of their cartesian product.

    YAML (a ``--matrix`` file, or the ``matrix:`` section of a batch file)::

        strategy: [none, joint_traj]          # shortcut for set: {strategy: [...]}
        seed: [1, 2]                          # shortcut for set: {seed: [...]}
        set:                                  # any dotted key, as --set takes it
          sensors.igps.rate_hz: [20, 40]

    gives 2 x 2 x 2 = 8 runs per scenario, ordered strategy, seed, then the ``set`` keys in file order (the
    last axis varies fastest). A scalar is an axis of one value; a key whose value is itself a list takes a
    list of lists (``robot.payload_com_m: [[0, 0, 0.05], [0, 0, 0.1]]``).
    """

    axes: tuple[tuple[str, tuple[Any, ...]], ...] = ()

    @property
    def size(self) -> int:
        """How many points the product has, without making them (1 when empty)."""
        return math.prod(len(v) for _, v in self.axes)

    def points(self) -> list[dict[str, Any]]:
        """Each point of the product as ``{dotted key: value}``, in a stable order; ``[{}]`` when empty."""
        if not self.axes:
            return [{}]
        keys = [k for k, _ in self.axes]
        return [
            dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in self.axes))
        ]

    def merged(self, top: Matrix | None) -> Matrix:
        """``top``'s axes replace same-named axes of this one (``--matrix`` over a batch file's section)."""
        if top is None:
            return self
        mine = dict(self.axes)
        mine.update(dict(top.axes))
        order = [k for k, _ in self.axes] + [k for k, _ in top.axes if k not in dict(self.axes)]
        return Matrix(tuple((k, mine[k]) for k in order))


def _axis(values: Any, where: str) -> tuple[Any, ...]:
    if isinstance(values, list | tuple):
        if not values:
            raise ConfigError(f"{where}: an axis needs at least one value")
        return tuple(values)
    if isinstance(values, Mapping):
        raise ConfigError(f"{where}: expected a list of values, got a mapping")
    return (values,)


def parse_matrix(data: Any, source: str, base: Path | None = None) -> Matrix:
    """A matrix from its YAML data; unknown keys are errors (a typo must not shrink the product silently).

    ``base``: the folder of the file the matrix is in. A file path among its ``set:`` values
    (``robot.urdf``, ...) is relative to it, as a scenario file's are to that file, and is made absolute
    here: kept as typed, it was looked up in the working folder, and the run folder's scenario.yaml (and the
    run's identity) named a file that ``igps run`` of it could not find.
    """
    if data is None:
        return Matrix()
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: matrix: expected a mapping of axes, got {type(data).__name__}")
    unknown = [k for k in data if k not in MATRIX_KEYS]
    if unknown:
        raise ConfigError(
            f"{source}: matrix: unknown key(s) {', '.join(map(str, unknown))} (use strategy, seed, "
            f"or set: {{dotted.key: [values]}})"
        )
    axes: list[tuple[str, tuple[Any, ...]]] = []
    for key in ("strategy", "seed"):
        if key in data:
            axes.append((key, _axis(data[key], f"{source}: matrix.{key}")))
    sets = data.get("set") or {}
    if not isinstance(sets, Mapping):
        raise ConfigError(f"{source}: matrix.set: expected a mapping of dotted keys to lists")
    for key, values in sets.items():
        key = str(key)
        if not key or not all(key.split(".")):
            raise ConfigError(f"{source}: matrix.set: '{key}': empty key in dotted path")
        if key in dict(axes):
            raise ConfigError(f"{source}: matrix.set.{key}: given twice")
        values = _axis(values, f"{source}: matrix.set.{key}")
        if base is not None:
            values = tuple(C.override_paths({key: v}, base)[key] for v in values)
        axes.append((key, values))
    # Its size is checked with the scenarios it multiplies (plan_batch), before any point is made.
    return Matrix(tuple(axes))


def load_matrix(path: Path) -> Matrix:
    """A ``--matrix FILE``: the axes at the top level, or under a ``matrix:`` key."""
    data = C.read_yaml(Path(path))
    if set(data) == {"matrix"}:
        data = data["matrix"]
    return parse_matrix(data, str(path), resolved(path).parent)


# --------------------------------------------------------------------------------------------- plan
@dataclass(frozen=True)
class PlannedRun:
    """One run of the batch, validated, with its identity and the names reports show."""

    id: str
    source: str  # the scenario file, as the reports name it (relative to the working folder when inside)
    label: str  # strategy, seed and the matrix point: unique within its source
    name: str
    strategy: str
    seed: int
    overrides: dict[str, Any]  # the matrix point
    scenario: dict[str, Any]  # the data handed to the worker (validated here, again there)
    #: every file the run is made from, resolved: the batch files that listed it, the scenario file and its
    #: ``extends`` bases, the URDFs and poses file it names; a report must not overwrite any of them
    inputs: tuple[Path, ...] = ()

    @property
    def where(self) -> str:
        """The run as its errors name it (``Job.source``): ``configs/x.yaml [joint_traj s3]``."""
        return f"{self.source} [{self.label}]"


def _display(path: Path) -> str:
    try:
        return str(resolved(path).relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(resolved(path))


def _fmt_value(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v, separators=(",", ":"))


def run_label(strategy: str, seed: int, point: Mapping[str, Any]) -> str:
    """``joint_traj s2 sensors.igps.rate_hz=20``: stable, readable, unique per matrix point."""
    extra = [f"{k}={_fmt_value(v)}" for k, v in point.items() if k not in ("strategy", "seed")]
    return " ".join([strategy, f"s{seed}", *extra])


def run_identity(cfg: C.ScenarioConfig) -> str:
    """A stable hash of the resolved scenario: same scenario, same id, in any process and invocation.

    The output folder is left out (it changes where, not what); everything else counts, defaults included,
    so a changed default or bound is a new run.
    """
    data = C.to_dict(cfg)
    data.get("output", {}).pop("dir", None)
    text = json.dumps({"format": RESULT_FORMAT, "scenario": data}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _is_batch_file(data: Mapping[str, Any]) -> bool:
    return "scenarios" in data


def _has_glob(text: str) -> bool:
    return any(c in text for c in "*?[")


def _folder_files(folder: Path) -> list[Path]:
    out = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        out += [
            Path(root) / f for f in sorted(files) if f.endswith(SCENARIO_SUFFIXES) and not f.startswith(".")
        ]
    return out


def expand_paths(
    paths: Iterable[str | Path],
    problems: list[str],
    base: Path | None = None,
    _depth: int = 0,
    listed_in: Path | None = None,
) -> list[tuple[Path, Matrix | None, tuple[Path, ...]]]:
    """Scenario files named by ``paths``, each with its batch file's matrix and the batch files above it.

    The matrix is None and the batch files are empty for a file named directly; the batch files are listed
    outermost first (a report must not overwrite them).

    Files are taken as given; folders are searched recursively for ``*.yaml``/``*.yml`` (hidden entries
    skipped, sorted); globs (``configs/**/*.yaml``) are expanded here too, for shells and CI files that do
    not. A YAML file with a ``scenarios:`` key is a batch file: its ``scenarios`` (paths relative to it)
    are expanded the same way, with its ``matrix:``. Problems are appended to ``problems``, not raised; a
    path a batch file lists (``listed_in``) is named with that file.
    """
    out: list[tuple[Path, Matrix | None, tuple[Path, ...]]] = []
    named: set[Path] = set()  # files named one by one (not found in a folder or by a pattern)
    for item in paths:
        text = str(item)
        given = f"{listed_in}: scenarios: {text}" if listed_in is not None else text
        p = Path(text) if base is None or Path(text).is_absolute() else base / text
        if _has_glob(text):
            matches = sorted(Path(m) for m in glob.glob(str(p), recursive=True))
            files = [m for m in matches if m.is_file() and m.suffix in SCENARIO_SUFFIXES]
            if not files:
                problems.append(f"{given}: no scenario file matches this pattern")
            candidates = files
        elif p.is_dir():
            candidates = _folder_files(p)
            if not candidates:
                problems.append(f"{given}: no *.yaml scenario files in this folder")
        elif p.is_file():
            candidates = [p]
            named.add(p)
        else:
            problems.append(f"{given}: no such file or folder")
            continue
        for f in candidates:
            try:
                data = C.read_yaml(f)
            except ConfigError as e:
                problems.append(str(e))
                out.append((f, None, ()))  # keeps its place; it is invalid and reported once
                continue
            if C.is_kf_test_data(data):
                # The thesis's filter tests share configs/ with the scenarios: a folder's are skipped.
                if f in named:
                    problems.append(f"{f}: a kf-test file (kind: kf_test): run it with `igps kf-test {f}`")
                continue
            if not _is_batch_file(data):
                if "matrix" in data:  # no scenario has a matrix: a batch file whose list is missing
                    problems.append(f"{f}: a batch file (it has matrix:) with no scenarios: list what to run")
                    continue
                out.append((f, None, ()))
                continue
            unknown = [k for k in data if k not in BATCH_KEYS]
            if unknown:
                problems.append(f"{f}: batch file: unknown key(s) {', '.join(map(str, unknown))}")
                continue
            if _depth >= 5:
                problems.append(f"{f}: batch files nested more than 5 levels (a cycle?)")
                continue
            listed = data["scenarios"]
            if isinstance(listed, str):
                listed = [listed]
            if not isinstance(listed, list) or not listed or not all(isinstance(s, str) for s in listed):
                problems.append(f"{f}: scenarios: expected a non-empty list of files, folders or globs")
                continue
            try:
                sub_matrix = parse_matrix(data.get("matrix"), str(f), resolved(f).parent)
            except ConfigError as e:
                problems.append(str(e))
                continue
            for sub, m, via in expand_paths(listed, problems, resolved(f).parent, _depth + 1, listed_in=f):
                out.append((sub, sub_matrix.merged(m) if m is not None else sub_matrix, (f, *via)))
    return out


def _run_inputs(
    via: Sequence[Path], layers: Sequence[tuple[str, Any]], cfg: C.ScenarioConfig
) -> tuple[Path, ...]:
    """The files one run is read from (``PlannedRun.inputs``), resolved so that reports compare by path."""
    named = [cfg.robot.urdf, cfg.robot.controller_urdf, cfg.trajectory.poses_file]
    files = [*via, *(Path(name) for name, _ in layers), *(p for p in named if p is not None)]
    return tuple(dict.fromkeys(resolved(p) for p in files))


def plan_batch(
    paths: Sequence[str | Path],
    *,
    matrix: Matrix | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> list[PlannedRun]:
    """Expand and validate every run; nothing runs and no folder is made here.

    Args:
        paths: scenario files, folders (recursive), globs or batch files.
        matrix: axes applied to every scenario (a batch file's own matrix is merged under it).
        overrides: ``--set`` values applied to every run, before the matrix point.

    Returns:
        The runs in a stable order (paths as given, folders sorted, matrix points in product order).
        A run whose resolved scenario equals an earlier one (the same file reached twice) is kept once.

    Raises:
        InvalidBatch: every problem found, one message each (files, keys, values, matrix points).
    """
    if not paths:
        raise InvalidBatch(["no scenario paths given"], 0)
    problems: list[str] = []
    files = expand_paths(paths, problems)
    # Before any point is made or validated: a matrix of 1e8 points would fill the memory, and a count
    # found while validating would come after 10 000 validations.
    # a file reached twice with the same matrix is planned once (its runs have the same identities)
    sizes = {(resolved(f), repr(mx := (m or Matrix()).merged(matrix))): mx.size for f, m, _ in files}
    preflight.check_run_count(
        sum(sizes.values()),
        f"{', '.join(map(str, paths))}: the scenarios x matrix points give up to",
        "fewer scenarios or matrix values (or several batches)",
        lambda: _first_run_s(files, matrix, overrides),
    )
    runs: list[PlannedRun] = []
    seen: set[str] = set()
    n_expanded = 0
    for f, file_matrix, via in files:
        source = _display(f)
        try:
            layers = C.read_scenario_layers(f)
            data = C.merge_layers(layers)
        except ConfigError as e:
            if str(e) not in problems:
                problems.append(str(e))
            continue
        m = (file_matrix or Matrix()).merged(matrix)
        points = m.points()
        for point in points:
            n_expanded += 1
            # a matrix point is named even when it is the only one: its values are not the file's
            where = (
                source
                if not point
                else f"{source} [{', '.join(f'{k}={_fmt_value(v)}' for k, v in point.items())}]"
            )
            try:
                given = {**(overrides or {}), **point}
                merged = C.apply_overrides(data, given)
                # --set and matrix values are the command line's: blamed on the run, as its own file's
                named = [(where, C.apply_overrides({}, given))] if given else []
                blamed = [*named, (where, layers[0][1]), *layers[1:]]
                cfg = C.validate_dict(merged, where, blamed)
                C.check_files(cfg, where, blamed)
                preflight.check_scenario(cfg, where, blamed)
            except ConfigError as e:
                problems.append(str(e))
                continue
            rid = run_identity(cfg)
            if rid in seen:
                continue
            seen.add(rid)
            runs.append(
                PlannedRun(
                    id=rid,
                    source=source,
                    label=run_label(cfg.strategy, cfg.seed, point),
                    name=cfg.name,
                    strategy=cfg.strategy,
                    seed=cfg.seed,
                    overrides=dict(point),
                    scenario=merged,
                    inputs=_run_inputs(via, layers, cfg),
                )
            )
    if problems:
        raise InvalidBatch(problems, n_expanded)
    if not runs:
        raise InvalidBatch(["no runs: the paths name no scenario"], n_expanded)
    return runs


def _first_run_s(
    files: Sequence[tuple[Path, Matrix | None, tuple[Path, ...]]],
    matrix: Matrix | None,
    overrides: Mapping[str, Any] | None,
) -> float | None:
    """The estimated wall time of the batch's first run (``preflight.run_wall_s``), for a refusal's message.

    None when the first scenario or its first matrix point is invalid: the count is refused all the same.
    """
    if not files:
        return None
    f, file_matrix, _ = files[0]
    point = (file_matrix or Matrix()).merged(matrix)
    first = dict(zip((k for k, _ in point.axes), (v[0] for _, v in point.axes), strict=True))
    try:
        data = C.apply_overrides(C.merge_layers(C.read_scenario_layers(f)), {**(overrides or {}), **first})
        return preflight.estimate_run_s(C.validate_dict(data, str(f)), str(f))
    except ConfigError:
        return None


# ---------------------------------------------------------------------------------------------- run
@dataclass(frozen=True)
class RunRecord:
    """One run's outcome, as stored in ``results/<id>.json`` and listed in ``batch.json``."""

    run: PlannedRun
    status: Status
    summary: Summary | None
    error: str | None
    run_dir: str | None
    wall_s: float
    finished_at: str
    reused: bool = False  # taken from the output folder by --resume, not computed by this invocation
    lost: bool = False  # did not finish for a reason outside the scenario (worker died): resume reruns it

    @property
    def expectations(self) -> list[Expectation]:
        """Each checked bound; empty without ``expect:``."""
        return list(self.summary.expectations or ()) if self.summary else []

    @property
    def failed_expectations(self) -> list[Expectation]:
        """The bounds that did not hold."""
        return [e for e in self.expectations if not e.ok]


@dataclass(frozen=True)
class BatchResult:
    """Everything ``igps batch`` prints and writes; records are in plan order."""

    out_dir: Path
    records: tuple[RunRecord, ...]
    computed: int
    reused: int
    wall_s: float
    started_at: str
    #: the stored results ``--resume`` did not trust and ran again, each naming its file
    warnings: tuple[str, ...] = ()

    @property
    def passed(self) -> int:
        """Runs that finished with every expectation holding (or none to check)."""
        return sum(r.status == "passed" for r in self.records)

    @property
    def failed(self) -> int:
        """Runs that finished with at least one failed expectation."""
        return sum(r.status == "failed" for r in self.records)

    @property
    def errors(self) -> int:
        """Runs that raised (planning, simulation, a dead worker) and have no metrics."""
        return sum(r.status == "error" for r in self.records)

    @property
    def exit_code(self) -> int:
        """0 when every run passed, 1 when an expectation failed or a run raised, 3 when a run hit a bug.

        (2 is ``InvalidBatch``.) A bug is what ``run_job_guarded`` reports as an internal error.
        """
        if any(is_bug(r.error) for r in self.records):
            return 3
        return 0 if self.failed == 0 and self.errors == 0 else 1

    @property
    def runs_s(self) -> float:
        """Each run's own wall time, summed (a reused run's from when it ran).

        Not how long the batch took (``wall_s``): runs in parallel add up to more, reused ones to less.
        """
        return sum(r.wall_s for r in self.records)


def time_text(result: BatchResult) -> str:
    """The batch's two times, each said for what it is: the reports gave one each, unlabelled."""
    return f"{result.wall_s:.1f} s wall time; the runs' own times add up to {result.runs_s:.1f} s"


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _status(result: JobResult) -> Status:
    if result.summary is None:
        return "error"
    return "failed" if result.summary.expectations_failed else "passed"


def _record_to_dict(rec: RunRecord) -> dict:
    r = rec.run
    return {
        "format": RESULT_FORMAT,
        "id": r.id,
        "source": r.source,
        "label": r.label,
        "name": r.name,
        "strategy": r.strategy,
        "seed": r.seed,
        "overrides": r.overrides,
        "status": rec.status,
        "error": rec.error,
        "lost": rec.lost,
        "run_dir": rec.run_dir,
        "wall_s": rec.wall_s,
        "finished_at": rec.finished_at,
        "summary": rec.summary.to_dict() if rec.summary else None,
    }


def _load_record(path: Path, run: PlannedRun, warnings: list[str] | None = None) -> RunRecord | None:
    """A stored result for ``run``, or None when absent, unreadable, of another run, or lost.

    A file that is this run's but not a valid result (edited by hand: ``metrics: null`` for a run that
    passed, a string metric, a negative distance) is run again, with a line in ``warnings`` naming it.
    """
    if not path.is_file():
        return None
    try:
        data = read_json(path)
    except (OSError, ValueError) as e:
        if warnings is not None:
            warnings.append(cache_warning(path, e))
        return None
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT or data.get("id") != run.id:
        return None  # another version's or another run's: not this run's result, nothing to warn about
    if data.get("lost") or data.get("status") not in ("passed", "failed", "error"):
        return None
    try:
        return _checked_record(data, run)
    except CacheProblem as e:
        if warnings is not None:
            warnings.append(cache_warning(path, e))
        return None


def _checked_record(data: dict, run: PlannedRun) -> RunRecord:
    """The record of a stored result whose format and id are this run's; CacheProblem if it is not valid."""
    status = data["status"]
    # a run that finished (passed or failed) has its metrics; one that raised has no summary to reuse
    summary = (
        cached_summary(data["summary"], need_metrics=status != "error")
        if data.get("summary") is not None
        else None
    )
    if status != "error" and summary is None:
        raise CacheProblem(f"status {status} without a summary")
    error = data.get("error")
    if (error is not None and not isinstance(error, str)) or (status == "error" and not error):
        raise CacheProblem(f"error is {error!r}, not a message")
    wall_s = data.get("wall_s") or 0.0
    if isinstance(wall_s, bool) or not isinstance(wall_s, int | float) or not math.isfinite(wall_s):
        raise CacheProblem(f"wall_s is {wall_s!r}, not a number")
    run_dir = data.get("run_dir")
    if run_dir is not None and not isinstance(run_dir, str):
        raise CacheProblem(f"run_dir is {run_dir!r}, not a path")
    return RunRecord(
        run=run,
        status=status,
        summary=summary,
        error=error,
        run_dir=run_dir,
        wall_s=float(wall_s),
        finished_at=str(data.get("finished_at", "")),
        reused=True,
    )


def batch_to_dict(
    plan: Sequence[PlannedRun],
    records: Mapping[str, RunRecord],
    *,
    out_dir: Path,
    started_at: str,
    finished: bool,
    computed: int,
    reused: int,
    wall_s: float,
) -> dict:
    """``batch.json``: every planned run with its status (``pending`` until done), counts and timings."""
    runs = []
    for p in plan:
        rec = records.get(p.id)
        entry: dict[str, Any] = {
            "id": p.id,
            "source": p.source,
            "label": p.label,
            "name": p.name,
            "strategy": p.strategy,
            "seed": p.seed,
            "overrides": p.overrides,
            "status": rec.status if rec else "pending",
            "result_file": f"results/{p.id}.json",
        }
        if rec is not None:
            metrics = rec.summary.metrics if rec.summary else None
            expectations = rec.summary.expectations if rec.summary else None
            entry.update(
                reused=rec.reused,
                lost=rec.lost,
                wall_s=rec.wall_s,
                finished_at=rec.finished_at,
                run_dir=rec.run_dir,
                metrics=metrics.to_dict() if metrics else None,
                expectations=[e.to_dict() for e in expectations] if expectations is not None else None,
                error=rec.error,
            )
        runs.append(entry)
    statuses = [e["status"] for e in runs]
    return {
        "format": BATCH_FORMAT,
        "out_dir": str(out_dir),
        "started_at": started_at,
        "updated_at": _now(),
        "finished": finished,
        "wall_s": wall_s,
        "host": platform.node(),
        "counts": {
            "runs": len(runs),
            "passed": statuses.count("passed"),
            "failed": statuses.count("failed"),
            "errors": statuses.count("error"),
            "pending": statuses.count("pending"),
            "computed": computed,
            "reused": reused,
        },
        "runs": runs,
    }


def result_to_dict(result: BatchResult) -> dict:
    """The finished batch as ``batch.json`` has it (for ``--json``)."""
    return batch_to_dict(
        [r.run for r in result.records],
        {r.run.id: r for r in result.records},
        out_dir=result.out_dir,
        started_at=result.started_at,
        finished=True,
        computed=result.computed,
        reused=result.reused,
        wall_s=result.wall_s,
    )


@contextlib.contextmanager
def _lock(out_dir: Path):
    """One batch at a time per output folder: two would overwrite each other's batch.json."""
    import fcntl

    path = out_dir / ".batch.lock"
    while True:
        try:
            fh = open(path, "w")  # noqa: SIM115 - held for the whole batch
        except OSError as e:
            raise OutputError(f"{out_dir}: cannot write ({e.strerror})") from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise OutputError(f"{out_dir}: another igps batch is writing to this folder") from None
        # The holder removes the file when it ends; a lock taken on a file removed meanwhile is no lock.
        try:
            if os.stat(path).st_ino == os.fstat(fh.fileno()).st_ino:
                break
        except FileNotFoundError:
            pass
        fh.close()
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            path.unlink()  # removed while still held, so no other batch can take the old file meanwhile
        fh.close()


def run_batch(
    plan: Sequence[PlannedRun],
    *,
    out_dir: Path,
    jobs: int | None = None,
    execute: Execute | None = None,
    resume: bool = False,
    on_result: Callable[[RunRecord], None] | None = None,
) -> BatchResult:
    """Run a validated plan; results are on disk as each run finishes.

    Args:
        plan: from ``plan_batch``.
        out_dir: the batch folder: ``batch.json``, ``results/<id>.json`` and one run folder per run.
        jobs: parallel runs (default all cores); passed to ``execute``.
        execute: where runs execute (default ``make_executor("local")``, a local process pool).
        resume: take every run whose result is already in ``out_dir/results`` instead of running it again
            (lost runs, whose worker died, are run again).
        on_result: called with each record as it is known (stored ones first), e.g. to advance a progress bar.

    Returns:
        The records in plan order, with how many were computed and how many reused.

    Raises:
        OutputError: the folder cannot be written, or another batch holds it.
    """
    t0 = time.perf_counter()
    started = _now()
    out_dir = Path(out_dir)
    results_dir = out_dir / "results"
    with folder_removed_on_refusal(results_dir):  # a refused --out is not left behind, empty
        check_free_space(results_dir)
    execute = execute or make_executor("local")
    by_id = {p.id: p for p in plan}
    records: dict[str, RunRecord] = {}
    computed = reused = 0
    warnings: list[str] = []

    def save_batch(finished: bool) -> None:
        data = batch_to_dict(
            plan,
            records,
            out_dir=out_dir,
            started_at=started,
            finished=finished,
            computed=computed,
            reused=reused,
            wall_s=time.perf_counter() - t0,
        )
        write_json(out_dir / "batch.json", data)

    with _lock(out_dir):
        if not resume:
            # A fresh batch: results of an earlier one in this folder must not sit beside the new ones.
            for stale in results_dir.glob("*.json"):
                with contextlib.suppress(OSError):
                    stale.unlink()
        if resume:
            for p in plan:
                rec = _load_record(results_dir / f"{p.id}.json", p, warnings)
                if rec is not None:
                    records[p.id] = rec
                    reused += 1
                    if on_result is not None:
                        on_result(rec)
        todo = [Job(p.id, p.scenario, str(out_dir), source=p.where) for p in plan if p.id not in records]
        save_batch(finished=not todo)
        finished = False
        try:
            if todo:
                for res in execute(todo, jobs or default_jobs()):
                    p = by_id[res.key]
                    rec = RunRecord(
                        run=p,
                        status=_status(res),
                        summary=res.summary,
                        error=res.error,
                        run_dir=res.run_dir,
                        wall_s=res.wall_s,
                        finished_at=_now(),
                        lost=res.lost,
                    )
                    records[p.id] = rec
                    computed += 1
                    write_json(results_dir / f"{p.id}.json", _record_to_dict(rec))
                    save_batch(finished=False)
                    if on_result is not None:
                        on_result(rec)
            finished = True
        finally:
            save_batch(finished=finished and len(records) == len(plan))
    missing = [p for p in plan if p.id not in records]
    if missing:  # an executor that returned fewer results than jobs: report, never drop silently
        now = _now()
        for p in missing:
            records[p.id] = RunRecord(
                p, "error", None, "no result came back from the executor", None, 0.0, now
            )
    return BatchResult(
        out_dir=out_dir,
        records=tuple(records[p.id] for p in plan),
        computed=computed,
        reused=reused,
        wall_s=time.perf_counter() - t0,
        started_at=started,
        warnings=tuple(warnings),
    )


def batch(
    paths: Sequence[str | Path],
    *,
    out_dir: Path,
    matrix: Matrix | None = None,
    overrides: Mapping[str, Any] | None = None,
    jobs: int | None = None,
    execute: Execute | None = None,
    resume: bool = False,
    on_result: Callable[[RunRecord], None] | None = None,
) -> BatchResult:
    """``plan_batch`` then ``run_batch``: the whole of ``igps batch`` without the rendering."""
    plan = plan_batch(paths, matrix=matrix, overrides=overrides)
    return run_batch(plan, out_dir=out_dir, jobs=jobs, execute=execute, resume=resume, on_result=on_result)


# ------------------------------------------------------------------------------------------ reports
@dataclass(frozen=True)
class TableRow:
    """One row of the batch table, formatted once for the terminal and the Markdown summary."""

    scenario: str
    label: str
    strategy: str
    seed: str
    overrides: str
    path_rms_mm: str
    path_max_mm: str
    expectations: str
    wall_s: str
    status: Status
    reused: bool = False
    detail: list[str] = field(default_factory=list)  # failed expectations or the error, one line each


def table_rows(result: BatchResult) -> list[TableRow]:
    """The table both the CLI and ``markdown_summary`` show, in plan order."""
    rows = []
    for rec in result.records:
        m = rec.summary.metrics if rec.summary else None
        exp = rec.expectations
        if rec.status == "error":
            # The row names the run already (file and label): its error's own naming of it is not repeated.
            exp_text, detail = "error", [first_line(rec.error).removeprefix(f"{rec.run.where}: ")]
        elif not exp:
            exp_text, detail = "-", []
        else:
            bad = sum(not e.ok for e in exp)
            exp_text = f"pass {len(exp)}/{len(exp)}" if not bad else f"FAIL {bad} of {len(exp)}"
            detail = [e.message for e in exp if not e.ok]
        rows.append(
            TableRow(
                scenario=rec.run.source,
                label=rec.run.label,
                strategy=rec.run.strategy,
                seed=str(rec.run.seed),
                overrides=" ".join(
                    f"{k}={_fmt_value(v)}"
                    for k, v in rec.run.overrides.items()
                    if k not in ("strategy", "seed")
                ),
                path_rms_mm=f"{m.path_rms_mm:.3f}" if m else "-",
                path_max_mm=f"{m.path_max_mm:.3f}" if m else "-",
                expectations=exp_text,
                wall_s=f"{rec.wall_s:.1f}",
                status=rec.status,
                reused=rec.reused,
                detail=detail,
            )
        )
    return rows


def _bound_text(bound: Mapping[str, Any]) -> str:
    parts = [f"{op} {bound[k]:g}" for k, op in (("min", ">="), ("max", "<=")) if bound.get(k) is not None]
    return " and ".join(parts) or "none"


def junit_xml(result: BatchResult, suite_name: str = "igps batch") -> str:
    """A JUnit XML report: one testcase per run, classname = scenario file, name = strategy, seed, overrides.

    A failed expectation is a ``<failure>`` (message: the failed bounds; text: each metric's measured value
    and bound); a run that raised is an ``<error>`` with its message. Read by GitHub Actions test reporters,
    GitLab's ``artifacts:reports:junit`` and Jenkins' junit step.
    """
    attrs = {
        "name": suite_name,
        "tests": str(len(result.records)),
        "failures": str(result.failed),
        "errors": str(result.errors),
        "skipped": "0",
        # how long the suite took, as the Markdown summary says: the runs' times summed exceed it when
        # they ran in parallel, and that sum is the property below and each testcase's time
        "time": f"{result.wall_s:.3f}",
    }
    root = ET.Element("testsuites", attrs)
    suite = ET.SubElement(
        root,
        "testsuite",
        {
            **attrs,
            "timestamp": result.started_at.split("+")[0],
            "hostname": platform.node() or "localhost",
        },
    )
    props = ET.SubElement(suite, "properties")
    for k, v in (
        ("out_dir", str(result.out_dir)),
        ("computed", str(result.computed)),
        ("reused", str(result.reused)),
        ("wall_time_s", f"{result.wall_s:.3f}"),
        ("runs_time_summed_s", f"{result.runs_s:.3f}"),
    ):
        ET.SubElement(props, "property", {"name": k, "value": v})
    for rec in result.records:
        case = ET.SubElement(
            suite,
            "testcase",
            {"classname": rec.run.source, "name": rec.run.label, "time": f"{rec.wall_s:.3f}"},
        )
        if rec.status == "error":
            err = ET.SubElement(
                case,
                "error",
                {"message": first_line(rec.error), "type": "WorkerLost" if rec.lost else "RunError"},
            )
            err.text = rec.error or ""
        elif rec.status == "failed":
            failed = rec.failed_expectations
            fail = ET.SubElement(
                case,
                "failure",
                {"message": "; ".join(e.message for e in failed), "type": "ExpectationFailed"},
            )
            fail.text = "\n".join(
                f"{e.metric}: measured {e.value!r}, bound {_bound_text(e.bound)}" for e in failed
            )
        lines = [
            f"{e.metric} = {e.value!r} ({_bound_text(e.bound)}): {'ok' if e.ok else 'FAILED'}"
            for e in rec.expectations
        ]
        m = rec.summary.metrics if rec.summary else None
        if m:
            lines.insert(0, f"path_rms_mm = {m.path_rms_mm!r}, path_max_mm = {m.path_max_mm!r}")
        if rec.run_dir:
            lines.append(f"run folder: {rec.run_dir}")
        if rec.reused:
            lines.append("result reused from the output folder (--resume)")
        if lines:
            ET.SubElement(case, "system-out").text = "\n".join(lines)
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_summary(result: BatchResult, title: str = "igps batch") -> str:
    """A GitHub-flavoured Markdown summary (for ``$GITHUB_STEP_SUMMARY``): totals, the table, the failures."""
    icon = {"passed": "✅", "failed": "❌", "error": "💥"}
    head = (
        f"## {title}: {'✅ all passed' if result.exit_code == 0 else '❌ failures'}\n\n"
        f"{runs_text(len(result.records))}: {result.passed} passed, {result.failed} failed, "
        f"{result.errors} errors ({result.computed} computed, {result.reused} reused; "
        f"{time_text(result)})\n"
    )
    cols = [
        "",
        "scenario",
        "strategy",
        "seed",
        "overrides",
        "path RMS (mm)",
        "path max (mm)",
        "expectations",
        "wall (s)",
    ]
    lines = [
        head,
        "| " + " | ".join(cols) + " |",
        "|" + "|".join([":-:", "---", "---", "--:", "---", "--:", "--:", "---", "--:"]) + "|",
    ]
    rows = table_rows(result)
    for r in rows:
        cells = [
            icon[r.status],
            f"`{r.scenario}`",
            r.strategy,
            r.seed,
            r.overrides,
            r.path_rms_mm,
            r.path_max_mm,
            r.expectations + (" (reused)" if r.reused else ""),
            r.wall_s,
        ]
        lines.append("| " + " | ".join(_md_cell(c) for c in cells) + " |")
    problems = [r for r in rows if r.detail]
    if problems:
        lines += ["", "### Failures", ""]
        for r in problems:
            for d in r.detail:
                lines.append(f"- {icon[r.status]} `{r.scenario}` [{r.label}]: {_md_cell(d)}")
    return "\n".join(lines) + "\n"


def write_report(path: Path, text: str) -> None:
    """Write a report file (JUnit, Markdown), making its folder; an ``OutputError`` names the file."""
    path = Path(path)
    ensure_folder(path.parent)
    write_text(path, text)


#: what the batch itself writes at the top of its folder; every subfolder (``results/``, the run folders)
#: is its own too
BATCH_RECORDS = ("batch.json", ".batch.lock", "results")


def _file_id(path: Path) -> tuple[int, int] | None:
    """Device and inode of an existing file (a hard link or another spelling is the same file), else None."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


def _reports(junit: Path | None, markdown: Path | None) -> list[tuple[str, Path]]:
    """The reports asked for, each with the option that named it (messages name the option)."""
    given = (("--junit", junit), ("--markdown", markdown))
    return [(option, Path(p)) for option, p in given if p is not None]


def check_reports(
    plan: Sequence[PlannedRun],
    *,
    out_dir: Path,
    matrix_file: Path | None = None,
    junit: Path | None = None,
    markdown: Path | None = None,
) -> None:
    """Refuse, before any run, a report that would overwrite something or could not be written at the end.

    A report is written after every run, atomically replacing whatever is at its path: a scenario, the
    batch's own ``batch.json``, or the other report would be lost without a word. So each report must not
    be one of the batch's inputs (``PlannedRun.inputs``, the ``--matrix`` file), nor the batch folder, one
    of its ancestors or one of its records (``BATCH_RECORDS``, anything in a subfolder: ``results/`` and the
    run folders); ``OUT/report.xml`` is fine. The two reports need two paths. Last, each report's folder is
    made and written to (``prepare_output_file``), so ``/proc/x/j.xml`` is refused now, not after the runs.

    Raises:
        OutputError: naming the option (``--junit``, ``--markdown``) and the path.
    """
    out = resolved(out_dir)
    inputs = {p for run in plan for p in run.inputs}
    if matrix_file is not None:
        inputs.add(resolved(matrix_file))
    input_ids = {i for i in map(_file_id, inputs) if i is not None}
    taken: list[tuple[str, Path, tuple[int, int] | None]] = []
    for option, path in _reports(junit, markdown):
        where = f"{option} {path}"
        if str(path) in ("", "."):
            raise OutputError(f"{option}: empty path")
        target = resolved(path)
        fid = _file_id(target)
        if target in inputs or (fid is not None and fid in input_ids):
            raise OutputError(f"{where}: is a file the batch reads; the report would overwrite it")
        if target == out or out.is_relative_to(target):
            raise OutputError(f"{where}: is the batch folder --out {out_dir} or a folder above it")
        if target.is_relative_to(out):
            inside = target.relative_to(out).parts
            if len(inside) > 1 or inside[0] in BATCH_RECORDS:
                raise OutputError(
                    f"{where}: is one of the batch's own records in --out {out_dir} (batch.json, results/, "
                    f"the run folders); put the report beside them, e.g. {Path(out_dir) / 'report.xml'}"
                )
        for other, other_target, other_id in taken:
            if target == other_target or (fid is not None and fid == other_id):
                raise OutputError(f"{where}: the same file as {other}; give each report its own file")
        prepare_output_file(path, option)
        taken.append((option, target, fid))


def write_reports(result: BatchResult, *, junit: Path | None = None, markdown: Path | None = None) -> None:
    """The CI reports a batch was asked for: JUnit XML and a Markdown summary (each only when given).

    Checked before the runs (``check_reports``), a write can still fail (a disk that filled meanwhile): each
    report is tried, and one ``OutputError`` names the option of every one that failed and says the
    batch's records are kept.
    """
    failed = []
    for option, path in _reports(junit, markdown):
        text = junit_xml(result) if option == "--junit" else markdown_summary(result)
        try:
            write_report(path, text)
        except OutputError as e:
            failed.append(f"{option} {path}: {e}")
    if failed:
        kept = f"the batch's results are kept in {result.out_dir} (batch.json, results/)"
        raise OutputError("; ".join([*failed, kept]))
