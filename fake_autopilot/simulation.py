"""The simulation core: N aircraft, their autopilot logic and the world, on one simulated clock.

A :class:`Simulation` holds the fleet (each aircraft's airframe, true state and, optionally, its
:class:`~fake_autopilot.vehicle.Vehicle` state machine), the world (obstacles, collision
judging) and the simulated time, and advances them in fixed physics steps with one call,
:meth:`Simulation.step`. It reads no clock, touches no socket or file and knows no MAVLink:
the emulator's realtime and lockstep shells and the in-process flight
(``tools.simulation.inprocess``) drive the
same object, and the same calls give the same floats.

Two ways to say what the aircraft fly:

- with vehicles: each aircraft's vehicle logic (failsafe timers, mission progress, the command
  it flies: the offboard setpoint or its own guidance) runs at every control-period boundary,
  like an autopilot's navigation loop, and at the next step after :meth:`Simulation.wake` (a
  command, a setpoint or a parameter reached the aircraft); the physics holds that command;
- without vehicles: the caller passes the (N, 3) command array (``COMMAND_COLUMNS``) every
  aircraft holds over the steps of the call, as a perfect offboard link would deliver it.

The states of the fleet live in one (N, 9) array (``STATE_COLUMNS``) advanced by the compiled
fleet kernel (:func:`~fake_autopilot.dynamics.advance_fleet`): one call per step (per call
without vehicles, however many steps) when every aircraft flies the same airframe, one per
aircraft otherwise. After each physics step the world is judged: a
:class:`~fake_autopilot.world.CollisionScreen` pass over the positions first, :func:`judge` per
step only when someone is near the ground, a tower or another aircraft; an ongoing collision is
reported once, when it starts, stamped with the time of the step that found it.

Wind and reported-state errors: each aircraft flies in its own
:class:`~fake_autopilot.wind.WindParams` (mean wind plus gusts, a
:class:`~fake_autopilot.wind.WindField` for the fleet) and reports its position and velocity
with its own :class:`~fake_autopilot.gps_noise.GpsNoiseParams` errors. The states are relative
to the air mass (airspeed, flight-path angle and course through the air); the positions are
ground positions, moved by the air-relative velocity plus the wind; the velocities the
simulation gives (:attr:`StepResult.velocity_ned_m_s`, :meth:`Simulation.ground_velocity_ned_m_s`)
are ground velocities. In still air the kernel is called without a wind array, so the floats are
those of the air-relative model alone. The errors touch only what
:meth:`Simulation.reported_position_ned_m` and :meth:`Simulation.reported_velocity_ned_m_s`
give (what telemetry reports), never the truth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import (
    COMMAND_COLUMNS,
    AttitudeCommand,
    PlaneState,
    advance_fleet,
    state_array,
    states_from_array,
    velocity_ned_m_s,
)
from fake_autopilot.gps_noise import GpsNoise, GpsNoiseParams
from fake_autopilot.vehicle import Vehicle, VehicleEvent
from fake_autopilot.wind import WindField, WindParams
from fake_autopilot.world import (
    PAIR_TREE_MIN_AIRCRAFT,
    CollisionEvent,
    CollisionKey,
    CollisionScreen,
    World,
    judge,
)

__all__ = ["AircraftEvent", "Simulation", "StepResult"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class AircraftEvent:
    """What one aircraft's vehicle logic reported (mode change, STATUSTEXT, mission progress)."""

    aircraft: int
    t_s: float
    event: VehicleEvent


class StepResult(NamedTuple):
    """What one :meth:`Simulation.step` call did (a named tuple: built once per control
    period, it must cost next to nothing).

    Attributes
    ----------
    t_s : float
        Simulated time after the call.
    states : ndarray, shape (N, 9)
        True states after the call (columns ``STATE_COLUMNS``, NED); a copy.
    velocity_ned_m_s : ndarray, shape (N, 3)
        Ground NED velocities of those states: their air-relative velocities (the floats of
        ``dynamics.velocity_ned_m_s``) plus the wind at that time (nothing added in still air).
    vehicle_events : tuple of AircraftEvent
        Vehicle reports, in order, stamped with the time the vehicle logic ran.
    collisions : tuple of CollisionEvent
        Collisions (ground contact included) that started, stamped with their step's time.
    """

    t_s: float
    states: FloatArray
    velocity_ned_m_s: FloatArray
    vehicle_events: tuple[AircraftEvent, ...]
    collisions: tuple[CollisionEvent, ...]


