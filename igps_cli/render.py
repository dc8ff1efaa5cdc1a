"""Tables for the terminal: results in, rich ``Table`` objects out; nothing here computes or prints.

With ``cli.py`` the only module that imports rich, so the library stays usable (and testable) without a
terminal, and a change of look touches one file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Group
from rich.markup import escape
from rich.table import Table

from igps_cli.errors import runs_text

if TYPE_CHECKING:
    from igps_cli.config import ScenarioConfig
    from igps_cli.experiments.batch import BatchResult, TableRow
    from igps_cli.experiments.budget import BudgetResult
    from igps_cli.experiments.comparison import CompareResult, SensorCompareResult
    from igps_cli.experiments.kftest import KfTestResult
    from igps_cli.experiments.tuning import Grid, TunePoint, TuneResult
    from igps_cli.report import Report
    from igps_cli.summary import Summary


def _shown_path(path: Path) -> str:
    """A path as a user would type it from here: relative to the working folder when under it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _joints_text(values: list | None) -> str:
    """``1-4`` or ``1,3``: the joints (numbered from 1, base first) that a per-joint list gives a value."""
    picked = [i + 1 for i, v in enumerate(values or []) if v]
    if len(picked) > 2 and picked == list(range(picked[0], picked[-1] + 1)):
        return f"{picked[0]}-{picked[-1]}"
    return ",".join(str(i) for i in picked)


def _value_text(v: object) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _robot_text(cfg: ScenarioConfig) -> str:
    """The arm model, its URDF and how the simulated (true) robot differs from it."""
    r, errors = cfg.robot, cfg.robot.errors
    flexible = _joints_text(errors.stiffness_nm_per_rad)
    true_robot = [
        f"flexible joints {flexible}" if flexible else "rigid joints",
        f"payload {r.payload_kg:g} kg",
    ]
    if (
        errors.origin_offset_mm
        or errors.origin_offset_deg
        or errors.origin_sigma_mm
        or errors.origin_sigma_deg
    ):
        true_robot.append("joint-origin errors")
    text = f"{r.model}, {_shown_path(r.urdf)} (true robot: {', '.join(true_robot)})"
    if r.controller_urdf is not None:
        text += f"; the controller uses {_shown_path(r.controller_urdf)}"
    return text


def _trajectory_text(cfg: ScenarioConfig) -> str:
    """The mode, how many targets it holds, where it starts and how fast it goes."""
    from igps_cli.config import read_poses_file

    t = cfg.trajectory
    if t.mode == "joints":
        targets = f"{len(t.joints)} joint target{'s' if len(t.joints) != 1 else ''}"
    else:
        from_file = len(read_poses_file(t.poses_file)) if t.poses_file is not None else 0
        n = len(t.waypoints) + from_file
        targets = f"{n} tool pose{'s' if n != 1 else ''}"
        if t.poses_file is not None:
            targets += f" ({from_file} from {_shown_path(t.poses_file)})"
    if t.start_joints is not None:
        start = "start_joints"
    else:  # the runner's rule: a pose mode starts on its first pose, a joints mode at HOME
        start = "the home configuration" if t.mode == "joints" else "the first pose"
    speed = (
        f"tool at most {t.max_tool_speed_m_s:g} m/s"
        if t.max_tool_speed_m_s
        else f"speed_scale {t.speed_scale:g}"
    )
    obstacles = f", {len(t.obstacles)} obstacle(s)" if t.obstacles else ""
    return f"{t.mode}: {targets}, starting at {start}, {speed}{obstacles}"


def _strategy_text(cfg: ScenarioConfig) -> str:
    """The strategy and the options its section sets (the others are its defaults; kf is the filter's)."""
    options = cfg.strategy_options()
    keys = sorted(options.model_fields_set - {"kf"}) if options is not None else []
    if not keys:
        return cfg.strategy
    return f"{cfg.strategy} ({', '.join(f'{k} {_value_text(getattr(options, k))}' for k in keys)})"


