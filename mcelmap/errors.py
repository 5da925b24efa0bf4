"""Exceptions and warnings raised by :mod:`mcelmap`.

Every error the library raises for bad input is a subclass of :class:`MCElmapError`, itself a
:class:`ValueError`, so callers can catch one type and still get a message that names the
argument, index or dimension at fault.
"""

from __future__ import annotations


class MCElmapError(ValueError):
    """Base class of every input or problem error raised by :mod:`mcelmap`."""


class DemonstrationError(MCElmapError):
    """The demonstrations are missing, mis-shaped, too short or not finite."""


class ConstraintError(MCElmapError):
    """A constraint is out of range, of the wrong dimension, or contradicts another."""


class InfeasibleConstraintsError(ConstraintError):
    """The tolerance / bound constraints admit no path; the message gives the solver's status."""


class SingularSystemError(MCElmapError):
    """The M-step has no unique solution: w_X = 0 with nothing pinning the map's position,
    nodes without data that no stretching or bending ties to the rest, or lambda and mu so
    large that the data terms are lost in rounding; the message says which."""


class ConfigurationError(MCElmapError):
    """An estimator parameter is invalid: reported when ``fit`` checks the parameters its
    class declares (:mod:`mcelmap.parameters`), or by
    :func:`mcelmap.baselines.check_method_params` before any fit."""


class NotFittedError(MCElmapError):
    """A method that needs a fitted model was called before :meth:`MCElmap.fit`."""


class ConvergenceWarning(UserWarning):
    """An EM stopped at its iteration bound before settling (as scikit-learn's warning of the
    same name): MCElmap's clustering still changing after ``max_iter`` M-steps, or a GMM of
    MCCB still improving after ``gmm_max_iter``. Not for ``weighting="authors"``, whose EM
    runs a fixed number of iterations by design (the authors' code makes no test)."""
