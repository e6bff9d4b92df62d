"""Which program owns which top-level table of a scenario file.

A scenario file (``mission_files/*.toml``) is read by three programs; each reads only its own
tables and refuses a table that no program owns, so a misspelt ``[formaton]`` is an error
instead of a silently ignored table. The emulator and the companion never import each other,
so the one list of owners, and :func:`read_scenario_document` that every program reads the file
with, live here.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

EMULATOR_TABLES = ("home", "airframe", "aircraft", "obstacles", "emulator", "wind", "gps")
"""Read by ``fake_autopilot.scenario``: the world, the aircraft start states, the wind and the
errors of the reported positions."""
COMPANION_TABLES = ("formation", "companion")
"""Read by ``companion.config``: the law's gains and the companion's settings."""
TOOLS_TABLES = ("mission", "criteria", "sim")
"""Read by ``tools.simulation.scenario_file``: the mission, the pass criteria, in-process run
settings."""
SCENARIO_TABLES = EMULATOR_TABLES + COMPANION_TABLES + TOOLS_TABLES
"""Every top-level table a scenario file may have."""


def unknown_tables(names: Iterable[str]) -> list[str]:
    """The top-level names that no program owns, sorted."""
    return sorted(set(names) - set(SCENARIO_TABLES))


def unknown_table_message(name: str) -> str:
    """The error text for an unknown top-level table, listing the known ones."""
    return f"unknown table [{name}] (known tables: {', '.join(SCENARIO_TABLES)})"


class ScenarioDocumentError(ValueError):
    """A scenario file that cannot be read, is not TOML, or has a table no program owns.

    Attributes
    ----------
    source : str
        The file.
    where : str
        ``"file"``, ``"toml"`` or the unknown table's name.
    problem : str
        What is wrong.
    """

    def __init__(self, source: str, where: str, problem: str) -> None:
        super().__init__(f"{source}: {where}: {problem}")
        self.source = source
        self.where = where
        self.problem = problem


def read_scenario_document(path: str | Path) -> dict[str, Any]:
    """The parsed TOML of a scenario file whose top-level tables all have an owner.

    Each program reads the file through this and then checks its own tables.

    Raises
    ------
    ScenarioDocumentError
        The file unreadable, not valid TOML, or a table no program owns (the first, sorted).
    """
    source = str(path)
    try:
        with open(path, "rb") as handle:
            doc = tomllib.load(handle)
    except OSError as exc:
        raise ScenarioDocumentError(source, "file", f"cannot read it ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioDocumentError(source, "toml", str(exc)) from None
    unknown = unknown_tables(doc)
    if unknown:
        raise ScenarioDocumentError(source, unknown[0], unknown_table_message(unknown[0]))
    return doc
