"""Parameter table and PX4-style parameter service, driven in-process through the real codec."""

from __future__ import annotations

import dataclasses
import math
import random
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.services.params import ENVELOPE_PARAMS, envelope_from_params
from fake_autopilot.airframe import Airframe
from fake_autopilot.param_table import (
    PARAM_COUNT,
    PARAMETERS,
    ParamSpec,
    ParamStore,
    ParamType,
    spec_for,
)
from fake_autopilot.services.params import (
    ParamBank,
    ParamChanged,
    ParamRejected,
    ParamService,
    ParamUnknown,
    decode_param_value,
    encode_param_value,
)
from mavwire.codec import mavlink
from mavwire.reference_airframe import ReferenceAirframe
from mavwire.testing import Wire

SYSID = 3
GCS = (255, 190)
INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@pytest.fixture
def wire() -> Wire:
    return Wire(GCS, (SYSID, 1))


def make_service(**kwargs: object) -> ParamService:
    bank = ParamBank(ParamStore.from_airframe(Airframe(), SYSID), Airframe())
    return ParamService(bank, SYSID, **kwargs)


def read_by_name(name: str) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_param_request_read_message(SYSID, 1, name.encode(), -1)


def read_by_index(index: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_param_request_read_message(SYSID, 1, b"IGNORED_NAME", index)


def param_set(name: str, value: float, param_type: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_param_set_message(SYSID, 1, name.encode(), value, param_type)


def wire_value(msg: mavlink.MAVLink_message) -> float | int:
    return decode_param_value(msg.param_value, ParamType(msg.param_type))


# --------------------------------------------------------------------------- table


def test_table_names_fit_param_id_and_are_unique() -> None:
    names = [spec.name for spec in PARAMETERS]
    assert len(set(names)) == len(names) == PARAM_COUNT
    assert all(1 <= len(n) <= 16 and n.isascii() for n in names)
    assert {spec.mav_type for spec in PARAMETERS} == {ParamType.INT32, ParamType.REAL32}


def test_table_has_the_parameters_the_companion_reads() -> None:
    required = [
        *("FW_AIRSPD_MIN", "FW_AIRSPD_TRIM", "FW_AIRSPD_MAX", "FW_R_LIM", "FW_P_LIM_MAX"),
        *("FW_P_LIM_MIN", "SIM_MASS", "SIM_WING_AREA", "SIM_RHO", "SIM_CL0", "SIM_CLA"),
        *("SIM_CLMAX", "SIM_CD0", "SIM_CDK", "SIM_THR_MAX", "SIM_NMAX", "SIM_ROLL_TAU"),
        *("SIM_PITCH_TAU", "SIM_ROLL_RMAX", "SIM_PITCH_RMAX", "COM_OF_LOSS_T", "COM_OBL_RC_ACT"),
        *("MAV_SYS_ID", "CAL_GYRO0_ID", "CAL_ACC0_ID", "CAL_MAG0_ID", "SYS_HITL"),
        *("NAV_LOITER_RAD", "NAV_ACC_RAD", "SYS_AUTOSTART", "MAV_FWDEXTSP"),
    ]
    for name in required:
        spec_for(name)
    store = ParamStore.defaults(sysid=7)
    assert store.get("MAV_SYS_ID") == 7
    assert store.get("SYS_HITL") == 0
    for name in ("CAL_GYRO0_ID", "CAL_ACC0_ID", "CAL_MAG0_ID"):
        assert spec_for(name).mav_type is ParamType.INT32 and store.get(name) != 0


def test_defaults_are_the_default_airframe() -> None:
    assert ParamStore.defaults().to_airframe(Airframe()) == Airframe()


def test_the_table_publishes_the_reference_airframe_the_companion_reads() -> None:
    store = ParamStore.defaults()
    env = envelope_from_params({name: store.get(name) for name in ENVELOPE_PARAMS})
    reference = ReferenceAirframe()
    for f in dataclasses.fields(ReferenceAirframe):
        want = getattr(reference, f.name)
        assert getattr(Airframe(), f.name) == want, f.name
        assert getattr(env, f.name) == pytest.approx(want, rel=1e-6), f.name


def test_degrees_on_the_wire_radians_in_the_airframe() -> None:
    store = ParamStore.from_airframe(Airframe(), SYSID)
    assert store.get("FW_R_LIM") == pytest.approx(45.0)
    assert store.get("SIM_ROLL_RMAX") == pytest.approx(120.0)
    assert store.get("FW_P_LIM_MIN") == pytest.approx(-25.0)
    store, ok, _ = store.set("SIM_PITCH_RMAX", 90.0)
    assert ok
    assert store.to_airframe(Airframe()).pitch_rate_max_rad_s == pytest.approx(math.pi / 2)


def test_tighter_pitch_limit_bounds_gamma() -> None:
    store, ok, _ = ParamStore.defaults().set("FW_P_LIM_MIN", -10.0)
    assert ok
    assert store.to_airframe(Airframe()).gamma_max_rad == pytest.approx(math.radians(10.0))
    store, ok, _ = store.set("FW_P_LIM_MAX", 5.0)
    assert ok
    assert store.to_airframe(Airframe()).gamma_max_rad == pytest.approx(math.radians(5.0))


def test_scenario_airframe_overrides_show_as_parameters() -> None:
    airframe = Airframe(mass_kg=4.5, bank_max_rad=math.radians(35.0), roll_tau_s=0.0)
    store = ParamStore.from_airframe(airframe, sysid=2)
    assert store.get("SIM_MASS") == 4.5
    assert store.get("FW_R_LIM") == pytest.approx(35.0)
    assert store.get("SIM_ROLL_TAU") == 0.0
    assert store.get("MAV_SYS_ID") == 2
    back = store.to_airframe(Airframe())
    for field in dataclasses.fields(Airframe):
        assert getattr(back, field.name) == pytest.approx(getattr(airframe, field.name), rel=1e-12)


def test_from_airframe_refuses_an_airframe_outside_the_ranges() -> None:
    with pytest.raises(ValueError, match="SIM_MASS"):
        ParamStore.from_airframe(Airframe(mass_kg=5000.0), sysid=1)


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("FW_R_LIM", 90.0, "outside"),
        ("FW_R_LIM", math.nan, "not finite"),
        ("FW_R_LIM", math.inf, "not finite"),
        ("MAV_SYS_ID", 2.0, "integer"),
        ("MAV_SYS_ID", True, "not a number"),
        ("MAV_SYS_ID", 0, "outside"),
        ("NO_SUCH_PARAM", 1.0, "unknown"),
    ],
)
def test_store_set_rejects_bad_values(name: str, value: object, reason: str) -> None:
    store = ParamStore.defaults()
    new, ok, message = store.set(name, value)
    assert not ok
    assert new is store
    assert reason in message


