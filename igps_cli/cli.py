"""The ``igps`` command line: a thin skin over the library (parse, call one function, render, exit code).

Exit codes: 0 ok, 1 an expectation failed, 2 bad input, 130/143 interrupted (SIGINT/SIGTERM).
"""

from __future__ import annotations

import json
import os
import signal
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from igps_cli import config as C
from igps_cli.errors import IgpsError

app = typer.Typer(
    help="Simulated experiments on end-effector (iGPS) feedback for a UR5: run, compare, tune, batch.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
# Piped output (CI logs, files) gets a wide table instead of rich's 80-column default.
console = Console(width=None if sys.stdout.isatty() else 120)
err_console = Console(stderr=True, width=None if sys.stderr.isatty() else 120)

ConfigArg = Annotated[Path, typer.Argument(help="Scenario YAML file.", show_default=False)]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a key by dotted path, e.g. sensors.igps.rate_hz=20."),
]
OutOpt = Annotated[Path | None, typer.Option("--out", help="Parent folder of run folders (default: runs/).")]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Shortcut for --set seed=N.")]
StrategyOpt = Annotated[str | None, typer.Option("--strategy", help="Shortcut for --set strategy=S.")]
QuietOpt = Annotated[bool, typer.Option("--quiet", help="No progress bar.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")]
ExecutorOpt = Annotated[
    str, typer.Option("--executor", help="Where runs execute: local (process pool) or dask.")
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler", help="Dask scheduler address, e.g. tcp://HOST:8786 (default: a local Dask cluster)."
    ),
]


def _fail(message: str, code: int = 2) -> typer.Exit:
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, markup=True, soft_wrap=True)
    return typer.Exit(code)


def _overrides(sets: list[str] | None, seed: int | None = None, strategy: str | None = None) -> dict:
    out: dict = {}
    for item in sets or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise C.ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. sensors.igps.rate_hz=20")
        out[key.strip()] = C.parse_value(value)
    if seed is not None:
        out["seed"] = seed
    if strategy is not None:
        out["strategy"] = strategy
    return out


def _load(path: Path, sets, seed=None, strategy=None) -> C.ScenarioConfig:
    return C.load_config(path, _overrides(sets, seed, strategy))


def metrics_table(title: str, rows: list[tuple[str, str]]) -> Table:
    """A two-column table of named numbers."""
    table = Table(title=title, title_justify="left")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in rows:
        table.add_row(name, value)
    return table


def _summary_rows(summary: dict) -> list[tuple[str, str]]:
    m = summary.get("metrics", {})
    rows = [
        ("path error max (mm)", f"{m['path_max_mm']:.3f}"),
        ("path error RMS (mm)", f"{m['path_rms_mm']:.3f}"),
        ("path error RMS x / y / z (mm)", " / ".join(f"{v:.3f}" for v in m["path_rms_axis_mm"])),
        ("tracking error max (mm)", f"{m['tracking_max_mm']:.3f}"),
        ("tracking error RMS (mm)", f"{m['tracking_rms_mm']:.3f}"),
    ]
    if m.get("target_position_mm"):
        rows.append(("target error max (mm)", f"{m['target_error_max_mm']:.3f}"))
        rows.append(("target orientation max (deg)", f"{max(m['target_orientation_deg']):.4f}"))
    tr = summary.get("trajectory", {})
    rows += [
        ("trajectory duration (s)", f"{tr.get('duration_s', 0):.2f}"),
        (
            "planning + parametrization (s)",
            f"{tr.get('planning_time_s', 0) + tr.get('parametrization_time_s', 0):.2f}",
        ),
        (
            "simulated (s) / wall (s)",
            f"{summary.get('sim_duration_s', 0):.2f} / {summary['wall_time_s']:.2f}",
        ),
    ]
    s = summary.get("sensors", {})
    rows.append(("iGPS readings (dropped)", f"{s.get('igps_readings', 0)} ({s.get('igps_dropped', 0)})"))
    return rows


