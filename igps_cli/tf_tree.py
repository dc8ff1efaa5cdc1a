"""The log's tf tree: frame names, and the arm's link transforms for ``/tf_static`` and ``/tf``.

One tree under one root, ``world``, so a viewer can place everything the log holds from the log alone::

    world ─┬─ base_link ─ base_link_inertia ─ shoulder_link ─ ... ─ wrist_3_link ─ flange ─ tool0
           │      └─ base
           └─ igps ─ igps_tool0

The arm's frames are the links of its URDF under the URDF's own names, so Foxglove's 3D panel draws the
URDF in ``/robot_description`` on them. ``world`` is where the true robot stands (its ``base_link`` is the
identity away); ``igps`` is the sensor's frame and ``igps_tool0`` the tool pose of each iGPS reading in it.
This module has no PyBullet in it: which URDF the tree is built from, and which joints move, is the
world's business (:func:`igps_cli.world.true_link_tree`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from igps_cli.kinematics import quat_from_matrix, rot_rpy, transform

#: the tree's root: the true robot's base_link stands at its origin
WORLD_FRAME = "world"
#: the frame every base-frame pose of the log is expressed in: the URDF's base_link, the root link of the
#: chain the controller's FK starts from (the URDF's own ``base`` is base_link turned by pi about z)
BASE_FRAME = "base_link"
#: the tool pose an iGPS reading measured, as a frame under the sensor's own frame
MEASURED_TOOL_FRAME = "igps_tool0"

#: (parent frame, child frame, translation (3,), rotation quaternion x, y, z, w): what ``Recorder.tf`` takes
Transform = tuple[str, str, np.ndarray, tuple[float, float, float, float]]


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint as the tree needs it: which links it joins, its origin and its axis."""

    name: str
    parent: str
    child: str
    #: 4x4, the child's frame in the parent's at zero joint angle
    origin: np.ndarray
    #: (3,) unit axis in the joint frame
    axis: np.ndarray


def urdf_joints(root: ET.Element) -> list[UrdfJoint]:
    """The joints of a parsed URDF, in file order."""
    out = []
    for j in root.findall("joint"):
        origin, axis = j.find("origin"), _numbers(j.find("axis"), "xyz", "1 0 0")
        xyz, rpy = _numbers(origin, "xyz", "0 0 0"), _numbers(origin, "rpy", "0 0 0")
        out.append(
            UrdfJoint(
                name=j.get("name", ""),
                parent=j.find("parent").get("link"),  # type: ignore[union-attr]
                child=j.find("child").get("link"),  # type: ignore[union-attr]
                origin=transform(rot_rpy(*rpy), xyz),
                axis=axis / np.linalg.norm(axis),
            )
        )
    return out


def _numbers(el: ET.Element | None, attr: str, default: str) -> np.ndarray:
    """An element's numbers attribute (``xyz``, ``rpy``), the URDF's default when either is absent."""
    return np.array([float(v) for v in (el.get(attr, default) if el is not None else default).split()])


@dataclass(frozen=True)
class _Moving:
    """A driven joint, pre-digested: the origin's translation and quaternion, the axis as Python floats."""

    parent: str
    child: str
    translation: np.ndarray
    quat: tuple[float, float, float, float]
    axis: tuple[float, float, float]


class LinkTree:
    """A robot's link frames as tf transforms: the constant ones once, the driven joints' per angle.

    Each URDF joint is one edge, parent link to child link. A driven joint's transform is its origin
    followed by the rotation about its axis by the joint's angle; every other joint (fixed, or not driven)
    stands at its origin. The root link hangs under ``world`` with the identity (unless it is ``world``).

    Args:
        joints: the URDF's joints the tree holds.
        driven: names of the joints whose angles :meth:`moving` takes, in that order.
    """

    def __init__(self, joints: Sequence[UrdfJoint], driven: Sequence[str]) -> None:
        by_name = {j.name: j for j in joints}
        missing = [n for n in driven if n not in by_name]
        if missing:
            raise ValueError(f"driven joints {missing} are not among the tree's joints")
        children = {j.child for j in joints}
        roots = sorted({j.parent for j in joints} - children)
        if len(roots) != 1:
            raise ValueError(f"a link tree has one root link, these joints have {roots}")
        #: the link every other link hangs from (the URDF's root: base_link for a UR arm)
        self.root_link = roots[0]
        static: list[Transform] = []
        if self.root_link != WORLD_FRAME:
            static.append((WORLD_FRAME, self.root_link, _frozen(np.zeros(3)), (0.0, 0.0, 0.0, 1.0)))
        for j in joints:
            if j.name not in driven:
                static.append((j.parent, j.child, _frozen(j.origin[:3, 3]), _quat(j.origin[:3, :3])))
        #: the transforms that never change (world -> root, fixed joints), for ``/tf_static``
        self.static: tuple[Transform, ...] = tuple(static)
        self._moving = tuple(
            _Moving(
                parent=by_name[n].parent,
                child=by_name[n].child,
                translation=_frozen(by_name[n].origin[:3, 3]),
                quat=_quat(by_name[n].origin[:3, :3]),
                axis=tuple(by_name[n].axis.tolist()),  # type: ignore[arg-type]
            )
            for n in driven
        )

    def moving(self, q: np.ndarray) -> list[Transform]:
        """The driven joints' transforms at angles ``q`` (rad, one per driven joint), for ``/tf``.

        Pure Python floats, as the log's other per-tick arithmetic: a revolute joint only turns its frame
        about the axis, so the translation is the origin's (the same read-only array every call) and the
        rotation the origin's quaternion times the axis-angle one, a Hamilton product of sixteen
        multiplications.
        """
        out: list[Transform] = []
        sin, cos = math.sin, math.cos
        for m, angle in zip(self._moving, q.tolist(), strict=True):
            s, w2 = sin(0.5 * angle), cos(0.5 * angle)
            x2, y2, z2 = m.axis[0] * s, m.axis[1] * s, m.axis[2] * s
            x1, y1, z1, w1 = m.quat
            rotation = (
                w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            )
            out.append((m.parent, m.child, m.translation, rotation))
        return out


def _frozen(v: np.ndarray) -> np.ndarray:
    """A read-only copy: the tree hands the same translations out every tick, so no caller may change them."""
    out = np.array(v, dtype=float)
    out.flags.writeable = False
    return out


def _quat(R: np.ndarray) -> tuple[float, float, float, float]:
    return tuple(quat_from_matrix(R).tolist())  # type: ignore[return-value]