@given(
    index=st.sampled_from([i for i, s in enumerate(PARAMETERS) if s.mav_type is ParamType.REAL32]),
    value=st.floats(allow_nan=True, allow_infinity=True, width=32),
)
def test_real32_set_accepts_exactly_the_finite_values_in_range(index: int, value: float) -> None:
    spec = PARAMETERS[index]
    new, ok, _ = ParamStore.defaults().set(spec.name, value)
    expected = math.isfinite(value) and spec.min_value <= value <= spec.max_value
    assert ok is expected
    if ok:
        assert new.get(spec.name) == value


# int32 values whose float32 bit pattern is not a signalling NaN (those get quieted on conversion).
SAFE_INT32 = st.integers(min_value=-(2**31), max_value=-8388608) | st.integers(
    min_value=-4194304, max_value=0x7F800000
)


@given(SAFE_INT32)
def test_int32_bytewise_encoding_round_trips(value: int) -> None:
    field = encode_param_value(value, ParamType.INT32)
    packed = struct.unpack("<i", struct.pack("<f", field))[0]
    assert packed == value
    assert decode_param_value(field, ParamType.INT32) == value


def test_int32_range_over_signalling_nan_patterns_is_refused() -> None:
    with pytest.raises(ValueError, match="signalling-NaN"):
        ParamSpec("X", ParamType.INT32, 0, "", -(2**31), 0, "covers 0xFF800001..0xFFBFFFFF")


# --------------------------------------------------------------------------- service


def test_list_streams_every_index_once_with_constant_count(wire: Wire) -> None:
    svc = make_service(burst=8, rate_hz=100.0)
    request = wire.up(mavlink.MAVLink_param_request_list_message(SYSID, 1))
    first = wire.down(svc.handle(request, GCS, now_s=0.0))
    assert len(first) == 8  # paced: one burst, not the whole table
    assert wire.down(svc.poll(0.0)) == []  # no tokens left at the same instant
    received = list(first)
    t = 0.0
    while svc.streaming:
        t += 0.01
        batch = wire.down(svc.poll(t))
        assert len(batch) <= 8
        received += batch
    assert t < 1.0
    assert sorted(m.param_index for m in received) == list(range(PARAM_COUNT))
    assert {m.param_count for m in received} == {PARAM_COUNT}
    by_index = {m.param_index: m for m in received}
    for i, spec in enumerate(PARAMETERS):
        assert by_index[i].param_id == spec.name
        assert by_index[i].param_type == spec.mav_type
    assert wire_value(by_index[spec_index("MAV_SYS_ID")]) == SYSID


