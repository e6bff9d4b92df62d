"""The few element-wise operations the law's per-follower maths needs, for floats and arrays.

The per-follower terms (formation force, obstacle term and braking, velocity tracking, Eq. 3
within the envelope, the setpoint mapping) are written once, on vector *components* (x, y, z
held separately), against one of these two namespaces: :class:`ArrayMath` runs them on [N]
NumPy columns for a whole formation at once, :class:`ScalarMath` on plain Python floats one
follower at a time. NumPy's fixed cost per call (about half a microsecond) dominates for a
handful of followers, so the cycle takes the float path for small formations
(docs/benchmarks.md "Control law"), compiled with numba against
:mod:`companion.law.compiled_math`, a module holding ScalarMath's operations.

Both namespaces follow NumPy's semantics for finite inputs; the cycle only gives the float path
inputs it has already checked to be finite. Code written against them combines booleans with
``&`` and ``|`` only (``~`` is not a logical negation on a Python bool).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from companion.frames import wrap_pi

__all__ = ["ArrayMath", "ScalarMath", "Vec"]

Vec = tuple[Any, Any, Any]
"""Three components: floats, or [N] columns of the same length."""

_TWO_PI = 2.0 * math.pi


class ScalarMath:
    """Element-wise operations on Python floats (``where`` evaluates both branches)."""

    sqrt = staticmethod(math.sqrt)
    hypot = staticmethod(math.hypot)
    arctan2 = staticmethod(math.atan2)
    cos = staticmethod(math.cos)
    sin = staticmethod(math.sin)
    abs = staticmethod(abs)
    any = staticmethod(bool)
    all = staticmethod(bool)

    @staticmethod
    def minimum(a: float, b: float) -> float:
        return b if b < a else a

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return b if b > a else a

    @staticmethod
    def clip(a: float, lo: float, hi: float) -> float:
        """``minimum(maximum(a, lo), hi)`` (so ``hi`` wins if ``lo > hi``)."""
        a = lo if lo > a else a
        return hi if hi < a else a

    @staticmethod
    def where(cond: bool, a: Any, b: Any) -> Any:
        return a if cond else b

    @staticmethod
    def choose(index: int, options: Sequence[Any]) -> Any:
        """``options[index]``."""
        return options[index]

    @staticmethod
    def choose_vec(index: int, vectors: Sequence[tuple[Any, Any, Any]]) -> tuple[Any, Any, Any]:
        """``vectors[index]``."""
        return vectors[index]

    @staticmethod
    def wrap_pi(angle: float) -> float:
        """The angle wrapped to (−π, π] (:func:`companion.frames.wrap_pi` on a float)."""
        return math.pi - (math.pi - angle) % _TWO_PI


class ArrayMath:
    """The same operations on NumPy arrays."""

    sqrt = staticmethod(np.sqrt)
    hypot = staticmethod(np.hypot)
    arctan2 = staticmethod(np.arctan2)
    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)
    abs = staticmethod(np.abs)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)
    wrap_pi = staticmethod(wrap_pi)

    @staticmethod
    def clip(a: Any, lo: Any, hi: Any) -> Any:
        """``minimum(maximum(a, lo), hi)`` (so ``hi`` wins if ``lo > hi``)."""
        return np.minimum(np.maximum(a, lo), hi)

    @staticmethod
    def choose(index: Any, options: Sequence[Any]) -> Any:
        """Element-wise ``options[index]`` (``index`` an integer array)."""
        return np.choose(index, options)

    @staticmethod
    def choose_vec(index: Any, vectors: Sequence[tuple[Any, Any, Any]]) -> tuple[Any, Any, Any]:
        """Element-wise ``vectors[index]`` of (x, y, z) vectors (``index`` an integer array)."""
        x, y, z = (np.choose(index, [v[axis] for v in vectors]) for axis in range(3))
        return x, y, z

    @staticmethod
    def any(a: Any) -> bool:
        return bool(np.any(a))

    @staticmethod
    def all(a: Any) -> bool:
        return bool(np.all(a))