def _sensors_text(cfg: ScenarioConfig) -> str:
    """Each sensor's rate, and the external one's preset, noise, latency and stamp."""
    enc, ig = cfg.sensors.encoder, cfg.sensors.igps
    stamp = "on arrival" if ig.stamp == "arrival" else "at sampling"
    dropouts = f", {len(ig.dropouts)} dropout(s)" if ig.dropouts else ""
    return (
        f"encoder {enc.rate_hz:g} Hz; igps {ig.rate_hz:g} Hz (preset {ig.preset}: "
        f"{ig.position_noise_mm:g} mm noise, {ig.latency_s * 1e3:g} ms latency, stamped {stamp}{dropouts})"
    )


def _filter_text(cfg: ScenarioConfig) -> str:
    """The filter the run uses: ``kf:`` under the strategy's own ``kf`` keys (joint_loop has some)."""
    from igps_cli.config import strategy_kf_override, with_strategy_kf

    def variance(v: float | list[float]) -> str:
        return f"{v:g}" if isinstance(v, int | float) else "per joint"

    kf = with_strategy_kf(cfg).kf
    text = f"model {kf.model}, q {variance(kf.q)}, r_encoder {variance(kf.r_encoder)}"
    text += f", r_igps {variance(kf.r_igps)}"
    if kf.model != "thesis":
        text += f", q_bias {kf.q_bias:g}"
    override = strategy_kf_override(cfg)
    if override:
        text += f" ({', '.join(sorted(override))} from {cfg.strategy}.kf)"
    return text


def _expect_text(cfg: ScenarioConfig) -> str:
    """The bounds of ``expect:``, ``path_rms_mm <= 2``."""
    bounds = []
    for key in type(cfg.expect).model_fields:
        b = getattr(cfg.expect, key)
        if b is not None:
            sides = [f">= {b.min:g}"] if b.min is not None else []
            sides += [f"<= {b.max:g}"] if b.max is not None else []
            bounds.append(f"{key} {' and '.join(sides)}")
    return ", ".join(bounds) or "no bounds"


def scenario_lines(cfg: ScenarioConfig, source: str) -> list[str]:
    """``igps validate``: what the scenario holds, a line per section, every default filled in.

    An empty file is the default scenario; without this a user could not tell what it would run.
    """
    empty = " (empty: every value below is the default)" if not cfg.model_fields_set else ""
    rows = [
        ("robot", _robot_text(cfg)),
        ("trajectory", _trajectory_text(cfg)),
        ("strategy", _strategy_text(cfg)),
        ("sensors", _sensors_text(cfg)),
        ("filter", _filter_text(cfg)),
        (
            "run",
            f"seed {cfg.seed}; controller {cfg.controller.rate_hz:g} Hz, physics {cfg.sim.physics_hz:g} Hz; "
            f"runs written to {cfg.output.dir}/",
        ),
    ]
    if cfg.expect is not None:
        rows.append(("expect", _expect_text(cfg)))
    width = max(len(name) for name, _ in rows)
    return [f"{source}: valid scenario '{cfg.name}'{empty}"] + [f"  {n:<{width}}  {text}" for n, text in rows]


def metrics_table(title: str, rows: list[tuple[str, str]]) -> Table:
    """A two-column table of named numbers."""
    table = Table(title=title, title_justify="left")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in rows:
        table.add_row(name, value)
    return table


def summary_rows(summary: Summary) -> list[tuple[str, str]]:
    """The headline numbers of a finished run (``igps run``), formatted."""
    m = summary.metrics
    rows = [
        ("path error max (mm)", f"{m.path_max_mm:.3f}"),
        ("path error RMS (mm)", f"{m.path_rms_mm:.3f}"),
        ("path error RMS x / y / z (mm)", " / ".join(f"{v:.3f}" for v in m.path_rms_axis_mm)),
        ("tracking error max (mm)", f"{m.tracking_max_mm:.3f}"),
        ("tracking error RMS (mm)", f"{m.tracking_rms_mm:.3f}"),
    ]
    if m.sensor_samples:
        rows.append(
            (
                "path error seen by the sensor max / RMS (mm)",
                f"{m.sensor_path_max_mm:.3f} / {m.sensor_path_rms_mm:.3f}",
            )
        )
    if m.target_position_mm:
        rows.append(("target error max (mm)", f"{m.target_error_max_mm:.3f}"))
        rows.append(("target orientation max (deg)", f"{max(m.target_orientation_deg):.4f}"))
    sc = summary.scoring
    if sc is not None:
        first = "none" if sc.first_correction_s is None else f"{sc.first_correction_s:.3f}"
        rows.append(("scored from (s) / first correction (s)", f"{sc.scoring_start_s:.3f} / {first}"))
    tr = summary.trajectory
    planning_s = tr.planning_time_s + tr.parametrization_time_s if tr else 0
    rows += [
        ("trajectory duration (s)", f"{tr.duration_s if tr else 0:.2f}"),
        ("planning + parametrization (s)", f"{planning_s:.2f}"),
        ("simulated (s) / wall (s)", f"{summary.sim_duration_s or 0:.2f} / {summary.wall_time_s:.2f}"),
    ]
    s = summary.sensors
    readings, dropped = (s.igps_readings, s.igps_dropped) if s else (0, 0)
    rows.append(("iGPS readings (dropped)", f"{readings} ({dropped})"))
    return rows