def test_new_list_request_restarts_from_index_zero(wire: Wire) -> None:
    svc = make_service(burst=4, rate_hz=100.0)
    request = wire.up(mavlink.MAVLink_param_request_list_message(0, 0))
    svc.handle(request, GCS, 0.0)
    again = svc.handle(request, GCS, 1.0)
    assert [m.param_index for m in again] == [0, 1, 2, 3]


def test_read_by_name_and_by_index(wire: Wire) -> None:
    svc = make_service()
    (by_name,) = wire.down(svc.handle(wire.up(read_by_name("FW_AIRSPD_TRIM")), GCS, 0.0))
    assert by_name.param_id == "FW_AIRSPD_TRIM"
    assert by_name.param_value == pytest.approx(18.0)
    assert by_name.param_index == spec_index("FW_AIRSPD_TRIM")
    assert by_name.param_count == PARAM_COUNT
    (by_index,) = wire.down(svc.handle(wire.up(read_by_index(0)), GCS, 0.0))
    assert by_index.param_id == PARAMETERS[0].name
    assert by_index.param_index == 0


def spec_index(name: str) -> int:
    return [s.name for s in PARAMETERS].index(name)


def test_sixteen_character_name_is_read(wire: Wire) -> None:
    long_names = [s.name for s in PARAMETERS if len(s.name) == 16]
    svc = make_service()
    for name in long_names:
        (reply,) = wire.down(svc.handle(wire.up(read_by_name(name)), GCS, 0.0))
        assert reply.param_id == name


@pytest.mark.parametrize("request_msg", [read_by_name("NOT_A_PARAM"), read_by_index(PARAM_COUNT)])
def test_unknown_parameter_gets_no_value_but_an_event(
    wire: Wire, request_msg: mavlink.MAVLink_message
) -> None:
    svc = make_service()
    assert svc.handle(wire.up(request_msg), GCS, 0.0) == []
    (event,) = svc.take_events()
    assert isinstance(event, ParamUnknown)
    assert event.sender == GCS
    assert "unknown param" in event.text


def test_requests_for_another_system_are_ignored(wire: Wire) -> None:
    svc = make_service()
    other = mavlink.MAVLink_param_request_read_message(SYSID + 1, 1, b"FW_R_LIM", -1)
    assert svc.handle(wire.up(other), GCS, 0.0) == []
    wrong_comp = mavlink.MAVLink_param_request_list_message(SYSID, 50)
    assert svc.handle(wire.up(wrong_comp), GCS, 0.0) == []
    assert svc.ignored == 2


def test_set_stores_and_echoes_the_new_value(wire: Wire) -> None:
    svc = make_service()
    (echo,) = wire.down(svc.handle(wire.up(param_set("FW_R_LIM", 30.0, REAL32)), GCS, 0.0))
    assert echo.param_id == "FW_R_LIM" and echo.param_value == pytest.approx(30.0)
    assert echo.param_index == spec_index("FW_R_LIM")
    (event,) = svc.take_events()
    assert isinstance(event, ParamChanged) and event.name == "FW_R_LIM"
    assert event.airframe.bank_max_rad == pytest.approx(math.radians(30.0))
    assert svc.bank.airframe.bank_max_rad == pytest.approx(math.radians(30.0))
    (read_back,) = wire.down(svc.handle(wire.up(read_by_name("FW_R_LIM")), GCS, 1.0))
    assert read_back.param_value == pytest.approx(30.0)


@pytest.mark.parametrize(
    ("name", "value", "param_type", "old"),
    [
        ("FW_R_LIM", 120.0, REAL32, 45.0),  # out of range
        ("FW_R_LIM", math.nan, REAL32, 45.0),  # NaN
        ("SIM_MASS", -math.inf, REAL32, 3.0),  # infinite
        ("MAV_SYS_ID", 9.0, REAL32, SYSID),  # REAL32 sent for an INT32 parameter
        ("FW_R_LIM", encode_param_value(30, ParamType.INT32), INT32, 45.0),  # INT32 for REAL32
        ("FW_AIRSPD_MIN", 30.0, REAL32, 14.0),  # in range, but above FW_AIRSPD_MAX
        ("SIM_CL0", 1.5, REAL32, 0.2),  # in range, but above SIM_CLMAX
    ],
)
def test_bad_set_echoes_the_old_value(
    wire: Wire, name: str, value: float, param_type: int, old: float
) -> None:
    svc = make_service()
    before = svc.bank.airframe
    (echo,) = wire.down(svc.handle(wire.up(param_set(name, value, param_type)), GCS, 0.0))
    assert echo.param_id == name
    assert wire_value(echo) == pytest.approx(old)
    assert echo.param_type == spec_for(name).mav_type
    (event,) = svc.take_events()
    assert isinstance(event, ParamRejected) and event.name == name
    assert svc.bank.airframe == before
    assert svc.bank.version == 0


