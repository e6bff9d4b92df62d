"""The improved-APF formation law of the seed paper, pure NumPy in the paper's ENU frame.

The one entry point is :func:`control_cycle` (with :func:`initial_memory`); the modules below
hold one group of terms each, named for what they are:

* :mod:`.params` — frozen parameter groups and the paper-scale / fixed-wing presets;
* :mod:`.leader` — virtual leader (Eq. 12–15);
* :mod:`.formation` — sphere attraction and like-charge repulsion (Eq. 6–11, 16);
* :mod:`.obstacles` — influence ellipsoids and rotational fields (Eq. 21–39, corrected);
* :mod:`.baseline` — the general APF (radial repulsion) the paper compares against;
* :mod:`.inversion` — Eq. 3 within the flight envelope, and the attitude setpoint;
* :mod:`.cycle` — one control cycle;
* :mod:`.elementwise` — the float / array math namespaces the per-follower terms are written
  against (plain floats for a few followers, NumPy columns for many);
* :mod:`.flat` — the parameter groups as named tuples of numbers (what compiled code reads);
* :mod:`.followers` — steps 3–4 for a few followers, one at a time on floats;
* :mod:`.compiled`, :mod:`.compiled_math` — that float path and the leader step compiled with
  numba into one call per cycle, and the namespace it is compiled against.
"""

from companion.law.cycle import (
    CycleOutput,
    Diagnostics,
    FollowerStates,
    LawMemory,
    control_cycle,
    initial_memory,
)
from companion.law.inversion import AttitudeSetpoints
from companion.law.obstacles import Obstacle
from companion.law.params import (
    AvoidanceMethod,
    AvoidanceMode,
    AvoidanceParams,
    Envelope,
    FormationParams,
    LawParams,
    LeaderForce,
    LeaderModel,
    LeaderParams,
    ModeRule,
    fixed_wing_scale,
    paper_scale,
)

__all__ = [
    "AttitudeSetpoints",
    "AvoidanceMethod",
    "AvoidanceMode",
    "AvoidanceParams",
    "CycleOutput",
    "Diagnostics",
    "Envelope",
    "FollowerStates",
    "FormationParams",
    "LawMemory",
    "LawParams",
    "LeaderForce",
    "LeaderModel",
    "LeaderParams",
    "ModeRule",
    "Obstacle",
    "control_cycle",
    "fixed_wing_scale",
    "initial_memory",
    "paper_scale",
]
