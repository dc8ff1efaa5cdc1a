"""Scenario schema: the YAML a user writes, validated once at the edge.

Every model forbids unknown keys (a typo in YAML must not vanish silently) and is frozen; variants are made by
re-validating a merged dict (``with_overrides``), never by copying without validation. Defaults describe a
UR5 with the thesis's iGPS set-up (encoder 125 Hz, iGPS 40 Hz, joint control 125 Hz, R_encoder 1e-9,
R_igps 1e-6, Q 1e-6). Units are in the field names; SI unless the name says otherwise.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import yaml
from pydantic import (
    BaseModel,
    Field,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)

from igps_cli.errors import ConfigError
from igps_cli.planner_names import DEFAULT_BUDGET_CHECKS, DEFAULT_TIME_LIMIT_S
from igps_cli.schema import N_JOINTS, Finite, InputModel
from igps_cli.schema import NonNeg as NonNeg  # re-exported: the kf-test file's field types
from igps_cli.schema import Positive as Positive
from igps_cli.textfile import check_input_file, read_text_file, resolved

_Model = InputModel


def _bounded(lo: float, hi: float, *, lo_open: bool = False) -> Any:
    """A finite float in [lo, hi] (or (lo, hi]): every number a user writes has a sane range.

    Without one, a value a million times too big or too small is accepted and then hangs the run, fills the
    memory or ends in a traceback deep in the simulation. Each use says why its range.
    """
    low = {"gt": lo} if lo_open else {"ge": lo}
    return Annotated[float, Field(le=hi, allow_inf_nan=False, **low)]


def _bounded_vec3(bound: float) -> Any:
    return Annotated[list[_bounded(-bound, bound)], Field(min_length=3, max_length=3)]


def _per_joint(item: Any) -> Any:
    return Annotated[list[item], Field(min_length=N_JOINTS, max_length=N_JOINTS)]


#: A position in the cell (m): 100 m is larger than any robot cell or iGPS hall (thesis 2.1: iGPS covers
#: tens of metres with a few transmitters).
CellPosition = _bounded_vec3(100.0)
#: A length or a distance error in mm: 1 m of error is beyond any calibration; beyond it the set-up is wrong.
ErrorMm = _bounded_vec3(1000.0)
#: An angle or angle error in deg: beyond a full turn it is the same angle written differently.
AngleDeg = _bounded_vec3(360.0)
#: A variance of the filter in rad^2 (or (rad/s)^2 per step): above 1e2 (a 10 rad sigma) it carries no
#: information; below 1e-20 the products in the filter's update (P H^T, about 1e-40) near float64's limits.
Variance = _bounded(1e-20, 1e2)
#: The quaternion of a pose or an obstacle must be a rotation: its norm within this of 1 (a typo, not
#: rounding, beyond it; [2, 0, 0, 0] is not a rotation).
QUAT_NORM_TOL = 1e-3


def check_quaternion(q: list[float] | tuple[float, ...]) -> None:
    """ValueError unless ``q`` (x, y, z, w) is a unit quaternion up to ``QUAT_NORM_TOL``."""
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise ValueError(f"the quaternion {list(q)} has norm {norm:.4g}, not 1: it is not a rotation")


HOME = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_URDF = REPO_ROOT / "robots" / "ur5.urdf"
#: UR5 joint velocity limits, thesis Table 4.1 (rad/s).
UR5_VELOCITY_LIMITS = (3.15, 3.15, 3.15, 3.2, 3.2, 3.2)
#: Conservative joint acceleration limits (rad/s^2); UR's own planner default is of this order.
UR5_ACCELERATION_LIMITS = (4.0, 4.0, 4.0, 8.0, 8.0, 8.0)
MAX_LIST = 10_000


def check_safe_name(name: str) -> str:
    """``name`` if it can be part of a folder name (run folders are named after scenarios), else ValueError.

    ASCII letters, digits, ``_``, ``-`` and ``.``, starting with a letter or digit and without ``..``: no
    path separators, nothing a shell or another OS would read differently.
    """
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name) or ".." in name:
        raise ValueError("name may hold letters, digits, '_', '-' and '.', must start with a letter or digit")
    return name


# --------------------------------------------------------------------------------------------- robot
#: The Universal Robots arms of ``igps_cli.ur_models`` (``robot.model``); each has ``robots/<model>.urdf``.
UrModelName = Literal["ur3", "ur5", "ur10", "ur3e", "ur5e", "ur10e", "ur16e"]
#: What the drive-train values of the error model scale with between arms (see ``ur_models.torque_ratio``).
_DRIVE_TRAIN = ("stiffness_nm_per_rad", "damping_nms_per_rad", "rotor_inertia_kgm2")


def model_urdf(model: str) -> Path:
    """The nominal URDF of a UR model shipped in ``robots/``."""
    return REPO_ROOT / "robots" / f"{model}.urdf"


def arm_label(robot: RobotConfig) -> str:
    """The arm as a title names it: ``UR10e``, and the URDF's file when it is not the model's shipped one.

    A plot or table without it looks the same for a UR5 and a UR10e scenario.
    """
    name = robot.model[:2].upper() + robot.model[2:]
    if robot.urdf.resolve() != model_urdf(robot.model).resolve():
        name += f" ({robot.urdf.name})"
    return name


class ErrorModelConfig(_Model):
    """How the simulated ("true") UR5 differs from the nominal URDF the controller knows.

    Joint flexibility is a passive spring-damper after each gearbox: gravity, payload and motion deflect the
    link side, the motor-side encoders cannot see it. Kinematic errors perturb the joint origins, as an
    uncalibrated arm differs from its DH model.
    """

    #: per joint; null (or the whole list null) makes that joint rigid. The spring is integrated explicitly
    #: at the physics rate, so a joint moving a tiny inertia cannot be very stiff (checked at build).
    #: Bounds: harmonic drives of this size are 1e4-1e5 N m/rad (Harmonic Drive CSG data sheets); 1 N m/rad
    #: would let the arm fold under its own weight, 1e8 is rigid for any purpose (use null for rigid).
    stiffness_nm_per_rad: _per_joint(_bounded(1.0, 1e8) | None) | None = None
    #: Damping and rotor inertia: a thousand times the defaults' order is beyond any drive.
    damping_nms_per_rad: _per_joint(_bounded(0.0, 1e5)) = Field(
        default_factory=lambda: [60.0, 60.0, 30.0, 4.0, 4.0, 4.0]
    )
    #: the rotor's reflected inertia behind each joint's spring, kg m^2 per joint
    rotor_inertia_kgm2: _per_joint(_bounded(1e-6, 100.0)) = Field(
        default_factory=lambda: [0.2, 0.2, 0.1, 0.02, 0.02, 0.02]
    )
    #: 0.1 rad (6 deg): harmonic drives have under 1 arcmin (3e-4 rad) of lost motion
    backlash_rad: _per_joint(_bounded(0.0, 0.1)) = Field(default_factory=lambda: [0.0] * N_JOINTS)
    #: 100 mm and 10 deg: a joint origin further off than that is a different robot, not a calibration error
    origin_offset_mm: _per_joint(_bounded_vec3(100.0)) | None = None
    #: the joint-origin rotation errors, deg per joint ([rx, ry, rz]); null: none
    origin_offset_deg: _per_joint(_bounded_vec3(10.0)) | None = None
    #: instead of origin_offset_mm: each joint origin's offset drawn from the seed with this sigma, mm
    origin_sigma_mm: _bounded(0.0, 100.0) = 0.0
    #: the same for the rotation errors, deg
    origin_sigma_deg: _bounded(0.0, 10.0) = 0.0
    #: the arm the stiffness, damping and rotor inertias above are stated for (the shipped scenarios state
    #: the thesis's UR5). On another ``robot.model`` they are scaled joint by joint by the ratio of the
    #: rated joint torques (``igps_cli.ur_models.torque_ratio``), and this becomes that model.
    reference_model: UrModelName = "ur5"


def _scaled_drive_train(errors: Mapping[str, Any], model: str) -> Mapping[str, Any]:
    """``errors`` restated for ``model``: its drive-train values times the rated-torque ratio per joint.

    Values that are not six numbers (or nulls) are left alone, for validation to report.
    """
    from igps_cli.ur_models import MODELS, torque_ratio

    reference = errors.get("reference_model", "ur5")
    if reference == model or reference not in MODELS or model not in MODELS:
        return errors
    ratio = torque_ratio(model, reference)
    out = dict(errors)
    for key in _DRIVE_TRAIN:
        values = (
            out[key]
            if key in out
            else ErrorModelConfig.model_fields[key].get_default(call_default_factory=True)
        )
        numbers = isinstance(values, list) and len(values) == N_JOINTS
        if not numbers or not all(v is None or type(v) in (int, float) for v in values):
            continue
        out[key] = [None if v is None else v * r for v, r in zip(values, ratio, strict=True)]
    out["reference_model"] = model
    return out


class RobotConfig(_Model):
    """The nominal model and the true robot's deviations from it.

    ``model`` picks the arm: its URDF (``robots/<model>.urdf``, unless ``urdf`` names another), its
    analytic IK, its joint speed limits, and the scale of the drive-train error model.
    """

    #: the UR arm: its URDF, analytic IK, joint speed limits and drive-train scale (docs/simulation.md)
    model: UrModelName = "ur5"
    #: the nominal model (unset: the model's robots/<model>.urdf); relative to the config's folder
    urdf: Path = DEFAULT_URDF
    #: the model the controller, IK, planner and strategies use (e.g. ``igps calibrate``'s
    #: calibrated.urdf); unset: the nominal ``urdf``. The true robot is always ``urdf`` plus ``errors``.
    controller_urdf: Path | None = None
    #: mass at the tool, at payload_com_m from the flange (a run warns above the arm's rated payload)
    payload_kg: Annotated[float, Field(ge=0.0, le=20.0, allow_inf_nan=False)] = 0.0
    #: 1 m from the flange: the UR5's whole reach (0.85 m, data sheet)
    payload_com_m: _bounded_vec3(1.0) = Field(default_factory=lambda: [0.0, 0.0, 0.05])
    errors: ErrorModelConfig = Field(default_factory=ErrorModelConfig)

    @field_validator("urdf", "controller_urdf", mode="before")
    @classmethod
    def _file_name(cls, v: Any) -> Any:
        return check_file_name(v)

    @model_validator(mode="wrap")
    @classmethod
    def _model_defaults(cls, data: Any, handler: Any) -> Any:
        """The model's URDF when the file names none (not counted as set), its error model scaled."""
        injected: set[str] = set()
        if isinstance(data, Mapping) and isinstance(data.get("model", "ur5"), str):
            model = data.get("model", "ur5")
            data = dict(data)
            if "urdf" not in data and model != "ur5":
                data["urdf"] = model_urdf(model)
                injected.add("urdf")
            errors = data.get("errors", {})
            if isinstance(errors, ErrorModelConfig):
                errors = errors.model_dump(exclude_unset=True)
            if isinstance(errors, Mapping):
                scaled = _scaled_drive_train(errors, model)
                if scaled is not errors:
                    data["errors"] = scaled
        robot = handler(data)
        if injected:
            object.__setattr__(robot, "__pydantic_fields_set__", robot.model_fields_set - injected)
        return robot

    @model_validator(mode="after")
    def _urdf_of_the_model(self) -> RobotConfig:
        shipped = {resolved(model_urdf(m)): m for m in UrModelName.__args__}
        other = shipped.get(resolved(self.urdf))
        if other is not None and other != self.model:
            raise ValueError(
                f"urdf is robots/{other}.urdf but model is {self.model}: "
                "leave urdf out to use the model's own"
            )
        return self