class _SignalGuard:
    """SIGINT/SIGTERM stop the work cleanly, so logs are finalized and run folders marked.

    ``simulating``: this process runs the simulation itself, so the signal is noted and the loop stops at
    its next control tick (a safe point); otherwise (a sweep waiting on workers) it stops at once.
    """

    def __init__(self, simulating: bool = False) -> None:
        self.simulating = simulating

    def __enter__(self):
        from igps_cli.runner import raise_interrupted, request_stop

        handler = request_stop if self.simulating else raise_interrupted
        self._old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)


@app.command()
def run(
    scenario: ConfigArg,
    set_: SetOpt = None,
    out: OutOpt = None,
    seed: SeedOpt = None,
    strategy: StrategyOpt = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Run one scenario and print its end-effector error summary."""
    from igps_cli.runner import Interrupted, run_scenario

    try:
        cfg = _load(scenario, set_, seed, strategy)
        show = not quiet and not json_ and sys.stderr.isatty()
        with _SignalGuard(simulating=True), _progress(show, f"{cfg.name} ({cfg.strategy})") as tick:
            result = run_scenario(cfg, out_dir=out, progress=tick)
    except Interrupted as e:
        raise _fail(f"interrupted ({e}); the run folder is marked incomplete", 128 + e.signum) from None
    except IgpsError as e:
        raise _fail(str(e)) from None
    for w in result.summary.get("warnings", []):
        err_console.print(f"[yellow]warning:[/] {w}", highlight=False)
    if json_:
        print(json.dumps(result.summary))
    else:
        console.print(
            metrics_table(
                f"{cfg.name}: strategy {cfg.strategy}, seed {cfg.seed}", _summary_rows(result.summary)
            )
        )
        console.print(f"run folder: {result.run_dir}", highlight=False)
    for e in result.summary.get("expectations", []):
        if e["ok"]:
            console.print(f"[green]expectation holds:[/] {e['message']}", highlight=False)
        else:
            err_console.print(f"[bold red]expectation failed:[/] {e['message']}", highlight=False)
    if result.summary.get("expectations_failed"):
        raise typer.Exit(1)


@contextmanager
def _progress(show: bool, label: str, total: int | None = None):
    """A rich progress bar (off when not a TTY or with --quiet), yielding the callback that moves it.

    Without ``total`` it shows simulated time (the callback takes seconds); with one it counts finished
    runs with an ETA (the callback takes a result).
    """
    if not show:
        yield None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    if total is None:
        columns = (
            TextColumn("{task.description}"),
            TextColumn("sim {task.completed:.1f} s"),
            TimeElapsedColumn(),
        )
    else:
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*columns, console=err_console, transient=True) as bar:
        task = bar.add_task(label, total=total)
        if total is None:
            yield lambda t: bar.update(task, completed=t)
        else:
            yield lambda _result: bar.advance(task)


def _pm(v: tuple[float, float] | None, n: int, fmt: str = ".3f") -> str:
    if v is None:
        return "-"
    return f"{v[0]:{fmt}}" if n <= 1 else f"{v[0]:{fmt}} ± {v[1]:{fmt}}"


@app.command()
def compare(
    scenario: ConfigArg,
    strategies: Annotated[
        str | None, typer.Option("--strategies", help="Comma-separated subset, e.g. none,joint_traj.")
    ] = None,
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="Repeat over N seeds (mean ± std).")] = 1,
    jobs: Annotated[
        int | None, typer.Option("--jobs", min=1, help="Parallel runs (default: all cores).")
    ] = None,
    set_: SetOpt = None,
    out: OutOpt = None,
    seed: SeedOpt = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Run every strategy on the same scenario and seed; one table like thesis Tables 6.1/6.2."""
    from igps_cli.executors import make_executor
    from igps_cli.experiments import compare as run_compare
    from igps_cli.experiments import compare_to_dict
    from igps_cli.runner import Interrupted
    from igps_cli.strategies import registry

    try:
        execute = make_executor(executor, scheduler=scheduler, jobs=jobs)
        cfg = _load(scenario, set_, seed)
        names = [s.strip() for s in strategies.split(",")] if strategies else None
        total = (len(names or registry()) + (0 if not names or "none" in names else 1)) * seeds
        show = not quiet and not json_ and sys.stderr.isatty()
        with _SignalGuard(), _progress(show, "runs", total) as advance:
            result = run_compare(
                cfg,
                strategies=names,
                n_seeds=seeds,
                jobs=jobs,
                out_dir=out,
                on_result=advance,
                execute=execute,
            )
    except Interrupted as e:
        raise _fail(f"interrupted ({e}); finished runs are kept", 128 + e.signum) from None
    except IgpsError as e:
        raise _fail(str(e)) from None
    if json_:
        print(json.dumps(compare_to_dict(result)))
        return
    n = len(result.seeds)
    seeds_txt = f"seed {result.seeds[0]}" if n == 1 else f"seeds {result.seeds[0]}..{result.seeds[-1]}"
    table = Table(title=f"{cfg.name}: path error by strategy ({seeds_txt})", title_justify="left")
    for col in (
        "strategy",
        "max (mm)",
        "RMS (mm)",
        "RMS % of baseline",
        "target RMS (mm)",
        "target %",
        "run time (s)",
    ):
        table.add_column(col, justify="left" if col == "strategy" else "right")
    for row in result.rows:
        table.add_row(
            row.strategy,
            _pm(row.path_max_mm, n),
            _pm(row.path_rms_mm, n),
            _pm(row.rms_percent_of_baseline, n, ".1f"),
            _pm(row.target_rms_mm, n),
            _pm(row.target_percent_of_baseline, n, ".1f"),
            f"{row.wall_s:.1f}",
        )
    console.print(table)
    for row in result.rows:
        for e in row.errors:
            err_console.print(f"[bold red]{row.strategy} failed:[/] {e}", highlight=False)
    console.print(
        f"compare folder: {result.out_dir}  (compare.json, compare.png, one run folder per run)",
        highlight=False,
    )
    if any(row.errors for row in result.rows):
        raise typer.Exit(1)


@app.command()
def batch(
    paths: Annotated[
        list[Path],
        typer.Argument(
            help="Scenario files, folders (searched recursively for *.yaml), globs, or batch files "
            "(a YAML with scenarios: and matrix:).",
            show_default=False,
        ),
    ],
    matrix: Annotated[
        Path | None,
        typer.Option(
            "--matrix",
            help="Matrix YAML: strategy: [...], seed: [...], set: {dotted.key: [...]}; runs the product.",
        ),
    ] = None,
    set_: SetOpt = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", min=1, help="Parallel runs (default: all cores).")
    ] = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    out: Annotated[
        Path, typer.Option("--out", help="Batch folder: batch.json, results/, one run folder per run.")
    ] = Path("runs/batch"),
    junit: Annotated[Path | None, typer.Option("--junit", help="Write a JUnit XML report here.")] = None,
    markdown: Annotated[
        Path | None,
        typer.Option("--markdown", help="Write a Markdown summary here (for $GITHUB_STEP_SUMMARY)."),
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Skip runs whose results are already in --out.")
    ] = False,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Run many scenarios (and a matrix of variants) in parallel; exit 1 if an expectation fails.

    Every run is validated before any starts (exit 2 lists every invalid file). Results are written as
    each run finishes; --resume skips the runs already done.
    """
    from rich.markup import escape

    from igps_cli import batch as B
    from igps_cli.executors import make_executor
    from igps_cli.runner import Interrupted

    try:
        execute = make_executor(executor, scheduler=scheduler, jobs=jobs)
        plan = B.plan_batch(
            paths, matrix=B.load_matrix(matrix) if matrix is not None else None, overrides=_overrides(set_)
        )
        show = not quiet and not json_ and sys.stderr.isatty()
        with _SignalGuard(), _progress(show, "runs", len(plan)) as advance:
            result = B.run_batch(
                plan, out_dir=out, jobs=jobs, execute=execute, resume=resume, on_result=advance
            )
        if junit is not None:
            B.write_report(junit, B.junit_xml(result))
        if markdown is not None:
            B.write_report(markdown, B.markdown_summary(result))
    except Interrupted as e:
        raise _fail(
            f"interrupted ({e}); finished runs are kept, --resume continues", 128 + e.signum
        ) from None
    except B.InvalidBatch as e:
        for problem in e.problems:
            err_console.print(f"[bold red]invalid:[/] {escape(problem)}", highlight=False, soft_wrap=True)
        raise _fail(f"{len(e.problems)} problem(s) in the batch; nothing was run") from None
    except IgpsError as e:
        raise _fail(str(e)) from None
    if json_:
        print(json.dumps(B.result_to_dict(result)))
        raise typer.Exit(result.exit_code)
    rows = B.table_rows(result)
    table = Table(
        title=f"igps batch: {len(rows)} runs, {result.passed} passed, {result.failed} failed, "
        f"{result.errors} errors ({result.computed} computed, {result.reused} reused)",
        title_justify="left",
    )
    with_overrides = any(r.overrides for r in rows)
    columns = ["scenario", "strategy", "seed", *(["overrides"] if with_overrides else [])]
    columns += ["path RMS (mm)", "path max (mm)", "expectations", "wall (s)"]
    for col in columns:
        table.add_column(
            col,
            justify="right" if "(" in col or col == "seed" else "left",
            overflow="fold" if col in ("scenario", "overrides") else "ellipsis",
        )
    style = {"passed": "green", "failed": "bold red", "error": "bold red"}
    for r in rows:
        table.add_row(
            escape(r.scenario),
            r.strategy,
            r.seed,
            *([escape(r.overrides)] if with_overrides else []),
            r.path_rms_mm,
            r.path_max_mm,
            f"[{style[r.status]}]{r.expectations}[/]" + (" (reused)" if r.reused else ""),
            r.wall_s,
        )
    console.print(table)
    for r in rows:
        what = "expectation failed" if r.status == "failed" else "run failed"
        for d in r.detail:
            err_console.print(
                f"[bold red]{what}:[/] {escape(f'{r.scenario} [{r.label}]: {d}')}",
                highlight=False,
                soft_wrap=True,
            )
    console.print(
        f"batch folder: {result.out_dir}  (batch.json, results/, one run folder per run)", highlight=False
    )
    raise typer.Exit(result.exit_code)


@app.command()
def validate(scenario: ConfigArg, set_: SetOpt = None) -> None:
    """Check a scenario file without running it."""
    try:
        cfg = _load(scenario, set_)
    except IgpsError as e:
        raise _fail(str(e)) from None
    console.print(
        f"{scenario}: valid ({cfg.trajectory.mode}, strategy {cfg.strategy}, seed {cfg.seed})",
        highlight=False,
    )


SweepOpt = Annotated[str | None, typer.Option(help="List a,b,c or log range lo:hi:n, e.g. 1e-9:1e-3:13.")]


@app.command("tune-kf")
def tune_kf(
    scenario: ConfigArg,
    q: SweepOpt = None,
    q_bias: SweepOpt = None,
    r_encoder: SweepOpt = None,
    r_igps: SweepOpt = None,
    model: Annotated[str | None, typer.Option(help="Filter models to sweep, e.g. thesis,bias.")] = None,
    seeds: Annotated[int | None, typer.Option(min=1, help="Runs per point over N seeds (mean).")] = None,
    search: Annotated[
        int | None, typer.Option(min=1, help="N trials of an Optuna search instead of the grid.")
    ] = None,
    measure_r: Annotated[
        bool, typer.Option("--measure-r", help="Hold still and measure R of both sensors.")
    ] = False,
    jobs: Annotated[
        int | None, typer.Option("--jobs", min=1, help="Parallel runs (default: all cores).")
    ] = None,
    executor: ExecutorOpt = "local",
    scheduler: SchedulerOpt = None,
    set_: SetOpt = None,
    strategy: StrategyOpt = None,
    out: OutOpt = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Sweep (or search) the Kalman-filter tuning on the closed loop; recommend the best setting."""
    from igps_cli import tuning
    from igps_cli.executors import make_executor
    from igps_cli.runner import Interrupted

    try:
        execute = make_executor(executor, scheduler=scheduler, jobs=jobs)
        cfg = _load(scenario, set_, None, strategy)
        if measure_r:
            r = tuning.measure_r(cfg)
            if json_:
                print(json.dumps(r))
                return
            table = Table(
                title=f"{cfg.name}: measured R (static, {r['encoder_readings'][0]} encoder and "
                f"{r['igps_readings'][0]} iGPS-IK readings)",
                title_justify="left",
            )
            table.add_column("joint")
            table.add_column("R_encoder (rad^2)", justify="right")
            table.add_column("R_igps (rad^2)", justify="right")
            for i, (a, b) in enumerate(zip(r["encoder_var_rad2"], r["igps_ik_var_rad2"], strict=True)):
                table.add_row(str(i + 1), f"{a:.3e}", f"{b:.3e}")
            console.print(table)
            enc = ", ".join(f"{v:.2e}" for v in r["encoder_var_rad2"])
            ik = ", ".join(f"{v:.2e}" for v in r["igps_ik_var_rad2"])
            console.print(
                f"paste into the scenario:\nkf:\n  r_encoder: [{enc}]\n  r_igps: [{ik}]", highlight=False
            )
            return
        grid = tuning.make_grid(
            cfg, {"q": q, "q_bias": q_bias, "r_encoder": r_encoder, "r_igps": r_igps}, model, seeds
        )
        n_runs = (search or len(grid.points()) + 1) * len(grid.seeds)
        show = not quiet and not json_ and sys.stderr.isatty()
        with _SignalGuard(), _progress(show, "runs", n_runs) as advance:
            if search:
                best, n_trials, folder = tuning.tune_search(
                    cfg, grid, search, out_dir=out, jobs=jobs, execute=execute, on_result=advance
                )
                result = None
            else:
                result = tuning.tune_grid(
                    cfg, grid, out_dir=out, jobs=jobs, execute=execute, on_result=advance
                )
    except Interrupted as e:
        raise _fail(
            f"interrupted ({e}); finished points are kept, run the same command to resume", 128 + e.signum
        ) from None
    except IgpsError as e:
        raise _fail(str(e)) from None
    if search:
        if json_:
            print(json.dumps({"best": best.__dict__, "trials": n_trials, "folder": str(folder)}, default=str))
            return
        console.print(
            f"best of {n_trials} trials: {_params(best.params)}: path RMS {best.path_rms_mm:.3f} mm, "
            f"max {best.path_max_mm:.3f} mm",
            highlight=False,
        )
        console.print(f"study: {folder / 'optuna.db'}", highlight=False)
        return
    if json_:
        print((result.out_dir / "tune.json").read_text())
        return
    table = Table(
        title=f"{cfg.name}: {cfg.strategy}, {len(result.points)} points, seeds {list(grid.seeds)}",
        title_justify="left",
    )
    for col in (
        "",
        "setting",
        "path RMS (mm)",
        "path max (mm)",
        "output std (rad)",
        "response (s)",
        "offset response (s)",
    ):
        table.add_column(col, justify="left" if col in ("", "setting") else "right", no_wrap=col == "setting")

    def cells(p) -> tuple[str, ...]:
        return (
            f"{p.path_rms_mm:.3f}",
            f"{p.path_max_mm:.3f}",
            f"{p.output_std_rad:.2e}",
            f"{p.response_time_s:.3f}",
            f"{p.offset_response_s:.3f}",
        )

    for i, p in enumerate(result.points):
        table.add_row("best" if i == 0 else str(i + 1), _params(p.params), *cells(p))
    b = result.baseline
    table.add_row("ref", _params(b.params) + " (scenario)", *cells(b), style="dim")
    console.print(table)
    console.print(
        f"{result.computed} runs computed, the rest resumed from {result.out_dir} "
        f"(tune.json, tune.csv, tune.png)",
        highlight=False,
    )


def _params(p: dict) -> str:
    """``bias q=1e-08 q_bias=1e-07``: the model, then the swept values."""
    rest = " ".join(f"{k}={v:g}" for k, v in p.items() if k != "model")
    return f"{p.get('model', '')} {rest}".strip()


KfConfigArg = Annotated[
    Path, typer.Argument(help="kf-test YAML file, e.g. configs/kf_delayed.yaml.", show_default=False)
]


@app.command("kf-test")
def kf_test(
    config: KfConfigArg, set_: SetOpt = None, seed: SeedOpt = None, out: OutOpt = None, json_: JsonOpt = False
) -> None:
    """The thesis's Kalman-filter tests (section 5.2): RMS error of each sensor and of the fused output."""
    from igps_cli.kftest import load_kf_test, run_kf_test

    try:
        result = run_kf_test(load_kf_test(config, _overrides(set_, seed)), out_dir=out)
    except IgpsError as e:
        raise _fail(str(e)) from None
    if json_:
        print(json.dumps(result.summary))
        return
    cfg = result.config
    table = Table(
        title=f"{cfg.name}: f_o = {cfg.output_rate_hz:g} Hz, {cfg.duration_s:g} s, seed {cfg.seed}",
        title_justify="left",
    )
    for column in ("sensor", "rate (Hz)", "delay (s)", "RMS error"):
        table.add_column(column, justify="left" if column == "sensor" else "right")
    for name, rate_hz, delay_s, rms in result.rows():
        table.add_row(name, f"{rate_hz:g}", f"{delay_s:g}", f"{rms:.4f}")
    console.print(table)
    console.print(
        f"after all readings arrived: RMS {result.rms_final:.4f}; "
        f"the filter predicts {result.rms_predicted:.4f}",
        highlight=False,
    )
    for line in result.warnings:
        err_console.print(f"[yellow]warning:[/] {line}", highlight=False)
    console.print(f"run folder: {result.run_dir}", highlight=False)


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="A run folder or its log.mcap.", show_default=False)],
    json_: JsonOpt = False,
) -> None:
    """Recompute a run's metrics and plots from its log alone, and check them against summary.json."""
    from igps_cli.report import report as make_report

    try:
        r = make_report(run_dir)
    except IgpsError as e:
        raise _fail(str(e)) from None
    if json_:
        print(json.dumps({"metrics": r.metrics.to_dict(), "max_difference_mm": r.max_difference_mm}))
    else:
        m = r.metrics.to_dict()
        rows = [
            ("path error max (mm)", f"{m['path_max_mm']:.6f}"),
            ("path error RMS (mm)", f"{m['path_rms_mm']:.6f}"),
            ("tracking error RMS (mm)", f"{m['tracking_rms_mm']:.6f}"),
            ("motion samples", str(m["samples"])),
        ]
        if m["target_position_mm"]:
            rows.append(("target error max (mm)", f"{m['target_error_max_mm']:.6f}"))
        console.print(metrics_table(f"{r.log.parent.name}: rebuilt from the log", rows))
        if r.max_difference_mm is None:
            console.print("no summary.json metrics to compare with", highlight=False)
        else:
            console.print(
                f"summary.json ({r.summary_status}): largest difference {r.max_difference_mm:.2e}",
                highlight=False,
            )
        if r.plot:
            console.print(f"plot: {r.plot}", highlight=False)
    if r.max_difference_mm is not None and r.max_difference_mm > 1e-9:
        err_console.print("[bold red]the log and summary.json disagree[/]")
        raise typer.Exit(1)


@app.command()
def schema() -> None:
    """Print the JSON Schema of scenario files (for editors' YAML autocompletion)."""
    print(json.dumps(C.json_schema(), indent=2))


def main() -> None:
    """Console-script entry point."""
    # Bullet and ur-analytic-ik write warnings to C-level stdout; keep our stdout for tables and JSON.
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    app()
