"""Kalman-filter tuning (thesis 5.2.4): measure R, sweep Q/R/model on the closed loop, or search them.

Each point of a sweep is a full closed-loop run of the scenario's strategy, plus properties of the filter
alone, computed from its model with the same parameters (``igps_cli.estimation.properties``): the steady
output deviation, the response time to a step both sensors see, and the offset response to a step only the
end-effector sensor sees. The thesis's model never takes up an offset (inf: the fused value stays on the
encoders); the ``bias`` model does, at a pace set by q_bias. Both kinds of work are jobs of the executor,
so a sweep spreads them over every worker.

The thesis's finding: smaller Q lowers the output deviation but slows the response; larger R does the same.
Points are kept as files in the output folder as they finish, so an interrupted sweep resumes where it
stopped when the same command runs again.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from igps_cli import config as C
from igps_cli import preflight
from igps_cli.errors import ConfigError, naming_errors
from igps_cli.estimation.models import FILTER_MODELS
from igps_cli.estimation.properties import filter_properties
from igps_cli.experiments.executors import LOCAL, Job, JobResult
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
from igps_cli.strategies import registry
from igps_cli.summary import CacheProblem, cache_warning, cached_summary

PARAMS = ("q", "q_bias", "q_bias_rate", "r_encoder", "r_igps")
#: values in one sweep (config.MAX_SWEEP; ``parse_sweep`` lives in config, which checks a ``tune:`` section)
MAX_SWEEP = C.MAX_SWEEP
parse_sweep = C.parse_sweep
#: trials an Optuna search asks for at once (then runs in parallel): fixed, so that the search is the same on
#: a machine with any number of cores; 4 keeps 2-8 workers busy while TPE still learns from most trials
SEARCH_BATCH = 4
#: runs in a whole grid (points x seeds) or search (trials x seeds): every command's bound on its runs
MAX_GRID_RUNS = preflight.MAX_RUNS


@dataclass(frozen=True)
class Grid:
    """The swept values; a parameter not swept keeps the scenario's value."""

    values: dict[str, list[float]]
    models: list[str]
    seeds: tuple[int, ...]

    def points(self) -> list[dict]:
        """The full grid: one dict of kf overrides per point (model first, then Q, R ...)."""
        out: list[dict] = []
        for model in self.models:
            # q_bias means nothing to a model without the offset state: do not run duplicates of it.
            names = [n for n in self.values if n in FILTER_MODELS[model].params]
            for combo in itertools.product(*(self.values[n] for n in names)):
                point = {"model": model, **dict(zip(names, combo, strict=True))}
                if point not in out:
                    out.append(point)
        return out


