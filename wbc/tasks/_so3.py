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
"""

from __future__ import annotations

import numpy as np

_SMALL = 1e-2  # [rad] below this angle c(theta) uses its Taylor series


def skew(w: np.ndarray) -> np.ndarray:
    """The cross-product matrix [w]x, shape (3, 3)."""
    return np.array(
        [
            [0.0 * w[0], -w[2], w[1]],
            [w[2], 0.0 * w[0], -w[0]],
            [-w[1], w[0], 0.0 * w[0]],
        ]
    )


def _c_coefficient(phi: np.ndarray) -> complex | float:
    theta2 = phi @ phi  # complex-analytic: no conjugate
    theta = np.sqrt(theta2 + 0j) if np.iscomplexobj(phi) else np.sqrt(theta2)
    if abs(theta) < _SMALL:
        return 1.0 / 12.0 + theta2 * (
            1.0 / 720.0 + theta2 * (1.0 / 30240.0 + theta2 / 1209600.0)
        )
    return 1.0 / theta2 - (1.0 + np.cos(theta)) / (2.0 * theta * np.sin(theta))


def right_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    r""":math:`J_r^{-1}(\varphi)`, shape (3, 3) (= ``pin.Jlog3(exp(phi))``)."""
    K = skew(phi)
    return np.eye(3) + 0.5 * K + _c_coefficient(phi) * (K @ K)


def left_jacobian_inverse(phi: np.ndarray) -> np.ndarray:
    r""":math:`J_l^{-1}(\varphi) = J_r^{-1}(-\varphi)`, shape (3, 3)."""
    return right_jacobian_inverse(-phi)


_STEP = 1e-30


def jacobian_rate(phi: np.ndarray, phi_dot: np.ndarray, left: bool) -> np.ndarray:
    r"""Time derivative of :math:`J_{l/r}^{-1}(\varphi)` along :math:`\dot\varphi`.

    Exact to rounding by a complex step.
    """
    fun = left_jacobian_inverse if left else right_jacobian_inverse
    return fun(phi + 1j * _STEP * phi_dot).imag / _STEP