def test_set_of_unknown_parameter_is_an_event_only(wire: Wire) -> None:
    svc = make_service()
    assert svc.handle(wire.up(param_set("NOPE", 1.0, REAL32)), GCS, 0.0) == []
    assert isinstance(svc.take_events()[0], ParamUnknown)


def test_int32_bytewise_round_trip_of_a_large_int(wire: Wire) -> None:
    svc = make_service()
    field = struct.unpack("<f", struct.pack("<i", 20_000_000))[0]
    assert field != pytest.approx(20_000_000)  # a plain float cast would be wrong
    svc.handle(wire.up(param_set("CAL_GYRO0_ID", field, INT32)), GCS, 0.0)
    assert svc.bank.store.get("CAL_GYRO0_ID") == 20_000_000
    (reply,) = wire.down(svc.handle(wire.up(read_by_name("CAL_GYRO0_ID")), GCS, 1.0))
    assert reply.param_type == INT32
    assert struct.unpack("<i", struct.pack("<f", reply.param_value))[0] == 20_000_000


def test_lost_values_are_recovered_by_index(wire: Wire) -> None:
    rng = random.Random(7)
    svc = make_service()
    got: dict[int, float] = {}
    t = 0.0
    out = svc.handle(wire.up(mavlink.MAVLink_param_request_list_message(SYSID, 1)), GCS, t)
    lost = 0
    while True:
        for m in wire.down(out):
            if rng.random() < 0.2:
                lost += 1
                continue
            got[m.param_index] = m.param_value
        if not svc.streaming:
            break
        t += 0.01
        out = svc.poll(t)
    assert lost > 0 and len(got) < PARAM_COUNT
    for index in sorted(set(range(PARAM_COUNT)) - set(got)):
        (reply,) = wire.down(svc.handle(wire.up(read_by_index(index)), GCS, t))
        got[reply.param_index] = reply.param_value
    assert sorted(got) == list(range(PARAM_COUNT))


def test_change_on_one_link_is_announced_on_the_other(wire: Wire) -> None:
    bank = ParamBank(ParamStore.defaults(SYSID), Airframe())
    gcs_link = ParamService(bank, SYSID)
    api_link = ParamService(bank, SYSID)
    assert api_link.poll(0.0) == []
    assert len(gcs_link.handle(wire.up(param_set("NAV_LOITER_RAD", 120.0, REAL32)), GCS, 0.0)) == 1
    assert gcs_link.poll(0.1) == []  # already echoed on this link
    (announced,) = wire.down(api_link.poll(0.1))
    assert announced.param_id == "NAV_LOITER_RAD"
    assert announced.param_value == pytest.approx(120.0)
    assert api_link.poll(0.2) == []
    assert api_link.take_events() == []  # one ParamChanged per change, from the link that set it
    assert len(gcs_link.take_events()) == 1


@settings(max_examples=50, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from([s.name for s in PARAMETERS]) | st.text(max_size=16),
            st.integers(0, 2**32 - 1),
            st.integers(0, 12),
            st.integers(-5, PARAM_COUNT + 5),
        ),
        max_size=20,
    )
)
def test_arbitrary_sets_and_reads_never_break_the_service(ops: list[tuple]) -> None:
    wire = Wire(GCS, (SYSID, 1))
    svc = make_service()
    for name, bits, param_type, index in ops:
        encoded = name.encode("ascii", "replace")[:16]
        value = struct.unpack("<f", struct.pack("<I", bits))[0]
        for msg in (
            mavlink.MAVLink_param_set_message(SYSID, 1, encoded, value, param_type),
            mavlink.MAVLink_param_request_read_message(SYSID, 1, encoded, index),
        ):
            for reply in wire.down(svc.handle(wire.up(msg), GCS, 0.0)):
                assert reply.param_count == PARAM_COUNT
                assert 0 <= reply.param_index < PARAM_COUNT
        # The held values always form a valid store and airframe.
        assert ParamStore(svc.bank.store.values).to_airframe(Airframe()) == svc.bank.airframe