# ---------------------------------------------------------------------------------------- trajectory
class ObstacleConfig(_Model):
    """A static obstacle in the world and in the planning scene (robot base frame)."""

    #: box (size_m: 3 edge lengths), sphere (1: radius) or cylinder (2: radius, length)
    kind: Literal["box", "sphere", "cylinder"]
    #: the centre, robot base frame, m
    position_m: CellPosition
    #: the orientation, a unit quaternion (default [0, 0, 0, 1]: the base frame's)
    quat_xyzw: Annotated[list[_bounded(-1.1, 1.1)], Field(min_length=4, max_length=4)] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0, 1.0]
    )
    #: 1e-4 m (0.1 mm, below the iGPS's noise) to 100 m (the cell, see CellPosition)
    size_m: Annotated[list[_bounded(1e-4, 100.0)], Field(min_length=1, max_length=3)]
    #: a label for messages (unset: its kind and number)
    name: str = ""

    @field_validator("quat_xyzw")
    @classmethod
    def _unit_quaternion(cls, v: list[float]) -> list[float]:
        check_quaternion(v)
        return v

    @model_validator(mode="after")
    def _size_matches_kind(self) -> ObstacleConfig:
        need = {"box": 3, "sphere": 1, "cylinder": 2}[self.kind]
        if len(self.size_m) != need:
            raise ValueError(f"a {self.kind} needs size_m with {need} values, got {len(self.size_m)}")
        return self


class PlannerConfig(_Model):
    """OMPL joint-space planning for `joints` and `poses` moves."""

    #: the OMPL planner (RRTConnect, RRTstar, PRM, BITstar and more); a misspelt name is refused
    name: str = "RRTConnect"
    #: Work budget of the anytime planners (RRTstar, InformedRRTstar, SORRTstar, BITstar, AORRTC, PRMstar) in
    #: state validity checks: they stop at the first iteration with it spent and a path found, so the path
    #: is the same on any machine. The others stop at their first path. Up to 1e7 checks (minutes of work).
    budget_checks: Annotated[int, Field(ge=1, le=10_000_000)] = DEFAULT_BUDGET_CHECKS
    #: Safety cap on the wall time of one search (s), never what ends it normally: a search still under way
    #: when it fires fails the run, naming this key, rather than return whatever it had found by then.
    time_limit_s: Annotated[float, Field(gt=0.0, le=600.0)] = DEFAULT_TIME_LIMIT_S
    #: simplify the found path (OMPL's path simplification)
    simplify: bool = True
    #: Collision-check spacing along a path. 1e-4 rad moves the tool by 0.1 mm at the UR5's 0.85 m reach,
    #: below the iGPS's noise; finer only multiplies the checks (1e-9 rad: 1e9 checks a radian, a hang).
    resolution_rad: Annotated[float, Field(ge=1e-4, le=0.5)] = 0.01

    @field_validator("name")
    @classmethod
    def _known_planner(cls, v: str) -> str:
        # Checked here, not when OMPL first plans: a misspelt planner is bad input, refused before a run.
        from igps_cli.errors import PlanningError
        from igps_cli.planner_names import resolve_planner

        try:
            resolve_planner(v)
        except PlanningError as e:
            raise ValueError(str(e)) from None
        return v  # as given: the resolved scenario keeps the user's spelling


Pose = Annotated[list[_bounded(-100.0, 100.0)], Field(min_length=6, max_length=7)]
#: Joint angles (rad): the URDF's limits are checked before a run (igps_cli.preflight); 100 rad is no
#: joint's range and keeps the arithmetic sane until then.
JointAngles = _per_joint(_bounded(-100.0, 100.0))


class TrajectoryConfig(_Model):
    """What the robot is asked to do.

    Poses are ``[x, y, z, qx, qy, qz, qw]`` (metres, unit quaternion, robot base frame = the URDF's
    ``base_link``) or ``[x, y, z, roll, pitch, yaw]`` (radians, fixed-axis XYZ).
    """

    #: the targets: joint targets, tool poses (each reached by IK and a joint plan) or a Cartesian path
    mode: Literal["joints", "poses", "waypoints"] = "waypoints"
    #: rad; null in a pose mode starts at the first pose (IK nearest to ``HOME``)
    start_joints: JointAngles | None = None
    #: the joint targets (rad) of mode joints
    joints: Annotated[list[JointAngles], Field(max_length=MAX_LIST)] = Field(default_factory=list)
    #: the poses: mode poses' targets, or the corners of mode waypoints' straight lines
    waypoints: Annotated[list[Pose], Field(max_length=MAX_LIST)] = Field(default_factory=list)
    #: the poses from a file in the thesis's text format (one 'x y z rx ry rz w' a line) instead
    poses_file: Path | None = None
    #: 1e-4 m (0.1 mm, below the iGPS's 0.2 mm noise) up: finer only multiplies the IK solves (MoveIt's
    #: computeCartesianPath is typically called with 1-10 mm)
    eef_step_m: Annotated[float, Field(ge=1e-4, le=0.1)] = 0.002
    #: refuse a Cartesian path's joint step larger than this many times the mean step (0: off)
    jump_threshold: _bounded(0.0, 1000.0) = 0.0
    #: above pi a "jump" check accepts any branch flip
    max_joint_step_rad: _bounded(0.0, math.pi, lo_open=True) = 0.2
    #: too slow for sim.max_duration_s is refused by the work estimate (igps_cli.preflight)
    speed_scale: Annotated[float, Field(gt=0.0, le=1.0)] = 0.5
    #: up to 20 rad/s and 1000 rad/s^2, beyond any arm joint (UR5: 3.15 rad/s, thesis Table 4.1); too slow
    #: for sim.max_duration_s is refused by the work estimate
    velocity_limits_rad_s: _per_joint(_bounded(0.0, 20.0, lo_open=True)) = Field(
        default_factory=lambda: list(UR5_VELOCITY_LIMITS)
    )
    #: rad/s^2 per joint; the default is conservative (of the order of UR's own planner's)
    acceleration_limits_rad_s2: _per_joint(_bounded(0.0, 1000.0, lo_open=True)) = Field(
        default_factory=lambda: list(UR5_ACCELERATION_LIMITS)
    )
    #: up to 10 m/s (the UR5's tool moves at most about 1 m/s, UR data sheet); too slow: the work estimate
    max_tool_speed_m_s: _bounded(0.0, 10.0, lo_open=True) | None = None
    #: at rest after each move, s (scored: the settling after a move counts)
    settle_s: Annotated[float, Field(ge=0.0, le=60.0)] = 0.5
    #: at rest before the motion, neither corrected nor scored (the robot settles on its drives)
    start_settle_s: Annotated[float, Field(ge=0.0, le=60.0)] = 1.0
    #: opt-in: a corrected hold at the start before the motion, scored on its own (``hold_metrics``)
    correction_hold_s: Annotated[float, Field(ge=0.0, le=60.0)] = 0.0
    #: analytic: ur-analytic-ik, the UR arm's closed form; numeric: pytorch-kinematics on any URDF
    ik: Literal["analytic", "numeric"] = "analytic"
    planner: PlannerConfig = Field(default_factory=PlannerConfig)
    obstacles: Annotated[list[ObstacleConfig], Field(max_length=100)] = Field(default_factory=list)

    @field_validator("poses_file", mode="before")
    @classmethod
    def _file_name(cls, v: Any) -> Any:
        return check_file_name(v)

    @field_validator("waypoints")
    @classmethod
    def _unit_quaternions(cls, v: list[list[float]]) -> list[list[float]]:
        for i, w in enumerate(v):
            if len(w) == 7:
                try:
                    check_quaternion(w[3:])
                except ValueError as e:
                    raise ValueError(f"waypoint {i}: {e}") from None
        return v

    @model_validator(mode="after")
    def _targets_for_mode(self) -> TrajectoryConfig:
        if self.mode == "joints" and not self.joints:
            raise ValueError("mode 'joints' needs a non-empty 'joints' list")
        if self.mode != "joints" and not self.waypoints and self.poses_file is None:
            raise ValueError(f"mode '{self.mode}' needs 'waypoints' or 'poses_file'")
        return self


