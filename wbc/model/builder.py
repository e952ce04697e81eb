r"""Build the one pinocchio model of a wheeled mobile manipulator.

The model holds a planar root joint for the platform (``root_joint``; its
velocity is :math:`(v_x, v_y, \\omega)` in the platform frame), the platform
body, a spin joint for every wheel and a steering joint for every orientable
wheel, each carrying its inertia, and the arm(s) mounted on the platform body.

The platform frame has its origin on the ground, x forward, z up; wheel centres
sit at height ``radius`` above it.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from wbc.model.platform import Platform
from wbc.model.wheel import WheelKind

ROOT_JOINT = "root_joint"
_WHEEL_COLOR = np.array([0.15, 0.15, 0.15, 1.0])
_BODY_COLOR = np.array([0.55, 0.6, 0.65, 1.0])


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def build_platform_model(
    platform: Platform, body_size: tuple[float, float, float] | None = None
) -> tuple[pin.Model, pin.GeometryModel]:
    """A pinocchio model of the bare platform body on a planar root joint.

    Args:
        platform: The platform (its body mass, com and inertia are used).
        body_size: Box size for the visual [m]; defaults to the wheel footprint.

    Returns:
        ``(model, visual_model)`` with the body frame named ``platform.name``.
    """
    import coal

    model = pin.Model()
    model.name = platform.name
    root = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), ROOT_JOINT)
    inertia = pin.Inertia(platform.mass, platform.com, platform.inertia)
    model.appendBodyToJoint(root, inertia, pin.SE3.Identity())
    frame = model.addBodyFrame(platform.name, root, pin.SE3.Identity(), 0)
    visual = pin.GeometryModel()
    if body_size is None:
        centres = np.array([w.centre for w in platform.wheels])
        extent = np.max(np.abs(centres), axis=0) * 2.0 + 0.1
        body_size = (float(extent[0]), float(extent[1]), 0.2)
    radius = max(w.radius for w in platform.wheels)
    placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, radius + body_size[2] / 2]))
    box = pin.GeometryObject(
        f"{platform.name}_body", root, frame, placement, coal.Box(*body_size)
    )
    box.meshColor = _BODY_COLOR
    visual.addGeometryObject(box)
    return model, visual


def add_wheels(
    model: pin.Model,
    platform: Platform,
    visual_model: pin.GeometryModel | None = None,
    heights: dict[str, float] | None = None,
) -> None:
    r"""Add a spin joint per wheel and a steering joint per orientable wheel.

    Spin joints are unbounded revolute joints about their local x axis, the
    axle :math:`(\cos\psi, \sin\psi, 0)` in the platform frame. A steering joint
    rotates about z; its angle is :math:`\beta - \beta_0` (0 at the wheel's
    neutral orientation). Castor steering joints are unbounded.

    Args:
        model: A model whose joint 1 is the planar root joint (modified in place).
        platform: The wheels to add.
        visual_model: If given, a cylinder is added per wheel.
        heights: Height of the wheel centre (steering axis point) above the
            ground per wheel name [m]; defaults to the wheel radius.
    """
    import coal

    heights = heights or {}
    root = model.getJointId(ROOT_JOINT)
    for wheel in platform.wheels:
        z = heights.get(wheel.name, wheel.radius)
        x, y = wheel.centre
        origin = np.array([x, y, z])
        if wheel.steered:
            steer_joint_model = (
                pin.JointModelRUBZ()
                if wheel.kind is WheelKind.OFF_CENTERED
                else pin.JointModelRZ()
            )
            steer_placement = pin.SE3(_rot_z(wheel.alpha + wheel.beta), origin)
            steer_id = model.addJoint(
                root,
                steer_joint_model,
                steer_placement,
                wheel.steering_joint,  # type: ignore[attr-defined]
                np.array([1e3]),
                np.array([1e3]),
                np.array([-1e3] * steer_joint_model.nq)
                if steer_joint_model.nq == 1
                else -np.ones(2) * 1.01,
                np.array([1e3] * steer_joint_model.nq)
                if steer_joint_model.nq == 1
                else np.ones(2) * 1.01,
            )
            m_s = getattr(wheel, "steering_mass", 0.5)
            r_s = 0.3 * wheel.radius
            model.appendBodyToJoint(
                steer_id,
                pin.Inertia(m_s, np.zeros(3), np.diag([m_s * r_s**2 / 2] * 3)),
                pin.SE3.Identity(),
            )
            model.addBodyFrame(f"{wheel.name}_fork", steer_id, pin.SE3.Identity(), 0)
            parent = steer_id
            spin_placement = pin.SE3(np.eye(3), np.array([0.0, -wheel.offset, 0.0]))
        else:
            parent = root
            spin_placement = pin.SE3(_rot_z(wheel.alpha + wheel.beta), origin)
        spin_id = model.addJoint(
            parent,
            pin.JointModelRUBX(),
            spin_placement,
            wheel.spin_joint,
            np.array([1e3]),
            np.array([1e3]),
            -np.ones(2) * 1.01,
            np.ones(2) * 1.01,
        )
        model.appendBodyToJoint(
            spin_id,
            pin.Inertia(wheel.mass, np.zeros(3), np.diag(wheel.spin_inertia_diagonal)),
            pin.SE3.Identity(),
        )
        frame = model.addBodyFrame(
            f"{wheel.name}_wheel", spin_id, pin.SE3.Identity(), 0
        )
        if visual_model is not None:
            cylinder = pin.GeometryObject(
                f"{wheel.name}_wheel_visual",
                spin_id,
                frame,
                pin.SE3(pin.utils.rotate("y", math.pi / 2), np.zeros(3)),
                coal.Cylinder(wheel.radius, wheel.width),
            )
            cylinder.meshColor = _WHEEL_COLOR
            visual_model.addGeometryObject(cylinder)
