"""The thesis's Kalman-filter tests (section 5.2, Tables 5.2-5.5, Figs. 5.3-5.5) as a reproducible experiment.

The thesis checked its multi-rate, delayed filter on "manually generated random sensor data": one true
signal, several sensors measuring it (H = I) with noise R at rates f_o, f_o/2, f_o/4 and delays 0, 5/f_o and
10/f_o, a random-walk model (A = I, B = 0, Q = 1e-2 I), and plots of sensor data, true value and filter
output. This module runs exactly that against :class:`igps_cli.estimation.filter.Estimator` -- the filter the
closed-loop runs use -- so the numbers here are a statement about the real code, not about a copy.

Time is integer steps ``k`` at the output rate f_o (t = k / f_o). Sensor i takes a reading every
``f_o / rate_i`` steps (an exact integer; other rates are refused) at k = 0, d_i, 2 d_i, ... and the reading
arrives ``delay_i`` steps later. The filter is fed in *arrival* order: at each step ``advance(k)``, then every
reading that arrives at k with the step it was taken at, then the output is read. That output, the "live"
estimate, is the headline: it is what a controller would get at step k. A second filter fed every reading
at the step it was taken (the "final" estimate, what the live filter's past becomes once everything has
arrived) shows what the delays cost; without delays both are identical to the last bit.

Determinism: the truth and every sensor draw from their own generator, spawned from the one seed with
``np.random.SeedSequence(seed).spawn(1 + n_sensors)``; a sensor's noise therefore does not depend on the other
sensors, on the delays, or on the process. (Changing a delay keeps every reading; the undelayed and delayed
thesis configs share their seed, and the delayed run's final estimate equals the undelayed live one.)

The log follows docs/DESIGN.md: ``/kf/true`` and ``/kf/estimate`` every step (stamp = log time), and one
``/kf/sensor_<i>`` per sensor (i = its index in ``sensors``, from 0), stamped when the reading was taken and
logged when it arrived; all sensor_msgs/msg/JointState with names ``x0, x1, ...``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from igps_cli.config import (
    COMMAND_LINE,
    Finite,
    NonNeg,
    OutputConfig,
    Positive,
    apply_overrides,
    check_safe_name,
    field_blamer,
    is_scenario_data,
    read_yaml,
    validation_message,
)
from igps_cli.errors import ConfigError, IgpsError, name_source
from igps_cli.estimation.filter import (
    Estimator,
    KFModel,
    SensorModel,
    check_history,
    check_psd,
    history_steps_for,
)
from igps_cli.io.run_folder import LOG_NAME, create_unique_folder, save_figure, write_json, write_text
from igps_cli.metrics import rms
from igps_cli.signals import Interrupted, check_stop

__all__ = [
    "KfSensorConfig",
    "KfSensorResult",
    "KfTestConfig",
    "KfTestResult",
    "RandomWalkSignal",
    "SineSignal",
    "build_model",
    "load_kf_test",
    "run_kf_test",
    "validate_kf_test",
]

MAX_STEPS = 2_000_000  # every step is kept in memory (truth, live and final estimates, std)
MAX_DIM = 100
#: Budget, in 8-byte numbers, of each thing a kf-test sizes from its config and holds in memory at once: the
#: (steps, dim) arrays (truth, estimates, std and temporaries: about ten, measured), the readings' (count,
#: dim) arrays and the estimator's history ring. 20 M numbers is 160 MB an array, so the worst valid test
#: needs about 3 GB; without a bound a delay or a history of 10^9 steps asked for tens of GB before the
#: first step (and was OOM-killed).
MAX_VALUES = 20_000_000
#: Readings over all sensors: each also costs about 250 bytes of Python bookkeeping (its arrival and taken
#: entries), so 4 M is about 1 GB -- the thesis's three sensors (f_o, f_o/2, f_o/4) for MAX_STEPS steps fit.
MAX_READINGS = 4_000_000
_NS_PER_S = 1_000_000_000
_RATIO_TOL = 1e-9  # relative tolerance for "f_o / rate is a whole number", "delay_s * f_o is whole"

Covariance = float | list[float] | list[list[float]]
"""A covariance as written in YAML: ``v`` (v I), ``[v1, .., vn]`` (a diagonal) or an n x n matrix."""


# ----------------------------------------------------------------------------------------------------------
# schema


class _Model(BaseModel):
    """Frozen and strict, as the scenario schema's models are."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _covariance(value: Any) -> Covariance:
    """Check the form of a covariance (number, diagonal or symmetric PSD matrix); its size is checked later.

    A covariance that is not symmetric PSD makes the filter's P indefinite after a few steps (and a truth with
    such a process noise cannot be sampled), so it is refused before anything runs, with the field named.
    """

    def number(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"expected a number, got {v!r}")
        f = float(v)
        if not math.isfinite(f):
            raise ValueError(f"must be finite, got {v!r}")
        return f

    if not isinstance(value, list):
        f = number(value)
        if f < 0.0:
            raise ValueError(f"a variance must be >= 0, got {f:g}")
        return f
    if not value:
        raise ValueError("empty list: give a number (v I), n variances (a diagonal) or an n x n matrix")
    if all(not isinstance(row, list) for row in value):
        diag = [number(v) for v in value]
        negative = [v for v in diag if v < 0.0]
        if negative:
            raise ValueError(f"variances must be >= 0, got {negative[0]:g} on the diagonal")
        return diag
    if not all(isinstance(row, list) for row in value):
        raise ValueError("mixes numbers and rows: give n variances (a diagonal) or an n x n matrix")
    n = len(value)
    if any(len(row) != n for row in value):
        raise ValueError(
            f"a covariance matrix must be square, got {n} rows of lengths {[len(r) for r in value]}"
        )
    matrix = [[number(v) for v in row] for row in value]
    check_psd(np.array(matrix), "the matrix")
    return matrix