# ------------------------------------------------------------------------------------------- sensors
class EncoderConfig(_Model):
    """Motor-side joint encoders, sampled with the controller."""

    #: 1 Hz up (and at most the controller's rate, checked below): UR's controllers read their encoders
    #: at 125 Hz (CB3) or 500 Hz (e-series); slower than 1 Hz is no joint feedback
    rate_hz: _bounded(1.0, 20000.0) = 125.0
    #: 0.1 rad (6 deg) of encoder noise or quantization is a broken encoder (UR5: about 2e-5 rad)
    noise_rad: _bounded(0.0, 0.1) = 2.0e-5
    #: RMS noise of the joint velocity reading, rad/s
    velocity_noise_rad_s: _bounded(0.0, 10.0) = 1.0e-3
    #: the encoders' resolution, rad (0: none)
    quantization_rad: _bounded(0.0, 0.1) = 0.0
    #: 1 s: UR's real-time interface delivers within milliseconds; a loop fed a second late is not a robot
    latency_s: _bounded(0.0, 1.0) = 0.0


#: The set-up of the thesis (4.2): the reference frame set up with the i6 probe by probing points at the
#: robot; each point is good to about 0.2 mm (Table 5.1), spread over about 0.5 m: 0.2 mm and 0.2/500 rad
#: (0.02 deg) per axis, pivoting about the robot base where the points were probed. The two i5 probes'
#: frame-of-frames to tool0 offset measured once with the same system: the same 0.2 mm / 0.02 deg.
_PROBED_SET_UP: dict[str, Any] = {
    "calibration_pivot": "robot_base",
    "calibration_sigma_mm": 0.2,
    "calibration_sigma_deg": 0.02,
    "tool_offset_sigma_mm": 0.2,
    "tool_offset_sigma_deg": 0.02,
}


def _probed_with(point_mm: float, spread_m: float = 0.5) -> dict[str, Any]:
    """The set-up of ``_PROBED_SET_UP`` done with another instrument: its point accuracy, the same spread.

    The frame is set up by probing points about ``spread_m`` apart at the robot, each good to
    ``point_mm``; the probe-to-tool0 offset is measured once with the same instrument.
    """
    deg = math.degrees(point_mm * 1e-3 / spread_m)
    return {
        "calibration_pivot": "robot_base",
        "calibration_sigma_mm": point_mm,
        "calibration_sigma_deg": deg,
        "tool_offset_sigma_mm": point_mm,
        "tool_offset_sigma_deg": deg,
    }


IGPS_PRESETS: dict[str, dict[str, Any]] = {
    # The iGPS as the thesis's set-up had it (thesis 2.1, 4.2, 5.1, Table 5.6), each value sourced:
    "igps": {
        # thesis Table 5.6 (and 2.1.2: the transmitters' fan beams rotate at 40-50 Hz)
        "rate_hz": 40.0,
        # thesis Table 5.1: 0.2 mm RMS static; static tests 0.05-0.25 mm (thesis 2.1.3, refs [24][25][28])
        "position_noise_mm": 0.2,
        # two i5 probes about 0.1 m apart, each 0.2 mm: about 0.2 / 100 rad ~ 0.1 deg between them, averaged
        # over the frame-of-frames fit; 0.01 deg is the order the i5 frame-of-frames reports statically
        "orientation_noise_deg": 0.01,
        # Sampling to use, an argument (no source measures it): a position needs both fan beams of every
        # transmitter, i.e. one rotation (25 ms at 40 Hz), then the position engine, the server, the network
        # and a ROS tf broadcaster (a few ms). The thesis's only figure, "a delay of 0.3 ms" (2.1.3, from
        # Depenthal & Schwendemann 2009, ref [25]), is the time offset of the iGPS's time-referenced 4-D
        # positions against a time-referenced test rig, not a latency to arrival (docs/thesis.md).
        "latency_s": 0.030,
        # thesis Table 5.6 sets delta_igps = 0 and tf stamps readings when they arrive: the filter is told
        # the arrival time, not the sampling time
        "stamp": "arrival",
        "time_sync_error_s": 0.0,
        # Wang et al. 2011 (thesis ref [21]): a MEAN tracking error of 3-4 mm at 1 m/s, i.e. systematic;
        # a position lag of 3.3 ms gives 3.3 mm at 1 m/s and less below 0.1 m/s, as the study found
        "dynamic_lag_s": 0.0033,
        "speed_noise_mm_per_m_s": 0.0,
        **_PROBED_SET_UP,
    },
    # thesis Table 5.1: Kinect with ViSP tracking, 10-30 Hz, 7.9 mm RMS static. A frame of latency (50 ms
    # at 20 Hz) stamped on arrival, as any camera behind ROS without hardware sync; no dynamic-error study
    # is cited. Its frame set up the same way as the iGPS's (same sigmas): the 7.9 mm noise dominates.
    "kinect": {
        "rate_hz": 20.0,
        "position_noise_mm": 7.9,
        "orientation_noise_deg": 1.0,
        "latency_s": 0.05,
        "stamp": "arrival",
        "time_sync_error_s": 0.0,
        "dynamic_lag_s": 0.0,
        "speed_noise_mm_per_m_s": 0.0,
        **_PROBED_SET_UP,
    },
    # A laser tracker with a 6-DoF probe (Leica AT960-class with a T-Mac). Leica Absolute Tracker user
    # manual (AT500/AT960 series, ISO 10360-10:2021 specifications): transverse MPE 15 um + 6 um/m, ADM
    # 10 um + 0.3 um/m, and "typical measurement results ... are half of the relevant MPE values".
    "laser_tracker": {
        # Leica's real-time output of the AT960 (data sheet): up to 1000 points per second
        "rate_hz": 1000.0,
        # typical = MPE/2 at the 2.3 m from the default sensor frame to the robot: (15 + 6 * 2.3) / 2 um,
        # taken as the 3-D RMS
        "position_noise_mm": 0.0144,
        # T-Mac 6-DoF probe: rotation MPE 0.01 deg (Leica T-Mac data sheet), typical half of it
        "orientation_noise_deg": 0.005,
        # no latency is published; 5 ms stands for a few 1 kHz frames of the real-time interface plus the
        # network (an assumption, said as one). Readings carry the tracker's own time stamps (its real-time
        # interface is time-triggered), so the filter is told the sampling time.
        "latency_s": 0.005,
        "stamp": "sampled",
        "time_sync_error_s": 0.0,
        "dynamic_lag_s": 0.0,
        "speed_noise_mm_per_m_s": 0.0,
        **_probed_with(0.0144),
    },
    # An optical CMM / dynamic photogrammetry tracker (Creaform C-Track 780-class with reflector targets on
    # the tool): Creaform HandyPROBE/C-Track data sheet, volumetric accuracy 0.064 mm in its 7.8 m^3
    # volume, taken as the 3-D RMS of a reading; the C-Track's dynamic tracking runs at about 30 Hz (the
    # same data sheet's order; not re-read for this preset).
    "optical_cmm": {
        "rate_hz": 30.0,
        "position_noise_mm": 0.064,
        # targets about 0.1 m apart on the tool, each 0.064 mm: about 0.064/100 rad ~ 0.04 deg
        "orientation_noise_deg": 0.04,
        # a camera pair: one frame (33 ms) and the pose computation, stamped on arrival behind ROS as the
        # kinect preset argues (an assumption)
        "latency_s": 0.040,
        "stamp": "arrival",
        "time_sync_error_s": 0.0,
        "dynamic_lag_s": 0.0,
        "speed_noise_mm_per_m_s": 0.0,
        **_probed_with(0.064),
    },
    # A marker motion-capture system (Vicon-class). Merriaux et al., "A Study of Vicon System Positioning
    # Performance", Sensors 17(7):1591, 2017: static mean absolute error 0.15 mm, variability below
    # 0.025 mm, dynamic error below 2 mm at the speeds of real applications.
    "mocap": {
        # Vicon Vantage/Vero cameras run 100-330 Hz at full resolution; 200 Hz, a usual setting
        "rate_hz": 200.0,
        # the variability (what changes from frame to frame); the 0.15 mm mean error is systematic and
        # sits in the frame calibration below
        "position_noise_mm": 0.025,
        # markers about 0.1 m apart on a rigid body: 0.025 mm / 100 mm rad ~ 0.015 deg
        "orientation_noise_deg": 0.015,
        # Qualisys real-time latency test at ETH Zurich (Qualisys news, Oqus system at 200 Hz): 6-7 ms from
        # the motion to the UDP stream at the control host; stamped on arrival as a stream behind ROS
        "latency_s": 0.007,
        "stamp": "arrival",
        "time_sync_error_s": 0.0,
        "dynamic_lag_s": 0.0,
        # Merriaux et al.'s dynamic figure (under 2 mm) is a bound, not a rate per speed: left out, so the
        # mocap shows its static best
        "speed_noise_mm_per_m_s": 0.0,
        # the wand-calibrated volume: Merriaux's 0.15 mm static mean error, as the frame's error
        **_probed_with(0.15),
    },
}
#: The sensor names ``preset`` takes, in the order the sensor trade-off (docs/results.md) lists them.
SENSOR_PRESETS = tuple(IGPS_PRESETS)


class DropoutConfig(_Model):
    """A line-of-sight loss: no readings taken in [start_s, end_s)."""

    #: within sim.max_duration_s's own bound (3600 s)
    start_s: _bounded(0.0, 3600.0)
    #: the end of the window, s after the run's start (after start_s)
    end_s: _bounded(0.0, 3600.0)

    @model_validator(mode="after")
    def _ordered(self) -> DropoutConfig:
        if self.end_s <= self.start_s:
            raise ValueError("end_s must be after start_s")
        return self


class SensorFaultsConfig(_Model):
    """Faults of the end-effector sensor, drawn from their own seeded generator (noise stays the same)."""

    #: probability per reading of a spike (a reflection, a probe mix-up) of ``outlier_mm``, random direction
    outlier_rate: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    #: 10 m: a spike further than the cell (CellPosition) is not a reflection
    outlier_mm: _bounded(0.0, 10000.0) = 5.0
    #: windows in which the sensor repeats its last reading (a frozen measurement server)
    stuck: Annotated[list[DropoutConfig], Field(max_length=1000)] = Field(default_factory=list)
    #: standard deviation of extra, random latency per reading (readings may arrive out of order), s
    jitter_s: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    #: probability per reading that the IK of the reading fails (no solution within the limits)
    ik_failure_rate: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0


