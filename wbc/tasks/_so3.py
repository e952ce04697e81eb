r"""Small SO(3) helpers that also accept complex input (for complex-step derivatives).

:math:`\log` of a rotation :math:`E = \exp([\varphi]_\times)` moves as

.. math::

    \frac{d}{dt}\log(E\,\exp([\omega]_\times dt)) = J_r^{-1}(\varphi)\,\omega,\qquad
    \frac{d}{dt}\log(\exp([\omega]_\times dt)\,E) = J_l^{-1}(\varphi)\,\omega,

with :math:`J_r^{-1}(\varphi) = I + \tfrac12[\varphi]_\times
+ c(\theta)[\varphi]_\times^2`,
:math:`c(\theta) = 1/\theta^2 - (1+\cos\theta)/(2\theta\sin\theta)` and
:math:`J_l^{-1}(\varphi) = J_r^{-1}(-\varphi) = J_r^{-1}(\varphi)^T`.
``right_jacobian_inverse`` equals ``pinocchio.Jlog3``.

The 3×3 matrices are written out entry by entry on Python scalars
(:math:`[\varphi]_\times^2 = \varphi\varphi^T - \theta^2 I`): numpy's
per-call overhead dominates on arrays this small.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

_SMALL = 1e-2  # [rad] below this angle c(theta) uses its Taylor series


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix [w]x, shape (3, 3)."""
    x, y, z = w.tolist()
    zero = 0.0 * x
    return np.array([[zero, -z, y], [z, zero, -x], [-y, x, zero]])


def _c_coefficient(theta2: complex | float) -> complex | float:
    """c(θ) from θ² (complex-analytic: no conjugate)."""
    if abs(theta2) < _SMALL * _SMALL:
        return 1.0 / 12.0 + theta2 * (
            1.0 / 720.0 + theta2 * (1.0 / 30240.0 + theta2 / 1209600.0)
        )
    if isinstance(theta2, complex):
        theta: complex | float = cmath.sqrt(theta2)
        return 1.0 / theta2 - (1.0 + cmath.cos(theta)) / (
            2.0 * theta * cmath.sin(theta)
        )
    theta = math.sqrt(theta2)
    return 1.0 / theta2 - (1.0 + math.cos(theta)) / (2.0 * theta * math.sin(theta))


def _right_jacobian_inverse(x: complex, y: complex, z: complex) -> np.ndarray:
    r""":math:`(1 - c\theta^2)I + \tfrac12[\varphi]_\times + c\,\varphi\varphi^T`."""
    theta2 = x * x + y * y + z * z
    c = _c_coefficient(theta2)
    d = 1.0 - c * theta2
    cx, cy, cz = c * x, c * y, c * z
    hx, hy, hz = 0.5 * x, 0.5 * y, 0.5 * z
    return np.array(
        [
            [d + cx * x, cx * y - hz, cx * z + hy],
            [cx * y + hz, d + cy * y, cy * z - hx],
            [cx * z - hy, cy * z + hx, d + cz * z],
        ]
    )


def right_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    r""":math:`J_r^{-1}(\varphi)`, shape (3, 3) (= ``pin.Jlog3(exp(phi))``)."""
    x, y, z = phi.tolist()
    return _right_jacobian_inverse(x, y, z)


def left_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    r""":math:`J_l^{-1}(\varphi) = J_r^{-1}(-\varphi)`, shape (3, 3)."""
    x, y, z = phi.tolist()
    return _right_jacobian_inverse(-x, -y, -z)


_STEP = 1e-30


def jacobian_rate(phi: np.ndarray, phi_dot: np.ndarray, left: bool) -> np.ndarray:
    r"""Time derivative of :math:`J_{l/r}^{-1}(\varphi)` along :math:`\dot\varphi`.

    Exact to rounding by a complex step.
    """
    fun = left_jacobian_inverse if left else right_jacobian_inverse
    return fun(phi + 1j * _STEP * phi_dot).imag / _STEP
