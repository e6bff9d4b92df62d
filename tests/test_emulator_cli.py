"""The emulator's command line: help, exit codes, scenario errors, clean shutdown."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess

import pytest

from fake_autopilot.__main__ import build_parser, main
from tests.emulator_harness import REPO_ROOT, emulator_command, running_emulator, wait_for

OPTIONS = (
    "SCENARIO",
    "--aircraft",
    "--clock",
    "--speedup",
    "--control-rate-hz",
    "--physics-rate-hz",
    "--lockstep-timeout-s",
    "--pin-cpu",
    "--no-pin-cpu",
    "--gcs-remote-port",
    "--api-remote-port",
    "--api-local-port",
    "--gcs-local-port",
    "--bind-address",
    "--tlog",
    "--events",
    "--truth",
    "--max-sim-time-s",
    "--quiet",
)


def _run(args: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        emulator_command(args),
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        stdin=subprocess.DEVNULL,
    )


def test_help_lists_and_explains_every_option():
    done = _run(["--help"])
    assert done.returncode == 0
    text = done.stdout
    for option in OPTIONS:
        assert option in text, option
    # Every option the parser knows has a help text of its own.
    for action in build_parser()._actions:
        if action.option_strings and action.dest != "help":
            assert action.help, action.option_strings
    assert "14550" in text and "14540" in text and "18570" in text and "14580" in text
    # The exit statuses it can return, from the one table of every program.
    assert "exit status:" in text and "  2    bad arguments" in text


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--aircraft", "0"], "--aircraft"),
        (["--aircraft", "255"], "--aircraft"),
        (["--speedup", "nan"], "--speedup"),
        (["--physics-rate-hz", "250", "--control-rate-hz", "70"], "multiple"),
        (["--clock", "sundial"], "--clock"),
        (["--gcs-remote-port", "70000"], "--gcs-remote-port"),
        (["--max-sim-time-s", "-1"], "--max-sim-time-s"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(args, needle, capsys):
    with pytest.raises(SystemExit) as raised:
        code = main([*args, "--quiet"])
        raise SystemExit(code)
    assert raised.value.code == 2
    assert needle in capsys.readouterr().err


def test_bad_scenario_exits_2_naming_the_file_and_field(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(
        "[[aircraft]]\nnorth_m = 0.0\neast_m = 0.0\nalt_m = 100.0\nairspeed_m_s = 'fast'\n"
    )
    done = _run([str(path), "--quiet"])
    assert done.returncode == 2
    assert str(path) in done.stderr
    assert "airspeed_m_s" in done.stderr
    assert "READY" not in done.stdout
    missing = _run([str(tmp_path / "absent.toml"), "--quiet"])
    assert missing.returncode == 2 and "absent.toml" in missing.stderr


def test_scenario_with_fewer_aircraft_than_asked_exits_2(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text("[[aircraft]]\nnorth_m = 0.0\neast_m = 0.0\nalt_m = 100.0\n")
    done = _run([str(path), "--aircraft", "2", "--quiet"])
    assert done.returncode == 2 and "aircraft" in done.stderr


def _summary_fields(line: str) -> dict[str, str]:
    return dict(re.findall(r"(\w+)=(\S+)", line))


def test_sigterm_stops_cleanly_with_the_summary_line(tmp_path):
    with running_emulator(n_aircraft=2, workdir=tmp_path, truth=True) as emu:
        wait_for(lambda: len(emu.truth_path.read_text().splitlines()) > 10)
        assert emu.stop(signal.SIGTERM) == 0
        fields = _summary_fields(emu.summary_line or "")
        assert fields["aircraft"] == "2" and fields["clock"] == "realtime"
        for key in (
            "sim_time_s",
            "wall_time_s",
            "x_realtime",
            "datagrams_out",
            "bad_frames",
            "rejected_setpoints",
            "lockstep_timeouts",
            "collisions",
        ):
            assert key in fields
        assert float(fields["sim_time_s"]) > 0
        events = emu.events()
        assert events[0]["event"] == "start" and events[-1]["event"] == "summary"
        header, *rows = emu.truth_path.read_text().splitlines()
        assert header.split(",") == _documented_truth_columns()
        assert {row.split(",")[1] for row in rows} == {"0", "1"}
        assert all(row.endswith("AUTO_LOITER") for row in rows)


def _documented_truth_columns() -> list[str]:
    """The columns ``--help`` promises for the ``--truth`` CSV (the list in parentheses)."""
    (truth,) = [a for a in build_parser()._actions if a.dest == "truth"]
    columns = re.fullmatch(r"CSV of true states per control period \((.*)\)", truth.help)
    assert columns is not None, truth.help
    return columns.group(1).split(", ")


def test_sigint_and_duration_also_exit_0(tmp_path):
    with running_emulator(n_aircraft=1) as emu:
        assert emu.stop(signal.SIGINT) == 0
        assert emu.summary_line is not None
    events = tmp_path / "ev.jsonl"
    done = _run(
        [
            "--max-sim-time-s",
            "2",
            "--speedup",
            "4",
            "--gcs-remote-port",
            "0",
            "--api-remote-port",
            "0",
            "--api-local-port",
            "0",
            "--gcs-local-port",
            "0",
            "--events",
            str(events),
            "--quiet",
        ]
    )
    assert done.returncode == 0, done.stderr
    ready, summary = done.stdout.splitlines()
    assert ready.startswith("READY ") and summary.startswith("SUMMARY ")
    assert json.loads(ready[6:])["aircraft"][0]["sysid"] == 1
    assert float(_summary_fields(summary)["sim_time_s"]) == pytest.approx(2.0, abs=0.005)


def test_lockstep_pins_one_cpu_by_default_and_reports_it():
    with running_emulator(n_aircraft=1, clock="lockstep") as emu:
        cpu = emu.ready["cpu"]
        assert cpu in os.sched_getaffinity(0)
        assert os.sched_getaffinity(emu.proc.pid) == {cpu}
    with running_emulator(n_aircraft=1, clock="lockstep", extra_args=["--no-pin-cpu"]) as emu:
        assert emu.ready["cpu"] is None
    with running_emulator(n_aircraft=1) as emu:
        assert emu.ready["cpu"] is None