class IgpsConfig(_Model):
    """The external tool-pose sensor (iGPS by default; `preset: kinect` for the thesis's camera).

    The measurement chain, from the true tool pose to what the filter is given:
    the tool offset error (probe frame -> tool0), the dynamic lag of a moving probe, noise, the sensor's
    own frame seen through the controller's calibrated transform (with its error about a pivot), the
    latency to arrival, and the stamp the filter is told (sampling time, or arrival as in the thesis).
    A preset fills every value it names unless the file sets it.
    """

    #: which instrument the values below default to (docs/simulation.md); a value the file sets wins
    preset: Literal["igps", "kinect", "laser_tracker", "optical_cmm", "mocap"] = "igps"
    #: 0.1 Hz up: the slowest sensor of thesis Table 5.1 (Kinect) reads at 10 Hz; slower than 0.1 Hz gives
    #: no reading in most motions (at most the physics rate, checked below)
    rate_hz: _bounded(0.1, 20000.0) = 40.0
    #: 1 m and 90 deg of noise: readings that no longer tell where the tool is (iGPS: 0.2 mm, Kinect 7.9 mm)
    position_noise_mm: _bounded(0.0, 1000.0) = 0.2
    #: RMS of the orientation noise, deg
    orientation_noise_deg: _bounded(0.0, 90.0) = 0.01
    #: the true age of a reading when it arrives at the controller (sampling -> available), s
    latency_s: Annotated[float, Field(ge=0.0, le=10.0, allow_inf_nan=False)] = 0.030
    #: the stamp the filter is told: when the reading was taken, or when it arrived (thesis: arrival)
    stamp: Literal["sampled", "arrival"] = "arrival"
    #: an extra offset of that stamp from the truth (a residual clock offset), s
    time_sync_error_s: Annotated[float, Field(ge=-10.0, le=10.0, allow_inf_nan=False)] = 0.0
    #: a moving probe is reported where it was this long before the sampling instant (systematic), s
    dynamic_lag_s: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.0033
    #: extra RMS position noise per m/s of tool speed (random, on top of the systematic lag)
    speed_noise_mm_per_m_s: _bounded(0.0, 1000.0) = 0.0
    #: the time the IK of a reading takes, s: 10 s as latency_s (microseconds for the analytic IK)
    ik_delay_s: _bounded(0.0, 10.0) = 0.002
    #: pose of the iGPS world frame in the robot base frame: [x, y, z] m and [roll, pitch, yaw] deg.
    frame_position_m: CellPosition = Field(default_factory=lambda: [2.0, -1.0, -0.5])
    #: (with frame_position_m) the iGPS frame's orientation in the robot base frame, deg
    frame_rpy_deg: AngleDeg = Field(default_factory=lambda: [0.0, 0.0, 30.0])
    #: error of the calibrated iGPS->robot transform the controller uses (the truth is exact): a fixed
    #: part, plus a part drawn per seed with these sigmas (per axis)
    calibration_error_mm: ErrorMm = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: the same, its rotation part, deg
    calibration_error_deg: AngleDeg = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: sigma of the calibration error drawn per seed, per axis, mm
    calibration_sigma_mm: _bounded(0.0, 1000.0) = 0.2
    #: the same for its rotation, deg
    calibration_sigma_deg: _bounded(0.0, 360.0) = 0.02
    #: where the calibration's rotation error pivots: the robot base (a frame set up by probing at the
    #: robot, as the thesis did) or the sensor frame's origin (a transform estimated there: its lever arm
    #: is the distance to the robot, 2.3 m by default)
    calibration_pivot: Literal["robot_base", "sensor_origin"] = "robot_base"
    #: error of the believed probe -> tool0 offset, in the tool frame: fixed, plus drawn per seed
    tool_offset_error_mm: ErrorMm = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: the same, its rotation part, deg
    tool_offset_error_deg: AngleDeg = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    #: sigma of the tool-offset error drawn per seed, per axis, mm
    tool_offset_sigma_mm: _bounded(0.0, 1000.0) = 0.2
    #: the same for its rotation, deg
    tool_offset_sigma_deg: _bounded(0.0, 360.0) = 0.02
    #: line-of-sight losses at given times: no readings taken in each [start_s, end_s)
    dropouts: Annotated[list[DropoutConfig], Field(max_length=1000)] = Field(default_factory=list)
    #: random line-of-sight losses: on average this many per second, each ``dropout_duration_s`` long
    dropout_rate_hz: Annotated[float, Field(ge=0.0, le=100.0)] = 0.0
    #: how long each random loss lasts, s
    dropout_duration_s: Annotated[float, Field(gt=0.0, le=60.0)] = 0.2
    faults: SensorFaultsConfig = Field(default_factory=SensorFaultsConfig)

    @model_validator(mode="wrap")
    @classmethod
    def _apply_preset(cls, data: Any, handler: Any) -> Any:
        """Fill the preset's values under the file's, and do not count them as set by the user.

        So a variant (``with_overrides``) that changes ``preset`` derives the new preset's values again,
        as loading the file with that override does.
        """
        injected: set[str] = set()
        if isinstance(data, Mapping):
            preset = data.get("preset", "igps")
            if isinstance(preset, str) and preset in IGPS_PRESETS:
                injected = set(IGPS_PRESETS[preset]) - set(data)
                data = {**IGPS_PRESETS[preset], **data}
        model = handler(data)
        if injected:
            object.__setattr__(model, "__pydantic_fields_set__", model.model_fields_set - injected)
        return model


class SensorsConfig(_Model):
    """All sensors of the set-up."""

    encoder: EncoderConfig = Field(default_factory=EncoderConfig)
    igps: IgpsConfig = Field(default_factory=IgpsConfig)


# ------------------------------------------------------------------------------- estimation, control
class KfConfig(_Model):
    """Kalman filter fusing encoders and iGPS-IK joint angles (thesis 3.4, Table 5.6)."""

    #: a name in the filter-model registry (igps_cli.estimation.models)
    model: str = "thesis"
    #: process noise Q of the joint angles per filter step, rad^2 (one value or one per joint; thesis: 1e-6)
    q: Variance | _per_joint(Variance) = 1.0e-6
    #: the offset state's random walk per step, rad^2 (bias and bias_rate models; igps's own: the thesis's
    #: filter has none)
    q_bias: Variance = 1.0e-9
    #: the bias_rate model's random walk of the offset's rate per step, (rad/s)^2
    q_bias_rate: Variance = 1.0e-9
    #: measurement noise R of the encoders, rad^2 (thesis Table 5.6: 1e-9)
    r_encoder: Variance | _per_joint(Variance) = 1.0e-9
    #: measurement noise R of the iGPS readings' IK angles, rad^2 (thesis Table 5.6: 1e-6)
    r_igps: Variance | _per_joint(Variance) = 1.0e-6
    #: initial covariance of every state
    p0: Variance = 1.0e-4
    #: how far back the filter keeps its steps to apply a delayed reading; older ones are rejected and counted
    history_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.5
    #: a chi-square gate on the innovation; 1e6 lets every reading through
    gate_igps: _bounded(0.0, 1e6, lo_open=True) | None = None

    @field_validator("model")
    @classmethod
    def _known_model(cls, v: str) -> str:
        return _check_filter_model(v)


class ControllerConfig(_Model):
    """Joint controller at ``rate_hz`` over the joint drives.

    Every period it takes the set-point and the feedback signal (the encoders), integrates their
    difference, and hands the drives a motor set-point with a computed-torque feed-forward of the nominal
    model. ``joint_loop`` brings its own law on the fused estimate (its section; ``igps_cli.control``).
    The drives close a motor-side PD loop at the physics rate (as UR's joint drives do inside the 125 Hz
    interface), tuned to ``servo_bandwidth_hz``.
    """

    #: 1 Hz up (and a divisor of the physics rate, checked below): UR's interface runs at 125 Hz (CB3)
    rate_hz: _bounded(1.0, 20000.0) = 125.0
    #: bandwidth of the drives' motor-side PD loop, Hz
    servo_bandwidth_hz: Annotated[float, Field(gt=0.0, le=100.0)] = 15.0
    #: damping ratio of that loop
    servo_damping_ratio: Annotated[float, Field(gt=0.0, le=5.0)] = 0.7
    #: 1 ms (a fraction of the 8 ms control period) to 1e4 s (no integral action to speak of: use null)
    integral_time_s: _bounded(1e-3, 1e4) | None = 0.3
    #: proportional gain on set-point minus feedback, rad/rad (0: integral action only)
    feedback_gain: Annotated[float, Field(ge=0.0, le=10.0, allow_inf_nan=False)] = 0.0


class SimConfig(_Model):
    """Physics settings."""

    #: 100 Hz up: Bullet's default is 240 Hz; the drives' servo (up to 100 Hz bandwidth) and the joint
    #: springs need a rate well above their own
    physics_hz: Annotated[float, Field(ge=100.0, le=20000.0)] = 1000.0
    #: PyBullet's constraint-solver iterations per step
    solver_iterations: Annotated[int, Field(ge=1, le=1000)] = 50
    #: the longest a run may simulate, s: a scenario whose least duration exceeds it is refused before it
    #: runs, and a run that reaches it fails
    max_duration_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 120.0


class OutputConfig(_Model):
    """Where runs go and what they log."""

    #: relative to the working folder, as ``--out`` (what a config reads -- urdf, poses_file, extends --
    #: resolves against the config's folder; what a run writes goes where the user is)
    dir: Path = Path("runs")
    #: write log.mcap (and the bag's metadata.yaml); false keeps only scenario.yaml and summary.json
    log: bool = True

    @field_validator("dir", mode="before")
    @classmethod
    def _not_empty(cls, v: Any) -> Any:
        if isinstance(v, str) and not v.strip():
            raise ValueError("an empty folder name (use '.' for the working folder)")
        return v


class Bound(_Model):
    """An expectation on one metric."""

    #: the metric must not exceed this
    max: Finite | None = None
    #: the metric must not fall below this
    min: Finite | None = None

    @model_validator(mode="after")
    def _ordered(self) -> Bound:
        if self.max is not None and self.min is not None and self.min > self.max:
            raise ValueError(f"min = {self.min:g} is above max = {self.max:g}: no value can pass")
        return self


