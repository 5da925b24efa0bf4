"""Constraints on the nodes of a map.

* :class:`Constraint` pins one node (or a subset of its dimensions) to a point. These are the
  paper's initial, final and via-point constraints; they are held exactly, by eliminating the
  pinned coordinates from the problem.
* :class:`BallConstraint` and :class:`BoxConstraint` keep one node within a radius or a box of a
  point (tolerance constraints, beyond the paper), and :class:`WorkspaceBounds` keeps every
  node within axis-aligned bounds. Any of these makes the M-step a convex conic problem, solved
  with clarabel.

Node indices may be negative and then count from the end, as in numpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mcelmap.demonstrations import MAX_ABS_COORDINATE, real_array
from mcelmap.errors import ConstraintError, InfeasibleConstraintsError


@dataclass(frozen=True)
class Constraint:
    """Pin node ``index`` to ``point``.

    Parameters
    ----------
    index:
        Node index; negative counts from the end (``-1`` is the last node).
    point:
        (d,) the node's position, or (len(dims),) when ``dims`` is given.
    dims:
        Dimensions to pin (e.g. ``(2,)`` to fix only the height); all when ``None``.
    """

    index: int
    point: ArrayLike
    dims: Sequence[int] | None = None


@dataclass(frozen=True)
class BallConstraint:
    """Keep node ``index`` within Euclidean distance ``radius`` of ``center`` (d,)."""

    index: int
    center: ArrayLike
    radius: float


@dataclass(frozen=True)
class BoxConstraint:
    """Keep node ``index`` within ``center`` +- ``half_width`` (scalar or (d,)) per dimension."""

    index: int
    center: ArrayLike
    half_width: ArrayLike


@dataclass(frozen=True)
class WorkspaceBounds:
    """Keep every node within ``lower`` <= y <= ``upper`` ((d,) each; +-inf for no bound)."""

    lower: ArrayLike
    upper: ArrayLike


AnyConstraint = Constraint | BallConstraint | BoxConstraint | WorkspaceBounds


@dataclass
class ConstraintSet:
    """Constraints resolved against a map of ``n_nodes`` nodes in ``n_dims`` dimensions.

    Attributes
    ----------
    pinned:
        (M, d) bool, True where a coordinate is pinned.
    values:
        (M, d) pinned values (0 where not pinned).
    lower, upper:
        (M, d) box bounds from box constraints and workspace bounds (+-inf where none).
    balls:
        (node index, (d,) centre, radius) of each ball constraint.
    """

    n_nodes: int
    n_dims: int
    pinned: np.ndarray
    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    balls: list[tuple[int, np.ndarray, float]] = field(default_factory=list)

    @property
    def has_inequalities(self) -> bool:
        """True when the M-step needs the conic solver."""
        return bool(self.balls) or bool(
            np.isfinite(self.lower).any() | np.isfinite(self.upper).any()
        )

    def apply(self, nodes: np.ndarray) -> np.ndarray:
        """A copy of ``nodes`` (M, d) with the pinned coordinates set to their values."""
        return np.where(self.pinned, self.values, nodes)


def _vector(value: ArrayLike, size: int, what: str) -> np.ndarray:
    arr = real_array(value, what, ConstraintError).reshape(-1)
    if arr.size == 1 and size > 1:
        arr = np.repeat(arr, size)
    if arr.size != size:
        raise ConstraintError(f"{what} has {arr.size} values, expected {size}")
    return arr


def _node(index: int, n_nodes: int, what: str) -> int:
    if not isinstance(index, int | np.integer) or isinstance(index, bool):
        raise ConstraintError(f"{what}: node index must be an integer, got {index!r}")
    if not -n_nodes <= index < n_nodes:
        raise ConstraintError(
            f"{what}: node index {index} is out of range for a map of {n_nodes} nodes "
            f"(valid: {-n_nodes}..{n_nodes - 1})"
        )
    return int(index) % n_nodes


def _dims(dims: object, n_dims: int, what: str) -> np.ndarray:
    """``dims`` as distinct indices 0..n_dims-1 (negative ones count from the end)."""
    arr = np.asarray(dims) if isinstance(dims, Sequence | np.ndarray) else np.empty(0)
    if arr.ndim != 1 or arr.size == 0 or arr.dtype.kind not in "iu":
        raise ConstraintError(
            f"{what}: dims must be a non-empty sequence of integers, e.g. (2,), got {dims!r}"
        )
    if arr.min() < -n_dims or arr.max() >= n_dims:
        raise ConstraintError(f"{what}: dims {dims} invalid for {n_dims}-D nodes")
    arr = arr % n_dims
    if np.unique(arr).size != arr.size:
        raise ConstraintError(f"{what}: dims {dims} repeat a dimension")
    return arr


def _representable(arr: np.ndarray, what: str) -> np.ndarray:
    """``arr`` if finite and within the demonstrations' bound, else ConstraintError."""
    if not np.isfinite(arr).all():
        raise ConstraintError(f"{what} has a non-finite value: {arr}")
    if (np.abs(arr) > MAX_ABS_COORDINATE).any():
        raise ConstraintError(
            f"{what} has a value beyond +-{MAX_ABS_COORDINATE:.0e} ({arr}), whose square "
            f"float64 cannot hold in the fit's sums; express the data in larger units"
        )
    return arr


