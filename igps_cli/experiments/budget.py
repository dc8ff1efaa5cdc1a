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
from typing import TYPE_CHECKING, Any

import numpy as np

from igps_cli import config as C
from igps_cli import preflight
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
    write_text,
)
from igps_cli.summary import Summary, cache_warning, cached_summary

if TYPE_CHECKING:
    from matplotlib.figure import Figure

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
    #: the part of a controller's model (``robot.controller_urdf``) fitted to this error, switched off with
    #: it (``calibration.model.MODEL_PARTS``): that model's error against the true robot is this source's too
    model_part: str | None = None

    def active(self, cfg: C.ScenarioConfig) -> bool:
        """Whether the scenario has it: switching it off changes the resolved scenario or the model."""
        if self.strategies is not None and cfg.strategy not in self.strategies:
            return False
        if self.model_part is not None and _exact_model(cfg, frozenset({self.model_part})) is not None:
            return True
        return C.to_dict(_variant(cfg, self.off, self.name)) != C.to_dict(cfg)


def _exact_model(cfg: C.ScenarioConfig, parts: frozenset[str]) -> str | None:
    """The controller's model with ``parts`` made robot.urdf's (the nominal robot's); None if nothing changes.

    None too without a ``robot.controller_urdf``: the controller then has the nominal model already.
    """
    from igps_cli.calibration.model import model_with_exact_parts

    if cfg.robot.controller_urdf is None or not parts:
        return None
    return model_with_exact_parts(cfg.robot.controller_urdf, cfg.robot.urdf, parts)


#: Every source the model has. A new error in the model gets its line here, or the floor stops being one.
SOURCES: tuple[ErrorSource, ...] = (
    ErrorSource(
        "kinematic_errors",
        "joint-origin offsets of the true robot (and robot.controller_urdf's joint origins: robot.urdf's)",
        {
            "robot.errors.origin_offset_mm": None,
            "robot.errors.origin_offset_deg": None,
            "robot.errors.origin_sigma_mm": 0.0,
            "robot.errors.origin_sigma_deg": 0.0,
        },
        model_part="geometry",
    ),
    ErrorSource(
        "joint_flexibility",
        "the joints' springs, rigid when off (and robot.controller_urdf's compliance)",
        {"robot.errors.stiffness_nm_per_rad": None},
        model_part="compliance",
    ),
    ErrorSource(
        "payload",
        "the payload at the tool (and the one robot.controller_urdf was calibrated under)",
        {"robot.payload_kg": 0.0},
        model_part="payload",
    ),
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
    #: the cache files in ``runs/`` that were not trusted and were run again (``cache_warning``)
    warnings: tuple[str, ...] = ()
    #: the scenario's ``robot.controller_urdf``: its errors are the sources' (``_plan``), which the table says
    controller_urdf: str | None = None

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
    cfg: C.ScenarioConfig,
    sources: tuple[ErrorSource, ...],
    source: str | None = None,
    out_dir: Path | None = None,
) -> dict[str, C.ScenarioConfig]:
    """Every run of the budget, by key: full, all_removed, removed:<name>, alone:<name>.

    ``source``: the scenario's file, which the refusal names (else the scenario's name). ``out_dir``: the
    budget's parent folder (``budget_folder``), where the controller models of the runs go (``_plan``).

    Raises:
        ConfigError: none of the sources is active in the scenario.
    """
    return _plan(cfg, sources, source, out_dir)[0]


