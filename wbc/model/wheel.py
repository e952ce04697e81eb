r"""Wheels in Campion's notation (paper §II, eq. 1–2; Campion et al. 1996).

Every wheel is described in the platform frame :math:`R_p` (origin on the
ground, x forward, z up) by:

- ``alpha`` [rad] and ``ell`` [m]: polar coordinates of the wheel centre (fixed,
  centred and Swedish wheels) or of the steering axis (off-centred wheel);
- ``beta`` [rad]: orientation of the wheel's axle, :math:`\psi = \alpha + \beta`
  being the axle's angle to the platform x axis. For a steered wheel this is the
  *neutral* orientation, reached when the steering joint reads 0;
- ``radius`` :math:`r` [m], castor offset (trail) ``offset`` :math:`d` [m] and
  roller angle ``gamma`` :math:`\gamma` [rad].

Spin sign: a positive spin rate :math:`\dot\varphi` rolls the wheel centre
along its *forward* direction :math:`f = (\sin\psi, -\cos\psi)` (the right-hand
rule about the axle :math:`(\cos\psi, \sin\psi)`): a wheel with
:math:`\psi = \pi/2` (axle along +y) rolls along +x.

The two rolling-without-slipping rows, in the platform frame, with
:math:`v_p = R(\theta)^T \dot\xi_p = (v_x, v_y, \omega)`:

.. math::

    [-\sin(\psi+\gamma),\ \cos(\psi+\gamma),\ \ell\cos(\beta+\gamma)]\, v_p
        + r\cos\gamma\,\dot\varphi = 0                      \quad (1)

    [\cos\psi,\ \sin\psi,\ d + \ell\sin\beta]\, v_p + d\,\dot\beta = 0   \quad (2)

Row (2) is absent for Swedish wheels; :math:`d = 0` for fixed and centred
wheels, :math:`\gamma = 0` for all but Swedish wheels.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from wbc._validation import as_positive
from wbc.exceptions import ModelDefinitionError


class WheelKind(enum.Enum):
    """Campion's four wheel types."""

    FIXED = "fixed"
    CENTERED = "centered"
    OFF_CENTERED = "off_centered"
    SWEDISH = "swedish"


@dataclass(frozen=True)
class Wheel:
    """A wheel with its Campion parameters, inertia and motors.

    Attributes:
        name: Unique name; joints are called ``{name}_spin`` (and
            ``{name}_steering``) unless a URDF names them.
        alpha: Angle of the wheel centre (or steering axis) in the platform
            frame [rad].
        ell: Distance of the wheel centre (or steering axis) from the platform
            origin [m].
        beta: Axle orientation relative to the radius, neutral value for steered
            wheels [rad].
        radius: Wheel radius [m].
        mass: Wheel mass [kg] (a solid disc of ``width`` for its inertia).
        width: Wheel width [m], for the inertia only.
        driven: True if a motor drives the spin joint.
        spin_velocity_limit: Spin motor rated speed [rad/s].
        spin_torque_limit: Spin motor rated torque [N·m].
        spin_joint: Name of the spin joint in the pinocchio model.
    """

    name: str
    alpha: float = 0.0
    ell: float = 0.0
    beta: float = 0.0
    radius: float = 0.1
    mass: float = 1.0
    width: float = 0.04
    driven: bool = True
    spin_velocity_limit: float = 10.0
    spin_torque_limit: float = 10.0
    spin_joint: str = ""

    kind: WheelKind = field(init=False, default=WheelKind.FIXED)
    offset: float = field(init=False, default=0.0)
    gamma: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        if not self.name:
            raise ModelDefinitionError("a wheel needs a non-empty name")
        for attr in ("alpha", "ell", "beta"):
            value = getattr(self, attr)
            if not math.isfinite(value):
                raise ModelDefinitionError(
                    f"wheel {self.name!r}: {attr} must be finite, got {value}"
                )
        if self.ell < 0.0:
            raise ModelDefinitionError(
                f"wheel {self.name!r}: ell is a distance [m] >= 0, got {self.ell}"
            )
        for attr in ("radius", "mass", "width", "spin_velocity_limit"):
            as_positive(
                getattr(self, attr),
                f"wheel {self.name!r}: {attr}",
                ModelDefinitionError,
            )
        as_positive(
            self.spin_torque_limit,
            f"wheel {self.name!r}: spin_torque_limit",
            ModelDefinitionError,
        )
        if not self.spin_joint:
            object.__setattr__(self, "spin_joint", f"{self.name}_spin")

    @property
    def steered(self) -> bool:
        """True for centred and off-centred wheels, which have a steering joint."""
        return False

    @property
    def spin_inertia_diagonal(self) -> tuple[float, float, float]:
        """Principal inertia of the wheel as a solid disc, axle first [kg·m²]."""
        r, w, m = self.radius, self.width, self.mass
        return (
            0.5 * m * r * r,
            m * (3 * r * r + w * w) / 12,
            m * (3 * r * r + w * w) / 12,
        )

    @property
    def centre(self) -> tuple[float, float]:
        """Wheel centre (steering axis for off-centred wheels) in R_p [m]."""
        return (self.ell * math.cos(self.alpha), self.ell * math.sin(self.alpha))