def _size(value: Covariance) -> int | None:
    """Dimension a covariance implies (None for a scalar, which fits any dimension)."""
    return None if isinstance(value, float) else len(value)


def _matrix(value: Covariance, dim: int) -> np.ndarray:
    """The (dim, dim) matrix of a validated covariance."""
    if isinstance(value, float):
        return value * np.eye(dim)
    a = np.array(value, dtype=float)
    return np.diag(a) if a.ndim == 1 else a


class RandomWalkSignal(_Model):
    """True value ``x_k = x_{k-1} + w``, ``w ~ N(0, q)``: the model the filter assumes (A = I, B = 0).

    With ``q`` equal to the filter's Q the filter is correctly tuned, so its live RMS error should match the
    RMS it predicts (``sqrt(mean trace P / dim)``); the summary reports both.
    """

    kind: Literal["random_walk"] = "random_walk"
    #: process noise per step; null = the filter's ``q`` (a well-tuned filter)
    q: Covariance | None = None
    #: start value of every component
    x0: Finite = 0.0

    @field_validator("q", mode="before")
    @classmethod
    def _q(cls, v: Any) -> Covariance | None:
        return None if v is None else _covariance(v)


class SineSignal(_Model):
    """True value ``offset + amplitude sin(2 pi f t + phase)`` in every component (a smooth, moving truth).

    The filter's random-walk model does not know the motion, so it lags: Q becomes a tuning knob trading
    lag against noise (thesis 5.2.4) rather than a known quantity.
    """

    kind: Literal["sine"]
    amplitude: Finite = 1.0
    frequency_hz: NonNeg = 0.5
    phase_rad: Finite = 0.0
    offset: Finite = 0.0


TrueSignal = Annotated[RandomWalkSignal | SineSignal, Field(discriminator="kind")]


class KfSensorConfig(_Model):
    """One simulated sensor, ``z = x + v``, ``v ~ N(0, r)`` (H = I, as in thesis Tables 5.3-5.5).

    The rate is ``rate_hz`` or ``rate_divisor`` (one reading every that many output steps); the delay is
    ``delay_steps`` or ``delay_s`` (the thesis writes delays as delta / f_o). Both must come out as whole
    numbers of output steps: the schedule is integer arithmetic, never accumulated floating-point time.
    """

    name: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    rate_hz: Positive | None = None
    rate_divisor: Annotated[int, Field(ge=1)] | None = None
    r: Covariance
    delay_steps: Annotated[int, Field(ge=0)] | None = None
    delay_s: NonNeg | None = None

    @field_validator("r", mode="before")
    @classmethod
    def _r(cls, v: Any) -> Covariance:
        return _covariance(v)

    @model_validator(mode="after")
    def _one_of_each(self) -> KfSensorConfig:
        if (self.rate_hz is None) == (self.rate_divisor is None):
            raise ValueError("give exactly one of rate_hz and rate_divisor")
        if self.delay_steps is not None and self.delay_s is not None:
            raise ValueError("give at most one of delay_steps and delay_s")
        return self


