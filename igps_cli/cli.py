"""The ``igps`` command line: a thin skin over the library (parse, call one function, render, exit code).

Exit codes: 0 ok, 1 an expectation failed, 2 bad input, 130/143 interrupted (SIGINT/SIGTERM).
"""

from __future__ import annotations

import json
import os
import signal
import sys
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
    """Turn SIGINT/SIGTERM into an exception inside the simulation loop, so files are finalized."""

    def __enter__(self):
        from igps_cli.runner import raise_interrupted

        self._old = {s: signal.signal(s, raise_interrupted) for s in (signal.SIGINT, signal.SIGTERM)}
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
        with _SignalGuard(), _progress(show, f"{cfg.name} ({cfg.strategy})") as tick:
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


class _progress:
    """A rich progress bar over simulated time (off when not a TTY or with --quiet)."""

    def __init__(self, show: bool, label: str) -> None:
        self.show = show
        self.label = label

    def __enter__(self):
        if not self.show:
            return None
        from rich.progress import Progress, TextColumn, TimeElapsedColumn

        self._p = Progress(
            TextColumn("{task.description}"),
            TextColumn("sim {task.completed:.1f} s"),
            TimeElapsedColumn(),
            console=err_console,
            transient=True,
        )
        self._p.start()
        task = self._p.add_task(self.label, total=None)
        return lambda t: self._p.update(task, completed=t)

    def __exit__(self, *exc):
        if self.show:
            self._p.stop()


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
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Run every strategy on the same scenario and seed; one table like thesis Tables 6.1/6.2."""
    from igps_cli.experiments import compare as run_compare
    from igps_cli.experiments import compare_to_dict
    from igps_cli.runner import Interrupted

    try:
        cfg = _load(scenario, set_, seed)
        names = [s.strip() for s in strategies.split(",")] if strategies else None
        total = (len(names or C.STRATEGIES) + (0 if not names or "none" in names else 1)) * seeds
        show = not quiet and not json_ and sys.stderr.isatty()
        with _SignalGuard(), _run_progress(show, total) as advance:
            result = run_compare(
                cfg, strategies=names, n_seeds=seeds, jobs=jobs, out_dir=out, on_result=advance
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


class _run_progress:
    """A rich progress bar over runs, with ETA (off when not a TTY or with --quiet)."""

    def __init__(self, show: bool, total: int) -> None:
        self.show = show
        self.total = total

    def __enter__(self):
        if not self.show:
            return None
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self._p = Progress(
            TextColumn("runs"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            console=err_console,
            transient=True,
        )
        self._p.start()
        task = self._p.add_task("runs", total=self.total)
        return lambda _result: self._p.advance(task)

    def __exit__(self, *exc):
        if self.show:
            self._p.stop()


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
    set_: SetOpt = None,
    strategy: StrategyOpt = None,
    out: OutOpt = None,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
) -> None:
    """Sweep (or search) the Kalman-filter tuning on the closed loop; recommend the best setting."""
    from igps_cli import tuning
    from igps_cli.runner import Interrupted

    try:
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
        with _SignalGuard(), _run_progress(show, n_runs) as advance:
            if search:
                best, n_trials, folder = tuning.tune_search(
                    cfg, grid, search, out_dir=out, jobs=jobs, on_result=advance
                )
                result = None
            else:
                result = tuning.tune_grid(cfg, grid, out_dir=out, jobs=jobs, on_result=advance)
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
