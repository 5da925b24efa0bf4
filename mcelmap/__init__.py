"""mcelmap: Multi-Coordinate Elastic Maps for robot learning from demonstration.

>>> from mcelmap import MCElmap, Constraint
>>> model = MCElmap(n_nodes=100).fit(demos)  # weighting="validated"
>>> path = model.reproduce([Constraint(0, start), Constraint(-1, goal)])
"""

from mcelmap.constraints import BallConstraint, BoxConstraint, Constraint, WorkspaceBounds
from mcelmap.elastic_map import WEIGHTINGS, IterationRecord, MCElmap
from mcelmap.energies import Energies
from mcelmap.errors import (
    ConfigurationError,
    ConstraintError,
    ConvergenceWarning,
    DemonstrationError,
    InfeasibleConstraintsError,
    MCElmapError,
    NotFittedError,
    SingularSystemError,
)
from mcelmap.operators import edge_matrix, laplacian_matrix, rib_matrix, tangent_matrix
from mcelmap.validation import SingleDemonstrationWarning

__all__ = [
    "WEIGHTINGS",
    "BallConstraint",
    "BoxConstraint",
    "ConfigurationError",
    "Constraint",
    "ConstraintError",
    "ConvergenceWarning",
    "DemonstrationError",
    "Energies",
    "InfeasibleConstraintsError",
    "IterationRecord",
    "MCElmap",
    "MCElmapError",
    "NotFittedError",
    "SingleDemonstrationWarning",
    "SingularSystemError",
    "WorkspaceBounds",
    "edge_matrix",
    "laplacian_matrix",
    "rib_matrix",
    "tangent_matrix",
]
__version__ = "0.1.0"