def make_grid(
    cfg: C.ScenarioConfig, cli: dict[str, str | None], models: str | None, seeds: int | None
) -> Grid:
    """Grid from the command line, else the scenario's ``tune:`` section; validated before any run."""
    fusing = [name for name, cls in registry().items() if cls.uses_estimate]
    if cfg.strategy not in fusing:
        raise ConfigError(
            f"strategy '{cfg.strategy}' runs no Kalman filter: tune-kf needs {' or '.join(fusing)} "
            f"(use --strategy)"
        )
    tune = cfg.tune or C.TuneConfig()
    values: dict[str, list[float]] = {}
    for name in PARAMS:
        given = cli.get(name)
        src = given if given is not None else getattr(tune, name)
        if src is not None:
            values[name] = parse_sweep(
                src, f"--{name.replace('_', '-')}" if given is not None else f"tune.{name}"
            )
    if models is not None:
        model_list = C.option_list(models, "--model")
    else:
        model_list = list(tune.model or [cfg.kf.model])
    for m in model_list:
        if m not in FILTER_MODELS:
            raise ConfigError(
                f"--model: unknown Kalman-filter model '{m}' (choose from {', '.join(FILTER_MODELS)})"
            )
    if len(set(model_list)) != len(model_list):
        raise ConfigError(f"--model {models}: a model is listed twice")
    for name, given in ((n, cli.get(n)) for n in values):
        users = [m for m in FILTER_MODELS if name in FILTER_MODELS[m].params]
        if not any(m in users for m in model_list):
            # Swept but used by no model of the sweep: it would be dropped from every point in silence.
            flag = f"--{name.replace('_', '-')}" if given is not None else f"tune.{name}"
            raise ConfigError(
                f"{flag}: the {', '.join(model_list)} model has no {name}; it is used by "
                f"{', '.join(users) or 'no model'} (add one with --model)"
            )
    if not values and len(model_list) == 1:
        raise ConfigError(
            "nothing to sweep: give --q, --q-bias, --q-bias-rate, --r-encoder, --r-igps or --model "
            "(or a tune: section)"
        )
    n_seeds = seeds or tune.seeds
    n_runs = math.prod(len(v) for v in values.values()) * len(model_list) * n_seeds
    preflight.check_run_count(
        n_runs,
        "the grid has up to",
        "fewer values or seeds, or tune-kf --search N",
        lambda: preflight.estimate_run_s(cfg),
    )
    preflight.check_seed_range(cfg.seed, n_seeds, "--seeds" if seeds else "tune.seeds")
    return Grid(values, model_list, tuple(cfg.seed + i for i in range(n_seeds)))


def sweepable(cfg: C.ScenarioConfig) -> C.ScenarioConfig:
    """The scenario with its strategy's own ``kf`` keys (``joint_loop.kf``) moved into ``kf:``.

    So a sweep of ``kf.q_bias`` tunes the filter the strategy runs, not one its override shadows, and the
    reference point is the strategy's own tuning.
    """
    override = C.strategy_kf_override(cfg)
    if not override:
        return cfg
    merged = C.with_strategy_kf(cfg).kf.model_dump(mode="json", exclude_unset=True)
    return C.with_overrides(
        cfg, {"kf": merged, f"{cfg.strategy}.kf": None}, f"{cfg.name} ({cfg.strategy}.kf)"
    )


def point_config(cfg: C.ScenarioConfig, point: dict) -> C.ScenarioConfig:
    """The scenario with the point's filter settings (re-validated)."""
    return C.with_overrides(cfg, {f"kf.{k}": v for k, v in point.items()}, f"tune point {point}")


# ---------------------------------------------------------------------------------------- sweeping


@dataclass(frozen=True)
class TunePoint:
    """One grid point's numbers (means over the seeds)."""

    key: str
    params: dict
    path_rms_mm: float
    path_max_mm: float
    output_std_rad: float
    response_time_s: float
    offset_response_s: float
    runs: int
    errors: tuple[str, ...] = ()


@dataclass(frozen=True)
class TuneResult:
    """A finished (or resumed) sweep."""

    points: tuple[TunePoint, ...]  # sorted by path RMS, best first; points whose every run failed last
    out_dir: Path
    computed: int  # runs executed now (the rest came from the folder)
    baseline: TunePoint | None  # the scenario's own filter settings, for comparison
    total: int = 0  # runs of the sweep, computed or resumed
    #: the stored points not trusted and run (or computed) again, each naming its file
    warnings: tuple[str, ...] = ()

    @property
    def best(self) -> TunePoint | None:
        """The best point with at least one finished run; None when every point failed."""
        return self.points[0] if self.points and self.points[0].runs > 0 else None

    @property
    def failed(self) -> list[TunePoint]:
        """The points (and the reference) with a failed run."""
        keys = {p.key for p in self.points}
        extra = [self.baseline] if self.baseline and self.baseline.key not in keys else []
        return [p for p in (*self.points, *extra) if p.errors]


