"""The typed summary of one run: what ``summary.json`` holds, as frozen dataclasses.

Readers use attributes (``summary.metrics.path_rms_mm``), not string keys, so renaming a field breaks at
once where it is read instead of silently yielding ``None``. ``Summary.to_dict()`` is the one place that
fixes summary.json's keys and their order; ``Summary.from_dict`` reads it back (a failed or interrupted
run has no metrics, trajectory or sensors: those are None).

Import-light (standard library, ``metrics`` and ``run_folder``) so batch and report code can read
summaries without importing the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from igps_cli.io.run_folder import read_json
from igps_cli.metrics import ErrorMetrics

#: every ``status`` a scenario run's summary.json can hold (``runner.run_scenario`` writes them): "running"
#: while it runs (left so by a process killed outright), then how it ended
RUN_STATUSES = ("running", "complete", "failed", "interrupted")


@dataclass(frozen=True)
class TrajectoryFacts:
    """How the motion was planned and timed, and what it touched."""

    duration_s: float
    planning_time_s: float
    parametrization_time_s: float
    planners: list[str]
    path_length_rad: float
    peak_joint_velocity_rad_s: list[float]
    cartesian_fraction: float | None
    obstacles: int
    obstacle_contacts: int
    first_contact_s: float | None

    def to_dict(self) -> dict[str, Any]:
        """The ``trajectory`` object of summary.json."""
        return {
            "duration_s": self.duration_s,
            "planning_time_s": self.planning_time_s,
            "parametrization_time_s": self.parametrization_time_s,
            "planners": list(self.planners),
            "path_length_rad": self.path_length_rad,
            "peak_joint_velocity_rad_s": list(self.peak_joint_velocity_rad_s),
            "cartesian_fraction": self.cartesian_fraction,
            "obstacles": self.obstacles,
            "obstacle_contacts": self.obstacle_contacts,
            "first_contact_s": self.first_contact_s,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrajectoryFacts:
        """Read the ``trajectory`` object back."""
        return cls(
            duration_s=d["duration_s"],
            planning_time_s=d["planning_time_s"],
            parametrization_time_s=d["parametrization_time_s"],
            planners=list(d["planners"]),
            path_length_rad=d["path_length_rad"],
            peak_joint_velocity_rad_s=list(d["peak_joint_velocity_rad_s"]),
            cartesian_fraction=d.get("cartesian_fraction"),
            obstacles=d["obstacles"],
            obstacle_contacts=d["obstacle_contacts"],
            first_contact_s=d.get("first_contact_s"),
        )


#: the sensor counts every run has; the rest (``igps_*`` of the tracker, ``kf_*`` and the strategy's own)
#: depend on the sensors' faults and the strategy, so they stay a mapping
_FIXED_COUNTS = (
    "encoder_readings",
    "igps_readings",
    "igps_dropped",
    "igps_in_flight_at_end",
    "igps_repeats_rejected",
)


@dataclass(frozen=True)
class SensorCounts:
    """Readings taken, dropped and rejected; ``extra`` holds the tracker's, filter's and strategy's counts."""

    encoder_readings: int
    igps_readings: int
    igps_dropped: int
    igps_in_flight_at_end: int
    igps_repeats_rejected: int
    extra: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, int]:
        """The ``sensors`` object of summary.json: the fixed counts first, then ``extra`` in its order."""
        return {**{k: getattr(self, k) for k in _FIXED_COUNTS}, **self.extra}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SensorCounts:
        """Read the ``sensors`` object back."""
        return cls(
            **{k: d[k] for k in _FIXED_COUNTS}, extra={k: v for k, v in d.items() if k not in _FIXED_COUNTS}
        )


@dataclass(frozen=True)
class ScoringFacts:
    """When the correction started acting and when scoring started (s of simulated time).

    Scoring starts no later than the first correction that changes anything (``first_correction_s``),
    so no correction converges unseen (docs/DESIGN.md "Scored window").
    """

    correction_start_s: float
    scoring_start_s: float
    first_correction_s: float | None
    scored_s: float

    def to_dict(self) -> dict[str, float | None]:
        """The ``scoring`` object of summary.json."""
        return asdict(self)


