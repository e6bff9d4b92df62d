"""MAVLink FTP requests are refused with a well-formed NAK (in-process, through the codec)."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fake_autopilot.services.ftp import (
    ERR_FILE_NOT_FOUND,
    ERR_UNKNOWN_COMMAND,
    OP_ACK,
    OP_NAK,
    FtpHeader,
    FtpService,
)
from mavwire.codec import mavlink
from mavwire.testing import Wire

SYSID = 2
CLIENT = (255, 230)
OPEN_FILE_RO = 4
READ_FILE = 5
TERMINATE_SESSION = 1


def request(
    seq: int, session: int, opcode: int, data: bytes = b"", target: tuple[int, int] = (SYSID, 1)
) -> mavlink.MAVLink_message:
    header = FtpHeader(seq, session, opcode, len(data), 0, 0, 0).pack()
    payload = (header + data).ljust(251, b"\x00")
    return mavlink.MAVLink_file_transfer_protocol_message(0, *target, list(payload))


def through_wire(svc: FtpService, msg: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
    wire = Wire(CLIENT, (SYSID, 1))
    return wire.down(svc.handle(wire.up(msg), CLIENT, now_s=0.0))


@given(
    seq=st.integers(0, 0xFFFF),
    session=st.integers(0, 255),
    opcode=st.integers(0, 255).filter(lambda op: op not in (OP_ACK, OP_NAK)),
    data=st.binary(max_size=239),
)
def test_any_request_gets_a_well_formed_nak(
    seq: int, session: int, opcode: int, data: bytes
) -> None:
    svc = FtpService(SYSID)
    (nak,) = through_wire(svc, request(seq, session, opcode, data))
    assert nak.get_type() == "FILE_TRANSFER_PROTOCOL"
    assert (nak.target_network, nak.target_system, nak.target_component) == (0, *CLIENT)
    assert nak.get_srcSystem() == SYSID
    payload = bytes(nak.payload)
    assert len(payload) == 251
    header = FtpHeader.unpack(payload)
    assert header.seq == (seq + 1) % 0x10000
    assert header.session == session
    assert header.opcode == OP_NAK
    assert header.req_opcode == opcode
    assert header.size == 1
    expected = (
        ERR_FILE_NOT_FOUND
        if opcode in {3, 4, 6, 8, 9, 10, 11, 12, 13, 14}
        else (ERR_UNKNOWN_COMMAND)
    )
    assert payload[12] == expected
    assert svc.naks == 1


def test_mavproxy_param_download_request_is_refused_as_file_not_found() -> None:
    ftp = pytest.importorskip("MAVProxy.modules.mavproxy_ftp")
    name = b"@PARAM/param.pck?withdefaults=1"
    op = ftp.FTP_OP(41, 0, ftp.OP_OpenFileRO, len(name), 0, 0, 0, bytearray(name))
    body = bytes(op.pack()).ljust(251, b"\x00")
    msg = mavlink.MAVLink_file_transfer_protocol_message(0, SYSID, 1, list(body))
    (nak,) = through_wire(FtpService(SYSID), msg)
    # Parse the reply exactly as MAVProxy's FTP module does.
    seq, session, opcode, size, req_opcode, _burst, _pad, _offset = struct.unpack(
        "<HBBBBBBI", bytes(nak.payload[0:12])
    )
    payload = bytes(nak.payload[12:])[:size]
    assert (seq - 1) % 256 == 41  # MAVProxy's reply-to-request matching
    assert opcode == ftp.OP_Nack and req_opcode == ftp.OP_OpenFileRO and session == 0
    assert payload == bytes([ftp.ERR_FileNotFound])


@pytest.mark.parametrize("opcode", [OP_ACK, OP_NAK])
def test_replies_are_never_answered(opcode: int) -> None:
    svc = FtpService(SYSID)
    assert through_wire(svc, request(5, 0, opcode, b"\x0a")) == []
    assert svc.ignored == 1


@pytest.mark.parametrize("target", [(SYSID + 1, 1), (SYSID, 99)])
def test_requests_to_others_are_ignored(target: tuple[int, int]) -> None:
    svc = FtpService(SYSID)
    assert through_wire(svc, request(1, 0, OPEN_FILE_RO, b"/x", target=target)) == []
    assert svc.ignored == 1


def test_broadcast_request_is_answered() -> None:
    (nak,) = through_wire(FtpService(SYSID), request(9, 3, READ_FILE, target=(0, 0)))
    assert FtpHeader.unpack(bytes(nak.payload)).req_opcode == READ_FILE


def test_payload_too_short_for_a_header_is_ignored() -> None:
    svc = FtpService(SYSID)
    short = mavlink.MAVLink_file_transfer_protocol_message(0, SYSID, 1, [0] * 8)
    assert svc.handle(short, CLIENT, 0.0) == []
    assert svc.ignored == 1


def test_other_messages_are_not_handled() -> None:
    svc = FtpService(SYSID)
    assert svc.handle(mavlink.MAVLink_param_request_list_message(SYSID, 1), CLIENT, 0.0) == []
    assert svc.naks == 0


def test_reply_sequence_number_wraps() -> None:
    (nak,) = through_wire(FtpService(SYSID), request(0xFFFF, 0, TERMINATE_SESSION))
    assert FtpHeader.unpack(bytes(nak.payload)).seq == 0