def _key(cfg: C.ScenarioConfig, point: dict, seed: int) -> str:
    """A point's file name: a digest of the whole run it stands for.

    So a sweep of another strategy, or with another ``--set``, in the same folder never reuses this one's
    results (keyed by the filter settings alone, they did).
    """
    data = C.apply_overrides(
        point_config(cfg, point).model_dump(mode="json", exclude_unset=True), {"seed": seed}
    )
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def tune_folder(cfg: C.ScenarioConfig, out_dir: Path | None) -> Path:
    """A stable folder per scenario name, so running the same command again resumes."""
    folder = Path(out_dir or cfg.output.dir) / f"tune-{cfg.name}"
    with folder_removed_on_refusal(folder / "points"):  # a refused --out is not left behind, empty
        check_free_space(folder)
    return folder


def _point_to_dict(r: JobResult) -> dict:
    return {"summary": r.summary.to_dict() if r.summary else None, "error": r.error, "wall_s": r.wall_s}


def _point_from_dict(key: str, data: dict) -> JobResult:
    """A point's stored run, checked as a cache file (``summary.cached_summary``); CacheProblem else."""
    if not isinstance(data, dict):
        raise CacheProblem(f"the point is {type(data).__name__}, not a mapping")
    summary = cached_summary(data["summary"]) if data.get("summary") is not None else None
    error, wall_s = data.get("error"), data.get("wall_s") or 0.0
    if error is not None and not isinstance(error, str):
        raise CacheProblem(f"error is {error!r}, not a message")
    if summary is None and error is None:
        raise CacheProblem("neither a summary nor an error: the run has no result")
    if isinstance(wall_s, bool) or not isinstance(wall_s, int | float) or not math.isfinite(wall_s):
        raise CacheProblem(f"wall_s is {wall_s!r}, not a number")
    return JobResult(key, summary, error, None, float(wall_s))


def run_points(
    cfg: C.ScenarioConfig,
    points: list[dict],
    seeds: tuple[int, ...],
    folder: Path,
    *,
    jobs: int | None = None,
    execute: Callable[[list[Job], int], Iterator[JobResult]] = LOCAL,
    on_result: Callable[[JobResult], None] | None = None,
    properties: bool = False,
    plot_after: bool = False,
    source: str | None = None,
    warnings: list[str] | None = None,
) -> tuple[dict[str, JobResult], int]:
    """Closed-loop runs for every point and seed; results stored as files, finished ones not recomputed.

    With ``properties``, each point's filter properties are jobs of the same executor, after the runs:
    half a second of CPU a point, spread over the workers instead of waiting in one thread of this process
    (on two cores that was a third of a cold 3 x 3 grid's wall time). Their files are what
    ``_cached_properties`` reads; a property job that fails leaves none, so the error shows there. With
    ``plot_after``, the plot's modules are imported beside the workers (``import_plotting_meanwhile``).
    ``source`` (the scenario file; default the scenario's name) names each run in its errors, with its seed
    (the point is the row the error is printed on). A stored point that is not a valid result (a file
    edited by hand) is run again, and ``warnings`` (when given) gets a line naming it.

    Returns:
        The runs' results by key, and how many runs were computed (property jobs not counted).
    """
    done: dict[str, JobResult] = {}
    runs: list[Job] = []
    property_jobs: list[Job] = []
    property_files: dict[str, Path] = {}  # a property job's key -> the file of its values
    source = source or cfg.name
    for point in points:
        pcfg = point_config(cfg, point)
        data = pcfg.model_dump(mode="json", exclude_unset=True)
        for seed in seeds:
            key = _key(cfg, point, seed)
            path = folder / "points" / f"{key}.json"
            if path.is_file():
                try:
                    done[key] = _point_from_dict(key, read_json(path))
                    continue
                except (OSError, ValueError) as e:  # edited, cut short, an older format: run it again
                    if warnings is not None:
                        warnings.append(cache_warning(path, e))
            # no run folder (a point is a summary, not a log): a bug's traceback goes beside the point's file
            runs.append(
                Job(
                    key,
                    C.apply_overrides(data, {"seed": seed}),
                    None,
                    source=f"{source} (seed {seed})",
                    traceback_file=str(folder / "points" / f"{key}.traceback.txt"),
                )
            )
        props = _properties_path(cfg, point, folder)
        if properties and not props.is_file():
            property_files[props.stem] = props
            property_jobs.append(Job(props.stem, data, None, source=source, task="filter_properties"))
    todo = runs + property_jobs
    if plot_after:
        import_plotting_meanwhile(execute, len(todo), jobs or default_jobs())
    for r in execute(todo, jobs or default_jobs()):
        if r.key in property_files:
            if r.values is not None:
                write_json(property_files[r.key], r.values, indent=None)
            continue
        write_json(folder / "points" / f"{r.key}.json", _point_to_dict(r), indent=None)
        done[r.key] = r
        if on_result is not None:
            on_result(r)
    return done, len(runs)