def summary_table(summary: Summary) -> Table:
    """``igps run``'s table."""
    title = f"{summary.name}: strategy {summary.strategy}, seed {summary.seed}"
    return metrics_table(title, summary_rows(summary))


def _pm(v: tuple[float, float] | None, n: int, fmt: str = ".3f") -> str:
    if v is None:
        return "-"
    return f"{v[0]:{fmt}}" if n <= 1 else f"{v[0]:{fmt}} ± {v[1]:{fmt}}"


def spread_text(seeds: tuple[int, ...]) -> str:
    """What a table's ± spans: the seeds, and what a seed changes in a run."""
    from igps_cli.experiments.comparison import seeds_text

    return (
        f"±: standard deviation over the {len(seeds)} {seeds_text(seeds)}; each seed draws its own sensor "
        "and encoder noise and, where the scenario gives a *_sigma_* value, its own joint-origin, frame "
        "calibration and tool-offset errors (the same for every strategy of a seed)"
    )


#: compare's columns: header, the row's field, the format of its numbers; the first three are the true path
#: error, the rest as the external sensor saw it and at the targets
_COMPARE_COLUMNS = (
    ("max (mm)", "path_max_mm", ".3f"),
    ("RMS (mm)", "path_rms_mm", ".3f"),
    ("RMS %", "rms_percent_of_baseline", ".1f"),
    ("sensor max (mm)", "sensor_path_max_mm", ".3f"),
    ("sensor RMS (mm)", "sensor_path_rms_mm", ".3f"),
    ("sensor %", "sensor_rms_percent_of_baseline", ".1f"),
    ("target RMS (mm)", "target_rms_mm", ".3f"),
    ("target %", "target_percent_of_baseline", ".1f"),
)
_COMPARE_CAPTION = (
    "true: the real tool against the user's path; sensor: the same as the external sensor saw it "
    "(its noise, latency, calibration and tool-offset errors included; the thesis's real-UR5 tables "
    "were measured that way); %: of the baseline's (none) value"
)


def _compare_part(result: CompareResult, title: str, columns: tuple, with_time: bool) -> Table:
    """One compare table over ``columns``.

    With several seeds every cell stays on one line (a wrapped "x ±" over "y" reads as two rows); with one,
    the headers may wrap, as they must for all eight columns to fit.
    """
    n = len(result.seeds)
    table = Table(title=title, title_justify="left", caption_justify="left")
    # never cut: calibrated+none and calibrated+joint_traj must stay apart
    width = max((len(row.strategy) for row in result.rows), default=0)
    table.add_column("strategy", justify="left", no_wrap=True, min_width=max(width, len("strategy")))
    for header, _, _ in columns:
        table.add_column(header, justify="right", no_wrap=n > 1)
    if with_time:
        table.add_column("run time (s)", justify="right")
    for row in result.rows:
        failed = row.runs == 0  # no run finished: its path cells say so, as tune-kf's do, not "nan"
        cells = [
            "failed"
            if failed and field in ("path_max_mm", "path_rms_mm")
            else _pm(getattr(row, field), n, fmt)
            for _, field, fmt in columns
        ]
        table.add_row(row.strategy, *cells, *([f"{row.wall_s:.1f}"] if with_time else []))
    return table


