"""Build a MobileManipulator from a full robot URDF whose wheel joints are named.

The URDF's wheel subtrees (spin joints, steering joints and their links) are read
for their geometry and masses, removed, and re-created as wbc wheel joints with
Campion parameters, so that every robot has the same joint conventions
(:mod:`wbc.model.builder`). The URDF's root link becomes the platform body on a
planar root joint; it must lie on the ground (``base_footprint``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from wbc.exceptions import JointNotFound, ModelDefinitionError
from wbc.model.builder import add_wheels
from wbc.model.platform import Platform
from wbc.model.robot import MobileManipulator
from wbc.model.wheel import (
    CenteredWheel,
    FixedWheel,
    OffCenteredWheel,
    SwedishWheel,
    Wheel,
    WheelKind,
)


@dataclass(frozen=True)
class UrdfWheel:
    """How one wheel of a URDF is typed.

    Attributes:
        kind: ``"fixed"``, ``"centered"``, ``"off_centered"`` or ``"swedish"``.
        spin_joint: Name of the wheel's spin joint in the URDF.
        steering_joint: Name of its steering joint (centred and off-centred).
        roller_angle: Campion γ for a Swedish wheel [rad] (not in URDFs).
        offset: Castor trail d [m]; default: from the URDF geometry.
        radius: Wheel radius [m]; default: height of the spin joint above the root.
        driven: The spin joint has a motor.
        steering_motor: The steering joint has a motor.
        spin_velocity_limit: [rad/s]; default: the URDF joint's velocity limit.
        spin_torque_limit: [N·m]; default: the URDF joint's effort limit.
        steering_velocity_limit: [rad/s]; default: the URDF joint's limit.
        steering_torque_limit: [N·m]; default: the URDF joint's effort limit.
    """

    kind: str
    spin_joint: str
    steering_joint: str | None = None
    roller_angle: float = 0.0
    offset: float | None = None
    radius: float | None = None
    driven: bool = True
    steering_motor: bool = True
    spin_velocity_limit: float | None = None
    spin_torque_limit: float | None = None
    steering_velocity_limit: float | None = None
    steering_torque_limit: float | None = None


def _origin(joint: ET.Element) -> pin.SE3:
    origin = joint.find("origin")
    xyz = np.zeros(3)
    rpy = np.zeros(3)
    if origin is not None:
        xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
        rpy = np.array([float(x) for x in origin.get("rpy", "0 0 0").split()])
    return pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)


class _UrdfTree:
    def __init__(self, root: ET.Element) -> None:
        self.root = root
        self.joints = {j.get("name", ""): j for j in root.findall("joint")}
        self.links = {link.get("name", ""): link for link in root.findall("link")}
        self.parent_joint = {}
        for j in self.joints.values():
            child = j.find("child")
            if child is not None:
                self.parent_joint[child.get("link", "")] = j
        children = set(self.parent_joint)
        roots = [name for name in self.links if name not in children]
        if len(roots) != 1:
            raise ModelDefinitionError(f"URDF must have one root link, got {roots}")
        self.root_link = roots[0]

    def joint(self, name: str) -> ET.Element:
        if name not in self.joints:
            raise JointNotFound(name, self.joints)
        return self.joints[name]

    def placement_in_root(self, joint: ET.Element) -> pin.SE3:
        """Pose of a joint frame in the root link frame."""
        placement = _origin(joint)
        parent = joint.find("parent")
        link = parent.get("link", "") if parent is not None else ""
        while link in self.parent_joint:
            up = self.parent_joint[link]
            placement = _origin(up) * placement
            parent = up.find("parent")
            link = parent.get("link", "") if parent is not None else ""
        return placement

    def subtree_links(self, joint: ET.Element) -> list[str]:
        child = joint.find("child")
        stack = [child.get("link", "")] if child is not None else []
        out = []
        while stack:
            link = stack.pop()
            out.append(link)
            for j in self.joints.values():
                parent = j.find("parent")
                if parent is not None and parent.get("link") == link:
                    c = j.find("child")
                    if c is not None:
                        stack.append(c.get("link", ""))
        return out

    def mass(self, links: Sequence[str]) -> float:
        total = 0.0
        for name in links:
            mass = self.links[name].find("inertial/mass")
            if mass is not None:
                total += float(mass.get("value", "0"))
        return total

    def remove(self, links: Sequence[str]) -> None:
        doomed = set(links)
        for j in list(self.joints.values()):
            child = j.find("child")
            if child is not None and child.get("link") in doomed:
                self.root.remove(j)
                del self.joints[j.get("name", "")]
        for name in doomed:
            self.root.remove(self.links.pop(name))
        self.parent_joint = {
            k: v for k, v in self.parent_joint.items() if k not in doomed
        }

    def limit(self, joint: ET.Element, key: str) -> float | None:
        limit = joint.find("limit")
        if limit is None or limit.get(key) is None:
            return None
        return float(limit.get(key, "0"))


def _wheel_from_urdf(
    tree: _UrdfTree, spec: UrdfWheel, name: str
) -> tuple[Wheel, float]:
    """Campion parameters of one URDF wheel, and its centre height [m]."""
    kind = WheelKind(spec.kind)
    spin = tree.joint(spec.spin_joint)
    spin_pose = tree.placement_in_root(spin)
    axis_el = spin.find("axis")
    axis = np.array(
        [
            float(x)
            for x in (
                axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0"
            ).split()
        ]
    )
    axle = spin_pose.rotation @ axis
    if abs(axle[2]) > 1e-6:
        raise ModelDefinitionError(
            f"wheel joint {spec.spin_joint!r}: axle {axle.round(3)} is not horizontal"
        )
    centre = spin_pose.translation
    radius = spec.radius if spec.radius is not None else float(centre[2])
    if radius <= 0:
        raise ModelDefinitionError(
            f"wheel joint {spec.spin_joint!r}: radius {radius} m <= 0 (is the URDF "
            "root "
            "on the ground? pass radius=...)"
        )
    psi = math.atan2(axle[1], axle[0])
    spin_links = tree.subtree_links(spin)
    limits: dict[str, Any] = {
        "spin_velocity_limit": spec.spin_velocity_limit
        or tree.limit(spin, "velocity")
        or 10.0,
        "spin_torque_limit": spec.spin_torque_limit
        or tree.limit(spin, "effort")
        or 10.0,
    }
    common: dict[str, Any] = dict(
        radius=radius,
        mass=max(tree.mass(spin_links), 1e-3),
        driven=spec.driven,
        spin_joint=name + "_spin",
        **limits,
    )
    height = float(centre[2])
    if kind in (WheelKind.FIXED, WheelKind.SWEDISH):
        x, y = centre[0], centre[1]
        ell, alpha = math.hypot(x, y), math.atan2(y, x)
        if kind is WheelKind.FIXED:
            return FixedWheel(
                name, alpha=alpha, ell=ell, beta=psi - alpha, **common
            ), height
        return SwedishWheel(
            name,
            alpha=alpha,
            ell=ell,
            beta=psi - alpha,
            roller_angle=spec.roller_angle,
            **common,
        ), height
    if spec.steering_joint is None:
        raise ModelDefinitionError(f"{kind.value} wheel {name!r} needs steering_joint")
    steer = tree.joint(spec.steering_joint)
    steer_pose = tree.placement_in_root(steer)
    a_xy = steer_pose.translation[:2]
    ell, alpha = float(np.hypot(*a_xy)), float(math.atan2(a_xy[1], a_xy[0]))
    steer_links = tree.subtree_links(steer)
    steering: dict[str, Any] = dict(
        steering_motor=spec.steering_motor,
        steering_velocity_limit=spec.steering_velocity_limit
        or tree.limit(steer, "velocity")
        or 5.0,
        steering_torque_limit=spec.steering_torque_limit
        or tree.limit(steer, "effort")
        or 20.0,
        steering_mass=max(tree.mass(steer_links) - tree.mass(spin_links), 0.05),
        steering_joint=name + "_steering",
    )
    if kind is WheelKind.CENTERED:
        return CenteredWheel(
            name, alpha=alpha, ell=ell, beta=psi - alpha, **common, **steering
        ), height
    trail = centre[:2] - a_xy
    d = spec.offset if spec.offset is not None else float(np.linalg.norm(trail))
    if np.linalg.norm(trail) > 1e-6:  # the centre sits at A + d (sin psi, -cos psi)
        psi = math.atan2(trail[0], -trail[1])
    return OffCenteredWheel(
        name, alpha=alpha, ell=ell, beta=psi - alpha, d=d, **common, **steering
    ), height


def load_urdf_robot(
    urdf_path: str | Path,
    wheels: dict[str, UrdfWheel],
    package_dirs: Sequence[str] = (),
    locked_joints: Sequence[str] = (),
    name: str = "robot",
    arm_velocity_limit: np.ndarray | None = None,
    arm_torque_limit: np.ndarray | None = None,
) -> MobileManipulator:
    """Load a wheeled robot from its URDF.

    Args:
        urdf_path: The URDF file.
        wheels: Wheel name → how it is typed in the URDF.
        package_dirs: Where ``package://`` mesh paths resolve.
        locked_joints: Joints held at their neutral position (heads, hands).
        name: Robot name.
        arm_velocity_limit: Overrides the URDF's arm velocity limits.
        arm_torque_limit: Overrides the URDF's arm effort limits.

    Raises:
        JointNotFound: for an unknown wheel or locked joint.
        UnsupportedWheelSet: if the wheels match no feasible platform type.
    """
    root = ET.parse(str(urdf_path)).getroot()
    tree = _UrdfTree(root)
    built: list[Wheel] = []
    heights: dict[str, float] = {}
    doomed: list[str] = []
    for wheel_name, spec in wheels.items():
        wheel, height = _wheel_from_urdf(tree, spec, wheel_name)
        built.append(wheel)
        heights[wheel_name] = height
        top = (
            tree.joint(spec.steering_joint)
            if spec.steering_joint
            else tree.joint(spec.spin_joint)
        )
        doomed.extend(tree.subtree_links(top))
    root_link = tree.root_link
    root_mass = max(tree.mass([root_link]), 1.0)
    tree.remove(doomed)
    xml = ET.tostring(root, encoding="unicode")
    model = pin.buildModelFromXML(xml, pin.JointModelPlanar())
    visual = pin.buildGeomFromUrdfString(
        model, xml, pin.GeometryType.VISUAL, package_dirs=list(package_dirs)
    )
    if locked_joints:
        names = list(model.names)
        ids = []
        for joint in locked_joints:
            if joint not in names:
                raise JointNotFound(joint, names[1:])
            ids.append(model.getJointId(joint))
        q_ref = pin.neutral(model)
        model, (visual,) = pin.buildReducedModel(model, [visual], ids, q_ref)
    platform = Platform(built, mass=root_mass, name=root_link)
    add_wheels(model, platform, visual, heights)
    return MobileManipulator(
        model,
        platform,
        visual_model=visual,
        name=name,
        platform_frame=root_link,
        arm_velocity_limit=arm_velocity_limit,
        arm_torque_limit=arm_torque_limit,
    )
