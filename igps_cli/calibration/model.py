"""The calibration's parameters and the measurement model they enter, and the calibrated URDF.

What the external sensor reports at a static pose, in the robot base frame through the controller's
believed sensor transform ``B`` (``T_base = B @ T_sensor``), is modelled as

    T_base(q_motor) = X @ FK(q_motor - c * tau_g(q_motor); origins_i @ D_i) @ Y

* ``D_i = transform(rot_rpy(roll, pitch, yaw), (x, y, z))`` after each joint's nominal origin: the same
  form in which ``world.py`` perturbs the true robot, so an error-free sensor lets it be recovered exactly;
* ``X``: the base-side correction (the sensor frame's calibration error and the arm's base offset, which no
  measurement can tell apart), ``Y``: the tool-side one (the probe -> tool0 offset error and any error
  after the last joint); both a translation and a rotation vector;
* ``c``: joint compliance (rad/N m) times the gravity torque of the arm with its known payload (gravity
  sag; the encoders sit on the motor side and cannot see it).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np

from igps_cli.errors import ConfigError
from igps_cli.kinematics import (
    JOINT_NAMES,
    Chain,
    fk_batch,
    matrix_from_rotvec,
    rot_rpy,
    rotvec_from_matrix,
    rpy_from_matrix,
    transform,
    urdf_numbers,
)

_AXES = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")
_SIX = ("x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad")

#: every parameter of the full model, in the order of the parameter vector
PARAMETER_NAMES: tuple[str, ...] = (
    *(f"base.{a}" for a in _SIX),
    *(f"{j}.{a}" for j in JOINT_NAMES for a in _AXES),
    *(f"tool.{a}" for a in _SIX),
    *(f"{j}.compliance_rad_per_nm" for j in JOINT_NAMES),
)
N_PARAMS = len(PARAMETER_NAMES)
BASE = slice(0, 6)
JOINTS = slice(6, 42)
TOOL = slice(42, 48)
COMPLIANCE = slice(48, 54)

#: The preference order in which columns are kept when they are redundant: the base- and tool-side
#: transforms first (they must be identified anyway, for the sensor), then the joints from the tool back,
#: then compliance. So the first joint's origin error, which the base transform absorbs entirely, is the one
#: reported as dropped, as is each joint's offset along and about its own axis that a neighbour absorbs.
PREFERENCE: tuple[int, ...] = (
    *range(0, 6),
    *range(42, 48),
    *(6 + 6 * j + a for j in reversed(range(6)) for a in range(6)),
    *range(48, 54),
)


def _six(v: np.ndarray) -> np.ndarray:
    return transform(matrix_from_rotvec(v[3:]), v[:3])


def perturbed_chain(chain: Chain, theta: np.ndarray) -> Chain:
    """The chain with each joint origin followed by its perturbation ``D_i`` (theta[JOINTS])."""
    d = theta[JOINTS].reshape(6, 6)
    origins = tuple(o @ transform(rot_rpy(*d[i, 3:]), d[i, :3]) for i, o in enumerate(chain.origins))
    return replace(chain, origins=origins)


def predict(chain: Chain, theta: np.ndarray, Q_motor: np.ndarray, tau_g: np.ndarray) -> np.ndarray:
    """Modelled base-frame tool poses (N, 4, 4) at motor angles Q (N, 6) with gravity torques tau_g (N, 6)."""
    q_link = Q_motor - theta[COMPLIANCE] * tau_g
    T = fk_batch(perturbed_chain(chain, theta), q_link)
    return _six(theta[BASE]) @ T @ _six(theta[TOOL])


def pose_residuals(T_meas: np.ndarray, T_pred: np.ndarray) -> np.ndarray:
    """Per pose: position error (m, 3) and rotation-vector error (rad, 3), measured minus modelled; (N, 6)."""
    out = np.empty((len(T_meas), 6))
    out[:, :3] = T_meas[:, :3, 3] - T_pred[:, :3, 3]
    for i, (A, B) in enumerate(zip(T_meas, T_pred, strict=True)):
        out[i, 3:] = rotvec_from_matrix(A[:3, :3] @ B[:3, :3].T)
    return out


# -------------------------------------------------------------------------------------------- URDF


def _origin_of(joint: ET.Element) -> ET.Element:
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    return origin


def _read_origin(origin: ET.Element) -> np.ndarray:
    xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
    return transform(rot_rpy(*rpy), xyz)


def _write_origin(origin: ET.Element, T: np.ndarray) -> None:
    origin.set("xyz", urdf_numbers(T[:3, 3]))
    origin.set("rpy", urdf_numbers(rpy_from_matrix(T[:3, :3])))


def check_tip_joint(urdf_text: str, chain: Chain) -> None:
    """The model's tip link must hang on a fixed joint: the calibrated tool offset Y is written there.

    Checked before any pose is measured (``igps calibrate``), so a model that cannot take the result is
    refused at once, not after minutes of measuring; ``write_calibrated_urdf`` relies on it.

    Raises:
        ConfigError: the tip joint is an arm joint, or not fixed.
    """
    root = ET.fromstring(urdf_text)
    _tip_joint({j.find("child").get("link"): j for j in root.findall("joint")}, chain)  # type: ignore[union-attr]


def _tip_joint(by_child: dict, chain: Chain) -> ET.Element:
    tip = by_child[chain.tip_link]
    if tip.get("type") != "fixed" or tip.get("name") in JOINT_NAMES:
        # No fixed frame before the tip: a fixed tip joint would change the link tree; refuse instead.
        raise ConfigError(f"the controller model's tip link '{chain.tip_link}' is not behind a fixed joint")
    return tip


def write_calibrated_urdf(
    base_text: str, chain: Chain, theta: np.ndarray, note: str, *, compliance: bool
) -> str:
    """URDF text of the calibrated model: the nominal file with every identified origin written in.

    Joint ``i`` gets ``origin_i @ D_i``. ``X`` goes into the first arm joint's origin (left of everything
    after ``base_link``): with ``F`` the fixed transform from ``base_link`` to that joint's parent,
    ``F O0' = X F O0 D0``. ``Y`` goes into the origin of the fixed joint whose child is the tip link.
    With ``compliance``, each joint gets a ``<compliance rad_per_nm="..."/>`` element (URDF parsers,
    pybullet's included, skip elements they do not know; ``kinematics.load_chain`` reads it), and
    ``base_text`` should carry the payload the compliance was identified with, so the controller's
    gravity model is the one of the calibration. Inertias, limits and collision shapes stay the model's.
    """
    root = ET.fromstring(base_text)
    joints = {j.get("name"): j for j in root.findall("joint")}
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}  # type: ignore[union-attr]
    d = theta[JOINTS].reshape(6, 6)
    # F: base_link -> parent of the first arm joint, through the fixed joints before it.
    first = joints[JOINT_NAMES[0]]
    F = np.eye(4)
    link = first.find("parent").get("link")  # type: ignore[union-attr]
    while link != chain.base_link:
        j = by_child[link]
        F = _read_origin(_origin_of(j)) @ F
        link = j.find("parent").get("link")  # type: ignore[union-attr]
    for i, name in enumerate(JOINT_NAMES):
        origin = _origin_of(joints[name])
        T = _read_origin(origin) @ transform(rot_rpy(*d[i, 3:]), d[i, :3])
        if i == 0:
            T = np.linalg.inv(F) @ _six(theta[BASE]) @ F @ T
        _write_origin(origin, T)
        for old in joints[name].findall("compliance"):
            joints[name].remove(old)
        if compliance:
            c = float(theta[COMPLIANCE][i])
            ET.SubElement(joints[name], "compliance", rad_per_nm=f"{c:.17g}")
    tip = _tip_joint(by_child, chain)
    origin = _origin_of(tip)
    _write_origin(origin, _read_origin(origin) @ _six(theta[TOOL]))
    root.insert(0, ET.Comment(f" {note} "))
    return ET.tostring(root, encoding="unicode")


# ------------------------------------------------------------------------ a model's parts made exact
#: The parts of a controller's model (``robot.controller_urdf``, e.g. a calibrated.urdf) that are fitted to
#: the true robot's errors: the joint origins to its kinematic errors, ``<compliance>`` to its joint springs,
#: the payload it was calibrated under to its payload (``igps budget`` removes each with that error).
MODEL_PARTS = ("geometry", "compliance", "payload")


def _origin_values(origin: ET.Element | None) -> tuple[str, str]:
    if origin is None:
        return ("0 0 0", "0 0 0")
    return (origin.get("xyz", "0 0 0"), origin.get("rpy", "0 0 0"))


def model_with_exact_parts(model: Path, nominal: Path, parts: frozenset[str]) -> str | None:
    """URDF text of ``model`` with ``parts`` (``MODEL_PARTS``) made those of ``nominal``; None if unchanged.

    ``geometry``: every joint origin of a joint ``nominal`` has too (the arm's and the tool's) is
    ``nominal``'s; ``compliance``: no ``<compliance>`` element; ``payload``: no payload link. The rest of
    the model (its inertias, limits, shapes) stays as it is.
    """
    from igps_cli.kinematics import read_urdf
    from igps_cli.world import PAYLOAD_ELEMENTS

    root = read_urdf(model)
    changed = False
    if "geometry" in parts:
        theirs = {j.get("name"): j for j in read_urdf(nominal).findall("joint")}
        for joint in root.findall("joint"):
            other = theirs.get(joint.get("name"))
            if other is None or _origin_values(joint.find("origin")) == _origin_values(other.find("origin")):
                continue
            for old in joint.findall("origin"):
                joint.remove(old)
            xyz, rpy = _origin_values(other.find("origin"))
            ET.SubElement(joint, "origin", xyz=xyz, rpy=rpy)
            changed = True
    if "compliance" in parts:
        for joint in root.findall("joint"):
            for old in joint.findall("compliance"):
                joint.remove(old)
                changed = True
    if "payload" in parts:
        for el in [*root.findall("link"), *root.findall("joint")]:
            if el.get("name") in PAYLOAD_ELEMENTS:
                root.remove(el)
                changed = True
    return ET.tostring(root, encoding="unicode") if changed else None
