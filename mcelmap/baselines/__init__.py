"""Baselines behind one interface: fit demonstrations, reproduce a path under pins.

>>> from mcelmap.baselines import METHODS, make_method
>>> model = make_method("mccb", n_nodes=100).fit(demos)      # demos: list of (T_i, d) arrays
>>> path = model.reproduce([Constraint(0, start), Constraint(-1, goal)])   # (100, d)

Methods (:data:`METHODS`, in this order), the three faces of MC-Elmap first:

* ``"mc-elmap"``: :class:`~mcelmap.MCElmap` as it comes, ``weighting="validated"`` on
  per-node coordinates (alpha and the smoothing gain chosen by leave-one-demonstration-out);
* ``"mc-elmap/paper-alpha"``: the paper's equations as printed, ``weighting="auto"`` (eq.
  alphas) on as-printed coordinates; its search ends at w = (1, 0, 0), see
  :mod:`mcelmap.validation`;
* ``"authors"``: ``weighting="authors"``, what the authors' published code computes
  (:mod:`mcelmap.authors`);
* ``"beta-only"``: alpha fixed at 1/3 with the beta scaling on this package's EM, as-printed
  coordinates; ``"uniform"`` (w = 1/3 each, as-printed, the paper's "Uni") and
  ``"cartesian"`` (w = (1, 0, 0)), gains 2;
* ``"mccb"``: :class:`~mcelmap.baselines.mccb.MCCB` (Ravichandar et al., ICRA 2019);
* ``"lte"``: :class:`~mcelmap.baselines.lte.LTE` (Nierhoff, Hirche, Nakamura, 2016);
* ``"dmp"``, ``"promp"``: :class:`~mcelmap.baselines.dmp.DMP` and
  :class:`~mcelmap.baselines.promp.ProMP`, wrapping the ``movement_primitives`` package; listed
  only when it (and its import dependency ``pytransform3d``) is installed.

``beta-only`` and ``uniform`` also come as ``"<name>/per-node"`` (:data:`PER_NODE_METHODS`):
the same weighting with ``coordinate_scale="per-node"``, the demonstrations' differential
coordinates rescaled to the node spacing.

Tuned and untuned: the baselines of :data:`TUNED_METHODS` (the Cartesian and uniform maps,
MCCB, LTE, DMP, ProMP) are tuned by default: at every fit the parameters of their grid
(:func:`tuning_grid`, declared beside each method) are chosen by the held-out criterion that
chooses mc-elmap's own, on the training demonstrations only. MCCB, LTE, DMP and ProMP are a
:class:`~mcelmap.tuner.HeldOutTuned` (the criterion through their ``fit`` and
``reproduce``). The elastic maps are an :class:`~mcelmap.MCElmap` with ``tune_gain=True``:
their gain scored in the criterion's batched form on a settled clustering, exactly as
mc-elmap chooses its own, so the maps and mc-elmap differ only in the weights (why not
through :class:`~mcelmap.tuner.HeldOutTuned`: its refitted maps at the chosen gains zigzag,
``docs/baselines.md`` gives the measurements). ``"<name>/default"`` (:data:`UNTUNED_METHODS`)
is the same method with its class's defaults, untuned. A parameter given in ``params`` is
fixed and leaves the grid (``make_method("dmp", params={"n_weights_per_dim": 20})`` searches
the gains only; a map given ``stretch_gain`` or ``bend_gain`` is not tuned). The faces of
MC-Elmap are not searched here: ``mc-elmap`` tunes itself by the same criterion;
``mc-elmap/paper-alpha``, ``authors`` and ``beta-only`` are the paper's and the authors' own
rules.

:data:`ALL_METHODS` is :data:`METHODS`, then :data:`PER_NODE_METHODS`, then
:data:`UNTUNED_METHODS`. Any other variant is a name with parameters, e.g.
``make_method("mc-elmap/paper-alpha", params={"coordinate_scale": "per-node"})``.

The baselines accept :class:`~mcelmap.Constraint` pins only (MCElmap also takes tolerance
constraints) and raise :class:`~mcelmap.ConstraintError` naming the class of any other.
"""

from __future__ import annotations

