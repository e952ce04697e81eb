"""Controllers: closed form (paper eq. 18, 26, §IV.B), weighted QP, hierarchical QP.

All share one call shape,
``compute_command(state, tasks, constraints, dt) -> (Command, Status)``, and
never raise in the loop.
"""

# the kernels the tasks, limits and reduced dynamics import lazily are
# compiled, or loaded from numba's cache, here with the controllers' own, so
# that no tick compiles (on a fresh install the first import takes ~35 s)
from wbc.constraints import _bounds_kernel, _motor_velocity_kernel  # noqa: F401
from wbc.controllers import _actuation_kernel  # noqa: F401 (steered bases)
from wbc.controllers.closed_form import ClosedFormController, redundancy_scaling
from wbc.controllers.command import LEVELS, Command, Level, Status
from wbc.controllers.controller import Controller
from wbc.controllers.hierarchical_qp import HierarchicalQPController
from wbc.controllers.qp_backend import QPBackend, available_solvers
from wbc.controllers.safe_command import safe_command
from wbc.controllers.weighted_qp import WeightedQPController
from wbc.model import _dynamics_kernel  # noqa: F401
from wbc.tasks import _rows_kernel  # noqa: F401

__all__ = [
    "LEVELS",
    "ClosedFormController",
    "Command",
    "Controller",
    "HierarchicalQPController",
    "Level",
    "QPBackend",
    "Status",
    "WeightedQPController",
    "available_solvers",
    "redundancy_scaling",
    "safe_command",
]
