"""What the figures share: one colour per method that a dozen methods can be told apart by."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

#: tab20's strong colours first, then its light ones: up to ten methods get ten distinct hues,
#: the next ten the light variants of the same hues (never a method next to its own variant).
_ORDER = (*range(0, 20, 2), *range(1, 20, 2))


def method_colours(methods: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """A colour per method, in the order given (the same method list gives the same colours)."""
    palette = matplotlib.colormaps["tab20"]
    return {m: palette(_ORDER[k % len(_ORDER)]) for k, m in enumerate(methods)}