def compare_table(result: CompareResult) -> Table | Group:
    """``igps compare``'s table, one row per strategy (mean ± std over the seeds).

    With several seeds each cell holds two numbers, and the eight columns no longer fit 120 columns (what
    igps prints into a pipe): rich wrapped every "x ± y" onto two lines. The table is then two, the true path
    error and what the sensor saw (with the targets), each with its strategy column.
    """
    from igps_cli.experiments.comparison import seeds_text

    name = f"{result.name} on a {result.arm}" if result.arm else result.name
    seeds = seeds_text(result.seeds)
    if len(result.seeds) == 1:
        table = _compare_part(result, f"{name}: path error by strategy ({seeds})", _COMPARE_COLUMNS, True)
        table.caption = _COMPARE_CAPTION
        return table
    true = _compare_part(result, f"{name}: true path error by strategy ({seeds})", _COMPARE_COLUMNS[:3], True)
    sensor = _compare_part(
        result, f"{name}: as the sensor saw it, and at the targets ({seeds})", _COMPARE_COLUMNS[3:], False
    )
    sensor.caption = f"{_COMPARE_CAPTION}. {spread_text(result.seeds)}"
    return Group(true, sensor)


def sensor_compare_table(result: SensorCompareResult) -> Table:
    """``igps compare --sensors``: one row per sensor and strategy (mean ± std over the seeds)."""
    from igps_cli.experiments.comparison import seeds_text

    n = len(result.seeds)
    on = f" on a {result.arm}" if result.arm else ""
    table = Table(
        title=f"{result.name}{on}: path error by sensor and strategy ({seeds_text(result.seeds)})",
        title_justify="left",
    )
    table.caption = "true: the real tool against the user's path; sensor: the same as that sensor saw it"
    if n > 1:
        table.caption += f". {spread_text(result.seeds)}"
    for col in ("sensor", "strategy", "max (mm)", "RMS (mm)", "RMS % of baseline", "sensor RMS (mm)"):
        table.add_column(col, justify="left" if col in ("sensor", "strategy") else "right")
    for sensor, row in result.rows:
        table.add_row(
            sensor,
            row.strategy,
            _pm(row.path_max_mm, n),
            _pm(row.path_rms_mm, n),
            _pm(row.rms_percent_of_baseline, n, ".1f"),
            _pm(row.sensor_path_rms_mm, n),
        )
    return table


def measured_r_table(name: str, r: dict[str, list[float]]) -> Table:
    """``igps tune-kf --measure-r``: the variance of each joint's reading, per sensor."""
    table = Table(
        title=f"{name}: measured R (static, {r['encoder_readings'][0]} encoder and "
        f"{r['igps_readings'][0]} iGPS-IK readings)",
        title_justify="left",
    )
    table.add_column("joint")
    table.add_column("R_encoder (rad^2)", justify="right")
    table.add_column("R_igps (rad^2)", justify="right")
    for i, (a, b) in enumerate(zip(r["encoder_var_rad2"], r["igps_ik_var_rad2"], strict=True)):
        table.add_row(str(i + 1), f"{a:.3e}", f"{b:.3e}")
    return table


def params_text(p: dict) -> str:
    """``bias q=1e-08 q_bias=1e-07``: the model, then the swept values."""
    rest = " ".join(f"{k}={v:g}" for k, v in p.items() if k != "model")
    return f"{p.get('model', '')} {rest}".strip()


def tune_caption(points: list[TunePoint], control_hz: float) -> str:
    """What the two response columns measure, and why a response of 0 is no missing value.

    The encoders read a step of the joint angle in the filter step it happens in, and wherever r_encoder is
    far below q (the defaults: 1e-9 against 1e-6) the filter takes their reading almost whole: its output is
    within 5 % at once. The number is right, and without a word it reads as a column never filled in.
    """
    text = (
        "response: after a unit step of the joint angles that both sensors see (noise-free), the time until "
        "the filter's output stays within 5 % of it (slowest joint); offset response: the same for a step "
        "only the iGPS sees (a deflection the encoders cannot see); never: not within 10 s."
    )
    if any(p.response_time_s == 0.0 for p in points):
        text += (
            f" A response of 0.000 is within the filter step the step arrives in (1/{control_hz:g} Hz = "
            f"{1e3 / control_hz:g} ms): the encoders read it at once, and with r_encoder far below q the "
            "output follows them."
        )
    return text