def _properties_path(cfg: C.ScenarioConfig, point: dict, folder: Path) -> Path:
    """Where a point's filter properties are kept (they do not depend on the seed)."""
    return folder / "points" / f"filter-{_key(cfg, point, -1)}.json"


#: a point's filter properties (``estimation.properties.filter_properties``): each a number >= 0, the two
#: response times inf when the output never settles
_PROPERTIES = ("output_std_rad", "response_time_s", "offset_response_s")


def _check_properties(data: object) -> dict[str, float]:
    """A stored properties file as ``filter_properties`` writes it; CacheProblem naming the value else."""
    if not isinstance(data, dict):
        raise CacheProblem(f"the properties are {type(data).__name__}, not a mapping")
    for name in _PROPERTIES:
        v = data.get(name)
        if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v) or v < 0:
            raise CacheProblem(f"{name} is {v!r}, not a number >= 0")
        if name == "output_std_rad" and not math.isfinite(v):
            raise CacheProblem(f"{name} is {v}, not finite")
    return data


def _cached_properties(
    cfg: C.ScenarioConfig, point: dict, folder: Path, warnings: list[str] | None = None
) -> dict[str, float]:
    """Filter properties of a point, kept in the sweep folder; computed here if no job left them.

    A file that is not valid (edited by hand) is computed again, with a line in ``warnings``.
    """
    path = _properties_path(cfg, point, folder)
    try:
        return _check_properties(read_json(path))
    except (OSError, ValueError) as e:
        if warnings is not None and path.is_file():
            warnings.append(cache_warning(path, e))
        props = filter_properties(point_config(cfg, point))
        write_json(path, props, indent=None)
        return props


def _summarize_point(
    cfg: C.ScenarioConfig,
    point: dict,
    seeds: tuple[int, ...],
    done: dict[str, JobResult],
    folder: Path,
    warnings: list[str] | None = None,
) -> TunePoint:
    recs = [done[_key(cfg, point, s)] for s in seeds]
    ok = [r.summary.metrics for r in recs if r.summary]
    props = _cached_properties(cfg, point, folder, warnings)
    nan = math.nan
    return TunePoint(
        key=_key(cfg, point, seeds[0]),
        params=point,
        path_rms_mm=float(np.mean([m.path_rms_mm for m in ok])) if ok else nan,
        path_max_mm=float(np.mean([m.path_max_mm for m in ok])) if ok else nan,
        output_std_rad=props["output_std_rad"],
        response_time_s=props["response_time_s"],
        offset_response_s=props["offset_response_s"],
        runs=len(ok),
        errors=tuple(r.error for r in recs if r.error),
    )


def count_runs(grid: Grid, search: int | None) -> int:
    """How many runs a sweep makes: the points and the reference (or the search's trials), per seed."""
    return (search or len(grid.points()) + 1) * len(grid.seeds)