class ExpectConfig(_Model):
    """Bounds a CI job checks; `igps run` exits 1 when one fails.

    ``target_error_mm`` bounds the largest target error; ``rms_ratio_to_baseline`` runs the baseline
    (strategy ``none``, same seed) as well and bounds path RMS / baseline path RMS. The ``sensor_*``
    bounds are on the path error as the external sensor measured it.
    """

    #: bounds on the path error's RMS, mm
    path_rms_mm: Bound | None = None
    #: bounds on the path error's maximum, mm
    path_max_mm: Bound | None = None
    #: bounds on the path error's RMS as the external sensor measured it, mm
    sensor_path_rms_mm: Bound | None = None
    #: bounds on its maximum as the sensor measured it, mm
    sensor_path_max_mm: Bound | None = None
    #: bounds on the tracking error's RMS, mm
    tracking_rms_mm: Bound | None = None
    #: bounds on the largest target error, mm
    target_error_mm: Bound | None = None
    #: bounds on path RMS / the baseline's path RMS (strategy none, same seed, run as well)
    rms_ratio_to_baseline: Bound | None = None


Sweep = Annotated[list[Variance], Field(min_length=1, max_length=1000)] | str


class TuneConfig(_Model):
    """What ``igps tune-kf`` sweeps when the command line does not say: lists or ``"lo:hi:n"`` log ranges."""

    #: the values of kf.q to sweep: a list, or a 'lo:hi:n' log range
    q: Sweep | None = None
    #: the same for kf.q_bias
    q_bias: Sweep | None = None
    #: the same for kf.q_bias_rate
    q_bias_rate: Sweep | None = None
    #: the same for kf.r_encoder
    r_encoder: Sweep | None = None
    #: the same for kf.r_igps
    r_igps: Sweep | None = None
    #: the filter models to sweep (kf.model names)
    model: Annotated[list[str], Field(min_length=1)] | None = None
    #: runs per point, over the scenario's seed and the next ones (mean)
    seeds: Annotated[int, Field(ge=1, le=100)] = 1

    @field_validator("q", "q_bias", "q_bias_rate", "r_encoder", "r_igps")
    @classmethod
    def _readable_sweep(cls, v: Any) -> Any:
        """A ``"lo:hi:n"`` or ``"a,b"`` string read as tune-kf will, so validate finds its mistakes too."""
        if isinstance(v, str):
            try:
                parse_sweep(v, "")
            except ConfigError as e:
                raise ValueError(str(e)) from None
        return v

    @field_validator("model")
    @classmethod
    def _known_models(cls, v: list[str] | None) -> list[str] | None:
        return None if v is None else [_check_filter_model(m) for m in v]


def _check_filter_model(name: str) -> str:
    from igps_cli.estimation.models import FILTER_MODELS

    if name not in FILTER_MODELS:
        raise ValueError(f"unknown Kalman-filter model '{name}' (choose from {', '.join(FILTER_MODELS)})")
    return name


# ---------------------------------------------------------------------------------------- scenario
class _ScenarioHead(_Model):
    """The sections before the strategies' own (see :data:`ScenarioConfig`)."""

    #: the scenario's name, the start of its run folders' names (letters, digits, '_', '-', '.')
    name: Annotated[str, Field(min_length=1, max_length=100)] = "scenario"
    #: the one seed every random part derives from: sensor noise, faults, drawn calibration and kinematic
    #: errors, planning
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    #: a name in the strategy registry (igps_cli.strategies: built-in or an installed entry point)
    strategy: str = "none"
    robot: RobotConfig = Field(default_factory=RobotConfig)
    trajectory: TrajectoryConfig = Field(
        default_factory=lambda: TrajectoryConfig(waypoints=[DEFAULT_POSE, DEFAULT_POSE_2])
    )
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    kf: KfConfig = Field(default_factory=KfConfig)

    @model_validator(mode="wrap")
    @classmethod
    def _model_trajectory_defaults(cls, data: Any, handler: Any) -> Any:
        """Another UR model's own joint speed limits, and the default path scaled to its reach.

        Only where the file says nothing (and not counted as set), so a variant with another
        ``robot.model`` derives them again.
        """
        from igps_cli.ur_models import DEFAULT_MODEL, MODELS

        robot = data.get("robot") if isinstance(data, Mapping) else None
        model = robot.get("model") if isinstance(robot, Mapping) else None
        if not isinstance(model, str) or model not in MODELS or model == DEFAULT_MODEL:
            return handler(data)
        arm, reach = MODELS[model], MODELS[model].reach_m / MODELS[DEFAULT_MODEL].reach_m
        data, top, nested = dict(data), set(), set()
        if "trajectory" not in data:
            poses = [[v * reach for v in p[:3]] + p[3:] for p in (DEFAULT_POSE, DEFAULT_POSE_2)]
            data["trajectory"] = {"waypoints": poses, "velocity_limits_rad_s": list(arm.velocity_rad_s)}
            top.add("trajectory")
        elif isinstance(data["trajectory"], Mapping) and "velocity_limits_rad_s" not in data["trajectory"]:
            data["trajectory"] = {**data["trajectory"], "velocity_limits_rad_s": list(arm.velocity_rad_s)}
            nested.add("velocity_limits_rad_s")
        cfg = handler(data)
        if top:
            object.__setattr__(cfg, "__pydantic_fields_set__", cfg.model_fields_set - top)
        if nested:
            traj = cfg.trajectory
            object.__setattr__(traj, "__pydantic_fields_set__", traj.model_fields_set - nested)
        return cfg

    @field_validator("name")
    @classmethod
    def _safe_name(cls, v: str) -> str:
        return check_safe_name(v)

    @field_validator("strategy")
    @classmethod
    def _known_strategy(cls, v: str) -> str:
        from igps_cli.strategies import BUILTIN, registry, unknown_strategy

        if v not in BUILTIN and v not in registry():  # installed plug-ins are looked up only when needed
            raise ValueError(unknown_strategy(v))
        return v

    @model_validator(mode="after")
    def _rates(self) -> _ScenarioHead:
        physics = self.sim.physics_hz
        if not float(physics).is_integer():
            raise ValueError("sim.physics_hz must be a whole number of Hz")
        for path, rate in (
            ("controller.rate_hz", self.controller.rate_hz),
            ("sensors.encoder.rate_hz", self.sensors.encoder.rate_hz),
            ("sensors.igps.rate_hz", self.sensors.igps.rate_hz),
        ):
            if rate > physics:
                raise ValueError(
                    f"{path} = {rate:g} Hz is faster than the physics (sim.physics_hz = {physics:g})"
                )
        ratio = physics / self.controller.rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"controller.rate_hz = {self.controller.rate_hz:g} must divide sim.physics_hz = {physics:g}"
            )
        enc = self.controller.rate_hz / self.sensors.encoder.rate_hz
        if abs(enc - round(enc)) > 1e-9:
            raise ValueError(
                "sensors.encoder.rate_hz must divide controller.rate_hz (the encoder feeds the loop)"
            )
        return self

    def strategy_options(self) -> Any:
        """The options of the scenario's strategy (its section), or None when it has none."""
        return getattr(self, self.strategy, None) if _strategy_has_options(self.strategy) else None


def _strategy_has_options(name: str) -> bool:
    from igps_cli.strategies import strategy_class

    return strategy_class(name).Options is not None


def _scenario_model(strategies: Mapping[str, Any], name: str) -> type[_ScenarioHead]:
    """The scenario schema, with one section per strategy that has options.

    Built from the strategy registry, so a strategy (built-in or installed) brings its own section,
    validated by its own ``Options`` model; the sections sit between ``kf`` and ``controller``.
    """
    sections: dict[str, Any] = {
        key: (cls.Options, Field(default_factory=cls.Options))
        for key, cls in strategies.items()
        if cls.Options is not None
    }
    return create_model(
        name,
        __base__=_ScenarioHead,
        __module__=__name__,
        __doc__="One experiment: robot, trajectory, sensors, filter, strategies' options, controller, "
        "physics, output.",
        **sections,
        controller=(ControllerConfig, Field(default_factory=ControllerConfig)),
        sim=(SimConfig, Field(default_factory=SimConfig)),
        output=(OutputConfig, Field(default_factory=OutputConfig)),
        expect=(ExpectConfig | None, None),
        tune=(TuneConfig | None, None),
    )


DEFAULT_POSE = [0.40, -0.20, 0.30, 1.0, 0.0, 0.0, 0.0]
#: the default path is a 0.2 m line from DEFAULT_POSE (one pose alone is no motion: the run starts there)
DEFAULT_POSE_2 = [0.40, 0.00, 0.30, 1.0, 0.0, 0.0, 0.0]


# ---------------------------------------------------------------------------------------- loading
def _builtin_scenario_model() -> type[_ScenarioHead]:
    from igps_cli.strategies import BUILTIN

    return _scenario_model(BUILTIN, "ScenarioConfig")


#: One experiment: robot, trajectory, sensors, strategy, filter, controller, physics, output.
ScenarioConfig = _builtin_scenario_model()
#: The same with the sections of installed plug-in strategies (built when a scenario needs one).
ScenarioConfigWithPlugins: type[_ScenarioHead] | None = None


def scenario_model(data: Any = None) -> type[_ScenarioHead]:
    """The schema a document needs: the built-in one, or the one with the installed plug-ins' sections.

    The second when the document names a strategy or a section that is not built in.

    Looking plug-ins up scans every installed package's metadata (about 40 ms), so commands that need
    none do not pay for it.
    """
    global ScenarioConfigWithPlugins
    from igps_cli.strategies import BUILTIN, registry

    if isinstance(data, Mapping) and data.get("strategy", "none") in BUILTIN:
        if all(key in ScenarioConfig.model_fields for key in data):
            return ScenarioConfig
    if len(registry()) == len(BUILTIN):
        return ScenarioConfig
    if ScenarioConfigWithPlugins is None:
        ScenarioConfigWithPlugins = _scenario_model(registry(), "ScenarioConfigWithPlugins")
    return ScenarioConfigWithPlugins