def tune_table(name: str, strategy: str, result: TuneResult, grid: Grid, control_hz: float) -> Table:
    """``igps tune-kf``'s table: the points best first, then the scenario's own setting.

    ``control_hz``: the filter's rate (the controller's), which a response of 0 is said against.
    """
    table = Table(
        title=f"{name}: {strategy}, {len(result.points)} points, seeds {list(grid.seeds)}",
        title_justify="left",
        caption=tune_caption([*result.points, *([result.baseline] if result.baseline else [])], control_hz),
        caption_justify="left",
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

    def seconds(x: float) -> str:
        return "never" if math.isinf(x) else f"{x:.3f}"  # the response never settles within the test

    def cells(p: TunePoint) -> tuple[str, ...]:
        ran = p.runs > 0
        return (
            f"{p.path_rms_mm:.3f}" if ran else "failed",
            f"{p.path_max_mm:.3f}" if ran else "-",
            f"{p.output_std_rad:.2e}",
            seconds(p.response_time_s),
            seconds(p.offset_response_s),
        )

    for i, p in enumerate(result.points):
        label = "best" if p is result.best else (str(i + 1) if p.runs > 0 else "-")
        table.add_row(label, params_text(p.params), *cells(p))
    b = result.baseline
    if b is not None:  # a TuneResult may come without the scenario's own point
        table.add_row("ref", params_text(b.params) + " (scenario)", *cells(b), style="dim")
    return table


def batch_table(result: BatchResult, rows: list[TableRow]) -> Table:
    """``igps batch``'s table, one row per run in plan order."""
    table = Table(
        title=f"igps batch: {runs_text(len(rows))}, {result.passed} passed, {result.failed} failed, "
        f"{result.errors} errors ({result.computed} computed, {result.reused} reused)",
        title_justify="left",
    )
    from igps_cli.experiments.batch import time_text

    table.caption = f"{time_text(result)} (as the --junit and --markdown reports say)"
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
    return table


def batch_problems(rows: list[TableRow]) -> list[str]:
    """One markup line per failed expectation or run error, for stderr."""
    out = []
    for r in rows:
        what = "expectation failed" if r.status == "failed" else "run failed"
        out += [f"[bold red]{what}:[/] {escape(f'{r.scenario} [{r.label}]: {d}')}" for d in r.detail]
    return out


def kf_test_table(result: KfTestResult) -> Table:
    """``igps kf-test``'s table: each sensor's RMS error and the fused output's."""
    cfg = result.config
    table = Table(
        title=f"{cfg.name}: f_o = {cfg.output_rate_hz:g} Hz, {cfg.duration_s:g} s, seed {cfg.seed}",
        title_justify="left",
    )
    for column in ("sensor", "rate (Hz)", "delay (s)", "RMS error"):
        table.add_column(column, justify="left" if column == "sensor" else "right")
    for name, rate_hz, delay_s, rms in result.rows():
        table.add_row(name, f"{rate_hz:g}", f"{delay_s:g}", f"{rms:.4f}")
    return table


def json_value(v: object) -> str:
    """A value as summary.json spells it (null, "abc", 1.5, [1, 2]), NaN as NaN: a disagreement's sides.

    ``repr`` of floats, not a rounded format: two sides 1e-9 apart must not print the same.
    """
    return json.dumps(v, allow_nan=True)


def report_table(r: Report) -> Table:
    """``igps report``'s table: the metrics rebuilt from the log, to more digits than ``run`` shows."""
    m = r.metrics
    rows = [
        ("path error max (mm)", f"{m.path_max_mm:.6f}"),
        ("path error RMS (mm)", f"{m.path_rms_mm:.6f}"),
        ("tracking error RMS (mm)", f"{m.tracking_rms_mm:.6f}"),
        ("motion samples", str(m.samples)),
    ]
    if m.sensor_samples:
        rows.append(("sensor-measured path error max (mm)", f"{m.sensor_path_max_mm:.6f}"))
        rows.append(("sensor-measured path error RMS (mm)", f"{m.sensor_path_rms_mm:.6f}"))
        rows.append(("sensor readings scored", str(m.sensor_samples)))
    if m.target_position_mm:
        rows.append(("target error max (mm)", f"{m.target_error_max_mm:.6f}"))
    return metrics_table(f"{r.log.parent.name}: rebuilt from the log", rows)


def budget_table(result: BudgetResult) -> Table:
    """``igps budget``'s table: the active sources by what removing each buys, then the inactive ones."""
    from igps_cli.experiments.budget import ranked

    full = result.full
    seeds = (
        f"seed {result.seeds[0]}"
        if len(result.seeds) == 1
        else f"seeds {result.seeds[0]}..{result.seeds[-1]}"
    )
    table = Table(
        title=f"{result.scenario}: error budget of {result.strategy} ({seeds}); full path RMS "
        f"{full.path_rms_mm:.3f} mm, max {full.path_max_mm:.3f} mm",
        title_justify="left",
    )
    table.caption = (
        f"Contributions do not add: the sources interact. Root-sum-square of the 'alone' RMS values: "
        f"{result.rss_alone_mm:.3f} mm, against the full {full.path_rms_mm:.3f} mm. With every source "
        f"removed (the controller's floor): {result.all_removed.path_rms_mm:.3f} mm."
    )
    if result.controller_urdf is not None:
        # the model was fitted to the robot's errors: each source takes its part of the model along
        table.caption += (
            " robot.controller_urdf is the controller's model: kinematic_errors, joint_flexibility and "
            "payload switch its joint origins (its base and tool frames too, fitted with the sensor's frame "
            "and tool offset), compliance and payload to robot.urdf's with the true robot's; the floor "
            "runs the nominal model."
        )
    for col in (
        "source",
        "removed: RMS (mm)",
        "removing it buys (mm)",
        "alone: RMS (mm)",
        "sensor RMS removed (mm)",
    ):
        table.add_column(col, justify="left" if col == "source" else "right")
    for s in ranked(result):
        sensor = s.removed.sensor_path_rms_mm
        table.add_row(
            s.name,
            f"{s.removed.path_rms_mm:.3f}",
            f"{full.path_rms_mm - s.removed.path_rms_mm:+.3f}",
            f"{s.alone.path_rms_mm:.3f}",
            "-" if sensor is None else f"{sensor:.3f}",
        )
    for s in result.sources:
        if not s.active:
            table.add_row(s.name, "not active", "", "", "")
    return table


def calibration_table(result) -> Table:
    """``igps calibrate``: residuals before and after, on the fitted and the held-out poses."""
    t = Table(title=f"calibration: {escape(result.scenario)} (seed {result.seed})")
    t.add_column("pose set")
    t.add_column("model")
    t.add_column("position RMS (mm)", justify="right")
    t.add_column("max (mm)", justify="right")
    t.add_column("orientation RMS (deg)", justify="right")
    for name, before, after in (
        (f"calibration ({len(result.q_calibration)})", result.before, result.after),
        (f"held out ({len(result.q_holdout)})", result.holdout_before, result.holdout_after),
    ):
        if name.startswith("held out") and not len(result.q_holdout):
            # zeros here would read as a perfect result; --holdout 0 measured nothing to check against
            t.add_row("held out (0)", "-", "no poses held out", "", "")
            continue
        for model, r in ((result.start_model, before), ("calibrated", after)):
            t.add_row(
                name,
                model,
                f"{r.position_rms_mm:.4f}",
                f"{r.position_max_mm:.4f}",
                f"{r.orientation_rms_deg:.4f}",
            )
    obs = result.observability
    t.caption = (
        f"{len(result.fit.kept)} parameters identified, {len(result.fit.dropped)} dropped as redundant; "
        f"condition number {obs.condition_number:.1f}, observability index {obs.observability_index:.4f}; "
        f"true rigid geometry vs calibrated: RMS {result.geometry_rms_mm:.4f} mm "
        f"({result.start_model} {result.geometry_nominal_rms_mm:.3f} mm)"
    )
    return t
