"""Many runs of one scenario: ``compare`` across strategies and seeds (executed by ``executors``)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from igps_cli import config as C
from igps_cli import preflight
from igps_cli.experiments.executors import LOCAL, Job, JobResult
from igps_cli.experiments.plot_imports import import_plotting_meanwhile
from igps_cli.experiments.pool_server import default_jobs
from igps_cli.io.run_folder import (
    CALIBRATION_FILES,
    LOG_NAME,
    MIN_FREE_BYTES,
    calibration_folder_problem,
    create_unique_folder,
    save_figure,
    write_json,
)
from igps_cli.strategies import registry, unknown_strategy
from igps_cli.textfile import resolved

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# --------------------------------------------------------------------------------------- compare


@dataclass(frozen=True)
class StrategyStats:
    """One row of the compare table: a strategy over the seeds."""

    strategy: str
    runs: int
    path_max_mm: tuple[float, float]  # mean, std over seeds
    path_rms_mm: tuple[float, float]
    rms_percent_of_baseline: tuple[float, float] | None
    target_rms_mm: tuple[float, float] | None
    target_percent_of_baseline: tuple[float, float] | None
    wall_s: float
    errors: tuple[str, ...]
    #: the same, as the external sensor saw it (what the thesis's real-UR5 tables measured)
    sensor_path_max_mm: tuple[float, float] | None = None
    sensor_path_rms_mm: tuple[float, float] | None = None
    sensor_rms_percent_of_baseline: tuple[float, float] | None = None


@dataclass(frozen=True)
class CompareResult:
    """Everything ``igps compare`` prints and writes."""

    name: str
    seeds: tuple[int, ...]
    rows: tuple[StrategyStats, ...]
    results: tuple[JobResult, ...]
    out_dir: Path
    #: the arm, as titles name it (``config.arm_label``: ``UR10e``); empty when not known
    arm: str = ""


def _mean_std(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


#: the rows ``compare --calibrated`` adds: calibration alone, and with each online correction
CALIBRATED_STRATEGIES = ("none", "joint_traj", "joint_loop")
#: how a calibrated row is named (``calibrated+none``); the baseline stays the uncalibrated ``none``
CALIBRATED_PREFIX = "calibrated+"


def calibrated_strategies(asked: Iterable[str] | None) -> tuple[str, ...]:
    """The strategies of the calibrated rows: all three, or those of them ``--strategies`` names.

    A user who narrows the comparison to ``none`` wants calibration alone, not two more closed loops.
    """
    if asked is None:
        return CALIBRATED_STRATEGIES
    named = set(asked)
    return tuple(s for s in CALIBRATED_STRATEGIES if s in named)


def compare_jobs(
    cfg: C.ScenarioConfig,
    strategies: Iterable[str],
    seeds: Iterable[int],
    out_dir: Path,
    calibrated_urdf: Path | None = None,
    calibrated_rows: Iterable[str] = CALIBRATED_STRATEGIES,
    *,
    source: str | None = None,
    sensor: str | None = None,
) -> list[Job]:
    """One job per strategy and seed, all on the same scenario (and per calibrated row, on its model).

    ``source`` (the scenario file; default the scenario's name) names each run in its errors, with its
    row and seed: ``configs/x.yaml (joint_traj, seed 3)``. ``sensor`` is a ``compare --sensors`` preset:
    it leads the keys (``igps/none/s3``) and the rows (``igps none``).
    """
    jobs = []
    source = source or cfg.name
    base = cfg.model_dump(mode="json", exclude_unset=True)
    variants = [(s, s, {}) for s in strategies]
    if calibrated_urdf is not None:
        model = {"robot.controller_urdf": str(calibrated_urdf)}
        variants += [(CALIBRATED_PREFIX + s, s, model) for s in calibrated_rows]
    for seed in seeds:
        for label, strategy, extra in variants:
            data = C.apply_overrides(base, {"strategy": strategy, "seed": seed, **extra})
            key, row = f"{label}/s{seed}", label
            if sensor is not None:
                key, row = f"{sensor}/{key}", f"{sensor} {label}"
            jobs.append(Job(key, data, str(out_dir), source=f"{source} ({row}, seed {seed})"))
    return jobs


def count_runs(strategies: list[str] | None, n_seeds: int, calibrated: bool = False) -> int:
    """How many runs ``compare`` makes: the strategies (all by default) plus the baseline, per seed."""
    names = strategies or list(registry())
    extra = len(calibrated_strategies(strategies)) if calibrated else 0
    return (len(names) + (0 if not strategies or "none" in strategies else 1) + extra) * n_seeds


def check_counts(
    cfg: C.ScenarioConfig, n_runs: int, n_seeds: int, source: str | None, also: str = ""
) -> None:
    """Refuse a comparison of more than ``preflight.MAX_RUNS`` runs, or seeds past the largest, up front.

    Before the seeds, the jobs or the folder are made (``--seeds 100000000``'s jobs would fill the memory).
    ``also`` names the other options that multiply the count (``", --sensors,"``).
    """
    preflight.check_run_count(
        n_runs,
        f"{source or cfg.name}: --seeds {n_seeds} gives",
        f"fewer --seeds{also} or --strategies",
        lambda: preflight.estimate_run_s(cfg, source or cfg.name),
    )
    preflight.check_seed_range(cfg.seed, n_seeds, f"{source or cfg.name}: --seeds")


def calibrated_model(path: Path) -> Path:
    """The URDF ``compare --calibrated`` names: a calibration folder's calibrated.urdf, or the file itself.

    A folder must be a whole calibrate folder (``run_folder.calibration_folder_problem``), as must the one a
    calibrated.urdf given alone sits in, when it is one (``check_controller_urdf``).
    """
    if path.is_dir():
        problem = calibration_folder_problem(path)
        if problem is not None:
            raise C.ConfigError(f"--calibrated {path}: {problem}")
    urdf = path / CALIBRATION_FILES[0] if path.is_dir() else path
    C.check_controller_urdf(resolved(urdf), "--calibrated")
    return resolved(urdf)


def _strategies(asked: list[str] | None) -> tuple[list[str], list[str]]:
    """The strategies asked for (all by default, each checked), and those to run: with the baseline.

    The baseline is needed for the percentages even when not asked for.
    """
    known = registry()
    strategies = list(asked or known)
    twice = sorted({s for s in strategies if strategies.count(s) > 1})
    if twice:
        raise C.ConfigError(f"--strategies: {', '.join(twice)} listed twice (each strategy runs once)")
    for s in strategies:
        if s not in known:
            raise C.ConfigError(f"--strategies: {unknown_strategy(s)}")
    return strategies, strategies if "none" in strategies else ["none", *strategies]


def compare(
    cfg: C.ScenarioConfig,
    *,
    strategies: list[str] | None = None,
    n_seeds: int = 1,
    jobs: int | None = None,
    out_dir: Path | None = None,
    on_result: Callable[[JobResult], None] | None = None,
    execute: Callable[[list[Job], int], Iterator[JobResult]] = LOCAL,
    calibrated: Path | None = None,
    source: str | None = None,
) -> CompareResult:
    """Run every strategy (or the ones named) on the same scenario and seeds; write compare.json and plots.

    ``calibrated`` (an ``igps calibrate`` folder or its calibrated.urdf) adds the rows ``calibrated+none``,
    ``calibrated+joint_traj`` and ``calibrated+joint_loop`` (those of them ``strategies`` names, when it is
    given): the same scenario with that model as ``robot.controller_urdf``, against the same uncalibrated
    baseline. ``source``: the scenario file, which each run's error names (``compare_jobs``).
    """
    check_counts(cfg, count_runs(strategies, n_seeds, calibrated is not None), n_seeds, source)
    calibrated_urdf = calibrated_model(calibrated) if calibrated is not None else None
    asked = strategies
    strategies, run_strategies = _strategies(strategies)
    calibrated_rows = calibrated_strategies(asked) if calibrated_urdf is not None else ()
    if calibrated_urdf is not None and not calibrated_rows:
        raise C.ConfigError(
            f"--calibrated: its rows are calibrated {', '.join(CALIBRATED_STRATEGIES)}, "
            f"and --strategies names none of them"
        )
    seeds = tuple(cfg.seed + i for i in range(n_seeds))
    folder = create_unique_folder(
        Path(out_dir or cfg.output.dir), f"compare-{cfg.name}", min_free_bytes=MIN_FREE_BYTES
    )
    results: dict[str, JobResult] = {}
    todo = compare_jobs(cfg, run_strategies, seeds, folder, calibrated_urdf, calibrated_rows, source=source)
    import_plotting_meanwhile(execute, len(todo), jobs or default_jobs())
    for r in execute(todo, jobs or default_jobs()):
        results[r.key] = r
        if on_result is not None:
            on_result(r)
    labels = [*strategies, *(CALIBRATED_PREFIX + s for s in calibrated_rows)]
    rows = tuple(_stats(s, seeds, results) for s in labels)
    runs = tuple(results[k] for k in sorted(results))
    out = CompareResult(cfg.name, seeds, rows, runs, folder, arm=C.arm_label(cfg.robot))
    write_json(folder / "compare.json", compare_to_dict(out))
    plot_compare(out, folder / "compare.png")
    return out


def _stats(strategy: str, seeds: tuple[int, ...], results: dict[str, JobResult]) -> StrategyStats:
    mine = [results[f"{strategy}/s{s}"] for s in seeds]
    base = [results[f"none/s{s}"] for s in seeds]
    ok = [(r, b) for r, b in zip(mine, base, strict=True) if r.summary and b.summary]
    errors = tuple(r.error for r in mine if r.error)
    if not ok:
        nan = (math.nan, math.nan)
        return StrategyStats(strategy, 0, nan, nan, None, None, None, sum(r.wall_s for r in mine), errors)
    m = [r.summary.metrics for r, _ in ok]
    bm = [b.summary.metrics for _, b in ok]
    pct = [100 * a.path_rms_mm / b.path_rms_mm for a, b in zip(m, bm, strict=True)]
    has_targets = all(a.target_error_rms_mm is not None for a in m)
    return StrategyStats(
        strategy=strategy,
        runs=len(ok),
        path_max_mm=_mean_std([a.path_max_mm for a in m]),
        path_rms_mm=_mean_std([a.path_rms_mm for a in m]),
        rms_percent_of_baseline=_mean_std(pct),
        target_rms_mm=_mean_std([a.target_error_rms_mm for a in m]) if has_targets else None,
        target_percent_of_baseline=_mean_std(
            [100 * a.target_error_rms_mm / b.target_error_rms_mm for a, b in zip(m, bm, strict=True)]
        )
        if has_targets and all(b.target_error_rms_mm for b in bm)
        else None,
        wall_s=sum(r.wall_s for r, _ in ok),
        errors=errors,
        **_sensor_stats(m, bm),
    )


def _sensor_stats(m: list, bm: list) -> dict:
    """The sensor-measured columns, when every run of the row and of the baseline has them."""
    if not all(a.sensor_samples for a in (*m, *bm)):
        return {}
    return {
        "sensor_path_max_mm": _mean_std([a.sensor_path_max_mm for a in m]),
        "sensor_path_rms_mm": _mean_std([a.sensor_path_rms_mm for a in m]),
        "sensor_rms_percent_of_baseline": _mean_std(
            [100 * a.sensor_path_rms_mm / b.sensor_path_rms_mm for a, b in zip(m, bm, strict=True)]
        ),
    }


def compare_to_dict(res: CompareResult) -> dict:
    """compare.json: the table rows and every run's summary."""
    return {
        "name": res.name,
        "seeds": list(res.seeds),
        "rows": [row.__dict__ for row in res.rows],
        "runs": _runs_to_dict(res.results),
    }


def _runs_to_dict(results: Iterable[JobResult]) -> dict:
    """Every run of a compare.json by key: its summary, or the error that stopped it, and its folder."""
    return {
        r.key: {"summary": r.summary.to_dict() if r.summary else None, "error": r.error, "run_dir": r.run_dir}
        for r in results
    }


def seeds_text(seeds: tuple[int, ...]) -> str:
    """``seed 1`` or ``seeds 1..3``: the seeds a table or plot spans."""
    return f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}..{seeds[-1]}"


def curves_text(seeds: tuple[int, ...]) -> str:
    """What compare.png's curves are: one run per strategy, of the first seed, whatever the table averages.

    A time series has no mean over seeds worth drawing (the runs' samples do not line up), so the title says
    which seed it shows and which the table spans.
    """
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    return f"curves of seed {seeds[0]}; the table averages {seeds_text(seeds)}"


def _named(name: str, arm: str) -> str:
    return f"{name} on a {arm}" if arm else name


def plot_compare(res: CompareResult, path: Path) -> None:
    """compare.png: :func:`compare_figure`."""
    save_figure(compare_figure(res), path, dpi=110)


def compare_figure(res: CompareResult) -> Figure:
    """Path error along the path and tool position along the axes for each strategy (first seed).

    Like thesis Figs. 5.10-5.13: read from each run's log, so the plot shows what the log records.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from igps_cli.metrics import nearest_on_polyline
    from igps_cli.report import metrics_from_log

    fig = Figure(figsize=(11, 7))
    FigureCanvasAgg(fig)  # the figure's own canvas: the caller's pyplot backend is never switched
    axes = fig.subplots(2, 2)
    (ax_err, ax_x), (ax_y, ax_z) = axes
    seed = res.seeds[0]
    drawn_desired = False
    for r in res.results:
        strategy, s = r.key.split("/")
        if s != f"s{seed}" or not r.run_dir or r.summary is None:  # a failed run's log stops short
            continue
        _, a = metrics_from_log(Path(r.run_dir) / LOG_NAME)
        t, p_true = a["t"], a["p_true"]
        _, vec = nearest_on_polyline(p_true, a["path"])
        ax_err.plot(t, np.linalg.norm(vec, axis=1) * 1e3, label=strategy, lw=1)
        for ax, i in ((ax_x, 0), (ax_y, 1), (ax_z, 2)):
            ax.plot(t, p_true[:, i] * 1e3, label=strategy, lw=1)
            if not drawn_desired:
                ax.plot(t, a["p_desired"][:, i] * 1e3, "k--", lw=0.8, label="desired")
        drawn_desired = True
    ax_err.set(title="path error", xlabel="time in motion (s)", ylabel="mm")
    for ax, n in ((ax_x, "x"), (ax_y, "y"), (ax_z, "z")):
        ax.set(title=f"tool position {n}", xlabel="time in motion (s)", ylabel="mm")
    if drawn_desired:  # a legend without a line would only print matplotlib's warning
        ax_err.legend(fontsize=8)
        ax_x.legend(fontsize=8)
    fig.suptitle(f"igps compare: {_named(res.name, res.arm)}, {curves_text(res.seeds)}")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------- sensor trade-off


@dataclass(frozen=True)
class SensorCompareResult:
    """``igps compare --sensors``: one compare table per sensor preset, on the same robot, path and seeds."""

    name: str
    seeds: tuple[int, ...]
    #: (sensor preset, its row of the compare table), sensor by sensor, strategies in the order asked
    rows: tuple[tuple[str, StrategyStats], ...]
    results: tuple[JobResult, ...]
    out_dir: Path
    #: the arm, as titles name it (``config.arm_label``)
    arm: str = ""


def parse_sensors(text: str) -> list[str]:
    """``igps,laser_tracker`` or ``all`` as preset names, each checked."""
    names = list(C.SENSOR_PRESETS) if text.strip() == "all" else C.option_list(text, "--sensors")
    for s in names:
        if s not in C.SENSOR_PRESETS:
            raise C.ConfigError(
                f"--sensors: unknown sensor preset '{s}' (choose from {', '.join(C.SENSOR_PRESETS)})"
            )
    if not names:
        raise C.ConfigError("--sensors: name at least one sensor preset")
    return names


def compare_sensors(
    cfg: C.ScenarioConfig,
    sensors: list[str],
    *,
    strategies: list[str] | None = None,
    n_seeds: int = 1,
    jobs: int | None = None,
    out_dir: Path | None = None,
    on_result: Callable[[JobResult], None] | None = None,
    execute: Callable[[list[Job], int], Iterator[JobResult]] = LOCAL,
    source: str | None = None,
) -> SensorCompareResult:
    """Every strategy under every sensor preset (``sensors.igps.preset``), all else the scenario's.

    What the scenario file sets in ``sensors.igps`` stays (e.g. physical_like.yaml's idealised
    integration: stamps at sampling, exact frame and tool offset); rate, noise and latency come from each
    preset. The filter keeps the scenario's tuning for every sensor. Each sensor gets its own baseline
    (``none``) for the percentages, as the sensor-measured error depends on the sensor. ``source``: the
    scenario file, which each run's error names (``compare_jobs``).
    """
    check_counts(cfg, count_runs(strategies, n_seeds) * len(sensors), n_seeds, source, ", --sensors,")
    strategies, run_strategies = _strategies(strategies)
    seeds = tuple(cfg.seed + i for i in range(n_seeds))
    folder = create_unique_folder(
        Path(out_dir or cfg.output.dir), f"sensors-{cfg.name}", min_free_bytes=MIN_FREE_BYTES
    )
    all_jobs = []
    for sensor in sensors:
        # named after the sensor too, so each run folder says which sensor it ran with
        overrides = {"sensors.igps.preset": sensor, "name": f"{cfg.name}-{sensor}"}
        variant = C.with_overrides(cfg, overrides, f"--sensors {sensor}")
        all_jobs += compare_jobs(variant, run_strategies, seeds, folder, source=source, sensor=sensor)
    results: dict[str, JobResult] = {}
    import_plotting_meanwhile(execute, len(all_jobs), jobs or default_jobs())
    for r in execute(all_jobs, jobs or default_jobs()):
        results[r.key] = r
        if on_result is not None:
            on_result(r)
    rows = []
    for sensor in sensors:
        mine = {k.removeprefix(f"{sensor}/"): r for k, r in results.items() if k.startswith(f"{sensor}/")}
        rows.extend((sensor, _stats(s, seeds, mine)) for s in strategies)
    runs = tuple(results[k] for k in sorted(results))
    out = SensorCompareResult(cfg.name, seeds, tuple(rows), runs, folder, arm=C.arm_label(cfg.robot))
    write_json(folder / "compare.json", sensors_to_dict(out))
    plot_sensors(out, folder / "sensors.png")
    return out


def sensors_to_dict(res: SensorCompareResult) -> dict:
    """compare.json of a sensor trade-off: the rows (each with its sensor) and every run's summary."""
    return {
        "name": res.name,
        "seeds": list(res.seeds),
        "rows": [{"sensor": sensor, **row.__dict__} for sensor, row in res.rows],
        "runs": _runs_to_dict(res.results),
    }


def plot_sensors(res: SensorCompareResult, path: Path) -> None:
    """Path RMS (true, and as each sensor saw it) per sensor, one bar per strategy, as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    sensors = list(dict.fromkeys(sensor for sensor, _ in res.rows))
    strategies = list(dict.fromkeys(row.strategy for _, row in res.rows))
    by = {(sensor, row.strategy): row for sensor, row in res.rows}
    fig = Figure(figsize=(11, 4.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    width = 0.8 / len(strategies)
    x = np.arange(len(sensors))
    for ax, attr, title in (
        (axes[0], "path_rms_mm", "true path error RMS"),
        (axes[1], "sensor_path_rms_mm", "path error RMS as the sensor saw it"),
    ):
        for i, strategy in enumerate(strategies):
            rows = [by[(sensor, strategy)] for sensor in sensors]
            mean = [(getattr(r, attr) or (math.nan, 0))[0] for r in rows]
            std = [(getattr(r, attr) or (0, 0))[1] for r in rows]
            ax.bar(x + (i - (len(strategies) - 1) / 2) * width, mean, width, yerr=std, label=strategy)
        ax.set_xticks(x, sensors)
        ax.set(title=title, ylabel="mm")
    axes[0].legend(fontsize=8)
    n = len(res.seeds)
    over = f"seed {res.seeds[0]}" if n == 1 else f"mean ± std over {n} seeds, {seeds_text(res.seeds)}"
    fig.suptitle(f"igps compare --sensors: {_named(res.name, res.arm)} ({over})")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
