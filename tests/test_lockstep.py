"""Lockstep clock end to end (determinism, the attach rule, counted timeouts) and the pure
realtime/lockstep drivers of ``fake_autopilot.clock``.

The emulator runs as a separate process; the minimal pymavlink responder of
``tools.bench.emulator`` answers every telemetry frame with a SET_ATTITUDE_TARGET computed only
from the frame's stamp, and switches the aircraft to OFFBOARD after 1.2 s of simulated time so
that its setpoints are flown.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fake_autopilot.clock import ClockParams, GateDecision, LockstepGate, RealtimeClock
from tests.emulator_harness import running_emulator, wait_for
from tools.bench.emulator import FrameRecord, respond, setpoint_for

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
        n_aircraft=1, clock="lockstep", extra_args=["--lockstep-timeout-s", str(timeout_s)]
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


# --------------------------------------------------------------------------- pure drivers


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from([1.0, 2.0, 4.0, 10.0]),
    st.lists(st.floats(0.0, 0.05), min_size=1, max_size=200),
)
def test_realtime_clock_tracks_wall_times_speedup_on_absolute_deadlines(speedup, gaps):
    params = ClockParams(speedup=speedup)
    clock = RealtimeClock(params, start_wall_s=100.0)
    wall = 100.0
    for gap in gaps:  # arbitrary wake-up jitter, never a long stall
        wall += gap
        clock.advance(clock.steps_due(wall))
        # Never ahead of the wall clock, never more than one step behind it.
        target = (wall - 100.0) * speedup
        assert clock.t_sim_s <= target + 1e-9
        assert target - clock.t_sim_s < params.physics_dt_s + 1e-9
        assert clock.next_step_wall_s() > wall - 1e-12
    assert clock.slips == 0


def test_realtime_clock_rebases_after_a_stall_instead_of_spiralling():
    params = ClockParams()
    clock = RealtimeClock(params, start_wall_s=0.0, max_lag_s=0.5)
    clock.advance(clock.steps_due(10.0))  # ten seconds of stall
    assert clock.slips == 1
    assert clock.t_sim_s == pytest.approx(0.5)
    assert clock.steps_due(10.0) == 0  # the rest is forgotten, not replayed
    clock.advance(clock.steps_due(10.1))
    assert clock.t_sim_s == pytest.approx(0.6)


def test_clock_params_reject_what_cannot_be_a_whole_number_of_steps():
    with pytest.raises(ValueError, match="multiple"):
        ClockParams(physics_rate_hz=250.0, control_rate_hz=60.0)
    with pytest.raises(ValueError):
        ClockParams(speedup=float("nan"))
    assert ClockParams().steps_per_period == 5


def test_lockstep_gate_waits_for_attachment_then_every_answer():
    gate = LockstepGate(2, timeout_s=1.0)
    gate.frame_sent(0, 0.0)
    gate.on_setpoint(0, 0)
    assert gate.decide(50.0) is GateDecision.WAIT  # aircraft 1 has no controller: no timeout
    gate.frame_sent(0, 50.0)  # the repeated t = 0 frame keeps aircraft 0's answer
    gate.on_setpoint(1, 0)
    assert gate.complete and gate.decide(50.0) is GateDecision.ADVANCE
    gate.frame_sent(20, 50.1)
    gate.on_setpoint(0, 20)
    gate.on_setpoint(1, 0)  # a late answer to the previous frame does not count
    assert gate.decide(50.5) is GateDecision.WAIT
    assert gate.deadline_wall_s() == pytest.approx(51.1)
    assert gate.decide(51.1) is GateDecision.TIMEOUT
    assert gate.timeouts == 1 and gate.last_missing == (1,)
