"""The emulator's parameter table and immutable parameter snapshots.

Every parameter the emulated PX4 fixed wing reports is declared exactly once, in
:data:`PARAMETERS`: its name (at most 16 characters, the width of MAVLink's ``param_id``), its
MAVLink type (PX4 uses only INT32 and REAL32), default, unit, inclusive range, a description and,
where it has one, the field it drives of one of the simulation's records: the
:class:`~fake_autopilot.airframe.Airframe`, the :class:`~fake_autopilot.wind.WindParams` or the
:class:`~fake_autopilot.gps_noise.GpsNoiseParams` of the aircraft. The table order
fixes each parameter's MAVLink ``param_index``; indices never change and the count is constant,
as the parameter protocol requires of a vehicle once a client has synchronised.

Units follow PX4: angles are in degrees (``FW_R_LIM``, ``FW_P_LIM_*``) and angular rates in
degrees per second (``SIM_ROLL_RMAX``, ``SIM_PITCH_RMAX``); :meth:`ParamStore.to_airframe`
converts them into the airframe's radians. Two parameters may drive one airframe field:
``FW_P_LIM_MAX`` and ``−FW_P_LIM_MIN`` both bound the flight-path angle, and the airframe, whose
envelope is symmetric (|γ| ≤ ``gamma_max_rad``), takes the tighter of the two.

:class:`ParamStore` is a frozen snapshot of all values. ``store.set(name, value)`` validates type,
finiteness and range and returns ``(new_store, accepted, message)``; on rejection ``new_store``
is the unchanged store, so callers can always report ``new_store.get(name)`` as the value held.
``ParamStore.from_airframe(airframe, sysid, wind, gps_noise)`` turns a scenario's records into
parameter values, and ``store.to_airframe(base)`` (``to_wind``, ``to_gps_noise``) turns the values
back into a record with ``dataclasses.replace`` (fields without a parameter, such as ``g_m_s2`` or
the seeds, come from ``base``).

The wind and GPS-error parameters (``SIM_WIND_*``, ``SIM_GPS1_*``) follow ArduPilot SITL's names
and meanings (``SIM_WIND_DIR`` is the direction the wind comes from); PX4's SITL has no such
parameters (its wind lives in the simulator's world), and ``SIM_WIND_TURB_L``, ``SIM_GPS1_VNOISE``,
``SIM_GPS1_BIAS`` and ``SIM_GPS1_BIAS_TC`` are extensions in the same style. Each aircraft's
parameters drive its own wind, as with one SITL instance per vehicle.

INT32 values are restricted to ranges that exclude the bit patterns of signalling NaNs, because
PX4's bytewise encoding carries an int32 in a float32 field and a signalling NaN does not survive
Python's float conversion.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, Any

from fake_autopilot.gps_noise import GpsNoiseParams
from fake_autopilot.wind import WindParams

if TYPE_CHECKING:
    from fake_autopilot.airframe import Airframe

__all__ = [
    "PARAMETERS",
    "PARAM_COUNT",
    "RECORDS",
    "ParamSpec",
    "ParamStore",
    "ParamType",
    "param_index",
    "spec_for",
]

PARAM_ID_LEN = 16
# Largest int32 below the signalling-NaN bit patterns (0x7F800000 is +inf as a float32).
INT32_SAFE_MAX = 0x7F800000
_DEG = math.pi / 180.0

ParamValue = int | float

RECORDS = ("airframe", "wind", "gps_noise")
"""The records a parameter may drive a field of (see :attr:`ParamSpec.record`)."""


class ParamType(IntEnum):
    """MAV_PARAM_TYPE values PX4 uses."""

    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """Declaration of one parameter.

    Attributes
    ----------
    name : str
        MAVLink ``param_id`` (ASCII, 1..16 characters).
    mav_type : ParamType
        INT32 or REAL32.
    default : int or float
        Value of a fresh store (an ``int`` for INT32).
    unit : str
        Unit of the value as reported on the wire ("" when dimensionless).
    min_value, max_value : float
        Inclusive range accepted by :meth:`ParamStore.set`.
    description : str
        What the parameter means and, for emulator extensions, how the emulator uses it.
    field : str or None
        The field of :attr:`record` this parameter drives, if any.
    si_per_unit : float
        Factor from the parameter's unit to the field's SI unit (π/180 for degrees;
        −π/180 for ``FW_P_LIM_MIN``, whose negative limit bounds a positive |γ|).
    record : str
        Which record ``field`` belongs to: ``"airframe"`` (:class:`Airframe`), ``"wind"``
        (:class:`WindParams`) or ``"gps_noise"`` (:class:`GpsNoiseParams`).
    """

    name: str
    mav_type: ParamType
    default: ParamValue
    unit: str
    min_value: float
    max_value: float
    description: str
    field: str | None = None
    si_per_unit: float = 1.0
    record: str = "airframe"

    def __post_init__(self) -> None:
        if self.record not in RECORDS:
            raise ValueError(f"{self.name}: record {self.record!r} is not one of {RECORDS}")
        if not (1 <= len(self.name) <= PARAM_ID_LEN and self.name.isascii()):
            raise ValueError(f"parameter name {self.name!r} must be 1..16 ASCII characters")
        if not self.min_value <= self.max_value:
            raise ValueError(
                f"{self.name}: min_value {self.min_value} > max_value {self.max_value}"
            )
        if self.mav_type is ParamType.INT32:
            if not isinstance(self.default, int) or isinstance(self.default, bool):
                raise TypeError(f"{self.name}: INT32 default must be an int")
            if _overlaps_signalling_nan(int(self.min_value), int(self.max_value)):
                raise ValueError(f"{self.name}: range includes signalling-NaN bit patterns")
        if not self.min_value <= self.default <= self.max_value:
            raise ValueError(f"{self.name}: default {self.default} outside its range")

    def check(self, value: object) -> tuple[ParamValue | None, str]:
        """Validate ``value`` for this parameter.

        Returns
        -------
        (value, message)
            The value as it would be stored (``int`` for INT32, ``float`` for REAL32) and "" if
            it is acceptable; ``None`` and the reason otherwise.
        """
        if isinstance(value, bool) or not isinstance(value, int | float):
            return None, f"{self.name}: value {value!r} is not a number"
        if self.mav_type is ParamType.INT32:
            if not isinstance(value, int):
                return None, f"{self.name}: INT32 parameter needs an integer, got {value!r}"
            stored: ParamValue = value
        else:
            if not math.isfinite(value):
                return None, f"{self.name}: value {value!r} is not finite"
            stored = float(value)
        if not self.min_value <= stored <= self.max_value:
            return None, (
                f"{self.name}: {stored:g} outside [{self.min_value:g}, {self.max_value:g}]"
                f"{' ' + self.unit if self.unit else ''}"
            )
        return stored, ""


def _overlaps_signalling_nan(lo: int, hi: int) -> bool:
    """True if [lo, hi] contains an int32 whose float32 bit pattern is a signalling NaN."""
    positive = (0x7F800001, 0x7FBFFFFF)
    negative = (0xFF800001 - 2**32, 0xFFBFFFFF - 2**32)
    return any(lo <= b and a <= hi for a, b in (positive, negative))


def _int(name: str, default: int, lo: int, hi: int, description: str, unit: str = "") -> ParamSpec:
    return ParamSpec(name, ParamType.INT32, default, unit, lo, hi, description)


def _real(
    name: str,
    default: float,
    unit: str,
    lo: float,
    hi: float,
    description: str,
    field: str | None = None,
    si_per_unit: float = 1.0,
    record: str = "airframe",
) -> ParamSpec:
    return ParamSpec(
        name, ParamType.REAL32, default, unit, lo, hi, description, field, si_per_unit, record
    )


def _wind(
    name: str, default: float, unit: str, lo: float, hi: float, description: str, field: str
) -> ParamSpec:
    si = _DEG if unit == "deg" else 1.0
    return _real(name, default, unit, lo, hi, description, field, si, "wind")


def _gps(
    name: str, default: float, unit: str, lo: float, hi: float, description: str, field: str
) -> ParamSpec:
    return _real(name, default, unit, lo, hi, description, field, 1.0, "gps_noise")


PARAMETERS: tuple[ParamSpec, ...] = (
    # Identity and set-up (PX4 names and meanings).
    _int("MAV_SYS_ID", 1, 1, 254, "MAVLink system id of this aircraft"),
    _int("SYS_AUTOSTART", 1030, 0, 9_999_999, "Airframe configuration id (1030: SITL plane)"),
    _int("SYS_HITL", 0, -1, 2, "Hardware-in-the-loop mode (0: disabled)"),
    _int("CAL_GYRO0_ID", 1310988, 0, INT32_SAFE_MAX, "Device id of the calibrated gyro (0: none)"),
    _int("CAL_ACC0_ID", 1310988, 0, INT32_SAFE_MAX, "Device id of the calibrated accel (0: none)"),
    _int(
        "CAL_MAG0_ID",
        197388,
        0,
        INT32_SAFE_MAX,
        "Device id of the calibrated magnetom. (0: none)",
    ),
    _int("MAV_FWDEXTSP", 1, 0, 1, "Forward external setpoint messages (1: enabled)"),
    # Offboard failsafe.
    _real("COM_OF_LOSS_T", 1.0, "s", 0.0, 60.0, "Offboard loss timeout"),
    _int(
        "COM_OBL_RC_ACT",
        0,
        0,
        7,
        "Offboard loss action; the emulator flies 3 as AUTO.RTL and every other value as "
        "AUTO.LOITER",
    ),
    # Navigation.
    _real("NAV_LOITER_RAD", 80.0, "m", 25.0, 1000.0, "Loiter radius"),
    _real("NAV_ACC_RAD", 10.0, "m", 0.05, 200.0, "Waypoint acceptance radius"),
    # Fixed-wing envelope (PX4 FW_* limits).
    _real("FW_AIRSPD_MIN", 14.0, "m/s", 0.5, 100.0, "Minimum airspeed", "airspeed_min_m_s"),
    _real(
        "FW_AIRSPD_TRIM", 18.0, "m/s", 0.5, 100.0, "Cruise (trim) airspeed", "airspeed_cruise_m_s"
    ),
    _real("FW_AIRSPD_MAX", 24.0, "m/s", 0.5, 100.0, "Maximum airspeed", "airspeed_max_m_s"),
    _real("FW_R_LIM", 45.0, "deg", 5.0, 85.0, "Bank limit", "bank_max_rad", _DEG),
    _real(
        "FW_P_LIM_MAX",
        25.0,
        "deg",
        1.0,
        85.0,
        "Maximum pitch (climb flight-path angle)",
        "gamma_max_rad",
        _DEG,
    ),
    _real(
        "FW_P_LIM_MIN",
        -25.0,
        "deg",
        -85.0,
        -1.0,
        "Minimum pitch (descent flight-path angle)",
        "gamma_max_rad",
        -_DEG,
    ),
    # Simulated airframe (emulator extensions, SI units).
    _real("SIM_MASS", 3.0, "kg", 0.05, 1000.0, "Aircraft mass", "mass_kg"),
    _real("SIM_WING_AREA", 0.40, "m^2", 0.01, 100.0, "Reference wing area", "wing_area_m2"),
    _real("SIM_RHO", 1.225, "kg/m^3", 0.1, 2.0, "Air density", "air_density_kg_m3"),
    _real("SIM_CL0", 0.20, "", -1.0, 2.0, "Lift coefficient at zero angle of attack", "cl0"),
    _real("SIM_CLA", 5.0, "1/rad", 0.1, 20.0, "Lift-curve slope", "cl_alpha_per_rad"),
    _real("SIM_CLMAX", 1.0, "", 0.1, 4.0, "Maximum lift coefficient (stall)", "cl_max"),
    _real("SIM_CD0", 0.030, "", 0.0, 2.0, "Zero-lift drag coefficient", "cd0"),
    _real("SIM_CDK", 0.050, "", 0.0, 2.0, "Induced-drag factor k", "cd_k"),
    _real("SIM_THR_MAX", 15.0, "N", 0.01, 10000.0, "Maximum thrust", "thrust_max_n"),
    _real("SIM_NMAX", 2.5, "g", 1.0, 20.0, "Load-factor limit", "load_factor_max"),
    _real("SIM_ROLL_TAU", 0.15, "s", 0.0, 10.0, "Roll inner-loop time constant", "roll_tau_s"),
    _real("SIM_PITCH_TAU", 0.20, "s", 0.0, 10.0, "Pitch inner-loop time constant", "pitch_tau_s"),
    _real(
        "SIM_ROLL_RMAX",
        120.0,
        "deg/s",
        1.0,
        2000.0,
        "Roll rate limit of the inner loop",
        "roll_rate_max_rad_s",
        _DEG,
    ),
    _real(
        "SIM_PITCH_RMAX",
        60.0,
        "deg/s",
        1.0,
        2000.0,
        "Pitch rate limit of the inner loop",
        "pitch_rate_max_rad_s",
        _DEG,
    ),
    # Wind and GPS errors (ArduPilot SITL names and meanings; see the module docstring).
    _wind("SIM_WIND_SPD", 0.0, "m/s", 0.0, 50.0, "Mean wind speed", "speed_m_s"),
    _wind(
        "SIM_WIND_DIR",
        180.0,
        "deg",
        -360.0,
        360.0,
        "Direction the wind comes from, clockwise from true north",
        "from_rad",
    ),
    _wind(
        "SIM_WIND_DIR_Z",
        0.0,
        "deg",
        -90.0,
        90.0,
        "Elevation of the wind vector, positive when the air rises",
        "dir_z_rad",
    ),
    _wind(
        "SIM_WIND_TURB",
        0.0,
        "m/s",
        0.0,
        20.0,
        "Gust standard deviation per axis (first-order Dryden-like filters)",
        "turbulence_m_s",
    ),
    _wind(
        "SIM_WIND_TURB_L",
        100.0,
        "m",
        1.0,
        10000.0,
        "Gust length scale: correlation time L / cruise airspeed",
        "turbulence_length_m",
    ),
    _gps(
        "SIM_GPS1_NOISE",
        0.0,
        "m",
        0.0,
        100.0,
        "Reported-position white noise, standard deviation per axis",
        "position_sigma_m",
    ),
    _gps(
        "SIM_GPS1_VNOISE",
        0.0,
        "m/s",
        0.0,
        20.0,
        "Reported-velocity white noise, standard deviation per axis",
        "velocity_sigma_m_s",
    ),
    _gps(
        "SIM_GPS1_BIAS",
        0.0,
        "m",
        0.0,
        100.0,
        "Reported-position slow bias (Gauss-Markov), standard deviation per axis",
        "bias_sigma_m",
    ),
    _gps(
        "SIM_GPS1_BIAS_TC",
        60.0,
        "s",
        0.1,
        100000.0,
        "Correlation time of the reported-position bias",
        "bias_tau_s",
    ),
)

PARAM_COUNT = len(PARAMETERS)
_INDEX: dict[str, int] = {spec.name: i for i, spec in enumerate(PARAMETERS)}
if len(_INDEX) != PARAM_COUNT:
    raise RuntimeError("duplicate parameter names in PARAMETERS")


def param_index(name: str) -> int | None:
    """Index of parameter ``name`` in :data:`PARAMETERS`, or ``None`` if there is none."""
    return _INDEX.get(name)


def spec_for(name: str) -> ParamSpec:
    """The declaration of ``name``; raises ``KeyError`` for an unknown name."""
    index = _INDEX.get(name)
    if index is None:
        raise KeyError(f"unknown parameter {name!r}")
    return PARAMETERS[index]


@dataclass(frozen=True, slots=True)
class ParamStore:
    """Immutable snapshot of every parameter value, in table order.

    Attributes
    ----------
    values : tuple of (int or float)
        ``values[i]`` is the value of ``PARAMETERS[i]``.
    """

    values: tuple[ParamValue, ...]

    def __post_init__(self) -> None:
        if len(self.values) != PARAM_COUNT:
            raise ValueError(f"ParamStore needs {PARAM_COUNT} values, got {len(self.values)}")
        for spec, value in zip(PARAMETERS, self.values, strict=True):
            stored, message = spec.check(value)
            if stored is None:
                raise ValueError(message)

    # ----------------------------------------------------------------- construction
    @classmethod
    def defaults(cls, sysid: int = 1) -> ParamStore:
        """Every parameter at its table default, ``MAV_SYS_ID`` = ``sysid``."""
        store = cls(tuple(spec.default for spec in PARAMETERS))
        return store._must_set("MAV_SYS_ID", sysid)

    @classmethod
    def from_airframe(
        cls,
        airframe: Airframe,
        sysid: int,
        wind: WindParams | None = None,
        gps_noise: GpsNoiseParams | None = None,
    ) -> ParamStore:
        """Table defaults overridden by the values of ``airframe``, ``wind``, ``gps_noise``
        (None: still air, no GPS errors) and ``sysid``.

        Each parameter that drives a field reports that field converted into the parameter's
        unit, so a scenario's overrides are visible to clients.

        Raises
        ------
        ValueError
            If a value falls outside the range of its parameter.
        """
        records: dict[str, Any] = {
            "airframe": airframe,
            "wind": WindParams() if wind is None else wind,
            "gps_noise": GpsNoiseParams() if gps_noise is None else gps_noise,
        }
        store = cls.defaults(sysid)
        for spec in PARAMETERS:
            if spec.field is not None:
                si_value = getattr(records[spec.record], spec.field)
                store = store._must_set(spec.name, si_value / spec.si_per_unit)
        return store

    def _must_set(self, name: str, value: ParamValue) -> ParamStore:
        store, accepted, message = self.set(name, value)
        if not accepted:
            raise ValueError(message)
        return store

    # ----------------------------------------------------------------- access
    def get(self, name: str) -> ParamValue:
        """Value of parameter ``name``; raises ``KeyError`` for an unknown name."""
        index = _INDEX.get(name)
        if index is None:
            raise KeyError(f"unknown parameter {name!r}")
        return self.values[index]

    def set(self, name: str, value: object) -> tuple[ParamStore, bool, str]:
        """Return a store with ``name`` set to ``value`` if the value is valid.

        Parameters
        ----------
        name : str
            Parameter name.
        value : int or float
            New value: an ``int`` for INT32 parameters, a finite number for REAL32, within the
            parameter's range.

        Returns
        -------
        (new_store, accepted, message)
            ``new_store`` is the updated store (or ``self`` when rejected), ``accepted`` whether
            the value was stored, ``message`` a human-readable reason ("" when accepted).
        """
        index = _INDEX.get(name)
        if index is None:
            return self, False, f"unknown parameter {name!r}"
        stored, message = PARAMETERS[index].check(value)
        if stored is None:
            return self, False, message
        values = list(self.values)
        values[index] = stored
        return ParamStore(tuple(values)), True, ""

    def to_airframe(self, base: Airframe) -> Airframe:
        """``base`` with every parameter-driven field replaced by the parameter's value in SI.

        When several parameters drive one field (the pitch limits), the field takes the smallest
        converted value, i.e. the tighter limit.

        Raises
        ------
        ValueError
            If the combination is not a valid airframe (e.g. FW_AIRSPD_MIN above FW_AIRSPD_MAX);
            the message is the airframe's own validation message.
        """
        return dataclasses.replace(base, **self._fields("airframe"))

    def to_wind(self, base: WindParams) -> WindParams:
        """``base`` (for its seed) with every ``SIM_WIND_*`` parameter's value in SI."""
        return dataclasses.replace(base, **self._fields("wind"))

    def to_gps_noise(self, base: GpsNoiseParams) -> GpsNoiseParams:
        """``base`` (for its seed) with every ``SIM_GPS1_*`` parameter's value in SI."""
        return dataclasses.replace(base, **self._fields("gps_noise"))

    def _fields(self, record: str) -> dict[str, float]:
        """The SI values of the fields of ``record`` the parameters drive; the smallest value
        where several parameters drive one field."""
        fields: dict[str, float] = {}
        for spec, value in zip(PARAMETERS, self.values, strict=True):
            if spec.field is None or spec.record != record:
                continue
            si_value = value * spec.si_per_unit
            previous = fields.get(spec.field)
            fields[spec.field] = si_value if previous is None else min(previous, si_value)
        return fields