class KfTestConfig(_Model):
    """A kf-test file: true signal, filter tuning (A = H = I, B = 0) and sensors, as thesis Tables 5.2-5.5."""

    #: tells a kf-test file from a scenario (``igps validate`` and ``batch`` recognise it by this)
    kind: Literal["kf_test"] = "kf_test"
    name: Annotated[str, Field(min_length=1, max_length=100)] = "kf_test"
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    #: f_o, the filter's output rate; a whole number of Hz so that step times are exact nanoseconds
    output_rate_hz: Annotated[int, Field(ge=1, le=1_000_000)] = 100
    duration_s: Positive = 30.0
    #: state dimension (every matrix is dim x dim; H = I)
    dim: Annotated[int, Field(ge=1, le=MAX_DIM)] = 1
    true_signal: TrueSignal = Field(default_factory=RandomWalkSignal)
    #: process noise Q of the filter per step (thesis Table 5.2: 1e-2 I)
    q: Covariance = 1e-2
    #: initial covariance P0 of the filter (prior mean 0)
    p0: Covariance = 1.0
    sensors: Annotated[list[KfSensorConfig], Field(min_length=1, max_length=32)]
    #: how far back the estimator keeps steps for delayed readings; null = the longest delay plus one step
    history_s: NonNeg | None = None
    #: seconds from the start shown in kf.png (null = the whole run; thousands of markers are unreadable)
    plot_s: Positive | None = 2.0
    output: OutputConfig = Field(default_factory=OutputConfig)

    @field_validator("name")
    @classmethod
    def _safe_name(cls, v: str) -> str:
        return check_safe_name(v)

    @field_validator("q", "p0", mode="before")
    @classmethod
    def _cov(cls, v: Any) -> Covariance:
        return _covariance(v)

    @field_validator("sensors", mode="after")
    @classmethod
    def _default_names(cls, sensors: list[KfSensorConfig]) -> list[KfSensorConfig]:
        # Filled here, so the resolved YAML of a run names every sensor as its log topic does.
        return [s if s.name else s.model_copy(update={"name": f"sensor_{i}"}) for i, s in enumerate(sensors)]

    @model_validator(mode="after")
    def _consistent(self) -> KfTestConfig:
        problem = _first_problem(self)
        if problem is not None:
            raise ValueError(problem)
        return self

    # -- derived quantities (integer schedule) --------------------------------------------------------------

    @property
    def steps(self) -> int:
        """Number of output steps simulated, ``duration_s * f_o``."""
        return round(self.duration_s * self.output_rate_hz)

    def divisor(self, i: int) -> int:
        """Output steps between two readings of sensor ``i`` (``f_o / rate``)."""
        s = self.sensors[i]
        return s.rate_divisor if s.rate_divisor is not None else round(self.output_rate_hz / s.rate_hz)

    def delay(self, i: int) -> int:
        """Delay of sensor ``i`` in output steps (taken -> arrived)."""
        s = self.sensors[i]
        if s.delay_steps is not None:
            return s.delay_steps
        return round((s.delay_s or 0.0) * self.output_rate_hz)

    def history_steps(self) -> int:
        """History the estimator keeps: ``history_s`` in steps (rounded up), else the longest delay + 1."""
        f_o = self.output_rate_hz
        if self.history_s is not None:
            return math.ceil(self.history_s * f_o - _RATIO_TOL)
        return history_steps_for([self.delay(i) / f_o for i in range(len(self.sensors))], f_o)


def _whole(x: float) -> bool:
    """Whether ``x`` is whole up to the rounding of a decimal in binary (0.07 * 100 = 7.000000000000001)."""
    return abs(x - round(x)) <= _RATIO_TOL * max(1.0, abs(x))


