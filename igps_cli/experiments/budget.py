"""``igps budget``: where the residual error comes from, source by source.

Every error source the model has is registered here once, with the settings that switch it off. For a
scenario and strategy, each *active* source (one whose switch changes the resolved scenario) is run twice
besides the full scenario: with only that source removed, and with only that source present (every other
one off). One more run has every source removed: the controller's own floor on that path. All runs share
the seed, so every sensor and fault stream draws the same numbers (common random numbers): differences
between runs are the sources, not noise.

Contributions do not add: the sources interact (the filter's lag matters only when something moves the
arm off its path). The table shows the root-sum-square of the "alone" residuals beside the full one.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from igps_cli import config as C
from igps_cli.errors import ConfigError, IgpsError
from igps_cli.experiments.executors import LOCAL, Job, JobResult, error_text, is_bug
from igps_cli.experiments.plot_imports import import_plotting_meanwhile
from igps_cli.experiments.pool_server import default_jobs
from igps_cli.io.run_folder import (
    check_free_space,
    folder_removed_on_refusal,
    read_json,
    save_figure,
    write_json,
)
from igps_cli.summary import Summary

ZERO3 = [0.0, 0.0, 0.0]
ZERO6 = [0.0] * 6


class RunsFailed(IgpsError):
    """Some of the budget's runs failed, so nothing is summarised: one line per failed run.

    ``bug``: one of them hit a bug (in igps or a plug-in strategy), which the CLI tells by exit 3 as
    ``batch`` does; its line is the bug's first line, which names where its traceback was saved
    (``runs/<key>.traceback.txt``: a budget's run has no run folder).
    """

    def __init__(self, lines: list[str], bug: bool) -> None:
        super().__init__("budget: some runs failed, nothing summarised:\n" + "\n".join(lines))
        self.bug = bug


@dataclass(frozen=True)
class ErrorSource:
    """One source of error and the dotted settings that switch it off."""

    name: str
    what: str
    off: Mapping[str, Any]
    #: only these strategies are affected (None: every strategy)
    strategies: tuple[str, ...] | None = None

    def active(self, cfg: C.ScenarioConfig) -> bool:
        """Whether the scenario has it: switching it off changes the resolved scenario."""
        if self.strategies is not None and cfg.strategy not in self.strategies:
            return False
        return C.to_dict(_variant(cfg, self.off, self.name)) != C.to_dict(cfg)


#: Every source the model has. A new error in the model gets its line here, or the floor stops being one.
SOURCES: tuple[ErrorSource, ...] = (
    ErrorSource(
        "kinematic_errors",
        "joint-origin offsets of the true robot",
        {
            "robot.errors.origin_offset_mm": None,
            "robot.errors.origin_offset_deg": None,
            "robot.errors.origin_sigma_mm": 0.0,
            "robot.errors.origin_sigma_deg": 0.0,
        },
    ),
    ErrorSource(
        "joint_flexibility",
        "the joints' springs (rigid joints when off)",
        {"robot.errors.stiffness_nm_per_rad": None},
    ),
    ErrorSource("payload", "the payload at the tool", {"robot.payload_kg": 0.0}),
    ErrorSource("backlash", "backlash in the joints", {"robot.errors.backlash_rad": ZERO6}),
    ErrorSource(
        "encoder_noise",
        "encoder noise and quantisation",
        {
            "sensors.encoder.noise_rad": 0.0,
            "sensors.encoder.velocity_noise_rad_s": 0.0,
            "sensors.encoder.quantization_rad": 0.0,
        },
    ),
    ErrorSource("encoder_latency", "the encoders' latency", {"sensors.encoder.latency_s": 0.0}),
    ErrorSource(
        "sensor_noise",
        "the external sensor's white noise",
        {
            "sensors.igps.position_noise_mm": 0.0,
            "sensors.igps.orientation_noise_deg": 0.0,
            "sensors.igps.speed_noise_mm_per_m_s": 0.0,
        },
    ),
    ErrorSource(
        "sensor_latency",
        "sampling to arrival, and the IK's time",
        {"sensors.igps.latency_s": 0.0, "sensors.igps.ik_delay_s": 0.0},
    ),
    ErrorSource(
        "sensor_time_sync",
        "the stamp the filter is told (arrival instead of sampling)",
        {"sensors.igps.stamp": "sampled", "sensors.igps.time_sync_error_s": 0.0},
    ),
    ErrorSource(
        "sensor_dynamic_error", "a moving probe's systematic lag", {"sensors.igps.dynamic_lag_s": 0.0}
    ),
    ErrorSource(
        "frame_calibration",
        "the error of the calibrated sensor -> base transform",
        {
            "sensors.igps.calibration_error_mm": ZERO3,
            "sensors.igps.calibration_error_deg": ZERO3,
            "sensors.igps.calibration_sigma_mm": 0.0,
            "sensors.igps.calibration_sigma_deg": 0.0,
        },
    ),
    ErrorSource(
        "tool_offset",
        "the error of the probe -> tool0 offset",
        {
            "sensors.igps.tool_offset_error_mm": ZERO3,
            "sensors.igps.tool_offset_error_deg": ZERO3,
            "sensors.igps.tool_offset_sigma_mm": 0.0,
            "sensors.igps.tool_offset_sigma_deg": 0.0,
        },
    ),
    ErrorSource(
        "dropouts_and_faults",
        "line-of-sight losses, outliers, stuck readings, jitter, IK failures",
        {
            "sensors.igps.dropouts": [],
            "sensors.igps.dropout_rate_hz": 0.0,
            "sensors.igps.faults": {},
        },
    ),
    ErrorSource(
        "driver_delay",
        "joint_traj's correction taking effect late",
        {"joint_traj.delay_s": 0.0},
        ("joint_traj",),
    ),
    ErrorSource(
        "pre_plan_joint_moves",
        "joint moves between pre_plan's targets (MoveIt's PoseMoveInterface), which leave the line",
        {"pre_plan.between_targets": "cartesian"},
        ("pre_plan",),
    ),
)
SOURCE_NAMES = tuple(s.name for s in SOURCES)


def _variant(cfg: C.ScenarioConfig, overrides: Mapping[str, Any], what: str) -> C.ScenarioConfig:
    return C.with_overrides(cfg, dict(overrides), f"{cfg.name} ({what})")


@dataclass(frozen=True)
class Measures:
    """What the budget compares (mm): path RMS and max, as the sensor saw it, the largest target error."""

    path_rms_mm: float
    path_max_mm: float
    sensor_path_rms_mm: float | None = None
    target_error_max_mm: float | None = None

    def to_dict(self) -> dict[str, float | None]:
        """The ``M`` of budget.json."""
        return {
            "path_rms_mm": self.path_rms_mm,
            "path_max_mm": self.path_max_mm,
            "sensor_path_rms_mm": self.sensor_path_rms_mm,
            "target_error_max_mm": self.target_error_max_mm,
        }


@dataclass(frozen=True)
class SourceResult:
    """One source: whether the scenario has it, and the runs without it and with it alone."""

    name: str
    what: str
    active: bool
    removed: Measures | None = None
    alone: Measures | None = None


@dataclass(frozen=True)
class BudgetResult:
    """Everything ``igps budget`` prints and writes."""

    scenario: str
    strategy: str
    seeds: tuple[int, ...]
    full: Measures
    all_removed: Measures
    sources: tuple[SourceResult, ...]
    out_dir: Path
    computed: int
    errors: tuple[str, ...] = field(default_factory=tuple)

    @property
    def rss_alone_mm(self) -> float:
        """Root-sum-square of the "alone" path RMS values of the active sources."""
        return math.sqrt(sum(s.alone.path_rms_mm**2 for s in self.sources if s.alone is not None))

    def to_dict(self) -> dict[str, Any]:
        """budget.json: its contract is what checks rely on; keep its keys."""
        return {
            "scenario": self.scenario,
            "strategy": self.strategy,
            "seeds": list(self.seeds),
            "full": self.full.to_dict(),
            "all_removed": self.all_removed.to_dict(),
            "rss_alone_path_rms_mm": self.rss_alone_mm,
            "sources": [
                {
                    "name": s.name,
                    "what": s.what,
                    "active": s.active,
                    "removed": s.removed.to_dict() if s.removed else None,
                    "alone": s.alone.to_dict() if s.alone else None,
                }
                for s in self.sources
            ],
        }


def pick_sources(names: list[str] | None) -> tuple[ErrorSource, ...]:
    """The sources named (all by default); ConfigError naming an unknown one."""
    if not names:
        return SOURCES
    by_name = {s.name: s for s in SOURCES}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ConfigError(f"--sources: unknown source '{unknown[0]}' (choose from {', '.join(SOURCE_NAMES)})")
    return tuple(by_name[n] for n in dict.fromkeys(names))


def plan(
    cfg: C.ScenarioConfig, sources: tuple[ErrorSource, ...], source: str | None = None
) -> dict[str, C.ScenarioConfig]:
    """Every run of the budget, by key: full, all_removed, removed:<name>, alone:<name>.

    ``source``: the scenario's file, which the refusal names (else the scenario's name).

    Raises:
        ConfigError: none of the sources is active in the scenario.
    """
    all_active = [s for s in SOURCES if s.active(cfg)]
    active = [s for s in sources if s in all_active]
    if not active:
        raise ConfigError(
            f"{source or cfg.name}: none of the sources is active in this scenario, nothing to budget"
        )
    every_off: dict[str, Any] = {}
    for s in all_active:  # the floor: every source off, not only the ones asked about
        every_off.update(s.off)
    runs = {"full": cfg, "all_removed": _variant(cfg, every_off, "every source removed")}
    for s in active:
        runs[f"removed:{s.name}"] = _variant(cfg, s.off, f"without {s.name}")
        others: dict[str, Any] = {}
        for o in all_active:
            if o.name != s.name:
                others.update(o.off)
        runs[f"alone:{s.name}"] = _variant(cfg, others, f"{s.name} alone")
    return runs


def budget_folder(cfg: C.ScenarioConfig, out_dir: Path | None) -> Path:
    """The budget's folder: fixed per scenario and strategy, so a second call resumes the first."""
    return Path(out_dir or cfg.output.dir) / f"budget-{cfg.name}-{cfg.strategy}"