@dataclass(frozen=True)
class FixedWheel(Wheel):
    """A conventional wheel whose axle is fixed to the platform."""

    kind: WheelKind = field(init=False, default=WheelKind.FIXED)


@dataclass(frozen=True)
class _SteeredWheel(Wheel):
    """A wheel with a steering joint about the vertical axis.

    Attributes:
        steering_motor: True if a motor drives the steering joint.
        steering_velocity_limit: Steering motor rated speed [rad/s].
        steering_torque_limit: Steering motor rated torque [N·m].
        steering_mass: Mass of the fork turning with the steering joint [kg].
        steering_joint: Name of the steering joint in the pinocchio model.
    """

    steering_motor: bool = True
    steering_velocity_limit: float = 5.0
    steering_torque_limit: float = 20.0
    steering_mass: float = 0.5
    steering_joint: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        for attr in (
            "steering_velocity_limit",
            "steering_torque_limit",
            "steering_mass",
        ):
            as_positive(
                getattr(self, attr),
                f"wheel {self.name!r}: {attr}",
                ModelDefinitionError,
            )
        if not self.steering_joint:
            object.__setattr__(self, "steering_joint", f"{self.name}_steering")

    @property
    def steered(self) -> bool:
        """True: the wheel has a steering joint."""
        return True


@dataclass(frozen=True)
class CenteredWheel(_SteeredWheel):
    """An orientable wheel whose steering axis passes through its centre.

    Each centred wheel is steered independently and adds one steering command
    to :math:`u_{st}` (so a platform has at most two of them).
    """

    kind: WheelKind = field(init=False, default=WheelKind.CENTERED)


@dataclass(frozen=True)
class OffCenteredWheel(_SteeredWheel):
    r"""A castor: the wheel centre trails the steering axis by ``d`` [m].

    The wheel centre sits at :math:`A + d\,(\sin\psi, -\cos\psi)`, behind the
    steering axis point :math:`A` along the wheel's backward direction.
    Castors are usually passive (``steering_motor=False``, ``driven=False``);
    PR2's powered castors drive both.
    """

    d: float = 0.05
    kind: WheelKind = field(init=False, default=WheelKind.OFF_CENTERED)

    def __post_init__(self) -> None:
        super().__post_init__()
        as_positive(
            self.d,
            f"off-centred wheel {self.name!r}: offset d [m]",
            ModelDefinitionError,
        )
        object.__setattr__(self, "offset", float(self.d))


@dataclass(frozen=True)
class SwedishWheel(Wheel):
    r"""A wheel with free rollers on its rim (omni or mecanum wheel).

    ``gamma`` is Campion's roller angle: the contact point slides freely along
    :math:`(\cos(\psi+\gamma), \sin(\psi+\gamma))`; :math:`\gamma = 0` is an omni
    wheel (free along the axle), :math:`\pm\pi/4` a mecanum wheel. The roller
    inertia is neglected.
    """

    roller_angle: float = math.pi / 4
    kind: WheelKind = field(init=False, default=WheelKind.SWEDISH)

    def __post_init__(self) -> None:
        super().__post_init__()
        if (
            not math.isfinite(self.roller_angle)
            or abs(math.cos(self.roller_angle)) < 1e-6
        ):
            raise ModelDefinitionError(
                f"Swedish wheel {self.name!r}: roller angle gamma={self.roller_angle} "
                "rad makes cos(gamma) = 0, so the spin cannot move the platform; "
                "use |gamma| < pi/2"
            )
        object.__setattr__(self, "gamma", float(self.roller_angle))