#: pydantic's names of the branches of a union in an error's location (``constrained-float``,
#: ``list[...]``, ``function-after[...]``): no field is named so (a field name is an identifier)
_TYPE_TAGS = {"float", "int", "bool", "str", "none", "list", "dict"}
#: a key a scenario could hold; anything else in an error is not echoed (``extends: /etc/shadow`` must not
#: print the file's first line as an "unknown key")
_KEY_LIKE = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
#: errors of a union's other branch ("a valid list" for a number): dropped when another error says more
#: pydantic's bound errors, said with the bound as a number people read (not 0.00000000000000000001)
_RANGE_OPS = {
    "greater_than": ("gt", ">"),
    "greater_than_equal": ("ge", ">="),
    "less_than": ("lt", "<"),
    "less_than_equal": ("le", "<="),
}
_BRANCH_TYPES = {"list_type", "float_type", "float_parsing", "int_type", "int_parsing", "model_type"}


def _field_loc(loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """An error's location without pydantic's union-branch tags: the fields a user wrote."""
    return tuple(
        x
        for x in loc
        if isinstance(x, int) or (str(x) not in _TYPE_TAGS and (str(x).isidentifier() or not _is_tag(x)))
    )


def _is_tag(item: Any) -> bool:
    text = str(item)
    return "[" in text or text.startswith(("constrained-", "function-", "tagged-union", "nullable"))


def _format_loc(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif _KEY_LIKE.fullmatch(str(item)):
            parts.append(("." if parts else "") + str(item))
        else:
            parts.append(("." if parts else "") + "<a key that is no field name>")
    return "".join(parts) or "(top level)"


def _useful_errors(err: ValidationError) -> list[dict[str, Any]]:
    """The errors worth showing: one per field, the union branch the value was meant for."""
    errors = [{**e, "loc": _field_loc(tuple(e["loc"]))} for e in err.errors()]
    out: list[dict[str, Any]] = []
    for e in errors:
        loc = e["loc"]
        others = [o for o in errors if o is not e and o["loc"][: len(loc)] == loc]
        if e["type"] in _BRANCH_TYPES and any(o["type"] not in _BRANCH_TYPES for o in others):
            continue
        if any(o["loc"] == loc for o in out):
            continue
        out.append(e)
    return out


def _number(value: Any) -> float | None:
    """The number a value stands for (YAML reads ``1e-9`` as a string; pydantic then converts it)."""
    if isinstance(value, bool):
        return None
    try:
        return float(value) if isinstance(value, int | float | str) else None
    except ValueError:
        return None


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models a field's type holds: itself, a list's items, an optional's or a union's arms."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in get_args(annotation) for m in _models_in(arg)]


def _keys_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """The field names a mapping at ``loc`` may hold (the keys beside an unknown key), from the schema.

    List indexes pass through: ``_models_in`` already looked inside the list.
    """
    models = [model]
    for part in loc:
        if isinstance(part, int):
            continue
        models = [
            m
            for parent in models
            if part in parent.model_fields
            for m in _models_in(parent.model_fields[part].annotation)
        ]
    return sorted({name for m in models for name in m.model_fields})


def _did_you_mean(model: type[BaseModel] | None, loc: tuple[Any, ...]) -> str:
    """``; did you mean 'waypoints'?`` for a misspelt key, from the keys its mapping may hold; else ""."""
    if model is None or not loc or not isinstance(loc[-1], str) or not _KEY_LIKE.fullmatch(loc[-1]):
        return ""
    import difflib  # only for a misspelt key: the bad-input path is timed (make bench)

    close = difflib.get_close_matches(loc[-1], _keys_at(model, loc[:-1]), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def _shown_number(value: Any) -> str:
    """A number as a message shows it: an integer whole (a seed of 4294967296), a float in 6 digits."""
    number = _number(value)
    if isinstance(value, int) or (isinstance(value, str) and value.strip().lstrip("+-").isdigit()):
        return str(int(value))
    return f"{number:g}"


def validation_message(
    source: str,
    err: ValidationError,
    blame: Callable[[tuple[Any, ...], str], str] | None = None,
    model: type[BaseModel] | None = None,
) -> str:
    """A pydantic error as the few lines a user reads: where (file and field), and what is wrong.

    ``blame`` names the file that holds a field (the base of an ``extends`` chain holds some), or the
    command line, from the error's location and message; else ``source``. ``model``, the one validated:
    an unknown key gets the nearest of the keys its place may hold ("did you mean").
    """
    lines = []
    errors = _useful_errors(err)
    for e in errors[:8]:
        loc = _format_loc(e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key" + _did_you_mean(model, e["loc"])
        elif e["type"] in _RANGE_OPS and _number(e.get("input")) is not None:
            op, bound = _RANGE_OPS[e["type"]], e["ctx"][_RANGE_OPS[e["type"]][0]]
            value = _number(e["input"])
            if math.isnan(value):  # NaN fails every bound: it is not a value out of range
                msg = f"nan is not a number: must be a number {op[1]} {_shown_number(bound)}"
            else:
                shown, limit = _shown_number(e["input"]), _shown_number(bound)
                if shown == limit and value != bound:  # 1.0000001 and 1 both read 1 in six digits
                    shown, limit = repr(value), repr(bound)
                msg = f"{shown} is out of range: must be {op[1]} {limit}"
        where = blame(e["loc"], msg) if blame is not None else source
        lines.append(f"{where}: {loc}: {msg}")
    more = len(errors) - 8
    if more > 0:
        lines.append(f"{source}: ... and {more} more problems")
    return "\n".join(lines)


def _resolve_paths(data: dict[str, Any], base: Path) -> dict[str, Any]:
    """Make config-relative paths absolute, against the YAML's folder (never the working directory).

    An empty (or blank) name is left as it is, for its field's validator to refuse: resolved, it would name
    the folder itself ("not a regular file (a folder)"), which hides the slip.
    """
    robot = data.get("robot")
    for key in ("urdf", "controller_urdf"):
        if isinstance(robot, dict) and isinstance(robot.get(key), str) and robot[key].strip():
            robot[key] = str(resolved(base / robot[key]))
    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("poses_file"), str) and traj["poses_file"].strip():
        traj["poses_file"] = str(resolved(base / traj["poses_file"]))
    return data


def check_file_name(value: Any) -> Any:
    """A file name a scenario gives: not empty or blank, no NUL byte (no file can be called so)."""
    if isinstance(value, str | Path):
        text = str(value)
        if not text.strip():
            raise ValueError("an empty file name")
        if "\x00" in text:
            raise ValueError("a file name cannot hold a NUL byte")
    return value


def override_paths(overrides: Mapping[str, Any], base: Path) -> dict[str, Any]:
    """Dotted overrides with their file paths (``robot.urdf``, ...) made absolute against ``base``.

    ``--set`` values against the working folder: a path typed on the command line is the shell's (as
    ``--out`` is). A batch matrix's ``set:`` values against the matrix file's folder. Kept relative, a path
    reached the run folder's scenario.yaml as it was typed, and ``igps run RUN_DIR/scenario.yaml`` (or a
    worker in another folder) then looked for it beside that file.
    """
    import copy

    out = dict(overrides)
    for dotted, value in overrides.items():
        keys = dotted.split(".")
        if not all(keys):
            continue  # apply_overrides names the empty key
        node: Any = _resolve_paths(apply_overrides({}, {dotted: copy.deepcopy(value)}), base)
        for key in keys:
            node = node[key]
        out[dotted] = node
    return out


def option_list(text: str, option: str) -> list[str]:
    """The names of a comma-separated option (``--strategies none,joint_traj``), each once, none empty.

    An empty value or an empty item (``a,,b``) is a slip, not "all": leaving the option out means all, so
    the two must not look alike. A name given twice would run (or be counted) twice.
    """
    items = [s.strip() for s in text.split(",")]
    # ``option`` heads each message; empty, the caller names the field (a scenario's ``tune:`` sweep)
    head = f"{option}: " if option else ""
    if not any(items):
        raise ConfigError(f"{head}empty; name at least one, or leave the option out for all")
    if "" in items:
        given = f"{option} {text}" if option else text
        raise ConfigError(f"{given}: an empty item (two commas, or one at an end)")
    twice = sorted({s for s in items if items.count(s) > 1})
    if twice:
        raise ConfigError(f"{head}{', '.join(twice)} listed twice")
    return items


#: values in one sweep, as the scenario's ``tune:`` lists allow (Sweep); a grid point is a whole closed-loop
#: run (seconds each), so a thousand is already hours
MAX_SWEEP = 1000


def parse_sweep(text: str | list[float], what: str) -> list[float]:
    """A sweep: a list, ``a,b,c``, or ``lo:hi:n`` (n values log-spaced from lo to hi, inclusive).

    Here, not in ``tune-kf``'s module, so that ``igps validate`` checks a ``tune:`` section's strings as
    ``tune-kf`` reads them. ``what`` prefixes each message (an option or a field); empty, none.
    """

    def problem(message: str) -> ConfigError:
        return ConfigError(f"{what}: {message}" if what else message)

    if isinstance(text, list):
        values = [float(v) for v in text]
    elif ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise problem(f"expected lo:hi:n (three fields), got '{text}'")
        try:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise problem(f"expected lo:hi:n, e.g. 1e-9:1e-3:13, got '{text}'") from None
        if n < 1:
            raise problem(f"expected lo:hi:n with n >= 1, got '{text}'")
        if n > MAX_SWEEP:
            # checked before the values are made: 1e9 of them would take minutes and gigabytes
            raise problem(f"{n} values, more than {MAX_SWEEP} in one sweep, in '{text}'")
        if lo <= 0 or hi <= 0:
            raise problem(f"a covariance range must be positive, got '{text}'")
        import numpy as np  # only for a range: validating a scenario needs no numpy otherwise

        values = list(np.geomspace(lo, hi, n)) if n > 1 else [lo]
    else:
        try:
            values = [float(v) for v in option_list(text, what)]
        except ValueError:
            raise problem(f"expected numbers, got '{text}'") from None
    if not values:
        raise problem("the range is empty")
    bad = [v for v in values if not (math.isfinite(v) and v > 0)]
    if bad:
        raise problem(f"covariances must be positive and finite, got {bad[0]:g}")
    return [float(f"{v:.6g}") for v in values]


def parse_value(text: str) -> Any:
    """Parse a ``--set`` value as YAML (``20`` -> int, ``[1, 2]`` -> list, ``none`` stays a string)."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return text if value is None and text.strip().lower() not in ("null", "~") else value


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Set dotted keys (``sensors.igps.rate_hz``) in a nested dict; returns a new dict."""
    import copy

    out = copy.deepcopy(data)
    for dotted, value in overrides.items():
        keys = dotted.split(".")
        if not all(keys):
            raise ConfigError(f"--set {dotted}: empty key in dotted path")
        node = out
        for i, key in enumerate(keys[:-1]):
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            if isinstance(child, list):  # a list's items have no dotted path: the list is set whole
                whole = ".".join(keys[: i + 1])  # its own dotted path: trajectory.waypoints, not waypoints
                raise ConfigError(
                    f"--set {dotted}: '{whole}' is a list, not a section; set it whole "
                    f"(--set {whole}='[...]', YAML) or edit the file"
                )
            if not isinstance(child, dict):
                raise ConfigError(f"--set {dotted}: '{key}' is not a section")
            node = child
        node[keys[-1]] = value
    return out


MAX_NODES = 200_000


def _check_size(data: Any, source: str) -> None:
    """Refuse documents that expand past MAX_NODES values (YAML alias bombs share nodes that expand).

    PyYAML's safe loader builds aliased nodes once, by reference, so loading is cheap; validating walks
    every reference. Counting visits with a budget stops a "billion laughs" document in milliseconds.
    """
    stack, seen = [data], 0
    while stack:
        node = stack.pop()
        seen += 1
        if seen > MAX_NODES:
            raise ConfigError(
                f"{source}: the document expands to more than {MAX_NODES} values (YAML aliases?)"
            )
        if isinstance(node, dict):
            stack.extend(node.keys())
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)


#: libyaml's parser when PyYAML has it (5x faster on a 20 000-line list), with the safe constructor
_SafeBase = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeyLoader(_SafeBase):
    """The safe loader, refusing a key given twice in one mapping (PyYAML silently keeps the last one)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        first: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # "<<: *base" merges a mapping; its keys may be overridden on purpose
            key = self.construct_object(key_node, deep=deep)
            try:
                seen = first.get(key)
            except TypeError:
                continue  # an unhashable key: the base constructor reports it
            if seen is not None:
                shown = f"'{key}'" if isinstance(key, str) and _KEY_LIKE.fullmatch(key) else "a key"
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"duplicate key {shown} (first given on line {seen.start_mark.line + 1})",
                    key_node.start_mark,
                )
            first[key] = key_node
        return super().construct_mapping(node, deep)


def read_yaml_document(path: Path, what: str = "YAML file") -> Any:
    """Any YAML document with the safe loader; every failure is one ConfigError line naming the file.

    Shared by scenario files and the other YAML inputs (``igps calibrate --joints``), so a malformed file
    reads the same everywhere: ``<file>: malformed YAML (line L, column C): <problem>``.
    """
    text = read_text_file(path, what)
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a safe loader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ConfigError(f"{path}: malformed YAML{where}: {getattr(e, 'problem', e)}") from None
    except RecursionError:
        raise ConfigError(f"{path}: the document is nested too deeply") from None
    _check_size(data, str(path))
    return data


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a scenario file with the safe loader; every failure is a ConfigError naming the file."""
    data = read_yaml_document(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections, got {type(data).__name__}")
    return data


def validate_dict(
    data: dict[str, Any], source: str, layers: list[tuple[str, dict[str, Any]]] | None = None
) -> ScenarioConfig:
    """Validate a scenario dict; errors name the source and the dotted field.

    ``layers`` (from :func:`read_scenario_layers`, the child first) name the file of an ``extends`` chain
    that holds a wrong field, instead of the file the chain started from.
    """
    model = scenario_model(data)
    _refuse_unusable_plugins(data, source, layers)
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(validation_message(source, e, field_blamer(source, layers), model)) from None
    except RecursionError:
        raise ConfigError(f"{source}: document nested too deeply") from None
    except BaseException as e:  # a plug-in's Options validator ran: what it raised is its own bug
        from igps_cli.strategies.foreign import raise_for_plugin

        raise_for_plugin(e, "its Options' validator")
        raise


def _refuse_unusable_plugins(data: Any, source: str, layers: list[tuple[str, dict[str, Any]]] | None) -> None:
    """A scenario that names an installed plug-in igps cannot use, as its strategy or a section: why, once.

    Validation would say ``unknown key`` of its section besides, which only follows from the plug-in's own
    failure (``strategies.unusable``).
    """
    from igps_cli.strategies import BUILTIN, unknown_strategy, unusable

    if not isinstance(data, Mapping):
        return
    if data.get("strategy", "none") in BUILTIN and all(key in ScenarioConfig.model_fields for key in data):
        return  # names no plug-in: the installed ones are not even looked up (``scenario_model``)
    if not unusable():
        return
    named = [("strategy", data.get("strategy")), *((key, key) for key in data)]
    for field, name in named:
        if isinstance(name, str) and name in unusable():
            raise ConfigError(f"{field_namer(source, layers)(field)}: {unknown_strategy(name)}")


def deep_merge(base: dict[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """``top`` over ``base``, section by section (lists and values are replaced, mappings merged)."""
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def read_scenario(path: Path) -> dict[str, Any]:
    """A scenario file as data, with ``extends: other.yaml`` merged in and paths resolved.

    ``extends`` names a preset (relative to this file) whose sections this file overrides, so a scenario
    can say only what differs from, e.g., ``physical_like.yaml``.
    """
    return merge_layers(read_scenario_layers(path))


def merge_layers(layers: list[tuple[str, dict[str, Any]]]) -> dict[str, Any]:
    """The layers of an ``extends`` chain (the child first) merged into one scenario."""
    out: dict[str, Any] = {}
    for _, data in reversed(layers):
        out = deep_merge(out, data)
    return out


#: bases an ``extends`` chain may have behind the scenario file (the shipped ones use one or two): a deeper
#: chain is a mistake to find, not a preset to read
MAX_EXTENDS = 5


def read_scenario_layers(path: Path, _chain: tuple[Path, ...] = ()) -> list[tuple[str, dict[str, Any]]]:
    """Each file of an ``extends`` chain with its own data (paths resolved), the named file first.

    At most ``MAX_EXTENDS`` bases; a file that extends itself, directly or through others, is named as a
    cycle with the files in it.
    """
    data = _resolve_paths(read_yaml(path), resolved(path).parent)
    parent = data.pop("extends", None)
    if parent is None:
        return [(str(path), data)]
    if not isinstance(parent, str):
        raise ConfigError(f"{path}: extends: expected a file name, got {type(parent).__name__}")
    try:
        check_file_name(parent)
    except ValueError as e:
        raise ConfigError(f"{path}: extends: {e}") from None
    chain = (*_chain, resolved(path))
    base_path = resolved(resolved(path).parent / parent)
    if base_path in chain:
        cycle = " -> ".join(p.name for p in (*chain[chain.index(base_path) :], base_path))
        raise ConfigError(f"{path}: extends: a cycle ({cycle})")
    if len(chain) > MAX_EXTENDS:
        raise ConfigError(
            f"{path}: extends: more than {MAX_EXTENDS} bases in the chain (at most {MAX_EXTENDS} files may "
            f"stand behind a scenario): {' -> '.join(p.name for p in (*chain, base_path))}"
        )
    if base_path.suffix not in (".yaml", ".yml"):
        # Only scenario files are read as a base: never echo what another file (/etc/shadow) holds.
        raise ConfigError(f"{path}: extends: {base_path} is not a scenario file (.yaml or .yml)")
    check_input_file(base_path, f"{path}: extends")
    return [(str(path), data), *read_scenario_layers(base_path, chain)]


def _holds(data: Any, loc: tuple[Any, ...]) -> bool:
    for key in loc:
        if isinstance(data, dict) and key in data:
            data = data[key]
        elif isinstance(data, list) and isinstance(key, int) and -len(data) <= key < len(data):
            data = data[key]
        else:
            return False
    return True


#: how a wrong value given by ``--set``, ``--seed`` or ``--strategy`` is named: the scenario it was set on,
#: and that the value is the command line's, not the file's
COMMAND_LINE = "{path} (the value set on the command line)"


#: a dotted field path in a cross-field rule's message (``controller.rate_hz must divide sim.physics_hz``)
_FIELD_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)+")


def field_blamer(
    source: str, layers: list[tuple[str, dict[str, Any]]] | None
) -> Callable[[tuple[Any, ...], str], str] | None:
    """Who holds a field: the first layer (the child first) that has it, else ``source`` (defaults).

    A layer is named by its file, or as :data:`COMMAND_LINE` says for the values of ``--set``, ``--seed``
    and ``--strategy``: a wrong value given there is not the file's mistake. A cross-field rule's error
    (top level, no field of its own) goes to the first layer when that layer holds a field the message
    names: the first layer is the command line's when values were set there (``load_config``, ``batch``),
    else the scenario file itself, ``source``, which such an error names as before.
    """
    if not layers or len(layers) < 2:
        return None

    def blame(loc: tuple[Any, ...], msg: str) -> str:
        if not loc:
            first, data = layers[0]
            named = (tuple(path.split(".")) for path in _FIELD_PATH.findall(msg))
            return first if any(_holds(data, path) for path in named) else source
        # The deepest layer that set the field wins the merge: the first from the child that holds it.
        for name, data in layers:
            if _holds(data, loc):
                return name
        return source

    return blame


def field_namer(source: str, layers: list[tuple[str, dict[str, Any]]] | None) -> Callable[[str], str]:
    """``field`` -> ``"<who>: field"``, who being the file (or the command line) that holds the field.

    A field is named as the messages name it, ``trajectory.waypoints[1]`` or ``trajectory.poses_file pose
    3`` (the poses file is the scenario's field); its location for ``field_blamer`` is the dotted
    part with its indexes.
    """
    blame = field_blamer(source, layers)
    if blame is None:
        return lambda field: f"{source}: {field}"

    def where(field: str) -> str:
        dotted = field.split(" ", 1)[0]
        loc: list[Any] = []
        for part in dotted.split("."):
            name, *indexes = re.split(r"\[(\d+)\]", part)
            loc += [name, *(int(i) for i in indexes if i)]
        return f"{blame(tuple(loc), '')}: {field}"

    return where


#: ``kind:`` of the thesis's filter-test files (``igps kf-test``), which are not scenarios
KF_TEST_KIND = "kf_test"


class KfTestFile(ConfigError):
    """A kf-test file was given where a scenario was expected (``igps validate`` checks it as one)."""


def is_kf_test_file(path: Path) -> bool:
    """Whether ``path`` is a kf-test file: ``kind: kf_test``, or (older files) a list of ``sensors``.

    A scenario's ``sensors`` is a mapping, so the two never look alike. Unreadable files are not kf-test
    files (the scenario loader then says what is wrong with them).
    """
    try:
        data = read_yaml(Path(path))
    except ConfigError:
        return False
    return is_kf_test_data(data)


def is_kf_test_data(data: Mapping[str, Any]) -> bool:
    """:func:`is_kf_test_file` on a document already read."""
    return data.get("kind") == KF_TEST_KIND or isinstance(data.get("sensors"), list)


def is_scenario_data(data: Mapping[str, Any]) -> bool:
    """Whether a document read as a kf-test file is a run scenario: no kf-test marks, some scenario key.

    The mirror of :func:`is_kf_test_data`, so ``igps kf-test`` on a scenario says which command runs it. The
    keys are the scenario's own (``extends`` and the fields a kf-test file does not share with it).
    """
    if is_kf_test_data(data):
        return False
    shared = {"name", "seed", "sensors", "output"}  # fields both kinds of file have
    scenario_only = (set(ScenarioConfig.model_fields) - shared) | {"extends"}
    return any(key in data for key in scenario_only)


def load_config(path: Path | str, overrides: Mapping[str, Any] | None = None) -> ScenarioConfig:
    """Load, override and validate a scenario file; paths inside resolve against the file's folder."""
    return load_config_layers(path, overrides)[0]


def load_config_layers(
    path: Path | str, overrides: Mapping[str, Any] | None = None
) -> tuple[ScenarioConfig, list[tuple[str, dict[str, Any]]]]:
    """``load_config``, and the layers it named fields by (the command line's, the file, its bases).

    For the checks that follow validation (``preflight.check_scenario``): they name a field as the layer
    that holds it, as validation does.
    """
    path = Path(path)
    layers = read_scenario_layers(path)
    if is_kf_test_data(layers[0][1]):
        raise KfTestFile(f"{path}: a kf-test file (kind: kf_test): run it with `igps kf-test {path}`")
    data = apply_overrides(merge_layers(layers), overrides or {})
    if overrides:  # a --set value is the command line's, not a file's
        layers = [(COMMAND_LINE.format(path=path), apply_overrides({}, overrides)), *layers]
    cfg = validate_dict(data, str(path), layers)
    check_files(cfg, str(path), layers)
    return cfg, layers


def check_files(
    cfg: ScenarioConfig, source: str, layers: list[tuple[str, dict[str, Any]]] | None = None
) -> None:
    """Files the scenario names must exist (and a poses file must be one) before anything runs.

    ``layers`` (as ``validate_dict`` takes them): a path given with ``--set`` is named as the command
    line's, one from an ``extends`` base as that file's, like a wrong value.
    """
    where = field_namer(source, layers)
    check_input_file(cfg.robot.urdf, where("robot.urdf"))
    _check_urdf_document(cfg.robot.urdf, where("robot.urdf"))
    if cfg.robot.controller_urdf is not None:
        check_controller_urdf(cfg.robot.controller_urdf, where("robot.controller_urdf"))
    pf = cfg.trajectory.poses_file
    if pf is not None:
        check_input_file(pf, where("trajectory.poses_file"))
        try:
            read_poses_file(pf)
        except ConfigError as e:
            raise ConfigError(f"{where('trajectory.poses_file')}: {e}") from None


def target_pose_rows(traj: TrajectoryConfig) -> list[list[float]]:
    """The scenario's tool poses as rows ``x y z rx ry rz w``: its ``waypoints``, then its poses file's."""
    rows = [list(w) for w in traj.waypoints]
    if traj.poses_file is not None:
        rows += read_poses_file(traj.poses_file)
    return rows


def read_poses_file(path: Path) -> list[list[float]]:
    """Poses in the thesis's text format: one ``x y z rx ry rz w`` per line (quaternion), # comments.

    A line that is not a pose is named by its number only: the file may be anything (``/etc/passwd``), and
    its content is not echoed.
    """
    out = []
    for n, line in enumerate(read_text_file(path, "poses file").splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            vals = [float(v) for v in line.replace(",", " ").split()]
        except ValueError:
            raise ConfigError(f"{path}: line {n}: expected 7 numbers 'x y z rx ry rz w'") from None
        if len(vals) != 7 or not all(math.isfinite(v) and abs(v) <= 100.0 for v in vals):
            raise ConfigError(
                f"{path}: line {n}: expected 7 finite numbers 'x y z rx ry rz w' (m, each at most 100)"
            )
        try:
            check_quaternion(vals[3:])
        except ValueError as e:
            raise ConfigError(f"{path}: line {n}: {e}") from None
        out.append(vals)
        if len(out) > MAX_LIST:
            raise ConfigError(f"{path}: more than {MAX_LIST} poses")
    if not out:
        raise ConfigError(f"{path}: no poses in the file")
    return out


def _check_urdf_document(path: Path, where: str) -> None:
    """A URDF whose numbers are all within their bounds (``kinematics.read_urdf``), before anything runs.

    The document only, in a millisecond for a UR's 8 kB (the preflight then reads its chain): a hand-edited
    file is named with its field by ``load_config`` itself, so ``batch``'s pre-validation refuses it too.
    """
    from igps_cli.kinematics import read_urdf

    try:
        read_urdf(path)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


def check_controller_urdf(path: Path, where: str) -> None:
    """A controller model must be a readable URDF with the UR5's six arm joints from base_link to tool0."""
    from igps_cli.kinematics import load_chain

    check_input_file(path, where)
    from igps_cli.io.run_folder import CALIBRATION_FILES, calibration_folder_problem, is_calibration_folder

    # calibrate's model in its own folder: the folder must be whole (one a stop cut short is refused);
    # a calibrated.urdf copied elsewhere is a URDF like any other
    if path.name == CALIBRATION_FILES[0] and is_calibration_folder(path.parent):
        problem = calibration_folder_problem(path.parent)
        if problem is not None:
            raise ConfigError(f"{where}: {path.parent}: {problem}")
    try:
        chain = load_chain(path)
    except ConfigError as e:
        raise ConfigError(f"{where}: not a usable URDF: {e}") from None
    check_arm_joint_names(chain.joint_names, path, where)


def check_arm_joint_names(names: tuple[str, ...], path: Path, where: str) -> None:
    """The chain base_link -> tool0 of ``path`` must be the UR arm's six joints, by name, in order."""
    from igps_cli.kinematics import JOINT_NAMES

    if names != JOINT_NAMES:
        raise ConfigError(
            f"{where}: {path}: the chain base_link -> tool0 has joints {list(names)}, "
            f"expected {list(JOINT_NAMES)}"
        )


def controller_urdf(cfg: ScenarioConfig) -> Path:
    """The URDF the controller, IK, planner and strategies use: ``robot.controller_urdf`` or the nominal."""
    return cfg.robot.controller_urdf or cfg.robot.urdf


def controller_urdf_field(cfg: ScenarioConfig) -> str:
    """The scenario field that chose ``controller_urdf(cfg)``, for the messages about that URDF."""
    return "robot.controller_urdf" if cfg.robot.controller_urdf is not None else "robot.urdf"


def with_overrides(
    cfg: ScenarioConfig, overrides: Mapping[str, Any], source: str = "override"
) -> ScenarioConfig:
    """A validated variant of a scenario (used by compare, tune-kf and batch)."""
    # Only what was set explicitly: defaults (and presets) are derived again from the new values.
    data = apply_overrides(cfg.model_dump(mode="json", exclude_unset=True), overrides)
    return validate_dict(data, source)


def strategy_kf_override(cfg: ScenarioConfig) -> dict[str, Any] | None:
    """The ``kf`` keys the scenario's strategy overrides in its own section (joint_loop), or None."""
    return getattr(cfg.strategy_options(), "kf", None)


def with_strategy_kf(cfg: ScenarioConfig) -> ScenarioConfig:
    """The scenario with its strategy's own ``kf`` keys over the ``kf:`` section (the filter it runs)."""
    override = strategy_kf_override(cfg)
    if not override:
        return cfg
    kf = KfConfig.model_validate({**cfg.kf.model_dump(mode="json", exclude_unset=True), **override})
    return cfg.model_copy(update={"kf": kf})


def to_dict(cfg: ScenarioConfig) -> dict[str, Any]:
    """The resolved scenario as plain data (paths as strings), e.g. for scenario.yaml in a run folder."""
    return cfg.model_dump(mode="json")


def to_yaml(cfg: ScenarioConfig) -> str:
    """The resolved scenario as YAML text."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


def json_schema() -> dict[str, Any]:
    """JSON Schema of the scenario file, for editors' YAML autocompletion.

    With ``extends`` (read by the loader, not a field of the model), which most shipped scenarios use.
    """
    schema = scenario_model().model_json_schema()
    schema.setdefault("properties", {})["extends"] = {
        "type": "string",
        "title": "Extends",
        "description": "A scenario file (.yaml, relative to this one) whose sections this file overrides; "
        f"a chain of extends holds at most {MAX_EXTENDS} such bases behind the scenario, and no cycle.",
        "pattern": r"\.ya?ml$",
    }
    return schema
