"""The summary of one formation flight, the same for a flight over UDP and in process.

``python -m tools.fly`` and ``python -m tools.sim`` both end here: :func:`flight_summary` turns
the flight's :class:`~tools.simulation.inprocess.TrajectoryRecord` and how the mission ended
(:class:`MissionOutcome`) into one dictionary with the same keys and meanings, judged by the
scenario's ``[criteria]``; :func:`write_summary` writes it as ``summary.txt``, ``summary.json``
(strict JSON: a time never reached, or a metric with nothing to measure, is null; every key is
in ``docs/summary.md``) and the plots.
The transport-only fields (rejected setpoints, lockstep timeouts, OFFBOARD losses, the programs'
exit statuses) are 0 or null in process, where there is no wire.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavwire.exit_codes import ExitCode
from tools.report.metrics import failed_criteria, orbit_radius_error_m, summarize
from tools.simulation.inprocess import TrajectoryRecord
from tools.simulation.scenario_file import PassCriteria

__all__ = [
    "MissionOutcome",
    "flight_summary",
    "loiter_summary",
    "summary_text",
    "verdict",
    "write_summary",
]


@dataclass(frozen=True, slots=True)
class MissionOutcome:
    """How the mission ended, as the companion's mission logic judged it.

    Attributes
    ----------
    goal_reached : bool
        The leader reached the goal, or flew the final loiter (an unlimited loiter: captured).
    leader_at_goal_s : float
        When (the loiter's capture for a loiter plan); inf when never.
    leader_goal_distance_m : float or None
        The leader's final distance from the goal (None for a loiter plan).
    loiter : dict
        :func:`loiter_summary` for a plan ending in a loiter, else empty.
    companion_exit : int
        The companion's exit status (0 in process).
    """

    goal_reached: bool
    leader_at_goal_s: float
    leader_goal_distance_m: float | None = None
    loiter: dict[str, Any] = field(default_factory=dict)
    companion_exit: int = 0


def loiter_summary(
    record: TrajectoryRecord,
    center_m: Any,
    radius_m: float,
    captured_s: float | None,
    second_turn_s: float | None,
    turns: float,
    done: bool,
) -> dict[str, Any]:
    """How the formation loiter went: capture, turns, and the centroid's orbit RMS.

    The first turn after the capture lets the formation settle; the orbit RMS is judged from
    the second turn on (NaN if the flight ended before it).
    """
    rms = math.nan
    if second_turn_s is not None:
        err = orbit_radius_error_m(record, np.asarray(center_m, dtype=float), radius_m)
        judged = err[record.time_s >= second_turn_s]
        rms = float(np.sqrt(np.mean(judged**2))) if judged.size else math.nan
    return {
        "loiter_captured_s": math.inf if captured_s is None else float(captured_s),
        "loiter_turns": float(turns),
        "loiter_done": bool(done),
        "orbit_rms_m": rms,
    }


def flight_summary(
    record: TrajectoryRecord,
    criteria: PassCriteria,
    outcome: MissionOutcome,
    **flight_fields: Any,
) -> dict[str, Any]:
    """Every metric of the flight, the mission's end, the failed criteria and the verdict.

    ``flight_fields`` are the fields of the flight itself: ``transport`` ("udp" or
    "in-process"), ``scenario``, and what only a flight over the wire measures (
    ``rejected_setpoints``, ``lockstep_timeouts``, ``offboard_losses``, ``companion_exit``,
    ``emulator_exit``, ``collisions`` counted by the emulator, ``sim_time_s``,
    ``wall_time_s``, ``x_realtime``); the collisions are the larger of the record's and
    theirs.
    """
    summary = summarize(
        record,
        settle_after_s=criteria.formation_rms_after_s,
        settle_radius_fraction=criteria.settle_radius_fraction,
        settle_spread=criteria.settle_spread_max,
    )
    collisions = max(summary["collisions"], int(flight_fields.pop("collisions", 0)))
    summary.update(
        rejected_setpoints=0,
        lockstep_timeouts=0,
        offboard_losses=0,
        companion_exit=None,
        emulator_exit=None,
    )
    summary.update(flight_fields, collisions=collisions)
    summary.update(outcome.loiter)
    if outcome.leader_goal_distance_m is not None:
        summary["leader_goal_distance_m"] = outcome.leader_goal_distance_m
    summary["leader_at_goal_s"] = outcome.leader_at_goal_s
    summary["goal_reached"] = outcome.goal_reached
    failures = failed_criteria(summary, criteria)
    summary["criteria_failed"] = failures
    code, phrase = verdict(summary, failures, outcome.companion_exit, bool(outcome.loiter))
    summary["exit_status"] = int(code)
    summary["success"] = code == ExitCode.OK
    summary["verdict"] = phrase
    return summary


def verdict(
    summary: dict[str, Any], failures: list[str], companion_code: int, loiter: bool
) -> tuple[ExitCode, str]:
    """The exit status and one-phrase verdict of a flown scenario.

    A collision wins; then a companion that stopped on a set-up failure or a lost link; then
    the criteria (the goal first: "goal not reached"); a companion that failed otherwise is an
    internal error.
    """
    if summary["collisions"]:
        return ExitCode.COLLISION, "collision"
    if companion_code in (ExitCode.SETUP_FAILED, ExitCode.LINK_LOST):
        return ExitCode(companion_code), ExitCode(companion_code).name.lower().replace("_", " ")
    if failures:
        phrase = "goal not reached" if "goal not reached" in failures else failures[0]
        return ExitCode.CRITERIA_FAILED, phrase
    if companion_code != 0:
        return ExitCode.INTERNAL_ERROR, f"companion exited with {companion_code}"
    if loiter:
        return ExitCode.OK, "loiter flown"
    return ExitCode.OK, "goal reached" if summary["goal_reached"] else "criteria met"


def summary_text(name: str, summary: dict[str, Any]) -> str:
    """The summary as the lines a terminal shows."""

    def num(key: str, unit: str, fmt: str = ".1f") -> str:
        value = summary.get(key)
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            return "never" if key.startswith("time") else "-"
        return f"{value:{fmt}} {unit}".rstrip()

    # A flight over UDP measures no load factor (the truth file has none): say so, not "0 s".
    measured = math.isfinite(summary.get("load_factor_max") or math.nan)
    load_over = f"{summary['load_over_max_s']:.1f} s" if measured else "not measured"
    lines = [
        f"Formation flight: {name} ({summary.get('transport', 'udp')})",
        f"  result                 {'SUCCESS' if summary['success'] else 'FAILED'}"
        f" ({summary['verdict']})",
        f"  time to goal           {num('leader_at_goal_s', 's')} (leader),"
        f" {num('time_to_goal_s', 's')} (formation centroid)",
        f"  formation RMS (e_R)    {num('formation_rms_m', 'm', '.2f')}"
        f"   max {num('radius_error_max_m', 'm')}   final {num('radius_error_final_m', 'm', '.2f')}"
        f"   (R* {summary['formation_radius_m']:.1f} m)",
        f"  re-formation time      {num('reformation_time_s', 's')}"
        f"   settle time {num('settle_time_s', 's')}",
        f"  min separation         {num('min_pairwise_m', 'm')}",
        f"  min obstacle clearance {num('min_clearance_m', 'm')}",
        f"  collisions (world)     {summary['collisions']}",
        f"  criteria failed        {'; '.join(summary['criteria_failed']) or 'none'}",
        f"  envelope violations    V<Vmin {summary['airspeed_below_min_s']:.1f} s, "
        f"V>Vmax {summary['airspeed_above_max_s']:.1f} s, "
        f"bank>max {summary['bank_over_max_s']:.1f} s, n>nmax {load_over}",
        f"  airspeed               {num('airspeed_min_m_s', 'm/s')} .. "
        f"{num('airspeed_max_m_s', 'm/s')}   max bank {num('bank_abs_max_deg', 'deg')}",
        f"  setpoints rejected     {num('rejected_setpoints', '', 'd')}"
        f"   lockstep timeouts {num('lockstep_timeouts', '', 'd')}"
        f"   offboard losses {num('offboard_losses', '', 'd')}",
        f"  simulated / wall time  {num('sim_time_s', 's')} / {num('wall_time_s', 's')}"
        f"   (x{num('x_realtime', '')} real time)",
    ]
    if "loiter_turns" in summary:
        lines.insert(
            3,
            f"  loiter                 {summary['loiter_turns']:.2f} turns after capture at "
            f"{num('loiter_captured_s', 's')}; centroid orbit RMS "
            f"{num('orbit_rms_m', 'm', '.2f')} from the second turn on",
        )
    return "\n".join(lines)


def write_summary(
    directory: Path, name: str, record: TrajectoryRecord, summary: dict[str, Any], plots: bool
) -> str:
    """Write ``summary.txt``, ``summary.json`` and (``plots``) ``plots/*.png``; the text."""
    directory.mkdir(parents=True, exist_ok=True)
    if plots:
        from tools.report.plotting import plot_all

        stem = Path(str(summary.get("scenario", name))).stem
        summary["plots"] = [str(p) for p in plot_all(record, directory / "plots", stem)]
    text = summary_text(name, summary)
    (directory / "summary.txt").write_text(text + "\n")
    strict = json.dumps(_finite_or_null(summary), indent=2, allow_nan=False, default=float)
    (directory / "summary.json").write_text(strict + "\n")
    return text


def _finite_or_null(value: Any) -> Any:
    """``value`` with every NaN or infinite float as None: ``summary.json`` is strict JSON (a
    time never reached, or a metric with nothing to measure, is null)."""
    if isinstance(value, dict):
        return {k: _finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_null(v) for v in value]
    if isinstance(value, float | np.floating) and not math.isfinite(value):
        return None
    return value