def _plan(
    cfg: C.ScenarioConfig,
    sources: tuple[ErrorSource, ...],
    source: str | None = None,
    out_dir: Path | None = None,
) -> tuple[dict[str, C.ScenarioConfig], dict[Path, str]]:
    """``plan``'s runs, and the controller models they name that ``run_budget`` writes before running.

    With a ``robot.controller_urdf`` (a calibrated model), switching a source off makes the part of that
    model fitted to it exact as well (``ErrorSource.model_part``): removing the kinematic errors from the
    true robot while the controller kept correcting them (its calibrated joint origins) would leave the
    correction as an error, in every "removed" and "alone" run and in the floor. So each run names a model
    in the budget folder's ``models/`` (by the hash of its text) with those parts the nominal robot's, and
    the floor, every source off, the nominal model itself.
    """
    all_active = [s for s in SOURCES if s.active(cfg)]
    active = [s for s in sources if s in all_active]
    if not active:
        raise ConfigError(
            f"{source or cfg.name}: none of the sources is active in this scenario, nothing to budget"
        )
    models_dir = budget_folder(cfg, out_dir).absolute() / "models"
    files: dict[Path, str] = {}

    def switched_off(off_sources: list[ErrorSource]) -> dict[str, Any]:
        off: dict[str, Any] = {}
        for s in off_sources:
            off.update(s.off)
        text = _exact_model(cfg, frozenset(s.model_part for s in off_sources if s.model_part))
        if text is not None:
            path = models_dir / f"model-{hashlib.sha256(text.encode()).hexdigest()[:12]}.urdf"
            files[path] = text
            off["robot.controller_urdf"] = str(path)
        return off

    every_off = switched_off(all_active)  # the floor: every source off, not only the ones asked about
    if cfg.robot.controller_urdf is not None:
        every_off["robot.controller_urdf"] = None  # no model error left at all: the nominal model
    runs = {"full": cfg, "all_removed": _variant(cfg, every_off, "every source removed")}
    for s in active:
        runs[f"removed:{s.name}"] = _variant(cfg, switched_off([s]), f"without {s.name}")
        others = [o for o in all_active if o.name != s.name]
        runs[f"alone:{s.name}"] = _variant(cfg, switched_off(others), f"{s.name} alone")
    used = {str(r.robot.controller_urdf) for r in runs.values()}
    return runs, {path: text for path, text in files.items() if str(path) in used}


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
    runs, models = _plan(cfg, sources, source, out_dir)
    # before the seeds or the folder are made: a list of 1e8 seeds alone would fill the memory
    preflight.check_run_count(
        len(runs) * n_seeds,
        f"{source or cfg.name}: --seeds {n_seeds} x {len(runs)} runs of the budget gives",
        "fewer --seeds or --sources",
        lambda: preflight.estimate_run_s(cfg, source or cfg.name),
    )
    preflight.check_seed_range(cfg.seed, n_seeds, f"{source or cfg.name}: --seeds")
    seeds = tuple(cfg.seed + i for i in range(n_seeds))
    folder = budget_folder(cfg, out_dir)
    with folder_removed_on_refusal(folder / "runs"):  # a refused --out is not left behind, empty
        check_free_space(folder)
    for path, text in models.items():  # the controller models the runs name (``_plan``)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, text)
    done: dict[str, Summary] = {}
    todo: list[Job] = []
    warnings: list[str] = []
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
                    done[fkey] = cached_summary(read_json(path))
                    continue
                except (OSError, ValueError) as e:  # edited, cut short: never trusted, run again
                    warnings.append(cache_warning(path, e))
            todo.append(
                Job(
                    fkey,
                    scfg.model_dump(mode="json", exclude_unset=True),
                    None,
                    source=f"{source or cfg.name} ({key})",
                    traceback_file=str(folder / "runs" / f"{fkey}.traceback.txt"),
                )
            )
    failed: dict[str, str] = {}
    bug = False
    import_plotting_meanwhile(execute, len(todo), jobs or default_jobs())
    for r in execute(todo, jobs or default_jobs()):
        if r.summary is not None and r.summary.metrics is not None:
            write_json(folder / "runs" / f"{r.key}.json", r.summary.to_dict())
            done[r.key] = r.summary
        else:
            bug = bug or is_bug(r.error)
            # a bug's line alone: its file has the traceback
            failed[r.key] = f"{r.key}: {error_text(r.error)}"
        if on_result is not None:
            on_result(r)
    if failed:
        # In the plan's order: runs finish in an order the machine's load decides.
        raise RunsFailed([failed[job.key] for job in todo if job.key in failed], bug)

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
        warnings=tuple(warnings),
        controller_urdf=str(cfg.robot.controller_urdf) if cfg.robot.controller_urdf is not None else None,
    )
    write_json(folder / "budget.json", result.to_dict())
    plot_budget(result, folder / "budget.png")
    return result


def ranked(result: BudgetResult) -> list[SourceResult]:
    """Active sources by what removing them buys (full RMS - removed RMS), largest first."""
    active = [s for s in result.sources if s.active]
    return sorted(active, key=lambda s: result.full.path_rms_mm - s.removed.path_rms_mm, reverse=True)


def plot_budget(result: BudgetResult, path: Path) -> None:
    """budget.png: :func:`budget_figure`."""
    save_figure(budget_figure(result), path, dpi=110)


def budget_figure(result: BudgetResult) -> Figure:
    """Two panels on the same sources: what removing each buys, and what each alone leaves.

    Each panel is scaled to its own bars, and the full and the floor are said in the title: drawn as lines
    on one axis with the bars, the full RMS stretched it to twice the longest bar and left half the plot
    empty (the largest buy is about 40 % of the full on the shipped scenarios).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = ranked(result)
    fig = Figure(figsize=(10, 1.4 + 0.42 * max(len(rows), 1)))
    FigureCanvasAgg(fig)  # its own canvas: the caller's pyplot backend is never switched
    ax_buys, ax_alone = fig.subplots(1, 2, sharey=True)
    y = np.arange(len(rows))
    buys = [result.full.path_rms_mm - s.removed.path_rms_mm for s in rows]
    alone = [s.alone.path_rms_mm for s in rows]
    for ax, values, color, title in (
        (ax_buys, buys, "tab:blue", "removing it buys (mm RMS; < 0: worse without it)"),
        (ax_alone, alone, "tab:orange", "it alone leaves (mm RMS)"),
    ):
        bars = ax.barh(y, values, height=0.6, color=color)
        ax.bar_label(bars, fmt="%.3f", padding=3, fontsize=8)
        ax.axvline(0.0, color="k", lw=0.6)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("path error RMS (mm)")
        ax.margins(x=0.18)  # room for the value labels at the bars' ends
    floor = result.all_removed.path_rms_mm
    ax_alone.axvline(floor, color="grey", lw=1, ls=":")  # a source alone cannot do better than the floor
    ax_buys.set_yticks(y, [s.name for s in rows])
    ax_buys.invert_yaxis()
    seeds = f"seed {result.seeds[0]}" if len(result.seeds) == 1 else f"mean of {len(result.seeds)} seeds"
    fig.suptitle(
        f"error budget: {result.scenario}, strategy {result.strategy} ({seeds}): full "
        f"{result.full.path_rms_mm:.3f} mm RMS; every source removed (the floor, dotted) {floor:.3f} mm",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
