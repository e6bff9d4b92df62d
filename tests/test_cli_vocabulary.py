"""One command-line vocabulary: the programs spell the same things the same way.

The emulator, the companion and the launcher take the scenario as the positional ``SCENARIO``,
carry the unit in every option that has one, explain every option in ``--help`` and list
their exit statuses from the one table :class:`mavwire.exit_codes.ExitCode`, which
``docs/architecture.md`` ("Command-line vocabulary") documents.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from companion.__main__ import build_parser as companion_parser
from fake_autopilot.__main__ import build_parser as emulator_parser
from mavwire.exit_codes import ExitCode
from tools.fly import build_parser as fly_parser
from tools.sim import build_parser as sim_parser

REPO = Path(__file__).resolve().parents[1]
PARSERS = {
    "companion": companion_parser,
    "fake_autopilot": emulator_parser,
    "fly": fly_parser,
    "sim": sim_parser,
}
UNIT_OF_METAVAR = {"S": "-s", "M": "-m", "HZ": "-hz"}
"""An option's value placeholder names its unit, and the option's name ends with it."""
DIMENSIONLESS = {"--speedup"}
"""Float options that are ratios, not quantities with a unit."""


def _options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if a.option_strings and a.dest != "help"]


def _vocabulary_section() -> str:
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    start = text.index("## Command-line vocabulary")
    return text[start : text.index("\n## ", start + 1)]


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_every_option_is_explained_and_carries_its_unit(name: str) -> None:
    parser = PARSERS[name]()
    for action in _options(parser):
        assert action.help and action.help != argparse.SUPPRESS, action.option_strings
        names = action.option_strings
        if action.metavar in UNIT_OF_METAVAR:
            assert names[-1].endswith(UNIT_OF_METAVAR[action.metavar]), names
        numeric = action.type is float or isinstance(action.default, float)
        if numeric and not DIMENSIONLESS & set(names):
            assert names[-1].endswith(tuple(UNIT_OF_METAVAR.values())), names
    (scenario,) = [a for a in parser._actions if a.dest == "scenario"]
    assert not scenario.option_strings and scenario.metavar == "SCENARIO"


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_exit_statuses_in_help_are_the_shared_table(name: str) -> None:
    """Every code a program's ``--help`` lists is one of :class:`ExitCode`, 0 and 2 in all."""
    text = PARSERS[name]().format_help()
    listed = text[text.index("exit status:") :]
    codes = {int(c) for c in re.findall(r"^  (\d+) ", listed, flags=re.MULTILINE)}
    assert {0, 1, 2} <= codes <= {int(c) for c in ExitCode}


def test_options_shared_by_programs_have_one_spelling() -> None:
    flags = {
        name: {o for a in _options(p()) for o in a.option_strings} for name, p in PARSERS.items()
    }
    assert all("--max-sim-time-s" in f for f in flags.values())
    both = flags["companion"] & flags["fake_autopilot"]
    assert {"--aircraft", "--api-local-port", "--bind-address", "--control-rate-hz"} <= both
    assert {"--clock", "--speedup"} <= flags["fly"] & flags["fake_autopilot"]


def test_the_docs_list_every_exit_status_and_only_real_options() -> None:
    section = _vocabulary_section()
    for code in ExitCode:
        assert re.search(rf"^\| {code.value} \| `{code.name}` \|", section, re.MULTILINE), code
    known = {o for p in PARSERS.values() for a in p()._actions for o in a.option_strings}
    bench = " ".join(f.read_text() for f in (REPO / "tools" / "bench").glob("*.py"))
    for flag in set(re.findall(r"`(--[a-z-]+)", section)):
        assert flag in known or f'"{flag}"' in bench, flag
