"""Telemetry streams of one link, scheduled in simulated time (sans-IO).

Each link owns one :class:`TelemetryService` with a profile (PX4's stream tables): ``"normal"``
for the GCS link and ``"onboard"`` for the API link, with PX4's default rates. Every rate can be
changed per link with SET_MESSAGE_INTERVAL and read back with GET_MESSAGE_INTERVAL; those
commands are decoded by the command service, which calls :meth:`TelemetryService.set_interval`,
:meth:`TelemetryService.message_interval` and :meth:`TelemetryService.request` (REQUEST_MESSAGE,
REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION) of the link the command came in on.

The service never reads a clock: :meth:`poll` gets ``now_s`` (= ``t_sim``) and a
:class:`VehicleSample` of the true state and returns the messages due, all stamped with
``t_sim`` (``time_boot_ms``/``time_usec``). Schedules run in integer microseconds of simulated
time with absolute deadlines, so rates do not drift and two runs emit identical streams.

Message contents: SYS_STATUS with every sensor of the health rule
present, enabled and healthy (GYRO, ACCEL, MAG, ABS_PRESSURE, DIFF_PRESSURE, GPS, AHRS, GEOFENCE,
PREARM_CHECK); GPS_RAW_INT with a 3D fix and 12 satellites; ATTITUDE and ATTITUDE_QUATERNION of
the same attitude; LOCAL_POSITION_NED relative to home; GLOBAL_POSITION_INT (alt mm AMSL,
relative_alt mm above home, velocity cm/s NED, heading cdeg); VFR_HUD; HOME_POSITION (0.5 Hz and
on request); EXTENDED_SYS_STATE (landed state, fixed-wing); ATTITUDE_TARGET echoing the last
accepted setpoint; MISSION_CURRENT (1 Hz and at once on change); SYSTEM_TIME; AUTOPILOT_VERSION
on request (no FTP bit); WIND_COV on the onboard profile only (2 Hz), the wind the aircraft flies
in (mean plus gust, NED, what a converged estimator reports), with the variability and accuracy
fields unknown (NaN and 0, as the message defines).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from fake_autopilot.world import Home
from mavwire.attitude import euler_to_quaternion
from mavwire.codec import mavlink

M = mavlink

# -- identity --------------------------------------------------------------------------------
#: Capabilities advertised in AUTOPILOT_VERSION (no FTP: the emulator NAKs MAVLink FTP).
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
#: PX4 1.14.0 release: major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE_OFFICIAL.
FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
#: Sensors of MAVSDK's health rule, all present, enabled and healthy, plus
#: the geofence (a client such as MAVProxy reports a fence without its health bit as breached).
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_GEOFENCE
    | M.MAV_SYS_STATUS_PREARM_CHECK
)
GPS_SATELLITES = 12

# -- stream tables ---------------------------------------------------------------------------
#: Default rates in Hz, PX4 ``configure_streams_to_default()`` (normal, onboard).
DEFAULT_RATES_HZ: Mapping[str, Mapping[int, float]] = {
    "normal": {
        M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 15.0,
        M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
        M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
        M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 2.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    },
    "onboard": {
        M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: 10.0,
        M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
        M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
        M.MAVLINK_MSG_ID_VFR_HUD: 10.0,
        M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
        M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
        M.MAVLINK_MSG_ID_WIND_COV: 2.0,
    },
}
#: Messages the lockstep telemetry frame always carries (docs/architecture.md).
FRAME_MESSAGES = (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE)
#: Messages that exist only on request.
ON_REQUEST_ONLY = frozenset({M.MAVLINK_MSG_ID_AUTOPILOT_VERSION})


# -- inputs ----------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """The last accepted attitude setpoint, echoed by ATTITUDE_TARGET.

    ``q`` is (w, x, y, z); rates in rad/s; ``thrust_frac`` in [0, 1].
    """

    type_mask: int
    q: tuple[float, float, float, float]
    body_rates_rad_s: tuple[float, float, float]
    thrust_frac: float


@dataclass(frozen=True, slots=True)
class VehicleSample:
    """The vehicle state telemetry reports at one instant.

    Attributes
    ----------
    pos_ned_m, vel_ned_m_s : (float, float, float)
        Position relative to home and ground velocity, local NED, as the aircraft's GPS reports
        them (the truth plus its errors, if any).
    lat_deg, lon_deg, alt_amsl_m : float
        The same position in WGS-84 (from the scenario's home).
    roll_rad, pitch_rad, yaw_rad : float
        Euler attitude (ZYX), NED/FRD; yaw is the heading from north, clockwise.
    body_rates_rad_s : (float, float, float)
        Roll, pitch, yaw rates (body FRD).
    airspeed_m_s : float
        True airspeed, relative to the air mass (in still air the speed along the path).
    throttle_frac : float
        Thrust fraction in [0, 1].
    in_air : bool
        Flying (True) or on the ground (False) for EXTENDED_SYS_STATE.
    mission_seq, mission_total, mission_state : int
        MISSION_CURRENT fields (MISSION_STATE enum).
    attitude_target : AttitudeTarget or None
        Last accepted setpoint (None: ATTITUDE_TARGET not sent).
    wind_ned_m_s : (float, float, float)
        The wind the aircraft flies in, where the air moves (NED, WIND_COV).
    """

    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    body_rates_rad_s: tuple[float, float, float]
    airspeed_m_s: float
    throttle_frac: float
    in_air: bool = True
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = M.MISSION_STATE_NO_MISSION
    attitude_target: AttitudeTarget | None = None
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)


# -- pure helpers ----------------------------------------------------------------------------
def _int(value: float, lo: int, hi: int) -> int:
    """Round to an integer field, clamped to its range (NaN → 0: a field must stay packable)."""
    if value != value:  # NaN
        return 0
    return int(min(max(round(value), lo), hi))


def _heading_cdeg(yaw_rad: float) -> int:
    return _int(math.degrees(yaw_rad) % 360.0 * 100.0, 0, 35999)


def _boot_ms(now_s: float) -> int:
    return _int(now_s * 1000.0, 0, 2**63) & 0xFFFFFFFF


def _time_usec(now_s: float) -> int:
    return _int(now_s * 1e6, 0, 2**63)


def build_message(
    msg_id: int, s: VehicleSample, home: Home, now_s: float, unix_epoch_s: float, sysid: int
) -> mavlink.MAVLink_message | None:
    """Build one telemetry message of ``msg_id`` for sample ``s`` at ``t_sim = now_s``.

    Returns None for ids this service does not produce (and for ATTITUDE_TARGET before any
    setpoint). ``unix_epoch_s`` is the wall time at which ``t_sim`` was 0 (for SYSTEM_TIME);
    ``sysid`` fills AUTOPILOT_VERSION's ``uid``.
    """
    n, e, d = s.pos_ned_m
    vn, ve, vd = s.vel_ned_m_s
    p, q, r = s.body_rates_rad_s
    t_ms = _boot_ms(now_s)
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
        return M.MAVLink_attitude_message(t_ms, s.roll_rad, s.pitch_rad, s.yaw_rad, p, q, r)
    if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return M.MAVLink_local_position_ned_message(t_ms, n, e, d, vn, ve, vd)
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        qw, qx, qy, qz = euler_to_quaternion(s.roll_rad, s.pitch_rad, s.yaw_rad)
        return M.MAVLink_attitude_quaternion_message(t_ms, qw, qx, qy, qz, p, q, r, (0, 0, 0, 0))
    if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        return M.MAVLink_global_position_int_message(
            t_ms,
            _int(s.lat_deg * 1e7, -(2**31), 2**31 - 1),
            _int(s.lon_deg * 1e7, -(2**31), 2**31 - 1),
            _int(s.alt_amsl_m * 1000.0, -(2**31), 2**31 - 1),
            _int((s.alt_amsl_m - home.alt_amsl_m) * 1000.0, -(2**31), 2**31 - 1),
            _int(vn * 100.0, -32768, 32767),
            _int(ve * 100.0, -32768, 32767),
            _int(vd * 100.0, -32768, 32767),
            _heading_cdeg(s.yaw_rad),
        )
    if msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
        return M.MAVLink_vfr_hud_message(
            s.airspeed_m_s,
            math.hypot(vn, ve),
            _int(math.degrees(s.yaw_rad) % 360.0, 0, 359),
            _int(s.throttle_frac * 100.0, 0, 100),
            s.alt_amsl_m,
            -vd,
        )
    if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
        ground_speed = math.hypot(vn, ve)
        cog = math.atan2(ve, vn) if ground_speed > 0.0 else s.yaw_rad
        return M.MAVLink_gps_raw_int_message(
            _time_usec(now_s),
            M.GPS_FIX_TYPE_3D_FIX,
            _int(s.lat_deg * 1e7, -(2**31), 2**31 - 1),
            _int(s.lon_deg * 1e7, -(2**31), 2**31 - 1),
            _int(s.alt_amsl_m * 1000.0, -(2**31), 2**31 - 1),
            80,  # HDOP × 100
            120,  # VDOP × 100
            _int(ground_speed * 100.0, 0, 65534),
            _heading_cdeg(cog),
            GPS_SATELLITES,
            _int(s.alt_amsl_m * 1000.0, -(2**31), 2**31 - 1),
            500,  # h_acc mm
            800,  # v_acc mm
            200,  # vel_acc mm/s
            0,  # hdg_acc: not measured
            0,  # yaw: no dual-antenna GPS
        )
    if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
        return M.MAVLink_sys_status_message(
            SENSORS, SENSORS, SENSORS, 150, 12600, -1, 100, 0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
        return M.MAVLink_home_position_message(
            _int(home.lat_deg * 1e7, -(2**31), 2**31 - 1),
            _int(home.lon_deg * 1e7, -(2**31), 2**31 - 1),
            _int(home.alt_amsl_m * 1000.0, -(2**31), 2**31 - 1),
            0.0,
            0.0,
            0.0,
            (1.0, 0.0, 0.0, 0.0),
            0.0,
            0.0,
            0.0,
            _time_usec(now_s),
        )
    if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        landed = M.MAV_LANDED_STATE_IN_AIR if s.in_air else M.MAV_LANDED_STATE_ON_GROUND
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_FW, landed)
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_TARGET:
        t = s.attitude_target
        if t is None:
            return None
        return M.MAVLink_attitude_target_message(
            t_ms, t.type_mask, t.q, *t.body_rates_rad_s, t.thrust_frac
        )
    if msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
        return M.MAVLink_mission_current_message(
            _int(s.mission_seq, 0, 65535), _int(s.mission_total, 0, 65535), s.mission_state, 0
        )
    if msg_id == M.MAVLINK_MSG_ID_WIND_COV:
        wx, wy, wz = s.wind_ned_m_s
        nan = math.nan  # variability unknown; accuracy 0: unknown
        return M.MAVLink_wind_cov_message(
            _time_usec(now_s), wx, wy, wz, nan, nan, s.alt_amsl_m, 0.0, 0.0
        )
    if msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
        return M.MAVLink_system_time_message(_time_usec(unix_epoch_s + now_s), t_ms)
    if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return M.MAVLink_autopilot_version_message(
            CAPABILITIES,
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            (0,) * 8,
            (0,) * 8,
            (0,) * 8,
            0,
            0,
            sysid,
            (0,) * 18,
        )
    return None


# -- the service -----------------------------------------------------------------------------
@dataclass(slots=True)
class _Stream:
    interval_us: int  # > 0 running, -1 disabled
    next_due_us: int


def _advance(stream: _Stream, now_us: int) -> None:
    """Move a stream's absolute deadline to the first one after ``now_us``.

    After a stall the missed deadlines are dropped (no burst) and the phase is kept.
    """
    stream.next_due_us += stream.interval_us
    if stream.next_due_us <= now_us:
        missed = (now_us - stream.next_due_us) // stream.interval_us + 1
        stream.next_due_us += missed * stream.interval_us


class TelemetryService:
    """Per-link stream scheduler and on-request messages.

    Parameters
    ----------
    profile : {"normal", "onboard"}
        Default rate table (PX4's normal/onboard stream rates).
    home : Home
        Home position (HOME_POSITION, relative altitude).
    sysid : int
        The aircraft's system id (AUTOPILOT_VERSION uid).
    unix_epoch_s : float
        Wall-clock Unix time at which ``t_sim`` was 0 (SYSTEM_TIME only).
    overrides_hz : mapping of int to float, optional
        Default rates replacing the profile's (the API link runs LOCAL_POSITION_NED and
        ATTITUDE at the control rate); ``0`` disables a stream by default.
    """

    def __init__(
        self,
        profile: str,
        home: Home,
        sysid: int,
        unix_epoch_s: float = 0.0,
        overrides_hz: Mapping[int, float] | None = None,
    ) -> None:
        if profile not in DEFAULT_RATES_HZ:
            raise ValueError(f"unknown stream profile {profile!r}; use 'normal' or 'onboard'")
        rates = dict(DEFAULT_RATES_HZ[profile])
        for msg_id, hz in (overrides_hz or {}).items():
            if not (math.isfinite(hz) and hz >= 0.0):
                raise ValueError(f"stream rate for message {msg_id} must be >= 0 Hz, got {hz!r}")
            rates[msg_id] = hz
        self.profile = profile
        self.home = home
        self.sysid = sysid
        self.unix_epoch_s = unix_epoch_s
        self._default_us = {mid: self._hz_to_us(hz) for mid, hz in rates.items()}
        self._streams = {mid: _Stream(us, 0) for mid, us in self._default_us.items()}
        self._next_due_us = 0
        self._last_mission: tuple[int, int, int] | None = None
        self.sent = 0

    @staticmethod
    def _hz_to_us(hz: float) -> int:
        return -1 if hz <= 0.0 else max(1, round(1e6 / hz))

    # -- rate control (SET_MESSAGE_INTERVAL / GET_MESSAGE_INTERVAL) -------------------------
    def set_interval(self, msg_id: int, interval_us: float, now_s: float = 0.0) -> int:
        """Apply SET_MESSAGE_INTERVAL on this link; returns the MAV_RESULT for the COMMAND_ACK.

        Parameters
        ----------
        msg_id : int
            Message to change (command param 1).
        interval_us : float
            Command param 2: ``> 0`` interval in µs, ``0`` back to the profile default, ``-1``
            stop the stream.
        now_s : float
            Current ``t_sim``; a (re)started stream is first due now.

        Returns
        -------
        int
            ``MAV_RESULT_ACCEPTED``; ``MAV_RESULT_UNSUPPORTED`` for a message this link cannot
            stream; ``MAV_RESULT_DENIED`` for a non-finite or otherwise invalid interval.
        """
        if not math.isfinite(interval_us) or not math.isfinite(msg_id):
            return M.MAV_RESULT_DENIED
        msg_id = int(msg_id)
        if msg_id not in self._streams:
            return M.MAV_RESULT_UNSUPPORTED
        if interval_us == -1:
            us = -1
        elif interval_us == 0:
            us = self._default_us[msg_id]
        elif interval_us > 0:
            us = max(1, round(interval_us))
        else:
            return M.MAV_RESULT_DENIED
        stream = self._streams[msg_id]
        stream.interval_us = us
        stream.next_due_us = _time_usec(now_s)
        self._recompute_next_due()
        return M.MAV_RESULT_ACCEPTED

    def interval_us(self, msg_id: int) -> int:
        """Current interval of ``msg_id`` in µs: ``-1`` stopped, ``0`` not available here."""
        stream = self._streams.get(msg_id)
        return 0 if stream is None else stream.interval_us

    def message_interval(self, msg_id: int) -> mavlink.MAVLink_message_interval_message:
        """The MESSAGE_INTERVAL answer to GET_MESSAGE_INTERVAL for ``msg_id``."""
        return M.MAVLink_message_interval_message(_int(msg_id, 0, 65535), self.interval_us(msg_id))

    # -- on request ---------------------------------------------------------------------------
    def request(
        self, msg_id: int, sample: VehicleSample, now_s: float
    ) -> list[mavlink.MAVLink_message] | None:
        """Messages answering REQUEST_MESSAGE(``msg_id``), or None when unsupported.

        Supports every streamed message and AUTOPILOT_VERSION (also the answer to
        REQUEST_AUTOPILOT_CAPABILITIES, 520) and HOME_POSITION (GET_HOME_POSITION, 410).
        """
        if msg_id not in self._streams and msg_id not in ON_REQUEST_ONLY:
            return None
        msg = build_message(msg_id, sample, self.home, now_s, self.unix_epoch_s, self.sysid)
        if msg is None:
            return None
        self.sent += 1
        return [msg]

    # -- streaming ----------------------------------------------------------------------------
    @property
    def next_due_s(self) -> float:
        """``t_sim`` at which :meth:`poll` next has something to send (inf when nothing runs)."""
        return math.inf if self._next_due_us < 0 else self._next_due_us * 1e-6

    def poll(self, now_s: float, sample: VehicleSample) -> list[mavlink.MAVLink_message]:
        """Every stream message due at ``t_sim = now_s``, plus MISSION_CURRENT on a change."""
        return self._collect(now_s, sample, forced=())

    def frame(self, now_s: float, sample: VehicleSample) -> list[mavlink.MAVLink_message]:
        """The lockstep telemetry frame: LOCAL_POSITION_NED and ATTITUDE, then all that is due.

        The two frame messages are sent whatever their stream state and restart their schedule
        from this instant, so the frame is the only place they appear in lockstep.
        """
        return self._collect(now_s, sample, forced=FRAME_MESSAGES)

    def _collect(
        self, now_s: float, sample: VehicleSample, forced: tuple[int, ...]
    ) -> list[mavlink.MAVLink_message]:
        now_us = _time_usec(now_s)
        out: list[mavlink.MAVLink_message] = []
        for msg_id in forced:
            msg = build_message(msg_id, sample, self.home, now_s, self.unix_epoch_s, self.sysid)
            if msg is not None:
                out.append(msg)
            stream = self._streams.get(msg_id)
            if stream is not None and stream.interval_us > 0:
                stream.next_due_us = now_us + stream.interval_us
        mission = (sample.mission_seq, sample.mission_total, sample.mission_state)
        mission_changed = self._last_mission is not None and mission != self._last_mission
        self._last_mission = mission
        if now_us >= self._next_due_us >= 0 or mission_changed:
            for msg_id, stream in self._streams.items():
                if msg_id in forced:
                    continue
                on_change = mission_changed and msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT
                if stream.interval_us <= 0 or not (now_us >= stream.next_due_us or on_change):
                    continue
                msg = build_message(msg_id, sample, self.home, now_s, self.unix_epoch_s, self.sysid)
                if msg is not None:
                    out.append(msg)
                _advance(stream, now_us)
            self._recompute_next_due()
        self.sent += len(out)
        return out

    def skip(self, now_s: float) -> None:
        """Pass the deadlines due at ``now_s`` without building anything (nobody listens).

        The schedule keeps its phase, so when a peer appears the streams carry the same stamps
        as if they had run all along (e.g. position on the control-period grid).
        """
        now_us = _time_usec(now_s)
        if now_us >= self._next_due_us >= 0:
            for stream in self._streams.values():
                if stream.interval_us > 0 and now_us >= stream.next_due_us:
                    _advance(stream, now_us)
            self._recompute_next_due()

    def _recompute_next_due(self) -> None:
        dues = [s.next_due_us for s in self._streams.values() if s.interval_us > 0]
        self._next_due_us = min(dues) if dues else -1
