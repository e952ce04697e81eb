"""Controllers: closed form (paper eq. 18, 26, §IV.B), weighted QP, hierarchical QP.

All share one call shape,
``compute_command(state, tasks, constraints, dt) -> (Command, Status)``, and
never raise in the loop.
"""

from wbc.controllers.closed_form import ClosedFormController, redundancy_scaling
from wbc.controllers.command import LEVELS, Command, Level, Status
from wbc.controllers.controller import Controller
from wbc.controllers.hierarchical_qp import HierarchicalQPController
from wbc.controllers.qp_backend import QPBackend, available_solvers
from wbc.controllers.safe_command import safe_command
from wbc.controllers.weighted_qp import WeightedQPController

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
