"""``igps calibrate``: offline kinematic calibration of the true robot with the scenario's own sensor.

1. Poses: a pool of joint configurations spread over the joint space the scenario uses (its path's IK
   solutions, widened by ``spread_rad``), collision-free on the controller's model and away from the
   elbow and wrist singularities; N of them chosen greedily for a D-optimal identification Jacobian.
2. Measurement: the true simulated robot is put at each pose at rest (as every run powers up: the motor
   angles with the static deflection the controller's model predicts), held there by the scenario's own
   controller for ``settle_s``, and measured over the next ``average_window_s`` by the scenario's own
   encoders and external sensor, with all of that sensor's noise, latency, frame and tool-offset errors.
3. Identification (``calibration.identify``): redundant columns dropped, then least squares.
4. A held-out pose set, measured the same way, and the true robot's geometry at ``check_poses`` more
   configurations (truth: read here for the report only, never by the identification).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from igps_cli import config as C
from igps_cli.calibration.identify import (
    Data,
    Fit,
    Observability,
    Weights,
    greedy_d_optimal,
    identify,
    model_jacobian,
    observability,
    parameter_names,
    select_columns,
)
from igps_cli.calibration.model import (
    COMPLIANCE,
    JOINTS,
    N_PARAMS,
    PARAMETER_NAMES,
    PREFERENCE,
    check_tip_joint,
    perturbed_chain,
    pose_residuals,
    predict,
    write_calibrated_urdf,
)
from igps_cli.errors import ConfigError, naming_errors
from igps_cli.io.run_folder import CALIBRATION_FILES, save_figure, write_json, write_text
from igps_cli.kinematics import Chain, fk_batch, load_chain

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Keep poses this far from the elbow (q3 = 0) and wrist (q5 = 0) singularities, |sin q| >= 0.2: there
#: the IK of a reading is ill-conditioned and a real cell would not stop.
SINGULARITY_MARGIN = 0.2
#: The tool stays above the table the arm stands on (z of tool0 in base_link, m): the thesis's UR5 is
#: table-mounted, and the probes need line of sight from the transmitters above.
MIN_TOOL_Z_M = 0.05
#: The largest condition number of a pose set's identification Jacobian (unit columns) that still determines
#: its parameters: Gauss-Newton solves the normal equations, whose condition is this squared, and at
#: 1 / sqrt(machine epsilon) ~ 6.7e7 they keep no significant digit. A spread set has 10-100; repeated or
#: near-identical poses reach 1e15 and more, and their "fit" is noise (and minutes of a stalled optimiser).
MAX_CONDITION_NUMBER = 1.0 / math.sqrt(float(np.finfo(float).eps))


@dataclass(frozen=True)
class CalibrationOptions:
    """What ``igps calibrate`` is asked for."""

    poses: int = 30
    holdout: int = 20
    check_poses: int = 50
    settle_s: float = 1.0
    average_window_s: float = 0.5
    spread_rad: float = 0.6
    compliance: bool = True
    #: peak joint speed (rad/s) of the moves between poses; 0: each pose is placed at rest instead
    drive_rad_s: float = 0.0
    pool: int = 0  # candidate poses; 0: 20 per pose asked for, at least 400

    def pool_size(self) -> int:
        """Candidate poses to choose from.

        At least every pose drawn from it (calibration, held-out and check poses alike): many check poses
        would otherwise be refused as if the joint range were too narrow, while the defaults' pool (20 per
        measured pose) is unchanged.
        """
        drawn = self.poses + self.holdout + self.check_poses
        return self.pool or max(400, 20 * (self.poses + self.holdout), drawn)


# ------------------------------------------------------------------------------------------ bounds
# Every option is refused up front (before the pool or the simulation is built) outside these bounds.

#: --poses: 36 parameters at most (34 on the UR5, identifiable_count); 1000 poses are 6000 equations, over
#: 160 per parameter, where more poses only average the noise down (a longer --average-window-s does that
#: cheaper), and each pose brings 20 candidates to collision-check and rank (pool_size)
MAX_POSES = 1000
#: free space --out must have before the measuring: calibration.json keeps about 1.2 kB a pose, 2.4 MB at
#: the most --poses and --holdout allow, beside a plot and a URDF of under 0.1 MB; four times that
MIN_FREE_BYTES = 10_000_000
#: --holdout: the held-out RMS of 1000 poses is already known to about 2 % (1 / sqrt(2 N))
MAX_HOLDOUT = 1000
#: --check-poses: the same 2 % for the geometry RMS; they are drawn from the collision-checked pool
MAX_CHECK_POSES = 1000
#: --settle-s: the scenario's controller settles a held arm in well under a second (the scenarios settle
#: 0.3 s after a move); 60 s is far beyond any real settle, and every second of it is simulated tick by tick
MAX_SETTLE_S = 60.0
#: --average-window-s: at least one control tick (8 ms at the default 125 Hz); at most 60 s, 2400 readings
#: of the 40 Hz iGPS (noise / 50), beyond which a real cell's thermal drift outweighs the averaging
MIN_AVERAGE_WINDOW_S = 0.01
MAX_AVERAGE_WINDOW_S = 60.0
#: --spread-rad: widened by a full turn, the range covers every angle a +-2 pi joint can take from anywhere
MAX_SPREAD_RAD = 2.0 * math.pi
#: --drive-rad-s: the UR5's joint speed limit (3.15 rad/s, thesis Table 4.1) at most; below 0.05 rad/s
#: (3 deg/s) a 1 rad move takes over 30 s, slower than any calibration run creeps (0 places at rest)
MIN_DRIVE_RAD_S = 0.05
MAX_DRIVE_RAD_S = 3.15
#: The holds in all (poses x (settle + window)) must fit sim.max_duration_s's own bound: past it the
#: simulation stops with an error after an hour of simulated time, so it is refused before it starts
MAX_HELD_S = 3600.0


def _check_range(option: str, value: float, lo: float, hi: float, unit: str) -> None:
    """ConfigError naming ``option`` unless ``value`` is a finite number in [lo, hi].

    A count is said as the integer it is (``--poses 1000000``, not ``1e+06``).
    """
    if math.isnan(value):
        raise ConfigError(f"{option} {value}: not a number (expected {lo:g} to {hi:g} {unit})")
    if not math.isfinite(value):
        raise ConfigError(f"{option} {value}: not a finite number (expected {lo:g} to {hi:g} {unit})")
    shown = str(value) if isinstance(value, int) else f"{value:g}"
    if value < lo:
        raise ConfigError(f"{option} {shown}: less than {lo:g} {unit}")
    if value > hi:
        raise ConfigError(f"{option} {shown}: more than {hi:g} {unit}")


def _check_count(option: str, n: int, most: int, per_pose_s: float) -> None:
    """A count of measured poses in [0, most]; beyond it, with the simulated time the holds would take."""
    if n > most and math.isfinite(per_pose_s) and per_pose_s > 0:
        from igps_cli.preflight import duration_text

        raise ConfigError(
            f"{option} {n}: more than {most} poses (each held --settle-s + --average-window-s = "
            f"{per_pose_s:g} s: {duration_text(n * per_pose_s)} of simulated time)"
        )
    _check_range(option, n, 0, most, "poses")


def check_options(opts: CalibrationOptions, joints_source: Path | str | None = None) -> None:
    """Refuse options out of their bounds (above) before anything is built or simulated.

    Not the pose count against the parameters: that needs the scenario's robot and payload
    (``identifiable_count``), and ``calibrate`` checks it next.
    ``joints_source``: the ``--joints`` file the calibration poses come from (``opts.poses`` is then its
    length), so messages name that file instead of a ``--poses`` the user never gave.
    """
    per_pose = opts.settle_s + opts.average_window_s
    if joints_source is None:
        _check_count("--poses", opts.poses, MAX_POSES, per_pose)
    elif opts.poses > MAX_POSES:
        raise ConfigError(f"--joints {joints_source}: {opts.poses} poses, more than {MAX_POSES}")
    _check_count("--holdout", opts.holdout, MAX_HOLDOUT, per_pose)
    _check_range("--check-poses", opts.check_poses, 1, MAX_CHECK_POSES, "poses")
    _check_range("--settle-s", opts.settle_s, 0.0, MAX_SETTLE_S, "s")
    _check_range("--average-window-s", opts.average_window_s, MIN_AVERAGE_WINDOW_S, MAX_AVERAGE_WINDOW_S, "s")
    _check_range("--spread-rad", opts.spread_rad, 0.0, MAX_SPREAD_RAD, "rad")
    _check_range("--drive-rad-s", opts.drive_rad_s, 0.0, MAX_DRIVE_RAD_S, "rad/s")
    if 0.0 < opts.drive_rad_s < MIN_DRIVE_RAD_S:
        raise ConfigError(
            f"--drive-rad-s {opts.drive_rad_s:g}: less than {MIN_DRIVE_RAD_S:g} rad/s (0 places each pose)"
        )
    held = (opts.poses + opts.holdout) * (opts.settle_s + opts.average_window_s)
    if held > MAX_HELD_S:
        poses = f"--joints {joints_source}" if joints_source is not None else f"--poses {opts.poses}"
        raise ConfigError(
            f"{poses} --holdout {opts.holdout}, each held --settle-s {opts.settle_s:g} + "
            f"--average-window-s {opts.average_window_s:g}: {held:g} s of simulated time, more than "
            f"{MAX_HELD_S:g} s (sim.max_duration_s's bound): fewer poses or shorter holds"
        )


@dataclass(frozen=True)
class Residuals:
    """Position (mm) and orientation (deg) residuals of a pose set, RMS and max of the norms."""

    position_rms_mm: float
    position_max_mm: float
    orientation_rms_deg: float
    orientation_max_deg: float

    @classmethod
    def of(cls, r: np.ndarray) -> Residuals:
        """From (N, 6) residuals in m and rad."""
        p = np.linalg.norm(r[:, :3], axis=1) * 1e3
        o = np.degrees(np.linalg.norm(r[:, 3:], axis=1))
        return cls(
            float(np.sqrt(np.mean(p**2))),
            float(p.max()),
            float(np.sqrt(np.mean(o**2))),
            float(o.max()),
        )


@dataclass(frozen=True)
class CalibrationResult:
    """What a calibration found, and how well the calibrated model does on data it was not fitted to."""

    scenario: str
    seed: int
    fit: Fit
    observability: Observability
    q_calibration: np.ndarray
    q_holdout: np.ndarray
    residuals_per_pose_before: np.ndarray  # (N,) mm
    residuals_per_pose_after: np.ndarray  # (N,) mm
    holdout_per_pose_before: np.ndarray
    holdout_per_pose_after: np.ndarray
    before: Residuals
    after: Residuals
    holdout_before: Residuals
    holdout_after: Residuals
    #: the calibrated model against the true robot's rigid geometry (no sag), at ``check_poses`` poses, mm;
    #: ``geometry_nominal_rms_mm`` is the model the calibration started from (``start_model``)
    geometry_rms_mm: float
    geometry_max_mm: float
    geometry_nominal_rms_mm: float
    poses_lost: int
    compliance: bool
    urdf_text: str
    #: what was measured and fitted (the encoder angles and the sensor's poses), for a cross-check elsewhere
    data: Data | None = None
    holdout_data: Data | None = None
    warnings: list[str] = field(default_factory=list)
    #: the model the calibration started from, as the table names it: "nominal", or the scenario's
    #: ``robot.controller_urdf`` (a model calibrated before)
    start_model: str = "nominal"

    def to_dict(self) -> dict:
        """calibration.json: every parameter with its sigma, the residuals, the pose sets."""
        params = []
        for i, name in enumerate(PARAMETER_NAMES):
            if i in self.fit.kept:
                params.append(
                    {"name": name, "value": float(self.fit.theta[i]), "std": float(self.fit.std[i])}
                )
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "poses": int(len(self.q_calibration)),
            "holdout_poses": int(len(self.q_holdout)),
            "compliance_identified": self.compliance,
            "condition_number": self.observability.condition_number,
            "observability_index": self.observability.observability_index,
            "parameters": params,
            "dropped": parameter_names(list(self.fit.dropped)),
            "reduced_chi2": self.fit.reduced_chi2,
            "optimizer": {
                "method": "scipy.optimize.least_squares (lm)",
                "evaluations": self.fit.iterations,
                "message": self.fit.message,
            },
            "residuals_before": vars(self.before),
            "residuals_after": vars(self.after),
            "holdout_before": vars(self.holdout_before),
            "holdout_after": vars(self.holdout_after),
            "geometry_check": {
                "calibrated_rms_mm": self.geometry_rms_mm,
                "calibrated_max_mm": self.geometry_max_mm,
                "nominal_rms_mm": self.geometry_nominal_rms_mm,
                "start_model": self.start_model,
            },
            "poses_lost": self.poses_lost,
            "q_calibration_rad": self.q_calibration.tolist(),
            "q_holdout_rad": self.q_holdout.tolist(),
            "warnings": self.warnings,
            "measurements": {
                name: _data_dict(d)
                for name, d in (("calibration", self.data), ("holdout", self.holdout_data))
            },
        }


def _data_dict(d: Data | None) -> dict | None:
    """Measured motor angles (rad), gravity torques (N m) and base-frame poses (4x4 rows) of a pose set."""
    if d is None:
        return None
    return {"q_motor_rad": d.q_motor.tolist(), "tau_g_nm": d.tau_g.tolist(), "T_base": d.T_meas.tolist()}


# ------------------------------------------------------------------------------------------ poses


def scenario_joint_range(cfg: C.ScenarioConfig, ik) -> np.ndarray:
    """Per joint [min, max] (rad) of the configurations the scenario uses.

    Its start (``start_joints``, or HOME, from which a pose mode's IK is seeded) and the IK solutions along
    its path: each segment between waypoints at 11 points, each solved from the one before.
    """
    from igps_cli.runner import target_poses

    home = np.array(cfg.trajectory.start_joints or C.HOME)
    qs = [home]
    if cfg.trajectory.mode == "joints":
        qs.extend(np.array(q, dtype=float) for q in cfg.trajectory.joints)
    else:
        poses = target_poses(cfg)
        seed = home
        for a, b in zip(poses, poses[1:] or poses, strict=False):
            for s in np.linspace(0.0, 1.0, 11):
                T = a.copy()
                T[:3, 3] = (1 - s) * a[:3, 3] + s * b[:3, 3]
                q = ik.solve(T, seed)
                if q is not None:
                    qs.append(q)
                    seed = q
    Q = np.array(qs)
    return np.stack([Q.min(axis=0), Q.max(axis=0)], axis=1)


def _clear_of_singularities(Q: np.ndarray) -> np.ndarray:
    """Per pose of ``Q`` (N, 6): elbow and wrist at least ``SINGULARITY_MARGIN`` from their singularities.

    The one statement of the rule, for the generated pool and for poses a user gives.
    """
    return (np.abs(np.sin(Q[:, 2])) >= SINGULARITY_MARGIN) & (np.abs(np.sin(Q[:, 4])) >= SINGULARITY_MARGIN)


def candidate_poses(
    rng: np.random.Generator, box: np.ndarray, chain: Chain, is_valid: Callable[[np.ndarray], bool], n: int
) -> np.ndarray:
    """Up to ``n`` configurations drawn uniformly in ``box`` that a calibration may use (see module doc)."""
    lo = np.maximum(box[:, 0], chain.limits[:, 0])
    hi = np.minimum(box[:, 1], chain.limits[:, 1])
    out: list[np.ndarray] = []
    for _ in range(50):
        Q = rng.uniform(lo, hi, (4 * n, 6))
        ok = _clear_of_singularities(Q) & (fk_batch(chain, Q)[:, 2, 3] >= MIN_TOOL_Z_M)
        for q in Q[ok]:
            if is_valid(q):
                out.append(q)
                if len(out) == n:
                    return np.array(out)
    return np.array(out).reshape(-1, 6)


# ------------------------------------------------------------------------------------- measurement


@dataclass
class _Measured:
    q_motor: list = field(default_factory=list)
    T_meas: list = field(default_factory=list)
    T_true: list = field(default_factory=list)
    kept: list = field(default_factory=list)


def _mean_pose(Ts: list[np.ndarray]) -> np.ndarray:
    """The mean of nearby poses: mean position, rotation averaged in the tangent space of the first."""
    from igps_cli.kinematics import matrix_from_rotvec, rotvec_from_matrix

    R0 = Ts[0][:3, :3]
    w = np.mean([rotvec_from_matrix(R0.T @ T[:3, :3]) for T in Ts], axis=0)
    out = np.eye(4)
    out[:3, :3] = R0 @ matrix_from_rotvec(w)
    out[:3, 3] = np.mean([T[:3, 3] for T in Ts], axis=0)
    return out


def measure(
    sim, Q: np.ndarray, opts: CalibrationOptions, on_pose: Callable[[], None] | None = None
) -> _Measured:
    """Hold the true robot at each pose and average what the encoders and the sensor report.

    ``on_pose`` is called after each pose, measured or lost to a dropout (a progress bar's step).
    """
    rec = sim.strategy
    out = _Measured()
    for i, q in enumerate(Q):
        if opts.drive_rad_s > 0.0 and i > 0:
            # Driven by the scenario's controller from the last pose, as a real calibration run moves: the
            # approach (and with backlash its side) is the move's, not a placement's.
            sim.drive(Q[i - 1], q, opts.drive_rad_s)
        else:
            sim.power_up(q)
        sim.hold(q, opts.settle_s, scored=None)
        rec.clear()
        sim.hold(q, opts.average_window_s, scored=None)
        if rec.poses:  # else a dropout over the whole window: nothing measured here
            out.q_motor.append(np.mean(rec.q, axis=0))
            out.T_meas.append(_mean_pose(rec.poses))
            out.T_true.append(sim.world.tool_pose())
            out.kept.append(i)
        if on_pose is not None:
            on_pose()
    return out


def _recorder_strategy():
    from igps_cli.strategies import Strategy

    class _Recording(Strategy):
        """No correction: keeps the encoder angles and the sensor's base-frame poses as they arrive."""

        def __init__(self, *args) -> None:
            super().__init__(*args)
            self.q: list[np.ndarray] = []
            self.poses: list[np.ndarray] = []

        def clear(self) -> None:
            self.q.clear()
            self.poses.clear()

        def observe(self, tick) -> None:
            self.q.append(tick.encoder.q)
            self.poses.extend(r.T_base for r in tick.poses)

    return _Recording


# ------------------------------------------------------------------------------------------ calibrate


#: Generic poses the robot's identifiable parameters are counted at (``identifiable_count``): uniform in the
#: joint limits, so with probability one no pose is special, and the column selection finds the structural
#: redundancies only; 40 poses give 240 equations, several times the 54 columns.
GENERIC_POSES = 40


def identifiable_parameters(
    chain: Chain, Q: np.ndarray, tau_g: np.ndarray, w: Weights, compliance: bool
) -> tuple[list[int], np.ndarray]:
    """The parameters the poses ``Q`` (N, 6) identify, and the identification Jacobian's columns for them.

    Column selection (``identify.select_columns``, in ``PREFERENCE`` order) on the nominal model's Jacobian
    at the poses and their gravity torques ``tau_g`` (N, 6): no measurement enters. Returns the kept
    parameter indices and the Jacobian (6 N, len(kept)). The one computation of the count, for the fit's
    pool and for ``identifiable_count``'s generic poses alike.
    """
    columns = np.arange(N_PARAMS) if compliance else np.arange(COMPLIANCE.start)
    order = tuple(c for c in PREFERENCE if c in set(columns.tolist()))
    J = model_jacobian(chain, np.zeros(N_PARAMS), Q, tau_g, w, columns)
    kept_local, _ = select_columns(J, [int(np.nonzero(columns == c)[0][0]) for c in order])
    return [int(columns[k]) for k in kept_local], J[:, kept_local]


def _gravity_torques(gravity, Q: np.ndarray) -> np.ndarray:
    """Gravity torques (N, 6) N m of the nominal model with its payload (``NominalDynamics``) at rest at Q."""
    return np.array([gravity.inverse_dynamics(q, np.zeros(6), np.zeros(6)) for q in Q])


def identifiable_count(cfg: C.ScenarioConfig, opts: CalibrationOptions) -> int:
    """How many parameters a calibration of this robot and payload can identify (``identifiable_set``)."""
    return len(identifiable_set(cfg, opts))


def identifiable_set(cfg: C.ScenarioConfig, opts: CalibrationOptions) -> list[int]:
    """How many parameters a calibration of this robot and payload can identify, before any pose is drawn.

    Not the model's 36 that are independent in general (4 per joint + base and tool, Everett, Driels and
    Mooring 1987, plus one compliance per joint): a joint whose gravity torque never changes has a
    compliance no measurement sees. On the UR5 that is the base joint (a vertical axis) and, with the
    payload's centre of mass on the tool axis, the last wrist joint: 34. Counted by the fit's own column
    selection (``identifiable_parameters``) at generic poses; the fit counts again at its pool, which only a
    joint range too narrow to move every joint (``--spread-rad``) makes fewer.

    Counted on the robot's own structure, ``robot.urdf``, even when the controller's model is a calibrated
    one: that model's base joint axis is tilted by a fraction of a degree and its tool frame moved, so the
    base and last wrist joints feel a gravity torque of millinewton-metres whose (unit) columns pass the
    column selection: 36 "identifiable" parameters, two of them compliances no measurement can see.
    """
    from igps_cli.world import NominalDynamics, nominal_with_payload_urdf

    model_urdf = cfg.robot.urdf
    chain = load_chain(model_urdf)
    Q = np.random.default_rng(0).uniform(chain.limits[:, 0], chain.limits[:, 1], (GENERIC_POSES, 6))
    gravity = NominalDynamics(model_urdf, nominal_with_payload_urdf(model_urdf, cfg.robot))
    try:
        tau_g = _gravity_torques(gravity, Q)
    finally:
        gravity.close()
    kept, _ = identifiable_parameters(chain, Q, tau_g, _weights(cfg, opts), opts.compliance)
    return kept


def read_joints(path: Path) -> np.ndarray:
    """A pose set from a YAML file: a list of 6 joint angles (rad) per pose; a bad row is named (from 1)."""
    # The scenario files' reader: one line for a malformed file, the same size and alias-bomb limits.
    data = C.read_yaml_document(path, "pose list")
    if not isinstance(data, list):
        raise ConfigError(f"{path}: expected a list of poses, each a list of 6 joint angles (rad)")
    for i, row in enumerate(data, start=1):
        if not isinstance(row, list) or len(row) != 6:
            raise ConfigError(f"{path}: pose {i}: expected a list of 6 joint angles (rad), got {row!r}")
        for x in row:
            # as in a scenario, true/false is no number (YAML would make it 1.0/0.0 rad)
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ConfigError(f"{path}: pose {i}: {x!r} is not a finite joint angle (rad)")
    return np.array(data, dtype=float).reshape(-1, 6)


def poses_needed(n_params: int) -> int:
    """The fewest poses that determine ``n_params`` parameters: 6 equations a pose, and one more pose."""
    return math.ceil(n_params / 6) + 1


def check_measured_count(
    n_measured: int, n_asked: int, n_params: int, joints_source: Path | str | None = None
) -> None:
    """After the measuring: refuse a fit when dropouts left too few poses for the identifiable parameters.

    Not ``check_pose_count``'s message: that one names ``--poses N`` with N the poses measured, which the
    user never gave (``--poses 7`` read "--poses 1: too few poses"). Here the poses asked for, the poses the
    sensor saw, and why the others are missing.
    """
    need = poses_needed(n_params)
    if n_measured >= need:
        return
    asked = f"--joints {joints_source}" if joints_source is not None else f"--poses {n_asked}"
    raise ConfigError(
        f"{asked}: the sensor measured only {n_measured} of the {n_asked} calibration poses (a dropout "
        f"over a pose's whole averaging window: sensors.igps.dropouts or dropout_rate_hz), too few for "
        f"the {n_params} identifiable parameters (6 equations per pose: at least {need})"
    )


def check_pose_count(n_poses: int, n_params: int, joints_source: Path | str | None = None) -> None:
    """Refuse a pose count that cannot determine the identifiable parameters (6 equations per pose).

    ``joints_source``: the ``--joints`` file the poses come from, named instead of ``--poses``.
    """
    need = poses_needed(n_params)
    if n_poses < need and joints_source is not None:
        raise ConfigError(
            f"--joints {joints_source}: {n_poses} poses, too few for the {n_params} identifiable "
            f"parameters (6 equations per pose: at least {need})"
        )
    if n_poses < need:
        raise ConfigError(
            f"--poses {n_poses}: too few poses for the {n_params} identifiable parameters "
            f"(6 equations per pose: at least {need})"
        )


def calibrate(
    cfg: C.ScenarioConfig,
    opts: CalibrationOptions,
    joints: np.ndarray | None = None,
    progress: Callable[[str], None] | None = None,
    joints_source: Path | str | None = None,
    source: str | None = None,
    on_pose: Callable[[], None] | None = None,
) -> CalibrationResult:
    """Calibrate the controller's model of the scenario's true robot; see the module docstring.

    ``progress`` takes a line on each stage (the pose set, the identification); ``on_pose`` is called
    after each of the ``opts.poses + opts.holdout`` poses is measured (a progress bar's step).

    ``joints`` (N, 6) replaces the generated calibration poses (they must be within the limits and free);
    ``joints_source`` (the file they came from) is what messages about them name. ``source``: the scenario
    file, which what only simulating the scenario finds names first (a hold that diverges, too few free
    poses in its joint range), as ``run_scenario``'s ``source``; None names the scenario's name where a
    message needs one, and leaves the simulation's errors as raised.
    """
    # what messages about given poses name: their file, as the CLI's --joints gave it
    given = None if joints is None else (joints_source or "(poses given)")
    scenario = source or cfg.name  # what messages about the scenario's own poses name
    if joints is not None and len(joints) != opts.poses:
        opts = replace(opts, poses=len(joints))  # the bounds and the pool count the poses measured
    check_options(opts, given)  # every bound first, before the simulation's imports: bad input is told fast
    structural = set(identifiable_set(cfg, opts))  # a gravity model only: still fast
    n_robot = len(structural)
    check_pose_count(opts.poses, n_robot, given)

    from igps_cli.io.recorder import NullRecorder
    from igps_cli.runner import Simulation
    from igps_cli.world import NominalDynamics, nominal_with_payload_urdf

    say = progress or (lambda _m: None)
    model_urdf = C.controller_urdf(cfg)
    chain = load_chain(model_urdf)
    try:  # before any pose is measured: a model that cannot take the result is refused at once
        check_tip_joint(model_urdf.read_text(), chain)
    except ConfigError as e:
        raise ConfigError(f"{scenario}: {C.controller_urdf_field(cfg)}: {model_urdf}: {e}") from None
    n_total = opts.poses + opts.holdout
    per_pose = opts.settle_s + opts.average_window_s
    if opts.drive_rad_s > 0.0:
        # a bound, not a plan: no joint moves more than 2 pi, at (pi / 2) span / peak speed
        per_pose += math.pi**2 / opts.drive_rad_s
    sim_cfg = C.with_overrides(
        cfg,
        {
            "strategy": "none",
            "expect": None,
            "sim.max_duration_s": min(3600.0, n_total * per_pose + 10.0),
        },
        f"{cfg.name} (calibration)",
    )
    w = _weights(cfg, opts)
    with naming_errors(source):
        sim = Simulation(sim_cfg, NullRecorder(), strategy_factory=_recorder_strategy())
    payload_text = nominal_with_payload_urdf(model_urdf, cfg.robot)
    gravity = NominalDynamics(model_urdf, payload_text)
    try:

        def tau_of(Q: np.ndarray) -> np.ndarray:
            return _gravity_torques(gravity, Q)

        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 15]))
        with naming_errors(source):
            box = scenario_joint_range(cfg, sim.ik)
        box = box + np.array([-opts.spread_rad, opts.spread_rad])
        if joints is not None:
            _check_joints(joints, chain, sim.scene, f"--joints {given}")
        pool = candidate_poses(rng, box, chain, sim.scene.is_valid, opts.pool_size())
        need = (0 if joints is not None else opts.poses) + opts.holdout + opts.check_poses
        if len(pool) < need:
            raise ConfigError(
                f"{scenario}: only {len(pool)} reachable, collision-free poses found in the scenario's "
                f"joint range widened by {opts.spread_rad} rad (need {need}): widen --spread-rad"
            )
        theta0 = np.zeros(N_PARAMS)
        kept, J_kept = identifiable_parameters(chain, pool, tau_of(pool), w, opts.compliance)
        # Only what the robot's structure can identify: a calibrated model passes two compliances no
        # measurement sees (identifiable_set). Columns are kept in preference order, so dropping them
        # leaves the others' selection as it was.
        mine = [i for i, k in enumerate(kept) if k in structural]
        kept, J_kept = [kept[i] for i in mine], J_kept[:, mine]
        check_pose_count(opts.poses, len(kept), given)
        blocks = J_kept.reshape(len(pool), 6, len(kept))
        if joints is None:
            chosen = greedy_d_optimal(blocks, opts.poses)
            Q_cal = pool[chosen]
        else:
            chosen = []
            Q_cal = np.asarray(joints, dtype=float)
        rest = np.setdiff1d(np.arange(len(pool)), chosen)
        picks = rng.permutation(rest)
        Q_hold = pool[picks[: opts.holdout]]
        Q_check = pool[picks[opts.holdout : opts.holdout + opts.check_poses]]
        J_cal = model_jacobian(chain, theta0, Q_cal, tau_of(Q_cal), w, np.array(kept))
        obs = observability(J_cal)
        if not obs.condition_number <= MAX_CONDITION_NUMBER:
            raise ConfigError(
                f"{'--joints ' + str(given) if given else scenario}: these {len(Q_cal)} poses cannot "
                f"tell the {len(kept)} parameters apart (condition number {obs.condition_number:.3g}, "
                f"at most {MAX_CONDITION_NUMBER:.2g}): repeated or too similar poses; spread them out"
            )
        say(
            f"{len(Q_cal)} poses, {len(kept)} identifiable parameters, "
            f"condition number {obs.condition_number:.1f}"
        )
        with naming_errors(source):  # a hold that diverges, a drive the controller cannot follow
            m_cal = measure(sim, Q_cal, opts, on_pose)
            m_hold = measure(sim, Q_hold, opts, on_pose)
        check_measured_count(len(m_cal.kept), len(Q_cal), len(kept), given)
        data = Data(np.array(m_cal.q_motor), tau_of(np.array(m_cal.q_motor)), np.array(m_cal.T_meas))
        hold = Data(
            np.array(m_hold.q_motor).reshape(-1, 6),
            tau_of(np.array(m_hold.q_motor).reshape(-1, 6)),
            np.array(m_hold.T_meas).reshape(-1, 4, 4),
        )
        errors = sim.errors
    finally:
        sim.close()
        gravity.close()
    say("identifying")
    fit = identify(chain, data, w, kept)
    lost = (len(Q_cal) - len(m_cal.kept)) + (len(Q_hold) - len(m_hold.kept))
    theta = fit.theta

    def per_pose(d: Data, th: np.ndarray) -> np.ndarray:
        return pose_residuals(d.T_meas, predict(chain, th, d.q_motor, d.tau_g))

    r0, r1 = per_pose(data, theta0), per_pose(data, theta)
    h0, h1 = (per_pose(hold, theta0), per_pose(hold, theta)) if hold.n else (np.zeros((1, 6)),) * 2
    geo, geo0 = _geometry_check(chain, load_chain(cfg.robot.urdf), theta, errors, Q_check)
    note = (
        f"calibrated by igps calibrate from {model_urdf.name}: scenario {cfg.name}, seed {cfg.seed}, "
        f"{data.n} poses, held-out position RMS {Residuals.of(h1).position_rms_mm:.4f} mm"
    )
    urdf_text = write_calibrated_urdf(payload_text, chain, theta, note, compliance=opts.compliance)
    warnings = (
        [f"{lost} pose(s) had no sensor reading in their window (dropouts) and were skipped"] if lost else []
    )
    if not fit.converged:
        warnings.append(f"the least-squares fit did not converge ({fit.message}): do not use this model")
    if len(kept) < n_robot:
        # The pool's joint range moves some joints too little to tell their parameters from the others':
        # those stay at the nominal model's values, a calibration of part of the arm only.
        warnings.append(
            f"the poses' joint range identifies only {len(kept)} of the {n_robot} parameters this robot "
            "can identify (the rest keep their nominal values): widen --spread-rad"
        )
    if opts.drive_rad_s == 0.0 and any(b > 0.0 for b in cfg.robot.errors.backlash_rad):
        # Each pose is reached by placing the arm at rest, not by a move: with backlash the measured pose
        # sits where the controller's hold leaves it in the dead band, not where an approach from a given
        # side would, so the identified model carries that difference.
        warnings.append(
            "robot.errors.backlash_rad is set: poses are placed, not approached from a fixed side, so the "
            "calibration does not see the dead band the way a real approach would (--drive-rad-s drives)"
        )
    return CalibrationResult(
        scenario=cfg.name,
        seed=cfg.seed,
        fit=fit,
        observability=obs,
        q_calibration=Q_cal,
        q_holdout=Q_hold,
        residuals_per_pose_before=np.linalg.norm(r0[:, :3], axis=1) * 1e3,
        residuals_per_pose_after=np.linalg.norm(r1[:, :3], axis=1) * 1e3,
        holdout_per_pose_before=np.linalg.norm(h0[:, :3], axis=1) * 1e3,
        holdout_per_pose_after=np.linalg.norm(h1[:, :3], axis=1) * 1e3,
        before=Residuals.of(r0),
        after=Residuals.of(r1),
        holdout_before=Residuals.of(h0),
        holdout_after=Residuals.of(h1),
        geometry_rms_mm=float(np.sqrt(np.mean(geo**2))),
        geometry_max_mm=float(geo.max()),
        geometry_nominal_rms_mm=float(np.sqrt(np.mean(geo0**2))),
        poses_lost=lost,
        compliance=opts.compliance,
        urdf_text=urdf_text,
        data=data,
        holdout_data=hold,
        warnings=warnings,
        start_model="nominal" if cfg.robot.controller_urdf is None else "controller_urdf",
    )