def _file_key(key: str, cfg: C.ScenarioConfig, seed: int) -> str:
    """A result file's name: the run, its seed, and a hash of its scenario (a changed file is rerun)."""
    digest = hashlib.sha256(json.dumps(C.to_dict(cfg), sort_keys=True).encode()).hexdigest()[:12]
    return f"{key.replace(':', '-')}-s{seed}-{digest}"


def _measures(summaries: list[Summary]) -> Measures:
    """Mean over the seeds."""
    m = [s.metrics for s in summaries]

    def mean(values: list[float | None]) -> float | None:
        return None if any(v is None for v in values) else float(np.mean(values))

    return Measures(
        path_rms_mm=float(np.mean([x.path_rms_mm for x in m])),
        path_max_mm=float(np.mean([x.path_max_mm for x in m])),
        sensor_path_rms_mm=mean([x.sensor_path_rms_mm for x in m]),
        target_error_max_mm=mean([x.target_error_max_mm for x in m]),
    )


def run_budget(
    cfg: C.ScenarioConfig,
    *,
    sources: tuple[ErrorSource, ...] = SOURCES,
    n_seeds: int = 1,
    jobs: int | None = None,
    out_dir: Path | None = None,
    execute: Callable[[list[Job], int], Iterator[JobResult]] = LOCAL,
    on_result: Callable[[JobResult], None] | None = None,
    source: str | None = None,
) -> BudgetResult:
    """Run (or resume) the budget of a scenario's strategy; write budget.json and budget.png.

    ``source``: the scenario's file, which the refusal and each run's error name (else the scenario's name).
    """
    runs = plan(cfg, sources, source)
    seeds = tuple(cfg.seed + i for i in range(n_seeds))
    folder = budget_folder(cfg, out_dir)
    with folder_removed_on_refusal(folder / "runs"):  # a refused --out is not left behind, empty
        check_free_space(folder)
    done: dict[str, Summary] = {}
    todo: list[Job] = []
    #: each run's result file per seed, by run key
    files: dict[str, list[str]] = {key: [] for key in runs}
    for key, rcfg in runs.items():
        for seed in seeds:
            scfg = _variant(rcfg, {"seed": seed}, key)
            fkey = _file_key(key, scfg, seed)
            files[key].append(fkey)
            path = folder / "runs" / f"{fkey}.json"
            if path.is_file():
                try:
                    done[fkey] = Summary.from_dict(read_json(path))
                    continue
                except (OSError, ValueError, KeyError, TypeError):
                    pass  # unreadable: run it again
            todo.append(
                Job(
                    fkey,
                    scfg.model_dump(mode="json", exclude_unset=True),
                    None,
                    source=f"{source or cfg.name} ({key})",
                    traceback_file=str(folder / "runs" / f"{fkey}.traceback.txt"),
                )
            )
    errors: list[str] = []
    bug = False
    import_plotting_meanwhile(execute, len(todo), jobs or default_jobs())
    for r in execute(todo, jobs or default_jobs()):
        if r.summary is not None and r.summary.metrics is not None:
            write_json(folder / "runs" / f"{r.key}.json", r.summary.to_dict())
            done[r.key] = r.summary
        else:
            bug = bug or is_bug(r.error)
            errors.append(f"{r.key}: {error_text(r.error)}")  # a bug's line alone: its file has the traceback
        if on_result is not None:
            on_result(r)
    if errors:
        raise RunsFailed(errors, bug)

    def measures(key: str) -> Measures:
        return _measures([done[fkey] for fkey in files[key]])

    results = tuple(
        SourceResult(s.name, s.what, True, measures(f"removed:{s.name}"), measures(f"alone:{s.name}"))
        if f"removed:{s.name}" in runs
        else SourceResult(s.name, s.what, False)
        for s in sources
    )
    result = BudgetResult(
        scenario=cfg.name,
        strategy=cfg.strategy,
        seeds=seeds,
        full=measures("full"),
        all_removed=measures("all_removed"),
        sources=results,
        out_dir=folder,
        computed=len(todo),
    )
    write_json(folder / "budget.json", result.to_dict())
    plot_budget(result, folder / "budget.png")
    return result


