"""MAVLink 2 codec of one link: encode outgoing messages, decode whole datagrams.

The codec wraps the generated pymavlink dialect (``pymavlink.dialects.v20.common``) and nothing
else: no ``mavutil`` connection object, no sockets, no clock. One :class:`Codec` exists per link
because MAVLink sequence numbers and parser state are per link. The companion, the autopilot
emulator, the ground station and the test client all use this one class.

Decoding is done a whole datagram at a time (several frames may be batched into one datagram,
as MAVProxy and MAVSDK accept). Hostile input never raises: every frame that is not a
well-formed MAVLink 2 message of the ``common`` dialect is counted in :class:`DecodeCounters`
and dropped, and whatever is left of a datagram that ends inside a frame is counted as
truncated and discarded, because UDP never continues a frame in the next datagram; so one bad
datagram cannot poison the next.

The hot messages of a lockstep cycle (the four telemetry messages of a frame, and
SET_ATTITUDE_TARGET) go through :mod:`mavwire.fastframes`, a ``struct`` codec that gives the
same bytes and the same message objects as pymavlink in a fraction of the time; every other
message, and every frame that codec does not take (signed, MAVLink 1, bad CRC...), is handled by
pymavlink's own ``pack`` and ``parse_buffer``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from mavwire import fastframes

MAVLINK_V2_MARKER = 0xFD
MAVLINK_V1_MARKER = 0xFE

__all__ = ["MAVLINK_V1_MARKER", "MAVLINK_V2_MARKER", "Codec", "DecodeCounters", "mavlink"]


@dataclass(slots=True)
class DecodeCounters:
    """Running counts of what a link's decoder has seen.

    Attributes
    ----------
    frames_ok : int
        Well-formed MAVLink 2 frames of a known message that were handed on.
    bad_crc : int
        Frames whose checksum (with CRC extra) or length did not match, and other frames
        pymavlink refused to decode.
    bad_prefix : int
        Runs of bytes that did not start with a MAVLink start-of-frame marker.
    mavlink1 : int
        Well-formed MAVLink 1 frames; both programs speak MAVLink 2 only and drop them.
    truncated : int
        Datagrams that ended inside a frame (the partial frame is discarded).
    unknown_id : int
        Frames with a message id outside the ``common`` dialect.
    """

    frames_ok: int = 0
    bad_crc: int = 0
    bad_prefix: int = 0
    mavlink1: int = 0
    truncated: int = 0
    unknown_id: int = 0

    @property
    def bad_frames(self) -> int:
        """Total number of dropped frames or fragments, of every kind."""
        return self.bad_crc + self.bad_prefix + self.mavlink1 + self.truncated + self.unknown_id


@dataclass(slots=True)
class Codec:
    """Encoder and whole-datagram decoder for one link.

    Parameters
    ----------
    src_system : int
        System id stamped on every outgoing frame (1..255).
    src_component : int
        Component id stamped on every outgoing frame (0..255; 1 = autopilot).

    Notes
    -----
    ``mav`` is the pymavlink dialect object; services use its ``*_encode`` methods to build
    message objects (``codec.mav.heartbeat_encode(...)``), which :meth:`encode` then packs with
    this link's sequence number.
    """

    src_system: int
    src_component: int
    counters: DecodeCounters = field(default_factory=DecodeCounters)
    mav: mavlink.MAVLink = field(init=False)

    def __post_init__(self) -> None:
        if not 1 <= self.src_system <= 255:
            raise ValueError(f"src_system must be in 1..255, got {self.src_system!r}")
        if not 0 <= self.src_component <= 255:
            raise ValueError(f"src_component must be in 0..255, got {self.src_component!r}")
        self.mav = mavlink.MAVLink(None, srcSystem=self.src_system, srcComponent=self.src_component)
        self.mav.robust_parsing = True

    def encode(self, msg: mavlink.MAVLink_message) -> bytes:
        """Pack one message as a MAVLink 2 frame and advance the link's sequence number."""
        mav = self.mav
        frame = None
        if not mav.signing.sign_outgoing:
            frame = fastframes.encode(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        if frame is None:
            frame = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256  # pack() stamps the sequence; only send() would bump it
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)
        return frame

    def encode_frames(self, msgs: Iterable[mavlink.MAVLink_message]) -> list[bytes]:
        """Pack several messages, one frame each, in order (a batch for one datagram)."""
        return [self.encode(m) for m in msgs]

    def decode(self, datagram: bytes) -> list[mavlink.MAVLink_message]:
        """Decode every valid MAVLink 2 frame in one datagram.

        Parameters
        ----------
        datagram : bytes
            The complete payload of one UDP datagram (one or more frames).

        Returns
        -------
        list of MAVLink_message
            The well-formed MAVLink 2 messages of the ``common`` dialect, in arrival order. Each
            keeps its raw frame (``msg.get_msgbuf()``) and header (``msg.get_srcSystem()``...).
            Everything else is counted in :attr:`counters` and dropped.
        """
        out: list[mavlink.MAVLink_message] = []
        counters, mav = self.counters, self.mav
        for part in fastframes.split(datagram):
            if isinstance(part, mavlink.MAVLink_message):
                counters.frames_ok += 1
                mav.total_packets_received += 1  # what pymavlink's parser would have counted
                mav.total_bytes_received += len(part.get_msgbuf())
                out.append(part)
            else:
                self._decode_slow(part, out)
        return out

    def _decode_slow(self, chunk: bytes | bytearray, out: list[mavlink.MAVLink_message]) -> None:
        """Run pymavlink's parser over ``chunk`` and reset it (a chunk stands alone)."""
        mav = self.mav
        try:
            parsed = mav.parse_buffer(chunk)
        except Exception:  # pymavlink may raise on inputs it never anticipated
            self.counters.bad_crc += 1
            parsed = None
        if mav.buf_len() > 0:
            self.counters.truncated += 1
        # Each datagram stands alone: drop any partial frame so it cannot swallow the next one.
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        for msg in parsed or ():
            self._classify(msg, out)

    def _classify(self, msg: mavlink.MAVLink_message, out: list[mavlink.MAVLink_message]) -> None:
        msg_id = msg.get_msgId()
        if msg_id == mavlink.MAVLINK_MSG_ID_BAD_DATA:
            if getattr(msg, "reason", "") == "Bad prefix":
                self.counters.bad_prefix += 1
            else:
                self.counters.bad_crc += 1
        elif msg_id == mavlink.MAVLINK_MSG_ID_UNKNOWN:
            self.counters.unknown_id += 1
        elif msg.get_msgbuf()[0] != MAVLINK_V2_MARKER:
            self.counters.mavlink1 += 1
        else:
            self.counters.frames_ok += 1
            out.append(msg)