def _first_problem(cfg: KfTestConfig) -> str | None:
    """The first cross-field inconsistency as ``"field: message"``, or None (checked after the fields)."""
    f_o = cfg.output_rate_hz
    n_steps = cfg.duration_s * f_o
    if not _whole(n_steps) or round(n_steps) < 1:
        return f"duration_s: {cfg.duration_s:g} s is not a whole number of steps at output_rate_hz = {f_o}"
    steps = round(n_steps)
    if steps > MAX_STEPS:
        return f"duration_s: {steps} steps is more than {MAX_STEPS} (shorten the run or lower f_o)"
    if steps * cfg.dim > MAX_VALUES:
        return (
            f"duration_s: {steps} steps of a {cfg.dim}-dimensional state are {steps * cfg.dim} numbers per "
            f"signal, more than {MAX_VALUES} (shorten the run, lower f_o or dim)"
        )
    fields: list[tuple[str, Covariance | None]] = [("q", cfg.q), ("p0", cfg.p0)]
    if isinstance(cfg.true_signal, RandomWalkSignal):
        fields.append(("true_signal.q", cfg.true_signal.q))
    fields += [(f"sensors[{i}].r", s.r) for i, s in enumerate(cfg.sensors)]
    for field, value in fields:
        size = None if value is None else _size(value)
        if size is not None and size != cfg.dim:
            shape = f"{size} variances" if isinstance(value[0], float) else f"a {size}x{size} matrix"
            return f"{field}: {shape} given, but dim = {cfg.dim}"
    names: set[str] = set()
    for i, s in enumerate(cfg.sensors):
        where = f"sensors[{i}]"
        if s.name in names:
            return f"{where}.name: {s.name!r} is used by another sensor (unnamed ones are sensor_<index>)"
        names.add(s.name or "")
        if s.rate_hz is not None:
            if s.rate_hz > f_o * (1 + _RATIO_TOL):
                return (
                    f"{where}.rate_hz: {s.rate_hz:g} Hz is faster than output_rate_hz = {f_o} Hz "
                    "(kf-test schedules readings on output steps)"
                )
            if not _whole(f_o / s.rate_hz):
                return (
                    f"{where}.rate_hz: {s.rate_hz:g} Hz does not divide output_rate_hz = {f_o} Hz "
                    "(a reading every f_o / rate steps must be a whole number of steps)"
                )
        if s.delay_s is not None and not _whole(s.delay_s * f_o):
            return f"{where}.delay_s: {s.delay_s:g} s is not a whole number of steps at {f_o} Hz"
        # A reading delayed by the whole test arrives after its end: the sensor would deliver nothing, and
        # the history sized from the delay would be allocated for nothing (10^9 steps: tens of GB).
        delay = cfg.delay(i)
        if delay >= steps:
            given = f"{s.delay_steps}" if s.delay_steps is not None else f"{s.delay_s:g} s ({delay} steps)"
            field = "delay_steps" if s.delay_steps is not None else "delay_s"
            return (
                f"{where}.{field}: {given} is not shorter than the test ({steps} steps): "
                "no reading would arrive"
            )
    return _memory_problem(cfg, steps)


