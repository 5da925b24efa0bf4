"""Sweep files (TOML) shipped with the package; ``python -m experiments.sweep benchmark`` runs
``benchmark.toml`` (see :mod:`experiments.sweep`)."""
