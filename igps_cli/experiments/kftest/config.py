"""A kf-test file: its model (true signal, filter tuning, sensors), its checks, and its loading.

Everything a kf-test can get wrong is refused here, before anything runs: the fields by pydantic, the
cross-field rules (a whole number of steps for every rate and delay, matching dimensions, the memory a
test would hold) by :func:`_first_problem`, and what the estimator itself would refuse by building the
filter model once (:func:`build_model`). Every message names the file and the dotted field, as the
scenario loader's do.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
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
from igps_cli.errors import ConfigError
from igps_cli.estimation.filter import history_steps_for
from igps_cli.estimation.kf_model import KFModel, SensorModel, check_psd

__all__ = [
    "MAX_DIM",
    "MAX_READINGS",
    "MAX_STEPS",
    "MAX_VALUES",
    "Covariance",
    "KfSensorConfig",
    "KfTestConfig",
    "RandomWalkSignal",
    "SineSignal",
    "TrueSignal",
    "build_model",
    "covariance_matrix",
    "load_kf_test",
    "to_yaml",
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


def covariance_matrix(value: Covariance, dim: int) -> np.ndarray:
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

    #: random_walk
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

    #: sine
    kind: Literal["sine"]
    #: amplitude of every component
    amplitude: Finite = 1.0
    #: its frequency, Hz
    frequency_hz: NonNeg = 0.5
    #: its phase, rad
    phase_rad: Finite = 0.0
    #: the value it oscillates about
    offset: Finite = 0.0


TrueSignal = Annotated[RandomWalkSignal | SineSignal, Field(discriminator="kind")]


class KfSensorConfig(_Model):
    """One simulated sensor, ``z = x + v``, ``v ~ N(0, r)`` (H = I, as in thesis Tables 5.3-5.5).

    The rate is ``rate_hz`` or ``rate_divisor`` (one reading every that many output steps); the delay is
    ``delay_steps`` or ``delay_s`` (the thesis writes delays as delta / f_o). Both must come out as whole
    numbers of output steps: the schedule is integer arithmetic, never accumulated floating-point time.
    """

    #: its name in the filter, the tables and messages (unset: sensor_<i>); its log topic is /kf/sensor_<i>
    name: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    #: its rate, Hz (or rate_divisor)
    rate_hz: Positive | None = None
    #: one reading every this many output steps (or rate_hz)
    rate_divisor: Annotated[int, Field(ge=1)] | None = None
    #: its noise covariance R (a number, a diagonal or a dim x dim matrix)
    r: Covariance
    #: each reading arrives this many output steps after it was taken (or delay_s)
    delay_steps: Annotated[int, Field(ge=0)] | None = None
    #: the same in seconds, a whole number of output steps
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
    #: the test's name, the start of its run folder's name
    name: Annotated[str, Field(min_length=1, max_length=100)] = "kf_test"
    #: the seed of the true signal and of every sensor's noise
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    #: f_o, the filter's output rate; a whole number of Hz so that step times are exact nanoseconds
    output_rate_hz: Annotated[int, Field(ge=1, le=1_000_000)] = 100
    #: simulated time, s
    duration_s: Positive = 30.0
    #: state dimension (every matrix is dim x dim; H = I)
    dim: Annotated[int, Field(ge=1, le=MAX_DIM)] = 1
    #: what the sensors measure: a random walk (default, with the filter's q) or a sine
    true_signal: TrueSignal = Field(default_factory=RandomWalkSignal)
    #: process noise Q of the filter per step (thesis Table 5.2: 1e-2 I)
    q: Covariance = 1e-2
    #: initial covariance P0 of the filter (prior mean 0)
    p0: Covariance = 1.0
    #: the sensors fused, 1 to 32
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
        # 1e300 s is a 301-digit count of steps: shown in three digits
        shown = str(steps) if steps < 10**12 else f"{float(steps):.3g}"
        return f"duration_s: {shown} steps is more than {MAX_STEPS} (shorten the run or lower f_o)"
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
    message = validation_message(source, err, field_blamer(source, layers), KfTestConfig)
    return message.replace(": (top level): ", ": ")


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
            SensorModel(s.name or f"sensor_{i}", eye, covariance_matrix(s.r, n))
            for i, s in enumerate(cfg.sensors)
        )
        return KFModel(
            "custom",
            eye,
            covariance_matrix(cfg.q, n),
            np.zeros(n),
            covariance_matrix(cfg.p0, n),
            eye,
            sensors,
        )
    except ValueError as e:
        raise ConfigError(f"{source}: filter model: {e}") from None
