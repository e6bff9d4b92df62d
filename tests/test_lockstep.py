"""Lockstep clock end to end: determinism, the attach rule, and counted timeouts.

The emulator runs as a separate process; the minimal pymavlink responder of
``tools.bench_emulator`` answers every telemetry frame with a SET_ATTITUDE_TARGET computed only
from the frame's stamp, and switches the aircraft to OFFBOARD after 1.2 s of simulated time so
that its setpoints are flown.
"""

from __future__ import annotations

import pytest

from tests.emulator_harness import running_emulator, wait_for
from tools.bench_emulator import FrameRecord, respond, setpoint_for

N_AIRCRAFT = 3
FRAMES = 200  # 4 s of simulated time at 50 Hz
OFFBOARD_AT = 60  # 1.2 s: the offboard gate needs > 2 Hz for >= 1 s of simulated time


def _run_once() -> tuple[list[FrameRecord], list[dict]]:
    with running_emulator(n_aircraft=N_AIRCRAFT, clock="lockstep") as emu:
        records = respond(
            [emu.api_port(i) for i in range(N_AIRCRAFT)],
            [emu.remote_api_port(i) for i in range(N_AIRCRAFT)],
            frames=FRAMES,
            offboard_at_frame=OFFBOARD_AT,
        )
        assert emu.stop() == 0
        return records, emu.events()


def _table(records: list[FrameRecord]) -> dict[tuple[int, int], tuple[float, ...]]:
    return {(r.aircraft, r.time_boot_ms): r.values for r in records}


@pytest.mark.slow
def test_two_lockstep_runs_give_identical_telemetry():
    first, events = _run_once()
    second, _ = _run_once()
    a, b = _table(first), _table(second)
    assert len(a) == N_AIRCRAFT * FRAMES
    assert a == b
    # Frames advance by exactly one control period (20 ms) from t = 0.
    for i in range(N_AIRCRAFT):
        stamps = sorted(t for (k, t) in a if k == i)
        assert stamps == [20 * n for n in range(FRAMES)]
    # The setpoints were flown: every aircraft entered OFFBOARD and its roll follows the
    # responder's weave (the default airframe's roll lag is 0.15 s).
    modes = [e for e in events if e["event"] == "mode" and e["new"] == "OFFBOARD"]
    assert sorted(e["aircraft"] for e in modes) == list(range(N_AIRCRAFT))
    for (i, t_ms), values in a.items():
        if t_ms >= 2500:
            assert values[6] == pytest.approx(setpoint_for(t_ms, i)[0], abs=0.05)
    summary = [e for e in events if e["event"] == "summary"][-1]
    assert summary["lockstep_timeouts"] == 0 and summary["rejected_setpoints"] == 0


def test_time_stands_still_until_every_aircraft_has_a_controller():
    with running_emulator(n_aircraft=2, clock="lockstep") as emu:
        # Only aircraft 0 answers: the clock must not move, however many frames go by.
        records = respond([emu.api_port(0)], [emu.remote_api_port(0)], wall_limit_s=1.5)
        assert len(records) == 1 and records[0].time_boot_ms == 0
        both = respond(
            [emu.api_port(0), emu.api_port(1)],
            [emu.remote_api_port(0), emu.remote_api_port(1)],
            frames=10,
        )
        assert max(r.time_boot_ms for r in both) >= 9 * 20
        emu.stop()


def test_a_silent_controller_costs_counted_timeouts_not_a_hang():
    timeout_s = 0.2
    with running_emulator(
        n_aircraft=1, clock="lockstep", extra_args=["--lockstep-timeout", str(timeout_s)]
    ) as emu:
        records = respond(
            [emu.api_port(0)], [emu.remote_api_port(0)], stop_answering_after=5, wall_limit_s=2.0
        )
        stamps = sorted({r.time_boot_ms for r in records})
        # Five answered frames, then the clock keeps advancing one period per timeout.
        assert stamps[:6] == [0, 20, 40, 60, 80, 100]
        assert len(stamps) > 7
        timeouts = wait_for(lambda: [e for e in emu.events() if e["event"] == "lockstep_timeout"])
        assert timeouts[0]["missing"] == [0]
        assert emu.stop() == 0
        summary = emu.summary_line
        assert summary is not None
        count = int(summary.split("lockstep_timeouts=")[1].split()[0])
        assert count >= len(stamps) - 6