def _weights(cfg: C.ScenarioConfig, opts: CalibrationOptions) -> Weights:
    """Sigma per axis of one averaged measurement, from the sensor's own noise figures.

    The RMS noise of the preset is 3-D (sigma per axis = RMS / sqrt 3), averaged over the readings of the
    window. A noise-free sensor still needs a scale: 1 um and 1 urad per axis, the same ratio as 1 m : 1 rad.
    """
    s = cfg.sensors.igps
    n = max(1.0, s.rate_hz * opts.average_window_s)
    sp = s.position_noise_mm * 1e-3 / math.sqrt(3.0 * n)
    so = math.radians(s.orientation_noise_deg) / math.sqrt(3.0 * n)
    return Weights(max(sp, 1e-6), max(so, 1e-6))


def _check_joints(Q: np.ndarray, chain: Chain, scene, option: str = "--joints") -> None:
    """A given calibration pose set: every pose within the limits and collision-free, or a ConfigError."""
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != 6 or not np.isfinite(Q).all():
        raise ConfigError(f"{option}: expected rows of 6 finite joint angles (rad), got shape {Q.shape}")
    tool_z_m = fk_batch(chain, Q)[:, 2, 3]
    clear = _clear_of_singularities(Q)
    for i, q in enumerate(Q):
        pose = f"{option}: pose {i + 1} {np.round(q, 3).tolist()}"
        if not scene.is_valid(q):
            what = "; ".join(scene.collisions(q) + scene.limit_violations(q)) or "not valid"
            raise ConfigError(f"{pose} cannot be reached: {what}")
        # the generated poses' rules (candidate_poses), for the same reasons
        if tool_z_m[i] < MIN_TOOL_Z_M:
            raise ConfigError(
                f"{pose}: the tool is {1e3 * tool_z_m[i]:.0f} mm above the base, below the table "
                f"(at least {1e3 * MIN_TOOL_Z_M:.0f} mm)"
            )
        if not clear[i]:
            raise ConfigError(
                f"{pose}: at the elbow (q3 = 0) or wrist (q5 = 0) singularity "
                f"(|sin q| must be at least {SINGULARITY_MARGIN})"
            )


