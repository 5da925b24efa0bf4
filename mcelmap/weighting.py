"""The weightings of MC-Elmap as strategy objects: how (w_X, w_T, w_L) are chosen.

The public parameter stays a string or a triple (``MCElmap(weighting="validated")``); it is
resolved once, by :func:`resolve_weighting`, to one of these objects, and the EM and the
tuning call methods on it instead of comparing strings. One name has one meaning in every
class that takes it:

=================  ==========================  ==============================================
name               strategy                    what it does
=================  ==========================  ==============================================
``"validated"``    :class:`Validated`          alpha and the smoothing gain chosen by leaving
                                               one demonstration out (:mod:`mcelmap.validation`)
``"auto"``         :class:`PaperAlpha`         eq. (alphas): the alpha search on the simplex,
                                               w = alpha / beta
``"beta-only"``    :class:`BetaOnly`           alpha held at 1/3, w = alpha / beta (the beta
                                               scaling alone); what the authors' code's
                                               ``'auto'`` computes, see :mod:`mcelmap.authors`
``"authors"``      :class:`AuthorsCode`        the authors' published code, whole
                                               (:class:`mcelmap.authors.AuthorsMCElmap`)
``"uniform"``      :class:`Fixed`              w = (1/3, 1/3, 1/3)
``"cartesian"``    :class:`Fixed`              w = (1, 0, 0)
(w_X, w_T, w_L)    :class:`Fixed`              the given weights
=================  ==========================  ==============================================

:class:`~mcelmap.MCElmap` takes every name; :class:`~mcelmap.authors.AuthorsMCElmap` takes
``"beta-only"``, ``"uniform"``, ``"cartesian"`` and triples (and, deprecated, ``"auto"``, its
old name for ``"beta-only"``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mcelmap.problem import ALL
from mcelmap.tuning import minimize_on_simplex, weights_from_alphas

__all__ = [
    "AuthorsCode",
    "BetaOnly",
    "Fixed",
    "PaperAlpha",
    "Validated",
    "WeightChoice",
    "Weighting",
    "resolve_weighting",
]


@dataclass(frozen=True)
class WeightChoice:
    """The weights (3,) of one M-step, the alpha (3,) they came from (None for fixed
    weights) and how many evaluations of the alpha objective choosing them took."""

    weights: np.ndarray
    alphas: np.ndarray | None
    evaluations: int


class Weighting:
    """How one weighting chooses the weights; subclasses override what differs.

    ``name`` is the public name (None for explicit weights); ``alpha_search`` the default
    (alpha_divisions, alpha_tol) of the strategies that search alpha (eq. alphas' and the
    validated search's).
    """

    name: str | None = None
    alpha_search: tuple[int, float] = (10, 1e-3)
    #: Whether the fit tunes once on a settled clustering instead of in every EM iteration.
    fits_on_settled_clustering: bool = False

    @property
    def fixed_weights(self) -> np.ndarray | None:
        """The weights (3,) if they are fixed, else None."""
        return None

    @property
    def scales_by_beta(self) -> bool:
        """Whether the weights depend on the betas, which the EM then computes every
        iteration (fixed weights need them only for the record)."""
        return True

    def coordinates(self) -> tuple[int, ...]:
        """The coordinates (0 = X, 1 = T, 2 = L) the M-step needs: those of nonzero weight."""
        return ALL

    #: Whether the whole fit is :class:`mcelmap.authors.AuthorsMCElmap`'s instead of this
    #: package's EM (the ``"authors"`` face).
    is_authors_code = False

    def choose(
        self,
        betas: np.ndarray,
        objective: Callable[[], Callable[[np.ndarray], float]],
        start: np.ndarray | None,
        search: tuple[int, float],
    ) -> WeightChoice:
        """Lines 15-16 of Algorithm 1 for one EM iteration: the weights for ``betas``.

        ``objective()`` builds eq. (alphas)'s objective of alpha (only the strategies that
        search alpha call it), ``start`` is the previous iteration's alpha (None at the
        first), ``search`` the (alpha_divisions, alpha_tol) in force."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Validated(Weighting):
    """``"validated"``: alpha and one gain chosen by leave-one-demonstration-out on a settled
    Cartesian clustering (:meth:`mcelmap.MCElmap.fit`, :mod:`mcelmap.validation`). It runs
    no per-iteration choice of its own: the pilot EM is :class:`Fixed` Cartesian."""

    name = "validated"
    alpha_search = (5, 1e-2)
    fits_on_settled_clustering = True


class PaperAlpha(Weighting):
    """``"auto"``: eq. (alphas), the alpha on the simplex minimising sum_j J_X(D_j) of the map
    solved with w = alpha / beta, searched from the previous iteration's alpha."""

    name = "auto"

    def choose(self, betas, objective, start, search):  # noqa: D102 - see Weighting.choose
        result = minimize_on_simplex(objective(), *search, start)
        return WeightChoice(weights_from_alphas(result.alphas, betas), result.alphas,
                            result.n_evaluations)  # fmt: skip


class BetaOnly(Weighting):
    """``"beta-only"``: alpha held at (1/3, 1/3, 1/3), w = alpha / beta normalised."""

    name = "beta-only"

    @property
    def alphas(self) -> np.ndarray:
        """(3,) the alpha held: 1/3 each."""
        return np.full(3, 1 / 3)

    def choose(self, betas, objective, start, search):  # noqa: D102 - see Weighting.choose
        alphas = self.alphas
        return WeightChoice(weights_from_alphas(alphas, betas), alphas, 0)


class AuthorsCode(Weighting):
    """``"authors"``: the whole fit is :class:`mcelmap.authors.AuthorsMCElmap`'s."""

    name = "authors"
    is_authors_code = True


class Fixed(Weighting):
    """Fixed weights: ``"uniform"`` (1/3 each), ``"cartesian"`` (1, 0, 0) or an explicit
    (w_X, w_T, w_L), used as given (not normalised)."""

    def __init__(self, weights: Sequence[float], name: str | None = None) -> None:
        self._weights = np.asarray(weights, dtype=np.float64)
        self.name = name

    @property
    def fixed_weights(self) -> np.ndarray:
        return self._weights.copy()

    @property
    def scales_by_beta(self) -> bool:
        return False

    def coordinates(self) -> tuple[int, ...]:
        return tuple(int(k) for k in np.flatnonzero(self._weights))

    def choose(self, betas, objective, start, search):  # noqa: D102 - see Weighting.choose
        return WeightChoice(self.fixed_weights, None, 0)

    def __repr__(self) -> str:
        if self.name is not None:
            return f"Fixed({self._weights.tolist()}, name={self.name!r})"
        return f"Fixed({self._weights.tolist()})"


#: The named weightings of :class:`~mcelmap.MCElmap`, each to the strategy it resolves to.
NAMED: dict[str, Callable[[], Weighting]] = {
    "validated": Validated,
    "auto": PaperAlpha,
    "beta-only": BetaOnly,
    "authors": AuthorsCode,
    "uniform": lambda: Fixed((1 / 3, 1 / 3, 1 / 3), "uniform"),
    "cartesian": lambda: Fixed((1.0, 0.0, 0.0), "cartesian"),
}


def resolve_weighting(weighting: str | Sequence[float]) -> Weighting:
    """The strategy of a public ``weighting``: a name of :data:`NAMED`, or explicit weights.

    The value must have been validated (:mod:`mcelmap.parameters`); an unknown name raises
    KeyError."""
    if isinstance(weighting, str):
        return NAMED[weighting]()
    return Fixed(weighting)