def tune_grid(
    cfg: C.ScenarioConfig,
    grid: Grid,
    *,
    out_dir: Path | None = None,
    jobs: int | None = None,
    execute: Callable[[list[Job], int], Iterator[JobResult]] = LOCAL,
    on_result: Callable[[JobResult], None] | None = None,
    source: str | None = None,
) -> TuneResult:
    """Sweep the grid (plus the scenario's own setting as the reference); write tune.json/csv/png.

    ``source``: the scenario file, which each run's error names (``run_points``).
    """
    folder = tune_folder(cfg, out_dir)
    points = grid.points()
    reference = {"model": cfg.kf.model, **{p: getattr(cfg.kf, p) for p in grid.values}}
    all_points = points + ([reference] if reference not in points else [])
    warnings: list[str] = []
    done, computed = run_points(
        cfg,
        all_points,
        grid.seeds,
        folder,
        jobs=jobs,
        execute=execute,
        on_result=on_result,
        properties=True,
        plot_after=True,
        source=source,
        warnings=warnings,
    )
    rows = [_summarize_point(cfg, p, grid.seeds, done, folder, warnings) for p in points]
    rows.sort(key=lambda r: (r.runs == 0 or math.isnan(r.path_rms_mm), r.path_rms_mm))
    base = _summarize_point(cfg, reference, grid.seeds, done, folder, warnings)
    total = len(all_points) * len(grid.seeds)
    result = TuneResult(tuple(rows), folder, computed, base, total=total, warnings=tuple(warnings))
    write_tune(result, grid)
    return result


def write_tune(result: TuneResult, grid: Grid) -> None:
    """tune.json, tune.csv and tune.png in the sweep folder."""
    folder = result.out_dir
    data = {
        "seeds": list(grid.seeds),
        "swept": {**grid.values, "model": grid.models},
        "best": asdict(result.best) if result.best else None,
        "failed_points": len([p for p in result.points if p.errors]),
        "reference": asdict(result.baseline) if result.baseline else None,
        "points": [asdict(p) for p in result.points],
    }
    write_json(folder / "tune.json", data, default=str)
    f = io.StringIO(newline="")
    w = csv.writer(f)
    # every number of the table and of tune.json's points (offset_response_s last: older columns keep places)
    w.writerow(
        [
            "rank",
            "model",
            *PARAMS,
            "path_rms_mm",
            "path_max_mm",
            "output_std_rad",
            "response_time_s",
            "offset_response_s",
        ]
    )
    for i, p in enumerate(result.points, 1):
        w.writerow(
            [
                i,
                p.params["model"],
                *(p.params.get(k, "") for k in PARAMS),
                p.path_rms_mm,
                p.path_max_mm,
                p.output_std_rad,
                p.response_time_s,
                p.offset_response_s,
            ]
        )
    write_text(folder / "tune.csv", f.getvalue())
    plot_tune(result, grid, folder / "tune.png")