import importlib.util
import inspect
import re
from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from mcelmap.constraints import Constraint
from mcelmap.elastic_map import MCElmap
from mcelmap.errors import ConfigurationError
from mcelmap.parameters import declared_constraints, parameter_problem
from mcelmap.tuner import Grid, HeldOutTuned, without
from mcelmap.validation import DEFAULT_GAINS


@runtime_checkable
class PathMethod(Protocol):
    """What the experiments need of a method: ``fit`` demonstrations, ``reproduce`` a path.

    Any class with these two methods is a method: give it to :func:`make_method` (and the
    jobs' ``--method``) as ``"package.module:ClassName"`` (a plug-in); its constructor's
    parameters are its parameters, ``n_nodes`` and ``seed`` passed when it takes them."""

    def fit(self, demos: Sequence[np.ndarray]) -> PathMethod:
        """Learn from demonstrations, a list of (T_i, d) arrays; returns self."""
        ...

    def reproduce(self, constraints: Sequence[Constraint]) -> np.ndarray:
        """A path (n_nodes, d) that holds the constraints."""
        ...


def _movement_primitives_available() -> bool:
    return all(
        importlib.util.find_spec(name) is not None
        for name in ("movement_primitives", "pytransform3d")
    )


MOVEMENT_PRIMITIVES_AVAILABLE: bool = _movement_primitives_available()
_ELMAP_WEIGHTINGS = {
    "mc-elmap": {"weighting": "validated"},
    "mc-elmap/paper-alpha": {"weighting": "auto", "coordinate_scale": "as-printed"},
    "authors": {"weighting": "authors"},
    "beta-only": {"weighting": "beta-only", "coordinate_scale": "as-printed"},
    "uniform": {"weighting": "uniform", "coordinate_scale": "as-printed"},
    "cartesian": {"weighting": "cartesian"},
}
_OPTIONAL = ("dmp", "promp")
METHODS: tuple[str, ...] = (
    *_ELMAP_WEIGHTINGS,
    "mccb",
    "lte",
    *(_OPTIONAL if MOVEMENT_PRIMITIVES_AVAILABLE else ()),
)


PER_NODE_SUFFIX = "/per-node"
PER_NODE_METHODS: tuple[str, ...] = tuple(
    f"{name}{PER_NODE_SUFFIX}" for name in ("beta-only", "uniform")
)

#: The elastic maps' grid: the smoothing gains lambda_0 = mu_0, mc-elmap's own candidates
#: (``MCElmap.gains``), scored by ``MCElmap(tune_gain=True)``.
ELASTIC_MAP_GRID: Grid = {("stretch_gain", "bend_gain"): tuple((g, g) for g in DEFAULT_GAINS)}
_TUNED_ELASTIC_MAPS = ("cartesian", "uniform", "uniform/per-node")
TUNED_METHODS: tuple[str, ...] = tuple(
    name for name in (*_TUNED_ELASTIC_MAPS, "mccb", "lte", "dmp", "promp")
    if name in METHODS or name in PER_NODE_METHODS
)
UNTUNED_SUFFIX = "/default"
UNTUNED_METHODS: tuple[str, ...] = tuple(f"{name}{UNTUNED_SUFFIX}" for name in TUNED_METHODS)
ALL_METHODS: tuple[str, ...] = (*METHODS, *PER_NODE_METHODS, *UNTUNED_METHODS)


#: A plug-in method's name: ``module.path:ClassName``.
_IDENTIFIER = r"[A-Za-z_][A-Za-z0-9_]*"
_PLUGIN = re.compile(rf"^({_IDENTIFIER}(?:\.{_IDENTIFIER})*):({_IDENTIFIER})$")


def is_plugin(name: object) -> bool:
    """Whether ``name`` names a plug-in method, ``"package.module:ClassName"``."""
    return isinstance(name, str) and _PLUGIN.match(name) is not None


