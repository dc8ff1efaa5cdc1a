"""Kinematics of the nominal robot: FK from the URDF in float64, IK by two solvers behind one interface.

FK is evaluated here from the URDF's joint origins in float64 numpy (exact, no float32 parse as in
pytorch-kinematics, and no torch import for a plain run). IK is either ``analytic`` (ur-analytic-ik, closed
form, microseconds: the per-reading IK of the control loop) or ``numeric`` (pytorch-kinematics on any URDF,
seeded, with restarts; torch is imported only when it is chosen). Both return the solution closest to the
seed within the URDF's joint limits ("distance" mode of trac_ik, as the thesis used).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from igps_cli.errors import ConfigError, PlanningError

# ----------------------------------------------------------------------------------- rotations


#: The UR5's arm joints, in chain order: the names every log, filter and controller uses.
JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


def rot_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix of URDF fixed-axis roll-pitch-yaw, R = Rz(yaw) Ry(pitch) Rx(roll); shape (3, 3)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (rad) of a rotation matrix, the inverse of :func:`rot_rpy` (gimbal lock: yaw 0)."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:
        roll, yaw = math.atan2(-R[1, 2], R[1, 1]), 0.0
    return np.array([roll, pitch, yaw])


def urdf_numbers(v: np.ndarray | list[float]) -> str:
    """Numbers as a URDF attribute (``xyz``, ``rpy``): 17 significant digits, so a float64 round-trips."""
    return " ".join(f"{float(x):.17g}" for x in v)


def rot_axis_angle(axis: np.ndarray | tuple[float, float, float], angle: float) -> np.ndarray:
    """Rodrigues' rotation about a unit axis; shape (3, 3)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def matrix_from_quat(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalised first; shape (3, 3)."""
    x, y, z, w = np.asarray(quat_xyzw, dtype=float) / np.linalg.norm(quat_xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) with w >= 0 of a rotation matrix (Shepperd's method, stable for all R).

    In Python floats (the log calls it for two or three poses every control tick): the same IEEE
    arithmetic on the same numbers as on numpy scalars, at less than half the cost.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s]
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = [0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s]
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = [(m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = [(m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s]
    return np.array([-v for v in q] if q[3] < 0 else q)


def transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous 4x4 transform from rotation (3, 3) and translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def pose_from_list(values: list[float] | np.ndarray) -> np.ndarray:
    """4x4 pose from ``[x, y, z, qx, qy, qz, qw]`` or ``[x, y, z, roll, pitch, yaw]`` (m, rad)."""
    v = np.asarray(values, dtype=float)
    if v.shape == (7,):
        if not 0.5 < np.linalg.norm(v[3:]) < 1.5:
            raise ConfigError(f"pose {v.tolist()}: quaternion (qx, qy, qz, qw) is far from unit length")
        return transform(matrix_from_quat(v[3:]), v[:3])
    if v.shape == (6,):
        return transform(rot_rpy(*v[3:]), v[:3])
    raise ConfigError(f"pose {v.tolist()}: expected 7 values (x y z qx qy qz qw) or 6 (x y z roll pitch yaw)")


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (SVD); ur-analytic-ik drops every solution if R is off by more than 1e-9."""
    U, _, Vt = np.linalg.svd(R)
    Rn = U @ Vt
    if np.linalg.det(Rn) < 0:
        U[:, -1] *= -1
        Rn = U @ Vt
    return Rn


def rotvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """Axis times angle (rad) of a rotation matrix; small-angle safe."""
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    return w * (angle / (2.0 * math.sin(angle))) if angle < math.pi - 1e-6 else _rotvec_near_pi(R)


def _rotvec_near_pi(R: np.ndarray) -> np.ndarray:
    vals, vecs = np.linalg.eigh((R + R.T) / 2.0)
    axis = vecs[:, np.argmax(vals)]
    return axis * math.pi


def matrix_from_rotvec(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of an axis-angle vector (rad)."""
    if isinstance(w, np.ndarray) and w.dtype == np.float64 and w.ndim == 1:
        # |w| as np.linalg.norm computes it (the dot product of the raveled vector, its square root),
        # without 1.5 us of wrapper: the iGPS draws a noise rotation for every reading
        v = w.ravel(order="K")
        angle = math.sqrt(v.dot(v))
    else:
        angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    x, y, z = np.asarray(w).tolist()
    return rot_axis_angle((x / angle, y / angle, z / angle), angle)


# --------------------------------------------------------------------------------------- chain


def drop_repeats(path: np.ndarray, tol: float) -> np.ndarray:
    """The rows of a joint path (M, 6) less those within ``tol`` (largest joint change) of the last kept.

    Spline fits (toppra) and OMPL's simplifier need strictly distinct vertices.
    """
    keep = [0]
    for i in range(1, len(path)):
        if np.abs(path[i] - path[keep[-1]]).max() > tol:
            keep.append(i)
    return path[keep]


@dataclass(frozen=True)
class Chain:
    """A serial chain read from a URDF: the fixed transform before each joint, its axis, and the tip."""

    joint_names: tuple[str, ...]
    origins: tuple[np.ndarray, ...]  # 4x4 per joint: fixed transform from the previous joint frame
    axes: tuple[np.ndarray, ...]  # (3,) unit axis per joint, in the joint frame
    tip: np.ndarray  # 4x4 from the last joint frame to the tip link
    limits: np.ndarray  # (n, 2) rad
    velocity_limits: np.ndarray  # (n,) rad/s
    effort_limits: np.ndarray  # (n,) N m
    base_link: str
    tip_link: str
    #: (n,) rad/N m per joint from a calibrated URDF's ``<compliance rad_per_nm>`` elements, or None: the
    #: link sags by compliance times the joint's gravity torque, which the controller then pre-compensates
    compliance_rad_per_nm: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)


def _origin(el: ET.Element | None) -> np.ndarray:
    if el is None:
        return np.eye(4)
    xyz = [float(v) for v in el.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in el.get("rpy", "0 0 0").split()]
    return transform(rot_rpy(*rpy), np.array(xyz))


# ----------------------------------------------------------------------------------- reading a URDF
# Every number igps or PyBullet reads from a URDF has a bound: a hand-edited file (calibrated.urdf is one
# a user may edit) with nan, a typo or a value a million times off would otherwise reach the kinematics,
# the gravity model or the simulated robot, and end in a traceback or be simulated as given.

#: A joint or inertial origin's offset, m: UR arms reach 0.5-1.3 m, the largest industrial arms 4 m; a
#: link longer than 10 m is a typo (1e300 would reach the messages as a 300-digit distance).
URDF_MAX_OFFSET_M = 10.0
#: An origin's roll, pitch or yaw, rad: beyond a full turn it is the same angle written differently.
URDF_MAX_ANGLE_RAD = 2.0 * math.pi + 1e-9
#: A joint limit, rad: as a scenario's joint angles (config.JointAngles): no joint turns 16 times.
URDF_MAX_JOINT_RAD = 100.0
#: A joint's velocity limit, rad/s: a UR joint's is 2-6.3 rad/s (data sheets); 100 is no arm's.
URDF_MAX_VELOCITY_RAD_S = 100.0
#: A joint's effort limit, N m: the UR16e's largest joint takes 330 N m; 1e5 is no arm's joint.
URDF_MAX_EFFORT_NM = 1e5
#: A link's mass, kg: a UR arm's heaviest link is under 10 kg (the UR16e's whole arm 33 kg); a ton is a typo.
URDF_MAX_MASS_KG = 1000.0
#: An inertia tensor's entry, kg m^2: a ton at 1 m is 1e3; a UR link's are below 1.
URDF_MAX_INERTIA_KGM2 = 1000.0
#: ``<compliance rad_per_nm>`` (``igps calibrate``'s joint compliance), rad/N m: its inverse, the joint's
#: stiffness, has the error model's own lower bound of 1 N m/rad (robot.errors.stiffness_nm_per_rad: below,
#: the arm folds under its own weight); a calibrated UR5's is 1e-5 to 1e-3.
URDF_MAX_COMPLIANCE_RAD_PER_NM = 1.0
#: The joint types of URDF (``urdf/model.h``); a robot's chain may hold revolute, continuous and fixed.
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


def _attr_text(text: str) -> str:
    """An attribute's value as a message shows it: the start of it, if long (a 3 MB attribute is possible)."""
    return text if len(text) <= 40 else text[:37] + "..."


def _urdf_numbers(
    urdf: Path, where: str, el: ET.Element, attr: str, default: str | None, n: int, bound: float, unit: str
) -> list[float] | None:
    """The ``n`` numbers of ``el``'s ``attr`` (``default`` when absent; None if that is None), each checked.

    ConfigError naming the file, the element and its value: not a number, not finite, or beyond ``bound``.
    """
    text = el.get(attr, default)
    if text is None:
        return None
    shown = f'{where} <{el.tag} {attr}="{_attr_text(text)}">'
    parts = text.split()
    if len(parts) != n:
        raise ConfigError(f"{urdf}: {shown}: expected {n} number{'s' if n > 1 else ''}, got {len(parts)}")
    values = []
    for part in parts:
        try:
            v = float(part)
        except ValueError:
            raise ConfigError(f"{urdf}: {shown}: '{_attr_text(part)}' is not a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{urdf}: {shown}: {part} is not a finite number")
        if abs(v) > bound:
            raise ConfigError(f"{urdf}: {shown}: {v:.4g} {unit} is beyond +-{bound:g} {unit}")
        values.append(v)
    return values


def _check_positive(urdf: Path, shown: str, v: float, unit: str, *, zero: bool = False) -> None:
    if v < 0 or (v == 0 and not zero):
        raise ConfigError(f"{urdf}: {shown}: {v:g} {unit} must be {'at least 0' if zero else 'above 0'}")


def _check_origin(urdf: Path, where: str, parent: ET.Element) -> None:
    origin = parent.find("origin")
    if origin is not None:
        _urdf_numbers(urdf, where, origin, "xyz", "0 0 0", 3, URDF_MAX_OFFSET_M, "m")
        _urdf_numbers(urdf, where, origin, "rpy", "0 0 0", 3, URDF_MAX_ANGLE_RAD, "rad")


def _check_joint(urdf: Path, joint: ET.Element) -> None:
    """A joint's type, links and numbers: origin, axis, limits and an ``igps calibrate`` compliance."""
    name = joint.get("name")
    if not name:
        raise ConfigError(f"{urdf}: a <joint> without a name")
    where = f"joint '{_attr_text(name)}'"
    kind = joint.get("type")
    if kind not in URDF_JOINT_TYPES:
        shown = "no type" if kind is None else f"type '{_attr_text(kind)}'"
        raise ConfigError(f"{urdf}: {where}: {shown} (URDF's are {', '.join(URDF_JOINT_TYPES)})")
    for end in ("parent", "child"):
        el = joint.find(end)
        if el is None or not el.get("link"):
            raise ConfigError(f"{urdf}: {where}: no <{end} link=...>")
    _check_origin(urdf, where, joint)
    axis = joint.find("axis")
    if axis is not None:
        xyz = _urdf_numbers(urdf, where, axis, "xyz", "1 0 0", 3, 1e6, "")
        if math.sqrt(sum(v * v for v in xyz or ())) < 1e-9:
            raise ConfigError(f'{urdf}: {where} <axis xyz="{axis.get("xyz")}">: the zero vector is no axis')
    limit = joint.find("limit")
    if limit is not None:
        lo, hi = (
            _urdf_numbers(urdf, where, limit, key, None, 1, URDF_MAX_JOINT_RAD, "rad")
            for key in ("lower", "upper")
        )
        if lo is not None and hi is not None and lo[0] > hi[0]:
            raise ConfigError(
                f'{urdf}: {where} <limit lower="{lo[0]:g}" upper="{hi[0]:g}">: lower is above upper'
            )
        for key, bound, unit in (
            ("velocity", URDF_MAX_VELOCITY_RAD_S, "rad/s"),
            ("effort", URDF_MAX_EFFORT_NM, "N m"),
        ):
            v = _urdf_numbers(urdf, where, limit, key, None, 1, bound, unit)
            if v is not None:
                _check_positive(urdf, f'{where} <limit {key}="{v[0]:g}">', v[0], unit)
    for comp in joint.findall("compliance"):
        c = _urdf_numbers(urdf, where, comp, "rad_per_nm", "0", 1, URDF_MAX_COMPLIANCE_RAD_PER_NM, "rad/N m")
        _check_positive(urdf, f'{where} <compliance rad_per_nm="{c[0]:g}">', c[0], "rad/N m", zero=True)


def _check_link(urdf: Path, link: ET.Element) -> None:
    """A link's inertial numbers (PyBullet simulates them) and its shapes' origins."""
    where = f"link '{_attr_text(link.get('name') or '')}'"
    for inertial in link.findall("inertial"):
        _check_origin(urdf, f"{where} <inertial>", inertial)
        mass = inertial.find("mass")
        if mass is not None:
            m = _urdf_numbers(urdf, where, mass, "value", "0", 1, URDF_MAX_MASS_KG, "kg")
            _check_positive(urdf, f'{where} <mass value="{m[0]:g}">', m[0], "kg", zero=True)
        inertia = inertial.find("inertia")
        if inertia is not None:
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                v = _urdf_numbers(urdf, where, inertia, key, "0", 1, URDF_MAX_INERTIA_KGM2, "kg m^2")
                if key in ("ixx", "iyy", "izz"):
                    _check_positive(urdf, f'{where} <inertia {key}="{v[0]:g}">', v[0], "kg m^2", zero=True)
    for shape in (*link.findall("visual"), *link.findall("collision")):
        _check_origin(urdf, f"{where} <{shape.tag}>", shape)


def read_urdf(urdf: Path) -> ET.Element:
    """A URDF's root element, every number in it checked against its bound (above); ConfigError else.

    The one reader of the URDFs igps is given, for the controller's model (``load_chain``) and the true robot
    (``world.build_true_urdf``): a regular file of at most 2 MB (a UR's is 8 kB), XML with a ``<robot>`` root.
    Each message names the file, the element and its value.
    """
    from igps_cli.textfile import read_text_file

    text = read_text_file(urdf, "URDF")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise ConfigError(f"{urdf}: not a URDF ({e})") from None
    if root.tag != "robot":
        raise ConfigError(f"{urdf}: not a URDF (its root element is <{_attr_text(root.tag)}>, not <robot>)")
    for joint in root.findall("joint"):
        _check_joint(urdf, joint)
    for link in root.findall("link"):
        _check_link(urdf, link)
    return root


def load_chain(urdf: Path, base_link: str = "base_link", tip_link: str = "tool0") -> Chain:
    """Parse the serial chain from ``base_link`` to ``tip_link``; fixed joints fold into the origins."""
    root = read_urdf(urdf)
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}  # type: ignore[union-attr]
    chain: list[ET.Element] = []
    link = tip_link
    while link != base_link:
        joint = by_child.get(link)
        if joint is None:
            raise ConfigError(
                f"{urdf}: no joint chain from '{base_link}' to '{tip_link}' (stuck at '{link}')"
            )
        chain.append(joint)
        link = joint.find("parent").get("link")  # type: ignore[union-attr]
    chain.reverse()
    # PyBullet would simulate any other moving joint as a free one igps never drives (a joint after tool0
    # swings the tool about), and the controller's model would not know it
    on_chain = {id(j) for j in chain}
    for j in root.findall("joint"):
        if j.get("type") != "fixed" and id(j) not in on_chain:
            raise ConfigError(
                f"{urdf}: joint '{_attr_text(j.get('name') or '')}' ({j.get('type')}) is not on the chain "
                f"'{base_link}' -> '{tip_link}': only the arm's joints may move; make it fixed or remove it"
            )
    names, origins, axes, lims, vels, effs, compliance = [], [], [], [], [], [], []
    pending = np.eye(4)
    for j in chain:
        T = pending @ _origin(j.find("origin"))
        if j.get("type") == "fixed":
            pending = T
            continue
        if j.get("type") not in ("revolute", "continuous"):
            raise ConfigError(f"{urdf}: joint '{j.get('name')}' of type {j.get('type')} is not supported")
        axis_el = j.find("axis")
        axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
        lim = j.find("limit")
        lo = float(lim.get("lower", -math.pi)) if lim is not None else -math.pi
        hi = float(lim.get("upper", math.pi)) if lim is not None else math.pi
        names.append(j.get("name"))
        origins.append(T)
        axes.append(axis / np.linalg.norm(axis))
        lims.append((lo, hi))
        vels.append(float(lim.get("velocity", "3.0")) if lim is not None else 3.0)
        effs.append(float(lim.get("effort", "100")) if lim is not None else 100.0)
        comp = j.find("compliance")
        compliance.append(
            float(comp.get("rad_per_nm", "0")) if comp is not None else 0.0
        )  # read_urdf checked it
        pending = np.eye(4)
    return Chain(
        joint_names=tuple(names),
        origins=tuple(origins),
        axes=tuple(axes),
        tip=pending,
        limits=np.array(lims),
        velocity_limits=np.array(vels),
        effort_limits=np.array(effs),
        base_link=base_link,
        tip_link=tip_link,
        compliance_rad_per_nm=np.array(compliance) if any(compliance) else None,
    )


def fk(chain: Chain, q: np.ndarray) -> np.ndarray:
    """Tip pose in the base frame for joint angles q (rad), shape (4, 4)."""
    T = np.eye(4)
    for origin, axis, qi in zip(chain.origins, chain.axes, q, strict=True):
        J = np.eye(4)
        J[:3, :3] = rot_axis_angle(axis, float(qi))
        T = T @ origin @ J
    return T @ chain.tip


def _joint_transforms(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """4x4 rotations about ``axis`` by each angle of q (N,): Rodrigues' formula, vectorised; (N, 4, 4)."""
    c, s = np.cos(q), np.sin(q)
    x, y, z = axis
    C = 1.0 - c
    J = np.zeros((len(q), 4, 4))
    J[:, 0, 0], J[:, 0, 1], J[:, 0, 2] = c + x * x * C, x * y * C - z * s, x * z * C + y * s
    J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = y * x * C + z * s, c + y * y * C, y * z * C - x * s
    J[:, 2, 0], J[:, 2, 1], J[:, 2, 2] = z * x * C - y * s, z * y * C + x * s, c + z * z * C
    J[:, 3, 3] = 1.0
    return J


def fk_batch(chain: Chain, Q: np.ndarray) -> np.ndarray:
    """Tip poses for many configurations at once, Q shape (N, n) -> (N, 4, 4); vectorised over N."""
    Q = np.atleast_2d(Q)
    N = Q.shape[0]
    T = np.broadcast_to(np.eye(4), (N, 4, 4)).copy()
    for i, (origin, axis) in enumerate(zip(chain.origins, chain.axes, strict=True)):
        T = T @ origin @ _joint_transforms(axis, Q[:, i])
    return T @ chain.tip


def jacobian(chain: Chain, q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6, n) of the tip, rows [v; w] in the base frame, reference point = tip origin."""
    T = np.eye(4)
    z_axes, points = [], []
    for origin, axis, qi in zip(chain.origins, chain.axes, q, strict=True):
        T = T @ origin
        z_axes.append(T[:3, :3] @ axis)
        points.append(T[:3, 3].copy())
        J = np.eye(4)
        J[:3, :3] = rot_axis_angle(axis, float(qi))
        T = T @ J
    p_tip = (T @ chain.tip)[:3, 3]
    Jac = np.zeros((6, chain.n))
    for i, (z, p) in enumerate(zip(z_axes, points, strict=True)):
        Jac[:3, i] = np.cross(z, p_tip - p)
        Jac[3:, i] = z
    return Jac


def jacobian_batch(chain: Chain, Q: np.ndarray) -> np.ndarray:
    """Geometric Jacobians (N, 6, n) for many configurations at once (vectorised over N)."""
    Q = np.atleast_2d(Q)
    N = Q.shape[0]
    T = np.broadcast_to(np.eye(4), (N, 4, 4)).copy()
    z_axes, points = [], []
    for i, (origin, axis) in enumerate(zip(chain.origins, chain.axes, strict=True)):
        T = T @ origin
        z_axes.append(T[:, :3, :3] @ axis)
        points.append(T[:, :3, 3].copy())
        T = T @ _joint_transforms(axis, Q[:, i])
    p_tip = (T @ chain.tip)[:, :3, 3]
    out = np.zeros((N, 6, chain.n))
    for i, (z, p) in enumerate(zip(z_axes, points, strict=True)):
        out[:, :3, i] = np.cross(z, p_tip - p)
        out[:, 3:, i] = z
    return out


# ------------------------------------------------------------------------------------------ IK

#: T(base_link -> tool0) = RZ_PI @ DH_FK(q): ROS's base_link is the UR controller's base turned by pi.
RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])


#: How far (m, or rad in the rotation's elements) a chain may be from the UR5's DH model and still use the
#: analytic IK as a seed: a calibrated arm differs by millimetres (1-2 mm uncalibrated, ur-analytic-ik's
#: documentation); 2 cm keeps the seed inside Newton's basin while refusing a different robot.
NEAR_DH_M = 0.02


def _off_dh(chain: Chain, solver: object) -> float:
    """How far (m) a chain's FK is from an ur-analytic-ik solver's DH model, at 5 fixed random poses."""
    rng = np.random.default_rng(1)
    return max(
        float(np.abs(fk(chain, q) - RZ_PI @ solver.forward_kinematics(*q)).max())  # type: ignore[attr-defined]
        for q in rng.uniform(-math.pi, math.pi, (5, chain.n))
    )


class IkSolver:
    """IK returning the joint solution closest to a seed, within the joint limits.

    ``analytic`` needs a chain with the DH kinematics of the UR ``model`` (ur-analytic-ik's solver of that
    name, checked at construction); ``numeric`` works for any URDF chain (pytorch-kinematics' damped
    pseudo-inverse with restarts around the seed).
    """

    def __init__(
        self, chain: Chain, urdf: Path, kind: Literal["analytic", "numeric"] = "analytic", model: str = "ur5"
    ) -> None:
        self.chain = chain
        self.kind = kind
        #: whether the analytic solution is only a seed, refined on this chain (a calibrated UR5)
        self.refine = False
        # The joint-limit window of a solution, computed once: the analytic IK runs for every iGPS reading.
        self._lo, self._hi = chain.limits[:, 0] - 1e-9, chain.limits[:, 1] + 1e-9
        #: the branch the last analytic solve chose: tried first next time (speed only, never the result)
        self._branch = 0
        if kind == "analytic":
            import ur_analytic_ik

            self._ur = getattr(ur_analytic_ik, model)  # the solver of that arm (ur5 by default)
            worst = _off_dh(chain, self._ur)
            if worst > NEAR_DH_M:
                # Another arm's URDF under the scenario's model is the likely slip: say which arm it is.
                from igps_cli.ur_models import MODELS

                near = [
                    m
                    for m in MODELS
                    if m != model and _off_dh(chain, getattr(ur_analytic_ik, m)) <= NEAR_DH_M
                ]
                off = f"this chain is {worst * 1e3:.1f} mm off it"
                fix = "set trajectory.ik: numeric"
                if near:
                    off += f"; it is the {near[0].upper()}'s"
                    fix = f"set robot.model: {near[0]}, or {fix}"
                raise ConfigError(
                    f"{urdf}: trajectory.ik 'analytic' needs the {model.upper()}'s DH kinematics "
                    f"(robot.model: {model}; {off}); {fix}"
                )
            # A calibrated arm is a few mm off the DH model: the closed form seeds, Newton steps finish.
            self.refine = worst > 1e-9
        else:
            self._pk_chain = None
            self._urdf = urdf

    def solve(self, T: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        """Joint angles reaching tip pose T (4x4, base frame) closest to ``seed``, or None if unreachable."""
        if self.kind == "analytic":
            return self._solve_analytic(T, seed)
        return self._solve_numeric(T[None], seed[None])[0]

    def _solve_analytic(self, T: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        q = self._solve_dh(T, seed)
        if q is None or not self.refine:
            return q
        q = _polish(self.chain, T, q, iterations=8)
        Tc = fk(self.chain, q)
        # Newton from a seed a few mm off converges quadratically; a residual left means a singular pose.
        if np.abs(Tc[:3, 3] - T[:3, 3]).max() > 1e-9 or np.abs(Tc[:3, :3] - T[:3, :3]).max() > 1e-8:
            return None
        return q

    def _solve_dh(self, T: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        T_dh = RZ_PI @ T  # RZ_PI is its own inverse
        R = T_dh[:3, :3]
        g = (R.T @ R).tolist()  # R'R - I, compared as numpy compared it (the max of exact differences)
        off = max(
            abs(g[0][0] - 1.0), abs(g[0][1]), abs(g[0][2]),
            abs(g[1][0]), abs(g[1][1] - 1.0), abs(g[1][2]),
            abs(g[2][0]), abs(g[2][1]), abs(g[2][2] - 1.0),
        )  # fmt: skip
        if off > 1e-12 and not any(math.isnan(v) for row in g for v in row):  # numpy's max: NaN if any
            T_dh[:3, :3] = orthonormalize(R)
        sols = self._ur.inverse_kinematics(T_dh)
        if not sols:
            return None
        seed = np.asarray(seed, dtype=float)
        q, self._branch = _closest_branch(sols, seed, self._lo, self._hi, self._branch)
        return q

    def _solve_numeric(self, Ts: np.ndarray, seeds: np.ndarray) -> list[np.ndarray | None]:
        import pytorch_kinematics as pk
        import torch

        if self._pk_chain is None:
            chain = pk.build_serial_chain_from_urdf(
                self._urdf.read_bytes(),
                end_link_name=self.chain.tip_link,
                root_link_name=self.chain.base_link,
            )
            self._pk_chain = chain.to(dtype=torch.float64)
        lim = torch.tensor(self.chain.limits, dtype=torch.float64)
        rng = np.random.default_rng(0)
        out: list[np.ndarray | None] = []
        for T, seed in zip(Ts, seeds, strict=True):
            restarts = np.vstack([seed, seed + rng.normal(0, 0.3, (7, self.chain.n))])
            restarts = np.clip(restarts, self.chain.limits[:, 0], self.chain.limits[:, 1])
            ik = pk.PseudoInverseIK(
                self._pk_chain,
                max_iterations=100,
                retry_configs=torch.tensor(restarts, dtype=torch.float64),
                joint_limits=lim,
                early_stopping_any_converged=True,
                pos_tolerance=1e-5,
                rot_tolerance=1e-4,
            )
            goal = pk.Transform3d(matrix=torch.tensor(T[None], dtype=torch.float64))
            sol = ik.solve(goal)
            conv = sol.converged[0].numpy()
            cands = sol.solutions[0].numpy()[conv]
            if len(cands) == 0:
                out.append(None)
                continue
            # Polish with the exact float64 FK (pk keeps joint origins from a float32 parse: ~2e-7 m off).
            best = min(cands, key=lambda q, s=seed: float(np.sum((q - s) ** 2)))
            out.append(_polish(self.chain, T, best))
        return out


def _closest_branch(
    sols: list[np.ndarray], seed: np.ndarray, lo: np.ndarray, hi: np.ndarray, first: int = 0
) -> tuple[np.ndarray | None, int]:
    """The IK branch closest to ``seed``, each joint turned by the 2 pi (within the limits) nearest to it.

    Per branch and joint the candidates are the angle - 2 pi, + 0 and + 2 pi (the solver returns angles in
    [-pi, pi]; one turn either way covers limits up to +-2 pi); the nearest one inside ``[lo, hi]`` is kept
    (the first on a tie); a branch with a joint that has none is out. Of the others, the one with the least
    sum of squared distances, the first on a tie. Returns it (None if no branch is in) and its index.

    This is :func:`_closest_branch_numpy` (35 us a call, nearly all of it numpy's per-call overhead on
    small 3-D temporaries) in Python floats at a fraction of the cost, with the same result to the bit:
    the same IEEE sums, differences and comparisons, and three exact shortcuts. A joint within 3 rad of the
    seed, its angle inside the limits, keeps that angle (a turn is at least 2 pi - 3 rad away: no other
    candidate is nearer). Branch costs are summed in Python, numpy deciding a near tie (1e-12 relative:
    six non-negative terms summed in any order agree to 6 ulp, and the order is numpy's business). A branch
    whose partial cost already exceeds the best complete one (times the tie margin) is dropped; starting
    with branch ``first`` (the last winner) makes that happen after a joint or two.
    """
    seed_l = seed.tolist()
    vals = [sol.tolist() for sol in sols]
    joints = list(zip(seed_l, lo.tolist(), hi.tolist(), strict=True))
    k = len(vals)
    order = [first, *range(first), *range(first + 1, k)] if 0 < first < k else range(k)
    branches: list[int] = []  # the complete ones, with their costs
    costs: list[float] = []
    bound = math.inf  # a branch costing more than this can neither be the best nor tie with it
    for b in order:
        cost = 0.0
        for v, (s, lo_j, hi_j) in zip(vals[b], joints, strict=True):
            d = abs(v - s)  # = |(v + 0) - s|: the sign of a zero does not survive abs
            if not (d < 3.0 and lo_j <= v <= hi_j):
                d = _turned(v, s, lo_j, hi_j)[1]
                if d == math.inf:  # no turn of this joint within the limits (or a NaN): not this branch
                    break
            cost += d * d
            if cost > bound:
                break
        else:
            branches.append(b)
            costs.append(cost)
            bound = min(bound, cost * _TIE)
    if not branches:
        return None, first
    best = min(costs)
    if sum(1 for c in costs if c <= best * _TIE) > 1:  # a near tie: numpy decides, as it did
        return _closest_branch_numpy(sols, seed, lo, hi)
    pick = branches[costs.index(best)]
    out = []
    for v, (s, lo_j, hi_j) in zip(vals[pick], joints, strict=True):
        out.append(v + 0.0 if abs(v - s) < 3.0 and lo_j <= v <= hi_j else _turned(v, s, lo_j, hi_j)[0])
    return np.array(out), pick


#: costs within this factor of the least are a tie that numpy's own sum decides (see _closest_branch)
_TIE = 1.0 + 1e-12
#: The solver returns angles in [-pi, pi]; one turn either way covers joint limits up to +-2 pi.
_SHIFTS = np.array([-2 * math.pi, 0.0, 2 * math.pi])


def _turned(v: float, s: float, lo: float, hi: float) -> tuple[float, float]:
    """Of ``v - 2 pi, v + 0, v + 2 pi`` the one inside ``[lo, hi]`` nearest to ``s`` and its distance.

    The first on a tie; ``(inf, inf)`` if none is inside (or ``v`` or ``s`` is NaN).
    """
    c, d = math.inf, math.inf
    for turned in (v - 2 * math.pi, v + 0.0, v + 2 * math.pi):
        if lo <= turned <= hi:
            d_turned = abs(turned - s)
            if d_turned < d:
                c, d = turned, d_turned
    return c, d


def _closest_branch_numpy(
    sols: list[np.ndarray], seed: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray | None, int]:
    """:func:`_closest_branch` vectorised: every 2-pi shift of every joint of every branch at once.

    The reference the Python version must equal to the bit (``tests/test_kinematics.py``), and the judge
    of its near ties.
    """
    S = np.asarray(sols, dtype=float)[None] + _SHIFTS[:, None, None]  # (3 shifts, k branches, n joints)
    dist = np.where((S >= lo) & (S <= hi), np.abs(S - seed), np.inf)
    pick = np.argmin(dist, axis=0)  # best shift per branch and joint
    # Plain fancy indexing: the same elements as take_along_axis, at a fraction of its set-up cost.
    branch, joint = np.arange(S.shape[1])[:, None], np.arange(S.shape[2])
    cand = S[pick, branch, joint]
    d = dist[pick, branch, joint]
    finite = np.isfinite(d)
    ok = finite.all(axis=1)
    if not ok.any():
        return None, 0
    cost = np.where(ok, np.sum(np.where(finite, d, 0.0) ** 2, axis=1), np.inf)
    b = int(np.argmin(cost))
    return cand[b].copy(), b


def _polish(chain: Chain, T: np.ndarray, q: np.ndarray, iterations: int = 5) -> np.ndarray:
    """A few damped Gauss-Newton steps on the exact FK, so numeric IK is as exact as the analytic one."""
    q = q.copy()
    for _ in range(iterations):
        Tc = fk(chain, q)
        err = np.concatenate([T[:3, 3] - Tc[:3, 3], rotvec_from_matrix(T[:3, :3] @ Tc[:3, :3].T)])
        if np.abs(err).max() < 1e-12:
            break
        J = jacobian(chain, q)
        q += np.linalg.solve(J.T @ J + 1e-12 * np.eye(chain.n), J.T @ err)
    return np.clip(q, chain.limits[:, 0], chain.limits[:, 1])


def require_ik(solver: IkSolver, T: np.ndarray, seed: np.ndarray, what: str) -> np.ndarray:
    """Solve or raise a PlanningError naming the pose (``what``)."""
    q = solver.solve(T, seed)
    if q is None:
        p = T[:3, 3]
        raise PlanningError(
            f"{what}: pose at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is out of reach "
            f"(no IK solution within the joint limits)"
        )
    return q