def _memory_problem(cfg: KfTestConfig, steps: int) -> str | None:
    """The readings and the estimator's history against MAX_READINGS / MAX_VALUES (fields checked before)."""
    f_o, dim, n_sensors = cfg.output_rate_hz, cfg.dim, len(cfg.sensors)
    readings = sum(-(-steps // cfg.divisor(i)) for i in range(n_sensors))  # k = 0, d, 2d, ... < steps
    limit = min(MAX_READINGS, MAX_VALUES // dim)
    if readings > limit:
        return (
            f"sensors: {readings} readings in all (dim = {dim}), more than the {limit} a kf-test keeps in "
            "memory (lower a rate or shorten the run)"
        )
    # No reading is older than steps - 1 when it arrives, so a longer history keeps nothing more; the
    # float comparison comes first so that a huge history_s is refused before it is turned into an int.
    if cfg.history_s is not None and cfg.history_s * f_o > steps * (1 + _RATIO_TOL):
        return (
            f"history_s: {cfg.history_s:g} s is longer than the test ({steps} steps = {steps / f_o:g} s): "
            "no reading can be older than the test"
        )
    history = cfg.history_steps()
    # the ring keeps (x, P) and a reading slot per sensor for the current step and `history` past ones
    ring = (history + 1) * (dim * (dim + 1) + n_sensors)
    if ring > MAX_VALUES:
        if cfg.history_s is not None:
            field = "history_s"
        else:
            longest = max(range(n_sensors), key=cfg.delay)
            s = cfg.sensors[longest]
            field = f"sensors[{longest}].{'delay_steps' if s.delay_steps is not None else 'delay_s'}"
        return (
            f"{field}: a history of {history} steps of a {dim}-dimensional filter with {n_sensors} sensor(s) "
            f"is {ring} numbers, more than {MAX_VALUES} (shorten the delay or lower dim)"
        )
    return None


# ----------------------------------------------------------------------------------------------------------
# loading


def _message(source: str, err: ValidationError, layers: list[tuple[str, dict[str, Any]]] | None) -> str:
    """The scenario loader's error text; cross-field problems name their field themselves."""
    return validation_message(source, err, field_blamer(source, layers)).replace(": (top level): ", ": ")


def validate_kf_test(
    data: Mapping[str, Any], source: str, layers: list[tuple[str, dict[str, Any]]] | None = None
) -> KfTestConfig:
    """Validate a kf-test dict; every problem is a ConfigError naming ``source`` and the dotted field.

    ``layers`` name who holds a field as the scenario loader's do (``--set`` values the command line's).
    Also builds the filter model once, so anything the estimator itself refuses is reported here, at the
    edge, instead of at run time.
    """
    try:
        cfg = KfTestConfig.model_validate(dict(data))
    except ValidationError as e:
        raise ConfigError(_message(source, e, layers)) from None
    except RecursionError:
        raise ConfigError(f"{source}: document nested too deeply") from None
    build_model(cfg, source)
    return cfg


def load_kf_test(path: Path | str, overrides: Mapping[str, Any] | None = None) -> KfTestConfig:
    """Load and validate a kf-test YAML file (safe loader; ``overrides`` as ``--set`` dotted keys).

    Raises:
        ConfigError: unreadable or malformed file, or any invalid field (the message names file and field).
    """
    path = Path(path)
    data = read_yaml(path)
    if is_scenario_data(data):  # else pydantic lists every scenario key as unknown, one line each
        raise ConfigError(
            f"{path}: a run scenario, not a kf-test file: run it with igps run (or igps compare)"
        )
    layers = None
    if overrides:  # a --set or --seed value is the command line's, not the file's (as for a scenario)
        layers = [(COMMAND_LINE.format(path=path), apply_overrides({}, overrides)), (str(path), data)]
    data = apply_overrides(data, overrides or {})
    return validate_kf_test(data, str(path), layers)


def to_yaml(cfg: KfTestConfig) -> str:
    """The resolved config (defaults and sensor names filled in) as YAML; it re-validates to ``cfg``."""
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)


def build_model(cfg: KfTestConfig, source: str = "kf-test") -> KFModel:
    """The estimator model of a config: F = I, Q = q, H = I and R = r per sensor, prior N(0, p0).

    Raises:
        ConfigError: the estimator refused the model (its ValueError, with ``source`` prepended).
    """
    n = cfg.dim
    eye = np.eye(n)
    try:
        sensors = tuple(
            SensorModel(s.name or f"sensor_{i}", eye, _matrix(s.r, n)) for i, s in enumerate(cfg.sensors)
        )
        return KFModel("custom", eye, _matrix(cfg.q, n), np.zeros(n), _matrix(cfg.p0, n), eye, sensors)
    except ValueError as e:
        raise ConfigError(f"{source}: filter model: {e}") from None


# ----------------------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True, eq=False)
class KfSensorResult:
    """One sensor's schedule, readings and errors.

    Attributes:
        name: Sensor name (estimator and table).
        topic: Its log topic, ``/kf/sensor_<i>``.
        rate_hz: Readings per second, ``f_o / divisor``.
        divisor: Output steps between readings.
        delay_steps: Steps from taken to arrived.
        rms: RMS error of its readings against the truth at the step each was taken (about sqrt(r)).
        rms_hold: RMS error of "use the latest arrived reading" against the truth now, over the steps after
            its first arrival: what this sensor alone gives a controller, delay and gaps included.
        taken_k: (M,) steps the readings were taken at.
        arrived_k: (M,) steps they arrive at (may be past the end: in flight when the run stops).
        z: (M, dim) the readings.
        counts: ``taken``, ``arrived``, ``in_flight_at_end`` and the estimator's statuses (live filter).
    """

    name: str
    topic: str
    rate_hz: float
    divisor: int
    delay_steps: int
    rms: float
    rms_hold: float
    taken_k: np.ndarray
    arrived_k: np.ndarray
    z: np.ndarray
    counts: dict[str, int]


@dataclass(frozen=True, eq=False)
class KfTestResult:
    """What one kf-test run produced (arrays are read-only; ``summary`` is summary.json's content).

    Attributes:
        config: The validated config.
        summary: The summary dict (status, RMS per sensor and fused, counts, seed, versions, wall time).
        run_dir: The run folder, or None when ``write=False``.
        t_s: (N,) time of each step, ``k / f_o``.
        truth: (N, dim) the true value.
        estimate: (N, dim) the live filter output at each step, from what had arrived by then.
        estimate_final: (N, dim) the filter output at each step once every reading taken up to it is in.
        std: (N, dim) the live filter's standard deviation, sqrt(diag P).
        sensors: One entry per sensor, in config order.
        rms: RMS error of ``estimate`` (the headline).
        rms_final: RMS error of ``estimate_final``.
        rms_predicted: RMS the live filter expects, ``sqrt(mean(diag P))``; equal to ``rms`` up to sampling
            noise when the truth is the random walk the filter assumes.
        warnings: E.g. a delay longer than the estimator's history (those readings are rejected).
    """

    config: KfTestConfig
    summary: dict[str, Any]
    run_dir: Path | None
    t_s: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    estimate_final: np.ndarray
    std: np.ndarray
    sensors: tuple[KfSensorResult, ...]
    rms: float
    rms_final: float
    rms_predicted: float
    warnings: tuple[str, ...]

    def rms_by_sensor(self) -> dict[str, float]:
        """Sensor name -> RMS error of its readings."""
        return {s.name: s.rms for s in self.sensors}

    def rows(self) -> list[tuple[str, float, float, float]]:
        """Table rows ``(sensor, rate_hz, delay_s, rms)``: each sensor, then ``"fused (KF)"`` at f_o.

        The fused row's delay is 0: the live estimate is available at every step without waiting.
        """
        f_o = self.config.output_rate_hz
        out = [(s.name, s.rate_hz, s.delay_steps / f_o, s.rms) for s in self.sensors]
        out.append(("fused (KF)", float(f_o), 0.0, self.rms))
        return out


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _noise(rng: np.random.Generator, cov: np.ndarray, count: int) -> np.ndarray:
    """``count`` draws of N(0, cov); a symmetric square root keeps PSD (singular) covariances valid."""
    w, v = np.linalg.eigh(cov)
    root = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T
    return rng.standard_normal((count, cov.shape[0])) @ root.T


def _truth(cfg: KfTestConfig, rng: np.random.Generator) -> np.ndarray:
    n, dim = cfg.steps, cfg.dim
    sig = cfg.true_signal
    if isinstance(sig, SineSignal):
        t = np.arange(n) / cfg.output_rate_hz
        x = sig.offset + sig.amplitude * np.sin(2.0 * math.pi * sig.frequency_hz * t + sig.phase_rad)
        return np.repeat(x[:, None], dim, axis=1)
    q = _matrix(sig.q if sig.q is not None else cfg.q, dim)
    steps = np.vstack([np.full((1, dim), sig.x0), _noise(rng, q, n - 1)])
    return np.cumsum(steps, axis=0)  # x_0 = x0, x_k = x_{k-1} + w_k


# ----------------------------------------------------------------------------------------------------------
# the run


def run_kf_test(
    cfg: KfTestConfig, *, out_dir: Path | None = None, write: bool = True, source: str | None = None
) -> KfTestResult:
    """Simulate truth and sensors, run the estimator on the readings in arrival order, measure, log, plot.

    Args:
        cfg: The validated config (:func:`load_kf_test`).
        out_dir: Parent folder of the run folder (default: the config's ``output.dir``).
        write: False keeps only the numbers (no run folder, log or plot), e.g. for tests and sweeps.
        source: the kf-test file the run's errors name first, as validation's do (``configs/kf_x.yaml:
            ...``); None names the test's ``name`` instead.

    Returns:
        The arrays, RMS errors and the summary (also written to ``summary.json`` in the run folder together
        with ``log.mcap``, ``scenario.yaml`` and ``kf.png``).

    Raises:
        ConfigError: the model is refused, or the filter hits a singular innovation covariance (q, p0 and r
            all degenerate).
        OutputError: the run folder cannot be made or written.
    """
    runner = None
    if write:
        from igps_cli import runner  # slow to import (toppra, pybullet): only when writing a run folder

    wall0 = time.perf_counter()
    where = cfg.name if source is None else source
    model = build_model(cfg, where)
    run_dir = (
        create_unique_folder(
            Path(out_dir or cfg.output.dir), f"{cfg.name}-kf-test", min_free_bytes=runner.MIN_FREE_BYTES
        )
        if runner
        else None
    )
    if run_dir is not None:
        write_text(run_dir / "scenario.yaml", to_yaml(cfg))
        # As a scenario run's: replaced when the run ends, however it ends; one that still says "running"
        # belongs to a process killed outright (SIGKILL, the OOM killer), which no handler outlives.
        write_json(run_dir / "summary.json", _summary(cfg, None, "running", None, 0.0, runner))
    status, error, result = "complete", None, None
    try:
        result = _simulate(cfg, model, run_dir, runner)
    except BaseException as e:
        stopped = (KeyboardInterrupt, Interrupted)
        stop = isinstance(e, stopped)
        if isinstance(e, IgpsError):
            name_source(e, where)  # before summary.json keeps the message: the same text as the user's
        status, error = ("interrupted" if stop else "failed"), (f"interrupted ({e})" if stop else str(e))
        raise
    finally:
        summary = _summary(cfg, result, status, error, time.perf_counter() - wall0, runner)
        if run_dir is not None:
            write_json(run_dir / "summary.json", summary)
    assert result is not None
    return KfTestResult(summary=summary, run_dir=run_dir, **result)


def _simulate(cfg: KfTestConfig, model: KFModel, run_dir: Path | None, runner: Any) -> dict[str, Any]:
    """The loop; returns the KfTestResult fields other than summary and run_dir."""
    from igps_cli.io.recorder import NullRecorder, Recorder

    n, dim, f_o = cfg.steps, cfg.dim, cfg.output_rate_hz
    n_sensors = len(cfg.sensors)
    names = tuple(s.name for s in model.sensors)
    rng_truth, *rng_sensors = (
        np.random.default_rng(s) for s in np.random.SeedSequence(cfg.seed).spawn(1 + n_sensors)
    )
    truth = _truth(cfg, rng_truth)

    # Each sensor's whole schedule, drawn up front from its own generator (independent of the others).
    taken, arrived, readings = [], [], []
    for i, s in enumerate(model.sensors):
        k = np.arange(0, n, cfg.divisor(i), dtype=np.int64)
        taken.append(k)
        arrived.append(k + cfg.delay(i))
        readings.append(truth[k] + _noise(rng_sensors[i], s.R, k.size))
    # What arrives at each step, in sensor order (the estimator's canonical order makes this irrelevant).
    arrivals: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for i in range(n_sensors):
        for j in np.nonzero(arrived[i] < n)[0]:
            arrivals[arrived[i][j]].append((i, int(j)))

    history = cfg.history_steps()
    warnings = tuple(check_history(history / f_o, {names[i]: cfg.delay(i) / f_o for i in range(n_sensors)}))
    live = Estimator(model, history_steps=history)
    final = Estimator(model, history_steps=0)  # every reading at the step it was taken: nothing is late
    by_taken: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for i in range(n_sensors):
        for j, k in enumerate(taken[i]):
            by_taken[k].append((i, j))

    estimate, estimate_final, var = np.empty((n, dim)), np.empty((n, dim)), np.empty((n, dim))
    joint_names = tuple(f"x{c}" for c in range(dim))
    topics = tuple(f"/kf/sensor_{i}" for i in range(n_sensors))
    ns = [k * _NS_PER_S // f_o for k in range(n)]  # exact integer nanoseconds of every step
    recorder = (
        Recorder(run_dir / LOG_NAME, metadata=_metadata(cfg, runner))
        if run_dir is not None and cfg.output.log
        else NullRecorder()
    )
    try:
        with recorder as rec:
            for k in range(n):
                check_stop()  # a signal stops at a step boundary, with the log finalised
                live.advance(k)
                final.advance(k)
                rec.joint_state("/kf/true", ns[k], ns[k], joint_names, truth[k])
                for i, j in arrivals[k]:
                    tk = int(taken[i][j])
                    live.add(names[i], tk, readings[i][j])
                    rec.joint_state(topics[i], ns[tk], ns[k], joint_names, readings[i][j])
                for i, j in by_taken[k]:
                    final.add(names[i], k, readings[i][j])
                y, P = live.output()
                estimate[k], var[k] = y, np.diag(P)
                estimate_final[k] = final.output()[0]
                rec.joint_state("/kf/estimate", ns[k], ns[k], joint_names, y)
    except np.linalg.LinAlgError as e:
        # named after the test's file (or name) by run_kf_test, as every error of the run is
        raise ConfigError(f"{e}; make q, p0 or the sensors' r positive definite") from None

    counts = live.counts
    sensors = []
    for i in range(n_sensors):
        err = readings[i] - truth[taken[i]]
        # latest reading arrived by step k (a constant delay keeps arrival order = taken order)
        last = np.searchsorted(arrived[i], np.arange(n), side="right") - 1
        have = last >= 0
        hold = readings[i][last[have]] - truth[have]
        n_arrived = int(np.count_nonzero(arrived[i] < n))
        sensors.append(
            KfSensorResult(
                name=names[i],
                topic=topics[i],
                rate_hz=f_o / cfg.divisor(i),
                divisor=cfg.divisor(i),
                delay_steps=cfg.delay(i),
                rms=rms(err),
                rms_hold=rms(hold),
                taken_k=_readonly(taken[i]),
                arrived_k=_readonly(arrived[i]),
                z=_readonly(readings[i]),
                counts={
                    "taken": int(taken[i].size),
                    "arrived": n_arrived,
                    "in_flight_at_end": int(taken[i].size) - n_arrived,
                    **counts[names[i]],
                },
            )
        )
    out = {
        "config": cfg,
        "t_s": _readonly(np.arange(n) / f_o),
        "truth": _readonly(truth),
        "estimate": _readonly(estimate),
        "estimate_final": _readonly(estimate_final),
        "std": _readonly(np.sqrt(var)),
        "sensors": tuple(sensors),
        "rms": rms(estimate - truth),
        "rms_final": rms(estimate_final - truth),
        "rms_predicted": float(np.sqrt(np.mean(var))),
        "warnings": warnings,
    }
    if run_dir is not None:
        plot(out, run_dir / "kf.png", cfg.plot_s)
    return out


def _metadata(cfg: KfTestConfig, runner: Any) -> dict[str, dict[str, str]]:
    return {"scenario": {"yaml": to_yaml(cfg)}, "igps": {"seed": str(cfg.seed), **runner.package_versions()}}


def _summary(
    cfg: KfTestConfig,
    result: dict[str, Any] | None,
    status: str,
    error: str | None,
    wall_s: float,
    runner: Any,
) -> dict[str, Any]:
    f_o = cfg.output_rate_hz
    out: dict[str, Any] = {"status": status, "name": cfg.name, "kind": "kf-test", "seed": cfg.seed}
    if error:
        out["error"] = error
    out.update(
        {
            "output_rate_hz": f_o,
            "duration_s": cfg.duration_s,
            "steps": cfg.steps,
            "dim": cfg.dim,
            "true_signal": cfg.true_signal.kind,
            "history_steps": cfg.history_steps(),
        }
    )
    if result is not None:
        sensors: list[KfSensorResult] = list(result["sensors"])
        out["rms"] = {
            "fused": result["rms"],
            "fused_final": result["rms_final"],
            "fused_predicted": result["rms_predicted"],
            **{s.name: s.rms for s in sensors},
        }
        out["sensors"] = [
            {
                "name": s.name,
                "topic": s.topic,
                "rate_hz": s.rate_hz,
                "rate_divisor": s.divisor,
                "delay_steps": s.delay_steps,
                "delay_s": s.delay_steps / f_o,
                "rms": s.rms,
                "rms_hold": s.rms_hold,
                "counts": s.counts,
            }
            for s in sensors
        ]
        out["estimate_messages"] = cfg.steps
        out["warnings"] = list(result["warnings"])
    out["wall_time_s"] = wall_s
    if runner is not None:
        out["versions"] = runner.package_versions()
    return out


def plot(result: Mapping[str, Any], path: Path, window_s: float | None = 2.0) -> None:
    """Write a figure like thesis Figs. 5.3-5.5: sensor readings (markers), truth and KF output vs time.

    First state component only; readings are drawn at the time they were taken. When some sensor is delayed
    the "final" output (after every reading arrived) is drawn dashed next to the live one, which is the
    difference the delays make. matplotlib is imported here, with the Agg canvas and no pyplot state, so the
    library never touches a display and importing this module stays cheap.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cfg: KfTestConfig = result["config"]
    f_o = cfg.output_rate_hz
    t = result["t_s"]
    end = len(t) if window_s is None else min(len(t), round(window_s * f_o) + 1)
    fig = Figure(figsize=(9.0, 4.8), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for s, marker in zip(result["sensors"], "o^sDvP*Xhp" * 4, strict=False):
        keep = s.taken_k < end
        label = f"{s.name}: {s.rate_hz:g} Hz, delay {s.delay_steps / f_o:g} s, RMS {s.rms:.4f}"
        ax.plot(s.taken_k[keep] / f_o, s.z[keep, 0], marker, ms=3.5, alpha=0.55, ls="none", label=label)
    ax.plot(t[:end], result["truth"][:end, 0], color="black", lw=1.6, label="true value")
    ax.plot(
        t[:end],
        result["estimate"][:end, 0],
        color="tab:red",
        lw=1.4,
        label=f"KF output (live), RMS {result['rms']:.4f}",
    )
    if any(s.delay_steps for s in result["sensors"]):
        ax.plot(
            t[:end],
            result["estimate_final"][:end, 0],
            color="tab:purple",
            lw=1.1,
            ls="--",
            label=f"KF after all readings arrived, RMS {result['rms_final']:.4f}",
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("x0")
    ax.set_title(f"{cfg.name}: {len(result['sensors'])} sensor(s), f_o = {f_o} Hz, seed {cfg.seed}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    save_figure(fig, path)