def _plugin_class(name: str) -> type:
    """The class a plug-in name names, imported; checked to have ``fit`` and ``reproduce``."""
    module_name, class_name = _PLUGIN.match(name).groups()
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - any failure to import is the user's to see
        raise ConfigurationError(
            f"method {name!r}: cannot import module {module_name!r} ({type(exc).__name__}: "
            f"{exc}); is it installed or on PYTHONPATH?"
        ) from None
    cls = getattr(module, class_name, None)
    if not isinstance(cls, type):
        raise ConfigurationError(f"method {name!r}: module {module_name!r} has no class "
                                 f"{class_name!r}")  # fmt: skip
    missing = [m for m in ("fit", "reproduce") if not callable(getattr(cls, m, None))]
    if missing:
        raise ConfigurationError(
            f"method {name!r}: {class_name} lacks {' and '.join(missing)}; a method needs "
            "fit(demos) -> self and reproduce(constraints) -> (M, d) path "
            "(mcelmap.baselines.PathMethod)"
        )
    return cls


def _method_class(name: str) -> tuple[type, dict]:
    """The class :func:`make_method` builds for ``name`` (for a tuned name, the class it
    tunes) and the name's preset arguments."""
    name = name.removesuffix(UNTUNED_SUFFIX) if name in UNTUNED_METHODS else name
    if is_plugin(name):
        return _plugin_class(name), {}
    if name in PER_NODE_METHODS:
        base = _ELMAP_WEIGHTINGS[name.removesuffix(PER_NODE_SUFFIX)]
        return MCElmap, {**_elmap_preset(base), "coordinate_scale": "per-node"}
    if name in _ELMAP_WEIGHTINGS:
        return MCElmap, _elmap_preset(_ELMAP_WEIGHTINGS[name])
    if name == "mccb":
        from mcelmap.baselines.mccb import MCCB

        return MCCB, {}
    if name == "lte":
        from mcelmap.baselines.lte import LTE

        return LTE, {}
    if name == "dmp":
        from mcelmap.baselines.dmp import DMP

        return DMP, {}
    from mcelmap.baselines.promp import ProMP

    return ProMP, {}


def _elmap_preset(entry: object) -> dict:
    """An entry of the MC-Elmap name table as MCElmap arguments: a weighting, or a mapping."""
    return dict(entry) if isinstance(entry, Mapping) else {"weighting": entry}


def tuning_grid(name: str) -> Grid | None:
    """The grid the method ``name`` is tuned over at fit, or None for a method not tuned."""
    _check_name(name)
    if name not in TUNED_METHODS:
        return None
    if name in _TUNED_ELASTIC_MAPS:
        return ELASTIC_MAP_GRID
    return _method_class(name)[0]._tuning_grid


def method_parameters(name: str) -> tuple[str, ...]:
    """The parameters ``make_method(name, params=...)`` accepts: those of the class it builds."""
    _check_name(name)
    cls, _ = _method_class(name)
    return tuple(p for p in inspect.signature(cls).parameters if p != "self")


def _check_name(name: str) -> None:
    if not isinstance(name, str) or (name not in ALL_METHODS and not is_plugin(name)):
        hint = ""
        if isinstance(name, str) and name in _OPTIONAL:
            hint = " (it needs the movement_primitives and pytransform3d packages)"
        raise ConfigurationError(
            f"unknown method {name!r}{hint}; valid methods: {', '.join(ALL_METHODS)}, or a "
            "plug-in 'package.module:ClassName'"
        )


def _constructor_arguments(
    name: str, n_nodes: int, seed: int, params: Mapping[str, object] | None
) -> tuple[type, dict[str, object]]:
    """The class :func:`make_method` builds for ``name`` and the keyword arguments it passes:
    ``n_nodes`` and ``seed`` where the class takes them, the name's preset, then ``params``.
    Raises :class:`ConfigurationError` for an unknown name, ``params`` that is not a mapping,
    or a key the class does not take."""
    allowed = method_parameters(name)
    cls, preset = _method_class(name)
    if params is not None and not isinstance(params, Mapping):
        raise ConfigurationError(
            f"{name}: params must be a mapping of parameter names to values, got "
            f"{type(params).__name__}"
        )
    params = dict(params or {})
    unknown = sorted(key for key in params if key not in allowed)
    if unknown:
        raise ConfigurationError(
            f"{name}: unknown parameter {', '.join(map(repr, unknown))}; "
            f"allowed: {', '.join(allowed)}"
        )
    defaults = {k: v for k, v in (("n_nodes", n_nodes), ("seed", seed)) if k in allowed}
    arguments = {**defaults, **preset, **params}
    if name in _TUNED_ELASTIC_MAPS and "tune_gain" not in params:
        # A gain given is fixed, as a parameter given leaves a baseline's grid.
        arguments["tune_gain"] = not {"stretch_gain", "bend_gain"} & set(params)
    return cls, arguments