def ranked(result: BudgetResult) -> list[SourceResult]:
    """Active sources by what removing them buys (full RMS - removed RMS), largest first."""
    active = [s for s in result.sources if s.active]
    return sorted(active, key=lambda s: result.full.path_rms_mm - s.removed.path_rms_mm, reverse=True)


def plot_budget(result: BudgetResult, path: Path) -> None:
    """Bars: what removing each source buys, and each source's residual alone, with the full and floor."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = ranked(result)
    fig = Figure(figsize=(10, 1.2 + 0.45 * max(len(rows), 1)))
    FigureCanvasAgg(fig)  # its own canvas: the caller's pyplot backend is never switched
    ax = fig.subplots()
    y = np.arange(len(rows))
    buys = [result.full.path_rms_mm - s.removed.path_rms_mm for s in rows]
    alone = [s.alone.path_rms_mm for s in rows]
    ax.barh(y - 0.2, buys, height=0.4, label="removing it buys (mm RMS)")
    ax.barh(y + 0.2, alone, height=0.4, label="it alone leaves (mm RMS)")
    ax.axvline(
        result.full.path_rms_mm, color="k", lw=1, ls="--", label=f"full {result.full.path_rms_mm:.3f} mm"
    )
    ax.axvline(
        result.all_removed.path_rms_mm,
        color="grey",
        lw=1,
        ls=":",
        label=f"floor {result.all_removed.path_rms_mm:.3f} mm",
    )
    ax.set_yticks(y, [s.name for s in rows])
    ax.invert_yaxis()
    ax.set_xlabel("path error RMS (mm)")
    ax.set_title(f"error budget: {result.scenario}, strategy {result.strategy}")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