def constraint_list(constraints: Iterable[AnyConstraint] | None) -> list[AnyConstraint]:
    """``constraints`` as a list; ConstraintError for one constraint not in a list, or for
    anything else that is neither None nor iterable."""
    if isinstance(constraints, Constraint | BallConstraint | BoxConstraint | WorkspaceBounds):
        raise ConstraintError(
            f"constraints must be a list of constraints, got one {type(constraints).__name__}: "
            f"pass [{type(constraints).__name__}(...)]"
        )
    if constraints is not None and not isinstance(constraints, Iterable):
        raise ConstraintError(
            f"constraints must be a list of constraints or None, got {type(constraints).__name__}"
        )
    return list(constraints or ())


def compile_constraints(
    constraints: Iterable[AnyConstraint] | None, n_nodes: int, n_dims: int
) -> ConstraintSet:
    """Check constraints against an (n_nodes, n_dims) map and merge them into a ConstraintSet.

    Raises
    ------
    ConstraintError
        An index out of range, a point of the wrong dimension, a non-finite value, two
        different points pinned to one coordinate, or a bound with lower > upper.
    InfeasibleConstraintsError
        A pinned coordinate outside its own box / bounds, or a fully pinned node outside its
        ball.
    """
    constraints = constraint_list(constraints)
    shape = (n_nodes, n_dims)
    out = ConstraintSet(
        n_nodes=n_nodes,
        n_dims=n_dims,
        pinned=np.zeros(shape, dtype=bool),
        values=np.zeros(shape),
        lower=np.full(shape, -np.inf),
        upper=np.full(shape, np.inf),
    )
    for number, con in enumerate(constraints):
        what = f"constraint {number} ({type(con).__name__})"
        add = next((f for kind, f in _ADD.items() if isinstance(con, kind)), None)
        if add is None:
            raise ConstraintError(
                f"{what}: not a constraint; use Constraint, BallConstraint, BoxConstraint or "
                f"WorkspaceBounds"
            )
        add(out, con, what)
    _check_consistent(out)
    return out


def _add_pin(out: ConstraintSet, con: Constraint, what: str) -> None:
    node = _node(con.index, out.n_nodes, what)
    dims = np.arange(out.n_dims) if con.dims is None else _dims(con.dims, out.n_dims, what)
    point = _representable(_vector(con.point, dims.size, f"{what}: point"), f"{what}: point")
    clash = out.pinned[node, dims] & (out.values[node, dims] != point)
    if clash.any():
        dim = int(dims[clash][0])
        raise ConstraintError(
            f"{what}: node {con.index} dimension {dim} is already pinned to "
            f"{out.values[node, dim]!r}; cannot also pin it to {point[clash][0]!r}"
        )
    out.pinned[node, dims] = True
    out.values[node, dims] = point


def _add_ball(out: ConstraintSet, con: BallConstraint, what: str) -> None:
    node = _node(con.index, out.n_nodes, what)
    center = _representable(_vector(con.center, out.n_dims, f"{what}: center"), f"{what}: center")
    radius = np.nan  # a real number (a 0-d real array too); not a complex, bool or string
    try:
        value = np.asarray(con.radius)
    except (TypeError, ValueError):
        value = np.asarray(np.nan)
    if value.ndim == 0 and value.dtype.kind in "iuf":
        radius = float(value)
    if not np.isfinite(radius) or radius < 0:
        raise ConstraintError(f"{what}: radius must be a finite number >= 0, got {con.radius!r}")
    out.balls.append((node, center, radius))


def _add_box(out: ConstraintSet, con: BoxConstraint, what: str) -> None:
    node = _node(con.index, out.n_nodes, what)
    center = _representable(_vector(con.center, out.n_dims, f"{what}: center"), f"{what}: center")
    half = _representable(
        _vector(con.half_width, out.n_dims, f"{what}: half_width"), f"{what}: half_width"
    )
    if (half < 0).any():
        raise ConstraintError(f"{what}: half_width must be >= 0, got {half}")
    out.lower[node] = np.maximum(out.lower[node], center - half)
    out.upper[node] = np.minimum(out.upper[node], center + half)


def _add_bounds(out: ConstraintSet, con: WorkspaceBounds, what: str) -> None:
    lower = _vector(con.lower, out.n_dims, f"{what}: lower")
    upper = _vector(con.upper, out.n_dims, f"{what}: upper")
    if np.isnan(lower).any() or np.isnan(upper).any():
        raise ConstraintError(f"{what}: bounds contain NaN")
    out.lower = np.maximum(out.lower, lower)
    out.upper = np.minimum(out.upper, upper)


#: How compile_constraints merges each kind of constraint into the ConstraintSet.
_ADD = {
    Constraint: _add_pin,
    BallConstraint: _add_ball,
    BoxConstraint: _add_box,
    WorkspaceBounds: _add_bounds,
}


def _check_consistent(cons: ConstraintSet) -> None:
    empty = cons.lower > cons.upper
    if empty.any():
        node, dim = np.argwhere(empty)[0]
        raise InfeasibleConstraintsError(
            f"node {node} dimension {dim}: its boxes and bounds leave no room "
            f"(lower {cons.lower[node, dim]} > upper {cons.upper[node, dim]})"
        )
    outside = cons.pinned & ((cons.values < cons.lower) | (cons.values > cons.upper))
    if outside.any():
        node, dim = np.argwhere(outside)[0]
        raise InfeasibleConstraintsError(
            f"node {node} dimension {dim} is pinned to {cons.values[node, dim]}, outside its "
            f"box / bounds [{cons.lower[node, dim]}, {cons.upper[node, dim]}]"
        )
    for node, center, radius in cons.balls:
        if cons.pinned[node].all() and np.linalg.norm(cons.values[node] - center) > radius:
            raise InfeasibleConstraintsError(
                f"node {node} is pinned to {cons.values[node]}, farther than {radius} from its "
                f"ball centre {center}"
            )