def plot_tune(result: TuneResult, grid: Grid, path: Path) -> None:
    """Path RMS and response time against Q, one curve per R (and model)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 4.2))
    FigureCanvasAgg(fig)  # the figure's own canvas: the caller's pyplot backend is never switched
    a1, a2, a3 = fig.subplots(1, 3)
    xname = "q" if "q" in grid.values else next(iter(grid.values), None)
    if xname is not None:
        curves: dict[str, list[TunePoint]] = {}
        for p in result.points:
            if xname not in p.params:
                continue  # e.g. q_bias for the thesis model
            label = ", ".join(
                f"{k}={v:g}" if isinstance(v, float) else f"{v}" for k, v in p.params.items() if k != xname
            )
            curves.setdefault(label, []).append(p)
        for label, pts in sorted(curves.items()):
            pts.sort(key=lambda p: p.params[xname])
            x = [p.params[xname] for p in pts]
            a1.plot(x, [p.path_rms_mm for p in pts], "o-", label=label, ms=3)
            a2.plot(x, [p.output_std_rad for p in pts], "o-", label=label, ms=3)
            a3.plot(x, [p.response_time_s for p in pts], "o-", label=label, ms=3)
            a3.plot(x, [p.offset_response_s for p in pts], "x--", label=f"{label} (offset)", ms=3)
        for a in (a1, a2, a3):
            a.set_xscale("log")
            a.set_xlabel(xname)
        if all(p.output_std_rad > 0 for p in result.points):
            a2.set_yscale("log")
    a1.set(title="path error RMS", ylabel="mm")
    a2.set(title="steady output std", ylabel="rad")
    a3.set(title="filter response time (5 %)", ylabel="s")
    a1.legend(fontsize=7)
    if a3.lines:  # two curves per setting here (response, offset response): unreadable without a key
        a3.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


# ------------------------------------------------------------------------------------------ search


@dataclass(frozen=True)
class FailedTrial:
    """A search trial with a failed run: Optuna keeps only its state, the user needs what went wrong."""

    number: int  # the trial's number in the Optuna study
    params: dict
    errors: tuple[str, ...]  # each failed run's error text (its first line is what is printed)


@dataclass(frozen=True)
class SearchResult:
    """A finished ``--search``: its best point, the study's finished trials, and this call's failures."""

    best: TunePoint | None  # None when no trial of the study finished
    finished: int  # COMPLETE trials in the study, earlier calls' included
    out_dir: Path
    failed: tuple[FailedTrial, ...] = ()
    #: the stored points not trusted and run again, each naming its file
    warnings: tuple[str, ...] = ()


def tune_search(
    cfg: C.ScenarioConfig,
    grid: Grid,
    trials: int,
    *,
    out_dir: Path | None = None,
    jobs: int | None = None,
    execute: Callable[[list[Job], int], Iterator[JobResult]] = LOCAL,
    on_result: Callable[[JobResult], None] | None = None,
    source: str | None = None,
) -> SearchResult:
    """Optuna TPE search over the grid's ranges (log-uniform between each sweep's ends).

    Returns the best point (None when no trial finished), how many trials of the study finished, the
    sweep folder, and this call's trials with a failed run. A trial none of whose runs finished, or one
    interrupted, is marked FAIL and counts in neither the best nor the finished ones; a trial with some
    seeds failed is told the mean of the others, and is reported failed as a grid point would be.

    The study lives in ``optuna.db`` (SQLite) in the sweep folder, so a search can be continued (the same
    command adds ``trials`` more) and inspected (``optuna-dashboard sqlite:///.../optuna.db``). Trials are
    asked :data:`SEARCH_BATCH` at a time, whatever ``jobs``, and run in parallel; each is a closed-loop run
    like a grid point. ``source``: the scenario file, which each run's error names (``run_points``).
    """
    # before the study or its folder is made: each trial is a closed-loop run per seed
    preflight.check_run_count(
        trials * len(grid.seeds),
        f"--search {trials} x {len(grid.seeds)} seed(s) gives",
        "fewer trials or seeds (the same command continues a search: run it again for more)",
        lambda: preflight.estimate_run_s(cfg, source or cfg.name),
    )
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    folder = tune_folder(cfg, out_dir)
    storage = f"sqlite:///{(folder / 'optuna.db').resolve()}"
    sampler = optuna.samplers.TPESampler(seed=cfg.seed)
    study = optuna.create_study(
        study_name=cfg.name, storage=storage, load_if_exists=True, sampler=sampler, direction="minimize"
    )
    failed = optuna.trial.TrialState.FAIL
    for stale in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(stale.number, state=failed)  # left by a process that was killed mid-trial
    workers = jobs or default_jobs()
    remaining = trials
    failed_trials: list[FailedTrial] = []
    warnings: list[str] = []
    while remaining > 0:
        # A fixed batch, not one per worker: TPE suggests from the trials told so far, so a batch size that
        # followed the core count would give another machine another search.
        batch = [study.ask() for _ in range(min(SEARCH_BATCH, remaining))]
        points = []
        for trial in batch:
            point = {
                "model": trial.suggest_categorical("model", grid.models)
                if len(grid.models) > 1
                else grid.models[0]
            }
            for name, vals in grid.values.items():
                lo, hi = min(vals), max(vals)
                v = trial.suggest_float(name, lo, hi, log=True) if hi > lo else lo
                point[name] = float(f"{v:.6g}")
            points.append(point)
        try:
            done, _ = run_points(
                cfg,
                points,
                grid.seeds,
                folder,
                jobs=workers,
                execute=execute,
                on_result=on_result,
                source=source,
                warnings=warnings,
            )
        except BaseException:
            # An interrupted trial has no value: it must not stay RUNNING nor count as one of the N.
            for trial in batch:
                study.tell(trial, state=failed)
            raise
        for trial, point in zip(batch, points, strict=True):
            recs = [done[_key(cfg, point, s)] for s in grid.seeds]
            vals = [r.summary.metrics.path_rms_mm for r in recs if r.summary]
            errors = tuple(r.error for r in recs if r.error)
            if errors:
                failed_trials.append(FailedTrial(trial.number, point, errors))
            if vals:
                study.tell(trial, float(np.mean(vals)))
            else:
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
        remaining -= len(batch)
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not complete:
        return SearchResult(None, 0, folder, tuple(failed_trials), tuple(warnings))
    best = study.best_trial
    point = {"model": best.params.get("model", grid.models[0])}
    for name, vals in grid.values.items():
        point[name] = float(f"{best.params.get(name, min(vals)):.6g}")
    done, _ = run_points(
        cfg, [point], grid.seeds, folder, jobs=1, execute=execute, source=source, warnings=warnings
    )
    best_point = _summarize_point(cfg, point, grid.seeds, done, folder, warnings)
    return SearchResult(best_point, len(complete), folder, tuple(failed_trials), tuple(warnings))


# ---------------------------------------------------------------------------------------- measure R


def measure_r(
    cfg: C.ScenarioConfig, duration_s: float = 10.0, source: str | None = None
) -> dict[str, list[float]]:
    """Hold the robot still and measure the variance per joint of the encoder and iGPS-IK angles (rad^2).

    As the thesis did (5.2.4): in a static configuration, what the two sensors deliver to the filter.
    ``source``: the scenario file, which the hold's errors name (as ``run_scenario``'s do).
    """
    from igps_cli.io.recorder import NullRecorder
    from igps_cli.runner import Simulation
    from igps_cli.strategies import Strategy

    class _Recording(Strategy):
        """No correction; keeps what the two sensors deliver to the filter: encoder and iGPS-IK angles."""

        def __init__(self, *args) -> None:
            super().__init__(*args)
            self.enc: list[np.ndarray] = []
            self.ik_q: list[np.ndarray] = []

        def observe(self, tick) -> None:
            self.enc.append(tick.encoder.q)
            for r in tick.poses:
                q = self.ctx.ik.solve(r.T_base, tick.encoder.q)
                if q is not None:
                    self.ik_q.append(q)

    static = C.with_overrides(cfg, {"strategy": "none"}, "measure-r")
    with naming_errors(source):  # the hold is a run of the scenario: its errors name the file as a run's
        sim = Simulation(static, NullRecorder(), strategy_factory=_Recording)
        rec = sim.strategy
        try:
            q0, _ = sim.start([])
            sim.power_up(q0)
            sim.hold(q0, 1.0, scored=None)  # settle first
            rec.enc.clear()
            rec.ik_q.clear()
            sim.hold(q0, duration_s, scored=None)
        finally:
            sim.close()
    enc, ik = np.array(rec.enc), np.array(rec.ik_q)
    return {
        "encoder_var_rad2": enc.var(axis=0, ddof=1).tolist(),
        "igps_ik_var_rad2": ik.var(axis=0, ddof=1).tolist(),
        "encoder_readings": [len(enc)],
        "igps_readings": [len(ik)],
    }