class Simulation:
    """N aircraft and the world, advanced in fixed physics steps; see the module docstring.

    Parameters
    ----------
    world : World
        Obstacles and collision distance.
    airframes : sequence of Airframe
        One per aircraft.
    states : sequence of PlaneState
        Initial true states, one per aircraft.
    physics_dt_s : float
        Length of one physics step; the time after k steps is ``k * physics_dt_s``.
    vehicles : sequence of Vehicle, optional
        One per aircraft (configured); without them :meth:`step` takes the commands.
    steps_per_period : int
        Physics steps per control period: the vehicle logic runs when the step count is a
        multiple of it.
    winds : sequence of WindParams, optional
        The wind of each aircraft (default: still air); its gusts' reference airspeed is the
        aircraft's cruise airspeed.
    gps_noise : sequence of GpsNoiseParams, optional
        The errors of each aircraft's reported position and velocity (default: none).
    """

    def __init__(
        self,
        world: World,
        airframes: Sequence[Airframe],
        states: Sequence[PlaneState],
        physics_dt_s: float,
        *,
        vehicles: Sequence[Vehicle] | None = None,
        steps_per_period: int = 1,
        winds: Sequence[WindParams] | None = None,
        gps_noise: Sequence[GpsNoiseParams] | None = None,
    ) -> None:
        n = len(states)
        if len(airframes) != n or any(
            extra is not None and len(extra) != n for extra in (vehicles, winds, gps_noise)
        ):
            raise ValueError(
                f"{n} states need as many airframes (and vehicles, winds, GPS noises, if any)"
            )
        if not (isinstance(steps_per_period, int) and steps_per_period >= 1):
            raise ValueError(f"steps_per_period must be an int >= 1, got {steps_per_period!r}")
        self.world = world
        self.physics_dt_s = float(physics_dt_s)
        self.steps_per_period = steps_per_period
        self.steps = 0
        self.t_s = 0.0
        self.vehicles: tuple[Vehicle, ...] | None = None if vehicles is None else tuple(vehicles)
        self._airframes = list(airframes)
        self._shared: Airframe | None = None
        self._airframes_changed()
        self._wind = WindField(
            [WindParams()] * n if winds is None else winds,
            [af.airspeed_cruise_m_s for af in self._airframes],
            self.physics_dt_s,
        )
        self._wind_steps: dict[int, FloatArray] = {}
        self._gps = GpsNoise(
            [GpsNoiseParams()] * n if gps_noise is None else gps_noise, self.physics_dt_s
        )
        self._array = state_array(states)
        self._next = self._array.copy()
        self._velocity = np.zeros((n, 3))
        self._states: list[PlaneState] | None = list(states)
        self._screen = CollisionScreen(world)
        self._ongoing: frozenset[CollisionKey] = frozenset()
        self._tracks: dict[int, FloatArray] = {}
        self._cmd_array = np.zeros((n, len(COMMAND_COLUMNS)))
        self._commands = [AttitudeCommand(0.0, 0.0, 0.0)] * n
        self._awake = [True] * n
        if self.vehicles is not None:
            for i, vehicle in enumerate(self.vehicles):
                self._set_command(i, vehicle.command(states[i], self._airframes[i], 0.0))

    # -- reading ------------------------------------------------------------------------------
    @property
    def n_aircraft(self) -> int:
        """Number of aircraft N."""
        return len(self._airframes)

    def state(self, index: int) -> PlaneState:
        """True state of aircraft ``index`` now."""
        if self._states is None:
            self._states = states_from_array(self._array)
        return self._states[index]

    def command(self, index: int) -> AttitudeCommand:
        """The command aircraft ``index`` flies (with vehicles: what its logic decided last)."""
        if self.vehicles is None:
            return AttitudeCommand(*self._cmd_array[index].tolist())
        return self._commands[index]

    def airframe(self, index: int) -> Airframe:
        """The airframe aircraft ``index`` flies."""
        return self._airframes[index]

    def wind(self, index: int) -> WindParams:
        """The wind parameters of aircraft ``index``."""
        return self._wind.params(index)

    def gps_noise(self, index: int) -> GpsNoiseParams:
        """The reported-state error parameters of aircraft ``index``."""
        return self._gps.params(index)

    def wind_ned_m_s(self, index: int) -> tuple[float, float, float]:
        """The wind (NED, m/s) aircraft ``index`` is in now (the one its next step flies in)."""
        wn, we, wd = self._wind.now_ned_m_s[index].tolist()
        return wn, we, wd

    def ground_velocity_ned_m_s(self, index: int) -> tuple[float, float, float]:
        """True ground velocity (NED, m/s) of aircraft ``index`` now: air-relative plus wind
        (in still air, or crashed, exactly ``dynamics.velocity_ned_m_s`` of its state)."""
        state = self.state(index)
        vn, ve, vd = velocity_ned_m_s(state)
        if self._wind.still or state.crashed:
            return vn, ve, vd
        wn, we, wd = self.wind_ned_m_s(index)
        return vn + wn, ve + we, vd + wd

    def reported_position_ned_m(self, index: int) -> tuple[float, float, float]:
        """Position (NED, m) of aircraft ``index`` as telemetry reports it: the truth plus its
        GPS error (exactly the truth without noise)."""
        s = self.state(index)
        if self._gps.quiet:
            return s.north_m, s.east_m, s.down_m
        en, ee, ed = self._gps.position_error_ned_m[index].tolist()
        return s.north_m + en, s.east_m + ee, s.down_m + ed

    def reported_velocity_ned_m_s(self, index: int) -> tuple[float, float, float]:
        """Ground velocity (NED, m/s) of aircraft ``index`` as telemetry reports it."""
        vn, ve, vd = self.ground_velocity_ned_m_s(index)
        if self._gps.quiet:
            return vn, ve, vd
        en, ee, ed = self._gps.velocity_error_ned_m_s[index].tolist()
        return vn + en, ve + ee, vd + ed

    # -- changing -----------------------------------------------------------------------------
    def set_airframe(self, index: int, airframe: Airframe) -> None:
        """Fly ``airframe`` for aircraft ``index`` from the next step on."""
        self._airframes[index] = airframe
        self._airframes_changed()
        self._wind.set(index, self._wind.params(index), airframe.airspeed_cruise_m_s)

    def set_wind(self, index: int, wind: WindParams) -> None:
        """Fly aircraft ``index`` in ``wind`` from the next step on."""
        self._wind.set(index, wind, self._airframes[index].airspeed_cruise_m_s)

    def set_gps_noise(self, index: int, noise: GpsNoiseParams) -> None:
        """Report aircraft ``index``'s position and velocity with ``noise`` from now on."""
        self._gps.set(index, noise)

    def wake(self, index: int) -> None:
        """Run the vehicle logic of aircraft ``index`` at the next step (something reached it)."""
        self._awake[index] = True

    # -- advancing ----------------------------------------------------------------------------
    def step(self, commands: FloatArray | None = None, n_steps: int = 1) -> StepResult:
        """Advance every aircraft ``n_steps`` physics steps and judge the world after each.

        ``commands`` (N, 3), without vehicles only: what every aircraft holds over the steps
        (None: the commands of the previous call, zero before any). With vehicles, their logic
        decides the commands, at each period boundary and after :meth:`wake`.

        Raises
        ------
        ValueError
            Commands given to a simulation with vehicles, a bad ``n_steps``, or a state or
            command the dynamics reject (the fleet's states are then left as they were; the
            gust filters have moved on by the steps).
        """
        if not (isinstance(n_steps, int) and n_steps >= 1):
            raise ValueError(f"n_steps must be an int >= 1, got {n_steps!r}")
        collisions: list[CollisionEvent] = []
        if self.vehicles is None:
            if commands is not None:
                self._cmd_array[:] = commands
            self._advance(n_steps, collisions)
            return self._result((), collisions)
        if commands is not None:
            raise ValueError("with vehicles, the vehicle logic decides the commands")
        reports: list[AircraftEvent] = []
        for _ in range(n_steps):
            self._run_vehicle_logic(reports)
            self._advance(1, collisions)
        return self._result(tuple(reports), collisions)

    def _run_vehicle_logic(self, reports: list[AircraftEvent]) -> None:
        assert self.vehicles is not None
        boundary = self.steps % self.steps_per_period == 0
        t = self.t_s
        for i, vehicle in enumerate(self.vehicles):
            if boundary or self._awake[i]:
                self._awake[i] = False
                state = self.state(i)
                reports.extend(AircraftEvent(i, t, ev) for ev in vehicle.tick(state, t))
                self._set_command(i, vehicle.command(state, self._airframes[i], t))

    def _set_command(self, index: int, command: AttitudeCommand) -> None:
        if command != self._commands[index]:
            self._commands[index] = command
            self._cmd_array[index] = (command.roll_rad, command.pitch_rad, command.thrust_frac)

    def _advance(self, n_steps: int, collisions: list[CollisionEvent]) -> None:
        """The physics of ``n_steps`` steps into the spare array, then the world judged.

        The new states replace the current ones only once every aircraft is done, so a step
        that raises leaves the fleet as it was.
        """
        track = self._tracks.get(n_steps)
        if track is None:
            track = self._tracks[n_steps] = np.empty((n_steps, self.n_aircraft, 3))
        dt = self.physics_dt_s
        wind = None
        if not self._wind.still:
            wind = self._wind_steps.get(n_steps)
            if wind is None:
                wind = self._wind_steps[n_steps] = np.empty((n_steps, self.n_aircraft, 3))
            self._wind.advance(wind)
        if self._shared is not None:
            advance_fleet(
                self._array,
                self._cmd_array,
                self._shared,
                dt,
                n_steps,
                out=self._next,
                track=track,
                velocity=self._velocity,
                wind=wind,
            )
        else:
            for i, airframe in enumerate(self._airframes):
                row = slice(i, i + 1)
                advance_fleet(
                    self._array[row],
                    self._cmd_array[row],
                    airframe,
                    dt,
                    n_steps,
                    out=self._next[row],
                    track=track[:, row],
                    velocity=self._velocity[row],
                    wind=None if wind is None else wind[:, row],
                )
        if wind is not None:  # the ground velocity; an aircraft on the ground stays still
            self._velocity += self._wind.now_ned_m_s * (self._next[:, 8:9] == 0.0)
        if not self._gps.quiet:
            self._gps.advance(n_steps)
        self._array, self._next = self._next, self._array
        self._states = None
        t0 = self.t_s
        self.steps += n_steps
        self.t_s = self.steps * dt
        if self._screen.clear(track):  # nobody near the ground, a tower or another aircraft
            self._ongoing = frozenset()
            return
        small = self.n_aircraft < PAIR_TREE_MIN_AIRCRAFT
        for s in range(n_steps):
            positions = track[s].tolist() if small else track[s].copy()
            verdict = judge(positions, self.world, t0 + (s + 1) * dt, self._ongoing)
            self._ongoing = verdict.ongoing
            collisions.extend(verdict.events)

    def _result(
        self, reports: tuple[AircraftEvent, ...], collisions: list[CollisionEvent]
    ) -> StepResult:
        return StepResult(
            self.t_s, self._array.copy(), self._velocity.copy(), reports, tuple(collisions)
        )

    def _airframes_changed(self) -> None:
        first = self._airframes[0] if self._airframes else None
        same = all(af == first for af in self._airframes)
        self._shared = first if same else None