def make_method(
    name: str, n_nodes: int = 100, seed: int = 0, params: Mapping[str, object] | None = None
) -> PathMethod:
    """A new, unfitted method by name (one of :data:`ALL_METHODS`) with ``n_nodes`` nodes.

    ``seed`` seeds the methods with a random element (MCCB's k-means++ initialisation of its
    mixtures: any class with a ``seed`` parameter); the others are deterministic and ignore it.
    ``params`` are constructor arguments of the method's class (:func:`method_parameters`);
    they override the name's preset (e.g. ``weighting`` of ``"cartesian"``), ``n_nodes`` and
    ``seed``.

    A name of :data:`TUNED_METHODS` gives a :class:`~mcelmap.tuner.HeldOutTuned` of the class
    over :func:`tuning_grid`, less the parameters ``params`` fixes (an elastic map: an
    :class:`~mcelmap.MCElmap` with ``tune_gain=True``, see the module doc).

    Parameter values are checked when the method is fitted (:func:`check_method_params` checks
    them at once). Raises :class:`ConfigurationError` for a name not in :data:`ALL_METHODS`
    (the message lists the valid names) or a key in ``params`` the class does not take (the
    message lists the ones it does).
    """
    cls, kwargs = _constructor_arguments(name, n_nodes, seed, params)
    if name in TUNED_METHODS and name not in _TUNED_ELASTIC_MAPS:
        grid = without(tuning_grid(name), list(params or {}))
        return HeldOutTuned(cls(**kwargs), grid) if grid else cls(**kwargs)
    if not is_plugin(name):
        return cls(**kwargs)
    try:
        return cls(**kwargs)
    except Exception as exc:  # noqa: BLE001 - a plug-in's constructor is the user's code
        raise ConfigurationError(f"method {name!r}: its constructor failed: "
                                 f"{type(exc).__name__}: {exc}") from None  # fmt: skip


def check_method_params(
    name: str, params: Mapping[str, object] | None = None, n_nodes: int = 100, seed: int = 0
) -> dict[str, object]:
    """Check :func:`make_method`'s arguments now rather than at ``fit``, building nothing.

    Every keyword argument the method's class would get (``n_nodes`` and ``seed`` where it
    takes them, the name's preset, ``params``) is checked against the constraints the class
    declares (``_parameter_constraints``, :mod:`mcelmap.parameters`), the same that its
    ``fit`` checks; no model is built or fitted. A plug-in class that declares none is
    checked only in that the arguments bind to its constructor's signature.

    Returns those keyword arguments, a new dict (``make_method(name, n_nodes, seed, params)``
    constructs the class with them). Raises :class:`ConfigurationError` naming the method, the
    key at fault, its value, what it may be and the allowed keys. Not caught here: what
    depends on the demonstrations (e.g. the shape of an ``init`` array), found at ``fit``.
    """
    cls, kwargs = _constructor_arguments(name, n_nodes, seed, params)
    declared = declared_constraints(cls)
    if declared is None:
        try:
            inspect.signature(cls).bind(**kwargs)
        except TypeError as exc:
            raise ConfigurationError(
                f"method {name!r}: its arguments do not fit its constructor: {exc}"
            ) from None
        return kwargs
    allowed = ", ".join(method_parameters(name))
    for key in sorted(kwargs):
        if key not in declared:
            continue
        problem = parameter_problem(key, kwargs[key], declared[key])
        if problem is not None:
            raise ConfigurationError(
                f"{name}: bad value {key}={kwargs[key]!r}: {problem}; allowed parameters: {allowed}"
            )
    return kwargs


__all__ = [
    "ALL_METHODS",
    "METHODS",
    "MOVEMENT_PRIMITIVES_AVAILABLE",
    "PER_NODE_METHODS",
    "TUNED_METHODS",
    "UNTUNED_METHODS",
    "PathMethod",
    "check_method_params",
    "is_plugin",
    "make_method",
    "method_parameters",
    "tuning_grid",
]