def _geometry_check(
    chain: Chain, robot: Chain, theta: np.ndarray, errors, Q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Tool position distance (mm) of the calibrated and of the starting model from the true rigid geometry.

    ``chain`` is the controller's model the calibration started from (the nominal one, or a calibrated
    ``robot.controller_urdf``), ``robot`` the true robot's nominal chain (``robot.urdf``): the truth is
    its joint origins perturbed by the error model (``world.py``'s), with no sag. Perturbing the starting
    model instead would compare a calibrated model with itself plus the errors (about 7 mm "off" on
    configs/ci/joint_traj.yaml, for a model 0.5 mm off the true robot). The calibrated model is evaluated
    without its compliance term.
    """
    true = np.zeros(N_PARAMS)
    true[JOINTS] = np.hstack([errors.offset_m, errors.offset_rad]).ravel()
    T_true = fk_batch(perturbed_chain(robot, true), Q)
    geometric = theta.copy()
    geometric[COMPLIANCE] = 0.0
    zero = np.zeros_like(Q)
    T_cal = predict(chain, geometric, Q, zero)
    T_nom = fk_batch(chain, Q)
    d = np.linalg.norm(T_cal[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3
    d0 = np.linalg.norm(T_nom[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3
    return d, d0


def write_outputs(result: CalibrationResult, folder: Path) -> None:
    """calibrated.urdf, calibration.json and calibration.png (``CALIBRATION_FILES``) into ``folder``.

    The command writes them through ``run_folder.write_whole_folder``: a folder holds all three or none.
    """
    folder.mkdir(parents=True, exist_ok=True)
    urdf, record, figure = (folder / name for name in CALIBRATION_FILES)
    write_text(urdf, result.urdf_text)
    write_json(record, result.to_dict())
    plot(result, figure)


def plot(result: CalibrationResult, path: Path) -> None:
    """calibration.png: :func:`calibration_figure`."""
    save_figure(calibration_figure(result), path, dpi=100)


def pose_ticks(n: int) -> list[int]:
    """Pose numbers to label on an axis of ``n`` poses: 1, then every 1, 2, 5, 10, ... (about 8 labels)."""
    step = next(s for s in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 10**9) if n / s <= 8)
    return [1, *(k for k in range(step, n + 1, step) if k > 1)]


def calibration_figure(result: CalibrationResult) -> Figure:
    """Residual norms per pose before and after, calibration and held-out sets.

    Poses are numbered from 1, as ``--joints``'s messages count its rows; the one legend sits above the
    axes, where no bar can be (a legend inside covered the bars of a log axis, whichever corner it took).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 4.4))
    FigureCanvasAgg(fig)
    for ax, (name, n, b, a) in zip(
        fig.subplots(1, 2),
        (
            (
                "calibration poses",
                len(result.q_calibration),
                result.residuals_per_pose_before,
                result.residuals_per_pose_after,
            ),
            (
                "held-out poses",
                len(result.q_holdout),
                result.holdout_per_pose_before,
                result.holdout_per_pose_after,
            ),
        ),
        strict=True,
    ):
        if not n:  # --holdout 0 (its residuals are a row of zeros): bars of 0 at "pose 1" would be a pose
            ax.set_xticks([])
            ax.set_yticks([])
            ax.text(0.5, 0.5, "no poses held out", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(name)
            continue
        x = np.arange(1, len(b) + 1)
        ax.bar(x - 0.2, b, 0.4, label="nominal model")
        ax.bar(x + 0.2, a, 0.4, label="calibrated model")
        if (b > 0).any() or (a > 0).any():
            # log only with something positive to show (matplotlib warns that zeros cannot be log-scaled)
            ax.set_yscale("log")
        ax.set_xticks(pose_ticks(len(b)))
        ax.set_xlim(0.4, len(b) + 0.6)
        ax.set_xlabel("pose (from 1)")
        ax.set_ylabel("position residual (mm)")
        ax.set_title(name)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.suptitle(f"igps calibrate: {result.scenario}, seed {result.seed}")
    fig.legend(
        handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.945), ncol=2, fontsize=8, frameon=False
    )
    fig.tight_layout(rect=(0, 0, 1, 0.93))  # the top strip: the title, then the legend
    return fig


def result_json(result: CalibrationResult, folder: Path | None = None) -> str:
    """calibration.json as text (``--json``), with its folder: where a script finds calibrated.urdf."""
    data = result.to_dict()
    if folder is not None:  # absolute, as run --json's run_dir: a relative --out names it from here only
        folder = folder.resolve()
        data = {"folder": str(folder), "calibrated_urdf": str(folder / "calibrated.urdf"), **data}
    return json.dumps(data, allow_nan=False)
