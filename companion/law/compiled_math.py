"""The law's float namespace inside numba-compiled code (this module *is* the namespace).

Compiled code cannot take a class such as :class:`~companion.law.elementwise.ScalarMath` as an
argument, but it can take a module: the component functions receive this module as ``xp``
and look the operations up on it while they are compiled. The operations are ScalarMath's own
functions (registered with ``numba.extending.register_jitable`` so compiled code may call
them) and the ``math`` functions ScalarMath uses; interpreted, the module behaves exactly like
ScalarMath.

numba has no ``math.remainder`` (the fixed-wing leader's turn angle): importing this module
gives compiled code one, the exact ``fmod`` moved into [−y/2, y/2] (the one difference from
IEEE remainder: a remainder of exactly ±y/2 keeps fmod's sign instead of rounding the
quotient to even).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import overload, register_jitable

from companion.law.elementwise import ScalarMath

sqrt = math.sqrt
hypot = math.hypot
arctan2 = math.atan2
cos = math.cos
sin = math.sin
abs = abs  # the builtin, looked up on the namespace like the rest
any = bool
all = bool
minimum = register_jitable(ScalarMath.minimum)
maximum = register_jitable(ScalarMath.maximum)
clip = register_jitable(ScalarMath.clip)
where = register_jitable(ScalarMath.where)
choose = register_jitable(ScalarMath.choose)
choose_vec = register_jitable(ScalarMath.choose_vec)
wrap_pi = register_jitable(ScalarMath.wrap_pi)


@overload(math.remainder)
def _remainder(x, y):  # type: ignore[no-untyped-def]  # numba matches the two signatures
    def remainder(x, y):  # type: ignore[no-untyped-def]
        r = np.fmod(x, y)
        half = 0.5 * abs(y)
        if r > half:
            return r - abs(y)
        if r < -half:
            return r + abs(y)
        return r

    return remainder
