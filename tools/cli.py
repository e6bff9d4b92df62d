"""The command line both flight commands share: ``python -m tools.fly`` and ``tools.sim``.

Both fly one scenario file and write the same summary (:mod:`tools.report.summary`), so they
take the scenario, the flight's time limit and the outputs with the same options, defined once
here; each command adds what only it has (the UDP flight's clock, for one).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = REPO_ROOT / "mission_files" / "fw3_tower.toml"

__all__ = ["DEFAULT_SCENARIO", "REPO_ROOT", "add_outputs", "add_scenario", "run_directory"]


def add_scenario(p: argparse.ArgumentParser, help_text: str) -> None:
    """The positional ``SCENARIO``: a scenario file with a ``[mission]`` plan."""
    p.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        default=DEFAULT_SCENARIO,
        metavar="SCENARIO",
        help=help_text,
    )


def add_outputs(p: argparse.ArgumentParser, run_name: str, quiet_help: str) -> None:
    """``--max-sim-time-s``, ``--out``, ``--no-plots`` and ``--quiet``.

    ``run_name`` is how the default output folder is named (shown in ``--help``; see
    :func:`run_directory`).
    """
    p.add_argument(
        "--max-sim-time-s",
        type=float,
        default=None,
        metavar="S",
        help="end the flight after S simulated seconds (default: the scenario's [mission] "
        "time_limit_s, else fly to the goal)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"output directory (default: runs/{run_name})",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help=quiet_help)


def run_directory(out: Path | None, scenario: Path, tag: str = "") -> Path:
    """``--out`` if given, else ``runs/<scenario stem><tag>-<date-time>`` in the repository."""
    if out is not None:
        return out
    return REPO_ROOT / "runs" / f"{scenario.stem}{tag}-{time.strftime('%Y%m%d-%H%M%S')}"
