"""Test-wide settings.

Hypothesis's per-example deadline is a wall-clock limit; on a shared machine it fails property
tests for the load of other jobs, not for the property, so it is off everywhere.
"""

from hypothesis import settings

settings.register_profile("project", deadline=None)
settings.load_profile("project")