@dataclass(frozen=True)
class Expectation:
    """One bound of the scenario's ``expect:`` checked against the measured value (None: not measured)."""

    metric: str
    value: float | None
    bound: dict[str, float | None]
    ok: bool
    message: str

    def to_dict(self) -> dict[str, Any]:
        """One entry of summary.json's ``expectations``."""
        return {
            "metric": self.metric,
            "value": self.value,
            "bound": dict(self.bound),
            "ok": self.ok,
            "message": self.message,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Expectation:
        """Read one entry back."""
        return cls(d["metric"], d.get("value"), dict(d["bound"]), bool(d["ok"]), d["message"])


@dataclass(frozen=True)
class Summary:
    """What a run reports about itself (docs/DESIGN.md "Metrics"); written as ``summary.json``.

    Optional parts are None when the run never got there: ``metrics`` when it failed or was interrupted,
    ``trajectory``/``sensors``/``sim_*``/``warnings`` when the simulation was never built, ``expectations``
    without ``expect:`` (or for a run that did not complete).
    """

    status: str
    name: str
    strategy: str
    seed: int
    wall_time_s: float
    versions: dict[str, str]
    error: str | None = None
    sim_time_reached_s: float | None = None
    metrics: ErrorMetrics | None = None
    trajectory: TrajectoryFacts | None = None
    sensors: SensorCounts | None = None
    sim_duration_s: float | None = None
    warnings: tuple[str, ...] | None = None
    baseline_path_rms_mm: float | None = None
    expectations: tuple[Expectation, ...] | None = None
    scoring: ScoringFacts | None = None
    #: the opt-in corrected hold before the motion (trajectory.correction_hold_s), scored on its own
    hold_metrics: ErrorMetrics | None = None

    @property
    def expectations_failed(self) -> list[str] | None:
        """The messages of the bounds that did not hold (None without expectations)."""
        if self.expectations is None:
            return None
        return [e.message for e in self.expectations if not e.ok]

    def to_dict(self) -> dict[str, Any]:
        """summary.json as plain data; the key order is part of the file's look, keep it."""
        out: dict[str, Any] = {"status": self.status, "name": self.name, "strategy": self.strategy}
        out["seed"] = self.seed
        if self.error:
            out["error"] = self.error
        if self.sim_time_reached_s is not None:
            out["sim_time_reached_s"] = self.sim_time_reached_s
        if self.metrics is not None:
            out["metrics"] = self.metrics.to_dict()
        if self.scoring is not None:
            out["scoring"] = self.scoring.to_dict()
        if self.hold_metrics is not None:
            out["hold_metrics"] = self.hold_metrics.to_dict()
        if self.trajectory is not None:
            out["trajectory"] = self.trajectory.to_dict()
        if self.sensors is not None:
            out["sensors"] = self.sensors.to_dict()
        if self.sim_duration_s is not None:
            out["sim_duration_s"] = self.sim_duration_s
        if self.warnings is not None:
            out["warnings"] = list(self.warnings)
        out["wall_time_s"] = self.wall_time_s
        out["versions"] = dict(self.versions)
        if self.baseline_path_rms_mm is not None:
            out["baseline_path_rms_mm"] = self.baseline_path_rms_mm
        if self.expectations is not None:
            out["expectations"] = [e.to_dict() for e in self.expectations]
            out["expectations_failed"] = self.expectations_failed
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Summary:
        """Read ``to_dict``'s output (or a summary.json) back; missing optional parts become None."""
        metrics = d.get("metrics")
        trajectory = d.get("trajectory")
        sensors = d.get("sensors")
        warnings = d.get("warnings")
        expectations = d.get("expectations")
        return cls(
            status=d["status"],
            name=d["name"],
            strategy=d["strategy"],
            seed=d["seed"],
            wall_time_s=d.get("wall_time_s", 0.0),
            versions=dict(d.get("versions") or {}),
            error=d.get("error"),
            sim_time_reached_s=d.get("sim_time_reached_s"),
            metrics=ErrorMetrics.from_dict(metrics) if metrics is not None else None,
            scoring=ScoringFacts(**d["scoring"]) if d.get("scoring") else None,
            hold_metrics=ErrorMetrics.from_dict(d["hold_metrics"]) if d.get("hold_metrics") else None,
            trajectory=TrajectoryFacts.from_dict(trajectory) if trajectory is not None else None,
            sensors=SensorCounts.from_dict(sensors) if sensors is not None else None,
            sim_duration_s=d.get("sim_duration_s"),
            warnings=tuple(warnings) if warnings is not None else None,
            baseline_path_rms_mm=d.get("baseline_path_rms_mm"),
            expectations=tuple(Expectation.from_dict(e) for e in expectations)
            if expectations is not None
            else None,
        )


def read_summary(path: Path) -> Summary:
    """A run folder's ``summary.json`` (or the file itself) as a ``Summary``.

    Raises:
        OSError, ValueError, KeyError: the file is missing, not strict JSON, or not a summary.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "summary.json"
    return Summary.from_dict(read_json(path))


# ---------------------------------------------------------------------------------------- cached files
class CacheProblem(ValueError):
    """A stored result (a sweep's cache file) that cannot be trusted; its message says which value and why."""


#: the metrics that are distances or angles (never negative) and, with scored samples, finite
_SCORED = ("path_max_mm", "path_rms_mm", "tracking_max_mm", "tracking_rms_mm")
_SENSOR = ("sensor_path_max_mm", "sensor_path_rms_mm")
_TARGET = ("target_error_max_mm", "target_error_rms_mm")


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_distance(name: str, value: Any, *, may_be_nan: bool = False) -> None:
    """A distance or angle as a run writes it: a number, finite (NaN only where no sample was taken), >= 0."""
    if not _number(value):
        raise CacheProblem(f"{name} is {value!r}, not a number")
    if math.isnan(value):
        if not may_be_nan:
            raise CacheProblem(f"{name} is NaN although samples were scored")
        return
    if not math.isfinite(value):
        raise CacheProblem(f"{name} is {value}, not finite")
    if value < 0:
        raise CacheProblem(f"{name} is {value:g}: a distance is never negative")


def check_metrics(m: ErrorMetrics, where: str = "metrics") -> None:
    """CacheProblem unless ``m`` holds what a run writes: types, finite values, nothing negative.

    A run leaves NaN only where it scored no sample (``metrics.rms`` of nothing); a user's edit of a cached
    file (``path_rms_mm: -5``, a string) must not be printed or averaged as a result.
    """
    for name in ("samples", "sensor_samples"):
        n = getattr(m, name)
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise CacheProblem(f"{where}.{name} is {n!r}, not a count")
    for name in _SCORED:
        _check_distance(f"{where}.{name}", getattr(m, name), may_be_nan=m.samples == 0)
    axis = m.path_rms_axis_mm
    if not isinstance(axis, list) or len(axis) != 3:
        raise CacheProblem(f"{where}.path_rms_axis_mm is {axis!r}, not 3 numbers")
    for i, v in enumerate(axis):
        _check_distance(f"{where}.path_rms_axis_mm[{i}]", v, may_be_nan=m.samples == 0)
    for name in _SENSOR:
        value = getattr(m, name)
        if value is not None:
            _check_distance(f"{where}.{name}", value, may_be_nan=m.sensor_samples == 0)
    for name in _TARGET:
        value = getattr(m, name)
        if value is not None:
            _check_distance(f"{where}.{name}", value)
    for name in ("target_position_mm", "target_orientation_deg"):
        values = getattr(m, name)
        if not isinstance(values, list):
            raise CacheProblem(f"{where}.{name} is {values!r}, not a list")
        for i, v in enumerate(values):
            _check_distance(f"{where}.{name}[{i}]", v)


def cached_summary(data: Any, *, need_metrics: bool = True) -> Summary:
    """A summary read back from a sweep's cache file and checked; CacheProblem naming what is wrong.

    For what ``budget``, ``batch --resume`` and ``tune-kf`` take from their folders instead of running
    again: a file edited by hand (``metrics: null``, a string metric, a negative distance) would end in a
    traceback or be printed as a result. ``need_metrics``: a finished run's summary must have them.
    """
    if not isinstance(data, Mapping):
        raise CacheProblem(f"the summary is {type(data).__name__}, not a mapping")
    try:
        summary = Summary.from_dict(data)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise CacheProblem(f"not a summary this version reads ({type(e).__name__}: {e})") from None
    if not isinstance(summary.status, str) or not isinstance(summary.seed, int):
        raise CacheProblem("status or seed of the wrong type")
    if summary.metrics is None:
        if need_metrics:
            raise CacheProblem("metrics is null: the run has no result")
    else:
        check_metrics(summary.metrics)
    if not _number(summary.wall_time_s):
        raise CacheProblem(f"wall_time_s is {summary.wall_time_s!r}, not a number")
    return summary


def cache_warning(path: Path, e: Exception) -> str:
    """What a sweep says of a cache file it does not trust and runs again: the file, and why."""
    why = str(e) if isinstance(e, CacheProblem) else f"not readable ({type(e).__name__}: {e})"
    return f"{path}: {why}; not trusted, run again"
