"""The parameter groups as NumPy records: the one place their layout is derived.

Compiled code reads a parameter group as one record whose fields are named after the
dataclass's fields and numeric properties (``fp["k_s"]``, ``env["speed_floor_m_s"]``), derived
generically from :func:`dataclasses.fields`: floats as float64, ints as int64, bools as bool,
an ``IntEnum`` as its int code and any other ``Enum`` as one bool per member
(``method_rotational``, ``model_fixed_wing``, …). The record's dtype carries the field names,
so numba's cache of the compiled law is keyed on the layout too.
"""

from __future__ import annotations

import dataclasses
from enum import Enum, IntEnum
from typing import Any

import numpy as np

__all__ = ["record"]


def _entries(obj: Any) -> list[tuple[str, Any]]:
    """(name, value) of every field and numeric property of a parameter object, in order."""
    names = [f.name for f in dataclasses.fields(obj)]
    names += [name for name, attr in vars(type(obj)).items() if isinstance(attr, property)]
    out: list[tuple[str, Any]] = []
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, Enum) and not isinstance(value, IntEnum):
            out += [(f"{name}_{m.name.lower()}", value is m) for m in type(value)]
        else:
            out.append((name, value))
    return out


def _dtype_of(value: Any) -> type:
    if isinstance(value, bool | np.bool_):
        return np.bool_
    if isinstance(value, int):
        return np.int64
    return np.float64


def record(obj: Any) -> Any:
    """A frozen parameter object as a read-only 1-element structured array (its one record).

    Parameters
    ----------
    obj : LeaderParams, FormationParams, AvoidanceParams or Envelope

    Returns
    -------
    ndarray, [1]
        Fields named after the object's fields and numeric properties (module docstring).
    """
    entries = _entries(obj)
    arr = np.array(
        [tuple(int(v) if isinstance(v, IntEnum) else v for _, v in entries)],
        dtype=np.dtype([(n, _dtype_of(v)) for n, v in entries]),
    )
    arr.setflags(write=False)
    return arr
