"""The compiled math namespace: the shared model maths on floats, compiled with numba.

:class:`CompiledMath` has the operations of :class:`fake_autopilot.airframe.ScalarMath` (the
same Python functions, registered so that compiled code may call them) and two decorators the
model definitions are wrapped in:

- ``inline``: a helper of the maths (the force model, the right-hand side, one RK4 step). It
  stays an ordinary Python function that compiled code can call (``numba.extending.
  register_jitable``); it is compiled into each entry point that uses it.
- ``entry(signature)``: a function called from Python, compiled once for that explicit signature
  (``numba.njit(signature, cache=True)``). Arguments are converted to the signature's types
  (an int where a float is expected, for example) instead of compiling a new specialisation,
  and the machine code is cached next to the source, so a new process loads it instead of
  compiling again.

The helpers are registered functions rather than compiled dispatchers on purpose: numba keys
the cache of a closure on the pickled contents of its cells, and a dispatcher pickles with a
random per-process identifier, which would make every process miss the cache. Plain functions
pickle the same way in every process. The cache of an entry point is invalidated when its
source file changes or the code of a helper it closes over does; the namespace's operations are
referenced by name, so after an edit of those alone (``ScalarMath.clip`` ...) the stale cache
must be removed (``fake_autopilot/__pycache__/*.nbi``, ``*.nbc``) or ``dynamics.py`` touched.

With ``NUMBA_DISABLE_JIT=1`` every decorator returns the Python function unchanged, so the same
code runs interpreted (slowly, with the same results).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
from numba.extending import register_jitable

from fake_autopilot.airframe import ScalarMath

__all__ = ["CompiledMath"]

for _operation in (ScalarMath.clip, ScalarMath.maximum, ScalarMath.where):
    register_jitable(_operation)


def _compiled(signature: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator compiling an entry point for ``signature``, its machine code cached on disk."""
    return numba.njit(signature, cache=True)  # type: ignore[no-any-return]


class CompiledMath(ScalarMath):
    """:class:`ScalarMath`'s operations inside numba-compiled code (floats, element by element)."""

    inline = staticmethod(register_jitable)
    entry = staticmethod(_compiled)
