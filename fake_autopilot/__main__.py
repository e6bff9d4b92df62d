"""Command line of the emulator: ``python -m fake_autopilot [SCENARIO]`` / ``fake-autopilot``.

Option names and exit statuses follow the one vocabulary of every program of the project
(``docs/architecture.md``, "Command-line vocabulary"; :class:`mavwire.exit_codes.ExitCode`).
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

from fake_autopilot.app import ConfigError, EmulatorConfig, PortPlan, run
from fake_autopilot.clock import ClockParams
from fake_autopilot.scenario import ScenarioError, default_scenario, load_scenario
from mavwire.cli import program_parser
from mavwire.exit_codes import ExitCode

_DESCRIPTION = (
    "Fixed-wing autopilot emulator: N simulated aircraft that look like PX4 SITL on the "
    "wire (MAVLink 2 over UDP)."
)

EPILOG = """\
ports (PX4 SITL layout):
  aircraft i (0-based) has sysid i+1, compid 1 and two UDP links, each one socket that talks
  first (HEARTBEAT from boot) and also answers every peer that sends it valid MAVLink:
    GCS link  binds --gcs-local-port + i   and sends to --gcs-remote-port   (normal streams)
    API link  binds --api-local-port + i   and sends to --api-remote-port + i (onboard streams)
  defaults: GCS 18570+i -> 14550, API 14580+i -> 14540+i. A local port of 0 binds ephemeral
  ports; a remote port of 0 sends nothing until a peer speaks. The READY line on stdout reports the
  ports actually bound:  READY {"aircraft": [{"sysid": 1, "gcs_port": ..., "api_port": ...}]}

clocks:
  realtime  t_sim follows the wall clock x SPEEDUP; physics catches up in fixed steps.
  lockstep  t_sim advances one control period once every aircraft has answered the last
            telemetry frame (LOCAL_POSITION_NED + ATTITUDE in one datagram on the API link)
            with a SET_ATTITUDE_TARGET whose time_boot_ms is at least the frame's, or after
            --lockstep-timeout-s of wall time (counted). t_sim stays 0 until every aircraft
            has received a setpoint. HEARTBEAT keeps 1 Hz of wall time in both.

exit status:
  0    clean stop: SIGINT, SIGTERM or --max-sim-time-s reached
  1    internal error (a traceback is on stderr)
  2    bad arguments or scenario file (the message names the option, file or field)
