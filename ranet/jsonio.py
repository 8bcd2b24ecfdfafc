"""JSON that every reader accepts: no ``NaN`` or ``Infinity`` (Python writes them, the JSON standard has none)."""

from __future__ import annotations

import math


def finite_or_null(obj):
    """``obj`` with every non-finite float (NaN, ±inf), also inside NumPy arrays, replaced by None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_null(v) for v in obj]
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):
        return finite_or_null(obj.tolist())
    return obj
