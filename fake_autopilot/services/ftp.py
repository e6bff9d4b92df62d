"""MAVLink FTP refusal (sans-IO): every request is answered with a NAK.

The emulator has no file system to offer. A client that tries MAVLink FTP first (MAVProxy
fetches parameters through ``@PARAM/param.pck``) must learn that at once, or it waits for its
own FTP timeouts (~3 s or more) before falling back to the parameter protocol.
FTP is therefore not advertised in AUTOPILOT_VERSION, and each FILE_TRANSFER_PROTOCOL request
gets a NAK.

API
---
``svc = FtpService(sysid, compid=1)``;
``svc.handle(msg, sender, now_s) -> list[MAVLink_message]`` returns one
FILE_TRANSFER_PROTOCOL NAK addressed to ``sender`` for a request to this aircraft, ``[]`` for
anything else (replies, other targets, payloads too short for a header; counted in
``svc.ignored``). There is nothing to poll.

Payload layout (MAVLink FTP, little-endian, 251 bytes)
------------------------------------------------------
``seq u16 | session u8 | opcode u8 | size u8 | req_opcode u8 | burst_complete u8 | padding u8 |
offset u32 | data[239]``

The NAK carries ``opcode`` 129, ``req_opcode`` = the request's opcode, the request's
``session``, ``size`` 1 and ``data[0]`` = the error: ``ERR_FileNotFound`` (10) for operations
that name a path, ``ERR_UnknownCommand`` (7) for the others. Its ``seq`` is the request's plus
one (mod 2¹⁶): the protocol numbers every new message, and clients match a reply to the request
whose ``seq`` is one less.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "ERR_FILE_NOT_FOUND",
    "ERR_UNKNOWN_COMMAND",
    "OP_ACK",
    "OP_NAK",
    "FtpHeader",
    "FtpService",
]

Sender = tuple[int, int]

PAYLOAD_LEN = 251
_HEADER = struct.Struct("<HBBBBBBI")

OP_ACK = 128
OP_NAK = 129
ERR_UNKNOWN_COMMAND = 7
ERR_FILE_NOT_FOUND = 10

# ListDirectory, OpenFileRO, CreateFile, RemoveFile, CreateDirectory, RemoveDirectory,
# OpenFileWO, TruncateFile, Rename, CalcFileCRC32: requests that name a path.
_PATH_OPCODES = frozenset({3, 4, 6, 8, 9, 10, 11, 12, 13, 14})


@dataclass(frozen=True, slots=True)
class FtpHeader:
    """The fixed 12-byte header at the start of a FILE_TRANSFER_PROTOCOL payload."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int

    @classmethod
    def unpack(cls, payload: bytes) -> FtpHeader:
        """Read the header from the first 12 bytes of ``payload``."""
        seq, session, opcode, size, req_opcode, burst, _padding, offset = _HEADER.unpack_from(
            payload
        )
        return cls(seq, session, opcode, size, req_opcode, burst, offset)

    def pack(self) -> bytes:
        """The header's 12 bytes (padding zero)."""
        return _HEADER.pack(
            self.seq,
            self.session,
            self.opcode,
            self.size,
            self.req_opcode,
            self.burst_complete,
            0,
            self.offset,
        )


class FtpService:
    """Answers every MAVLink FTP request to this aircraft with a NAK."""

    handles = frozenset({mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL})

    def __init__(self, sysid: int, compid: int = 1) -> None:
        self.sysid = sysid
        self.compid = compid
        self.ignored = 0
        self.naks = 0

    def handle(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """NAK one FILE_TRANSFER_PROTOCOL request from ``sender``; ``now_s`` is unused."""
        if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL:
            return []
        payload = bytes(msg.payload)
        addressed = msg.target_system in (0, self.sysid) and msg.target_component in (
            0,
            self.compid,
        )
        if not addressed or len(payload) < _HEADER.size:
            self.ignored += 1
            return []
        request = FtpHeader.unpack(payload)
        if request.opcode in (OP_ACK, OP_NAK):
            self.ignored += 1  # a reply, never answered (two refusers must not ping-pong)
            return []
        error = ERR_FILE_NOT_FOUND if request.opcode in _PATH_OPCODES else ERR_UNKNOWN_COMMAND
        nak = FtpHeader(
            seq=(request.seq + 1) & 0xFFFF,
            session=request.session,
            opcode=OP_NAK,
            size=1,
            req_opcode=request.opcode,
            burst_complete=0,
            offset=0,
        )
        body = nak.pack() + bytes([error])
        self.naks += 1
        return [
            mavlink.MAVLink_file_transfer_protocol_message(
                0, sender[0], sender[1], list(body.ljust(PAYLOAD_LEN, b"\x00"))
            )
        ]
