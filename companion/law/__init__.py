"""The improved-APF formation law of the seed paper, in the paper's ENU frame.

The one entry point is :func:`control_cycle` (with :func:`initial_memory`); the modules below
hold one group of terms each, named for what they are:

* :mod:`.params` — frozen parameter groups and the paper-scale / fixed-wing presets;
* :mod:`.kernel` — every term on one aircraft, and the compiled cycle over all followers
  (numba; the one definition of the maths);
* :mod:`.layout` — the parameter groups as records, derived from their fields;
* :mod:`.leader` — virtual leader (Eq. 12–15);
* :mod:`.formation` — sphere attraction and like-charge repulsion (Eq. 6–11, 16);
* :mod:`.obstacles` — influence ellipsoids and rotational fields (Eq. 21–39, corrected);
* :mod:`.baseline` — the general APF (radial repulsion) the paper compares against;
* :mod:`.inversion` — Eq. 3 within the flight envelope, and the attitude setpoint;
* :mod:`.safety` — the per-aircraft safety layer on the setpoints (escape turns, envelope);
* :mod:`.cycle` — one control cycle, and the per-flight :class:`LawContext`.

The NumPy-facing functions of ``leader``, ``formation``, ``obstacles`` and ``baseline`` (for
the in-process simulation and the figures) run the kernel's terms over [N, 3] rows.
"""

from companion.law.cycle import (
    CycleOutput,
    Diagnostics,
    FollowerStates,
    LawContext,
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
    SafetyParams,
    fixed_wing_scale,
    paper_scale,
)
from companion.law.safety import SafetyAction, SafetyMemory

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
    "LawContext",
    "LawMemory",
    "LawParams",
    "LeaderForce",
    "LeaderModel",
    "LeaderParams",
    "ModeRule",
    "Obstacle",
    "SafetyAction",
    "SafetyMemory",
    "SafetyParams",
    "control_cycle",
    "fixed_wing_scale",
    "initial_memory",
    "paper_scale",
]