"""


def _positive(text: str) -> float:
    value = float(text)
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def _port(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a UDP port 0..65535, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (``--help`` documents every option)."""
    p = program_parser("fake-autopilot", _DESCRIPTION, EPILOG)
    p.add_argument(
        "--aircraft", type=int, default=1, metavar="N", help="number of aircraft (default 1)"
    )
    p.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        metavar="SCENARIO",
        help="scenario TOML file (its home, aircraft, airframe, obstacles); default: N aircraft "
        "in AUTO.LOITER near the PX4 default home",
    )
    p.add_argument(
        "--clock",
        choices=("realtime", "lockstep"),
        default="realtime",
        help="how simulated time advances (default realtime; see below)",
    )
    p.add_argument(
        "--speedup",
        type=_positive,
        default=1.0,
        metavar="K",
        help="realtime clock: simulated seconds per wall second (default 1)",
    )
    p.add_argument(
        "--control-rate-hz",
        type=_positive,
        default=50.0,
        metavar="HZ",
        help="control period: lockstep frame rate and the API link's LOCAL_POSITION_NED and "
        "ATTITUDE rate (default 50; must divide the physics rate)",
    )
    p.add_argument(
        "--physics-rate-hz",
        type=_positive,
        default=250.0,
        metavar="HZ",
        help="fixed RK4 physics step rate (default 250)",
    )
    p.add_argument(
        "--lockstep-timeout-s",
        type=_positive,
        default=1.0,
        metavar="S",
        help="lockstep: wall seconds to wait for every answer before advancing anyway "
        "(counted and logged; default 1)",
    )
    p.add_argument(
        "--pin-cpu",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="pin the process to one CPU (the lowest allowed; reported as 'cpu' in READY). "
        "Default: on for lockstep (pin the controller to the same CPU), off for realtime",
    )
    p.add_argument(
        "--gcs-remote-port",
        type=_port,
        default=14550,
        metavar="PORT",
        help="remote port every GCS link sends to (default 14550; 0: none)",
    )
    p.add_argument(
        "--api-remote-port",
        type=_port,
        default=14540,
        metavar="PORT",
        help="remote port of aircraft 0's API link; aircraft i sends to PORT+i (default 14540; "
        "0: none)",
    )
    p.add_argument(
        "--api-local-port",
        type=_port,
        default=14580,
        metavar="PORT",
        help="API link of aircraft i binds PORT+i (default 14580; 0: ephemeral)",
    )
    p.add_argument(
        "--gcs-local-port",
        type=_port,
        default=18570,
        metavar="PORT",
        help="GCS link of aircraft i binds PORT+i (default 18570; 0: ephemeral)",
    )
    p.add_argument(
        "--bind-address",
        default="127.0.0.1",
        metavar="ADDR",
        help="address every link binds (default 127.0.0.1). Datagrams from outside loopback "
        "are dropped unless this is set to a non-loopback address",
    )
    p.add_argument(
        "--remote-host",
        default="127.0.0.1",
        metavar="ADDR",
        help="host of the default remotes (default 127.0.0.1)",
    )
    p.add_argument("--tlog", type=Path, metavar="PATH", help="write every frame to a .tlog")
    p.add_argument(
        "--events",
        type=Path,
        metavar="PATH",
        help="JSON lines: start, mode changes, collisions, rejected setpoints, lockstep "
        "timeouts, parameter and mission changes, final summary",
    )
    p.add_argument(
        "--truth",
        type=Path,
        metavar="PATH",
        help="CSV of true states per control period (t_s, aircraft, north_m, east_m, down_m, "
        "airspeed_m_s, gamma_rad, heading_rad, roll_rad, pitch_rad, thrust_frac, mode)",
    )
    p.add_argument(
        "--max-sim-time-s",
        type=_positive,
        metavar="S",
        help="stop after S simulated seconds (default: run until SIGINT/SIGTERM)",
    )
    p.add_argument("--quiet", action="store_true", help="print only the READY and SUMMARY lines")
    return p


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    """Turn parsed arguments into an :class:`EmulatorConfig` (raises ConfigError)."""
    try:
        clock = ClockParams(
            physics_rate_hz=args.physics_rate_hz,
            control_rate_hz=args.control_rate_hz,
            speedup=args.speedup,
            lockstep_timeout_s=args.lockstep_timeout_s,
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    pin = args.pin_cpu if args.pin_cpu is not None else args.clock == "lockstep"
    ports = PortPlan(
        bind_address=args.bind_address,
        remote_host=args.remote_host,
        gcs_remote_port=args.gcs_remote_port,
        api_remote_base=args.api_remote_port,
        api_local_base=args.api_local_port,
        gcs_local_base=args.gcs_local_port,
    )
    return EmulatorConfig(
        n_aircraft=args.aircraft,
        scenario_path=args.scenario,
        clock_mode=args.clock,
        clock=clock,
        pin_cpu=pin,
        ports=ports,
        tlog_path=args.tlog,
        events_path=args.events,
        truth_path=args.truth,
        duration_s=args.max_sim_time_s,
        quiet=args.quiet,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Console-script entry: parse, load the scenario, run; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)  # exits with 2 on bad arguments
    try:
        config = config_from_args(args)
        if config.scenario_path is not None:
            scenario = load_scenario(config.scenario_path)
        else:
            scenario = default_scenario(config.n_aircraft)
        if not config.quiet:
            print(
                f"fake-autopilot: {config.n_aircraft} aircraft, {config.clock_mode} clock, "
                f"physics {config.clock.physics_rate_hz:g} Hz, control "
                f"{config.clock.control_rate_hz:g} Hz",
                file=sys.stderr,
            )
        return run(config, scenario)
    except (ConfigError, ScenarioError) as exc:
        print(f"fake-autopilot: error: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    except Exception:
        traceback.print_exc()
        print("fake-autopilot: internal error", file=sys.stderr)
        return int(ExitCode.INTERNAL_ERROR)


if __name__ == "__main__":
    sys.exit(main())
