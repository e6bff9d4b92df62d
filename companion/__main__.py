"""Command line of the companion program: ``python -m companion [SCENARIO]`` / ``companion``.

Option names and exit statuses follow the one vocabulary of every program of the project
(``docs/architecture.md``, "Command-line vocabulary"; :class:`mavwire.exit_codes.ExitCode`).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from collections.abc import Sequence

from companion.app import Companion, StartupError
from companion.config import CompanionConfig, ConfigError
from mavwire.cli import program_parser
from mavwire.exit_codes import ExitCode

_DESCRIPTION = (
    "Companion computer flying a fixed-wing formation with the improved artificial "
    "potential field law over MAVLink 2 (one UDP link per aircraft): downloads the "
    "mission and geofence from the autopilots, streams SET_ATTITUDE_TARGET setpoints, "
    "switches each aircraft to OFFBOARD and flies the formation along the mission."
)

_EPILOG = """\
exit status:
  0    mission complete: the leader reached the goal (or --max-sim-time-s ended the flight);
       every aircraft was put on hold (AUTO.LOITER)
  1    internal error (a bug: please report the log); aircraft put on hold if flying
  2    bad arguments or scenario file, or a --log path that cannot be written
  3    start-up failure: an aircraft missing, parameters unreadable, mission empty or
       no telemetry (the aircraft are left in the mode they were in), or OFFBOARD
       refused (every aircraft is put on hold)
  4    a link was lost in flight (no HEARTBEAT, or no telemetry frame, for --link-timeout-s
       seconds); every aircraft still reachable was put on hold
  130  stopped by SIGINT (aircraft put on hold first)
  143  stopped by SIGTERM (aircraft put on hold first)

Aircraft i (0-based) is expected on UDP port --api-local-port + i, where PX4 SITL's offboard
API link of instance i sends (14540 + i). The companion answers each autopilot at the
address its datagrams come from.
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (every option documented in ``--help``)."""
    p = program_parser("companion", _DESCRIPTION, _EPILOG)
    d = CompanionConfig()
    p.add_argument(
        "--aircraft", type=int, metavar="N", help=f"number of aircraft (default {d.aircraft})"
    )
    p.add_argument(
        "--api-local-port",
        dest="api_port_base",
        type=int,
        metavar="PORT",
        help=f"the link of aircraft i binds PORT + i (default {d.api_port_base})",
    )
    p.add_argument(
        "--bind-address",
        metavar="ADDR",
        help=f"address the links bind to (default {d.bind_address})",
    )
    p.add_argument(
        "--sysid", type=int, help=f"the companion's MAVLink system id (default {d.sysid})"
    )
    p.add_argument(
        "--compid", type=int, help=f"the companion's MAVLink component id (default {d.compid})"
    )
    p.add_argument(
        "--connect-timeout-s",
        dest="connect_timeout_s",
        type=float,
        metavar="S",
        help=f"seconds to wait for each start-up step, e.g. every HEARTBEAT "
        f"(default {d.connect_timeout_s:g})",
    )
    p.add_argument(
        "--link-timeout-s",
        dest="link_timeout_s",
        type=float,
        metavar="S",
        help=f"in flight, seconds without HEARTBEAT (or without a complete telemetry frame) "
        f"before a link counts as lost "
        f"(default {d.link_timeout_s:g})",
    )
    p.add_argument(
        "--control-rate-hz",
        type=float,
        metavar="HZ",
        help=f"rate requested for LOCAL_POSITION_NED and ATTITUDE; one control cycle per "
        f"frame (default {d.control_rate_hz:g})",
    )
    p.add_argument(
        "--keepalive-hz",
        type=float,
        metavar="HZ",
        help=f"wall-clock resend rate of the latched setpoints (default {d.keepalive_hz:g})",
    )
    p.add_argument(
        "--obstacle-height-m",
        dest="obstacle_height_m",
        type=float,
        metavar="M",
        help=f"height of fence exclusion cylinders that carry no altitude "
        f"(default {d.obstacle_height_m:g})",
    )
    p.add_argument(
        "--goal-radius-m",
        dest="goal_radius_m",
        type=float,
        metavar="M",
        help=f"mission complete when the virtual leader is this close to the last waypoint "
        f"(default {d.goal_radius_m:g})",
    )
    p.add_argument(
        "--accept-radius-m",
        dest="accept_radius_m",
        type=float,
        metavar="M",
        help="waypoint acceptance radius (default: the item's own, else the autopilot's "
        "NAV_ACC_RAD; for intermediate waypoints never below 1.1 x the leader's minimum turn "
        "radius)",
    )
    p.add_argument(
        "--max-sim-time-s",
        dest="max_sim_time_s",
        type=float,
        metavar="S",
        help="end the flight after S seconds of autopilot time (default: fly to the goal)",
    )
    p.add_argument(
        "--leader-start-m",
        dest="leader_start_m",
        type=float,
        nargs=3,
        metavar=("EAST", "NORTH", "UP"),
        help="where the virtual leader starts, metres about home (default: the aircraft's "
        "centroid)",
    )
    p.add_argument(
        "--plan-path",
        dest="plan_path",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="plan the virtual leader's route round the fence's obstacles at start-up "
        "(default: off; [companion] plan_path)",
    )
    p.add_argument("--log", dest="log_path", metavar="PATH", help="JSON-lines log of every cycle")
    p.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO",
        help="scenario TOML file: its [formation] and [companion] tables override the defaults "
        "(options given here override the file)",
    )
    p.add_argument(
        "--preset",
        choices=("fixed_wing", "paper"),
        help=f"law preset the gains start from (default {d.preset})",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    p.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (see ``--help``)."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    options = vars(args).copy()
    scenario = options.pop("scenario")
    for flag in ("verbose", "quiet"):
        options.pop(flag)
    try:
        config = CompanionConfig.build(scenario, options)
    except ConfigError as exc:
        print(f"companion: error: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    try:
        return int(asyncio.run(_run(config)))
    except ConfigError as exc:
        print(f"companion: error: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    except StartupError as exc:
        logging.getLogger("companion").error("start-up failed: %s", exc)
        return int(ExitCode.SETUP_FAILED)
    except KeyboardInterrupt:
        return int(ExitCode.SIGINT)
    except Exception:
        logging.getLogger("companion").exception("internal error")
        return int(ExitCode.INTERNAL_ERROR)


async def _run(config: CompanionConfig) -> int:
    return await Companion(config).run()


if __name__ == "__main__":
    sys.exit(main())
