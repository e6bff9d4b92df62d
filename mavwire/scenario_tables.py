"""Which program owns which top-level table of a scenario file.

A scenario file (``mission_files/*.toml``) is read by three programs; each reads only its own
tables and refuses a table that no program owns, so a misspelt ``[formaton]`` is an error
instead of a silently ignored table. The emulator and the companion never import each other,
so the one list of owners lives here.
"""

from __future__ import annotations

from collections.abc import Iterable

EMULATOR_TABLES = ("home", "airframe", "aircraft", "obstacles", "emulator")
"""Read by ``fake_autopilot.scenario``: the world and the aircraft start states."""
COMPANION_TABLES = ("formation", "companion")
"""Read by ``companion.config``: the law's gains and the companion's settings."""
TOOLS_TABLES = ("mission", "criteria", "sim")
"""Read by ``tools.scenario_file``: the mission, the pass criteria, in-process run settings."""
SCENARIO_TABLES = EMULATOR_TABLES + COMPANION_TABLES + TOOLS_TABLES
"""Every top-level table a scenario file may have."""


def unknown_tables(names: Iterable[str]) -> list[str]:
    """The top-level names that no program owns, sorted."""
    return sorted(set(names) - set(SCENARIO_TABLES))


def unknown_table_message(name: str) -> str:
    """The error text for an unknown top-level table, listing the known ones."""
    return f"unknown table [{name}] (known tables: {', '.join(SCENARIO_TABLES)})"
