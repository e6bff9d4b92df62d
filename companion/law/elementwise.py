"""The few element-wise operations the law's per-follower maths needs, for floats and arrays.

The per-follower terms (formation force, velocity tracking, Eq. 3 within the envelope, the
setpoint mapping) are written once, on vector *components* (x, y, z held separately), against
one of these two namespaces: :class:`ArrayMath` runs them on [N] NumPy columns for a whole
formation at once, :class:`ScalarMath` on plain Python floats one follower at a time. NumPy's
fixed cost per call (about half a microsecond) dominates for a handful of followers, so the
cycle takes the float path for small formations (docs/benchmarks.md "Control law").

Both namespaces follow NumPy's semantics for finite inputs; the cycle only gives the float path
inputs it has already checked to be finite.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["ArrayMath", "ScalarMath"]


class ScalarMath:
    """Element-wise operations on Python floats (``where`` evaluates both branches)."""

    sqrt = staticmethod(math.sqrt)
    hypot = staticmethod(math.hypot)
    arctan2 = staticmethod(math.atan2)
    any = staticmethod(bool)
    all = staticmethod(bool)

    @staticmethod
    def minimum(a: float, b: float) -> float:
        return b if b < a else a

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return b if b > a else a

    @staticmethod
    def where(cond: bool, a: Any, b: Any) -> Any:
        return a if cond else b


class ArrayMath:
    """The same operations on NumPy arrays."""

    sqrt = staticmethod(np.sqrt)
    hypot = staticmethod(np.hypot)
    arctan2 = staticmethod(np.arctan2)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)

    @staticmethod
    def any(a: Any) -> bool:
        return bool(np.any(a))

    @staticmethod
    def all(a: Any) -> bool:
        return bool(np.all(a))
