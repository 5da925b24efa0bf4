"""The fitted hyperparameters of a method, as results tables and reports show them.

An MC-Elmap fit has weights w, the searched alpha, the scaling factors beta, lambda and mu,
the smoothing gains (chosen by ``weighting="validated"``) and, when validated, the held-out
RMS distance of the choice and the node factors' exponent p (:mod:`mcelmap.node_weights`);
a baseline has only those of them it defines (MCCB its weights). A method tuned by
:mod:`mcelmap.tuner` shows its chosen model's values, the setting the tuner chose
(``tuned``) and that setting's held-out RMS distance; an elastic map with ``tune_gain`` its
chosen gains the same way.
"""

from __future__ import annotations

import numpy as np

COORDINATES = ("x", "t", "l")
#: Result columns of :func:`fit_summary`, in order.
FIT_COLUMNS = (
    *(f"w_{c}" for c in COORDINATES),
    *(f"alpha_{c}" for c in COORDINATES),
    *(f"beta_{c}" for c in COORDINATES),
    "stretch", "bend", "stretch_gain", "bend_gain", "validation_rms", "node_power", "tuned",
)  # fmt: skip
_SCALARS = {
    "stretch": "stretch_",
    "bend": "bend_",
    "stretch_gain": "stretch_gain_",
    "bend_gain": "bend_gain_",
    "validation_rms": "validation_score_",
    "node_power": "node_power_",
}


def fitted_model(model: object) -> object:
    """The model that reproduces: a tuned method's chosen one, else ``model`` itself."""
    return getattr(model, "best_estimator_", model)


def tuning_text(model: object) -> str:
    """How a method (fitted or not) is tuned at every fit, e.g. ``"tuned over n_components"``;
    "" for one that is not."""
    if getattr(model, "tune_gain", False):
        return "tuned over stretch_gain = bend_gain (MC-Elmap's batched held-out criterion)"
    names = getattr(model, "grid_names", None)
    return "" if names is None else "tuned over " + ", ".join(names)


def tuned_text(model: object) -> str:
    """``"n_components=8"``: the setting a tuned method's tuning chose; "" for others."""
    if getattr(model, "tune_gain", False):
        params = {"stretch_gain": model.stretch_gain_, "bend_gain": model.bend_gain_}
    else:
        params = getattr(model, "best_params_", None)
    if params is None:
        return ""
    return ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in params.items()) or "not tuned"  # fmt: skip


def fit_summary(model: object) -> dict[str, float | str]:
    """:data:`FIT_COLUMNS` of a fitted method: numbers (``tuned``: text), or "" where it has
    no such value."""
    tuned = tuned_text(model)
    score = getattr(model, "validation_score_", None)
    model = fitted_model(model)
    row: dict[str, float | str] = dict.fromkeys(FIT_COLUMNS, "")
    for prefix, attribute in (("w", "weights_"), ("alpha", "alphas_"), ("beta", "betas_")):
        values = getattr(model, attribute, None)
        if values is not None and np.size(values) == 3:
            for c, v in zip(COORDINATES, np.asarray(values, dtype=float), strict=True):
                row[f"{prefix}_{c}"] = float(v)
    for column, attribute in _SCALARS.items():
        value = getattr(model, attribute, None)
        if value is not None:
            row[column] = float(value)
    if tuned:
        row["tuned"] = tuned
        row["validation_rms"] = float(score)
    return row


def format_triple(row: dict, prefix: str) -> str:
    """``"(0.01, 0.07, 0.92)"`` from a row's ``<prefix>_x/_t/_l``; "" where absent."""
    values = [row.get(f"{prefix}_{c}", "") for c in COORDINATES]
    if any(v in ("", None) for v in values):
        return ""
    return "(" + ", ".join(f"{float(v):.3g}" for v in values) + ")"


def format_number(value: float | str) -> str:
    return "" if value in ("", None) else f"{float(value):.3g}"
