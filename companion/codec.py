"""MAVLink 2 codec of one companion link: whole datagrams in, typed messages out.

A thin wrapper around pymavlink's generated common-dialect encoder/decoder
(:class:`pymavlink.dialects.v20.common.MAVLink`), never around ``mavutil``'s connection objects.
One :class:`Codec` per link keeps its own sequence counter and its own counters of what it had to
throw away. Decoding takes one UDP datagram at a time (several frames may be batched in one
datagram); a frame cut off at the end of a datagram is dropped and counted, never carried over
into the next datagram, because UDP never splits a frame across datagrams.

Decoding never raises on hostile bytes: bad prefixes, bad CRCs, unknown message ids, truncated
frames and MAVLink 1 frames are counted in :attr:`Codec.bad_frames` and skipped.

SET_ATTITUDE_TARGET out and the per-cycle telemetry in (LOCAL_POSITION_NED, ATTITUDE,
ATTITUDE_QUATERNION, GLOBAL_POSITION_INT) take a ``struct`` fast path
(:mod:`companion.fastframes`) that yields the same bytes and the same message objects as
pymavlink; pymavlink handles every other message and every frame the fast path declines.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from companion import fastframes

__all__ = ["Codec", "mavlink"]

_MAVLINK2_MARKER = 0xFD


class Codec:
    """Encoder/decoder of one link.

    Parameters
    ----------
    src_system, src_component : int
        Ids stamped on every frame this link sends (the companion's own ids, 1..255).
    """

    def __init__(self, src_system: int, src_component: int) -> None:
        for name, value in (("src_system", src_system), ("src_component", src_component)):
            if not 1 <= int(value) <= 255:
                raise ValueError(f"{name} must be in 1..255, got {value!r}")
        self._mav = mavlink.MAVLink(None, int(src_system), int(src_component))
        self._mav.robust_parsing = True
        self.bad_frames = 0
        """Frames dropped while decoding (bad data, MAVLink 1, truncated)."""
        self.frames_in = 0
        """Valid MAVLink 2 frames decoded."""

    def encode(self, msg: mavlink.MAVLink_message) -> bytes:
        """Pack one message into a MAVLink 2 frame with this link's ids and next sequence."""
        mav = self._mav
        frame = None
        if not mav.signing.sign_outgoing:
            frame = fastframes.encode(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        if frame is None:
            frame = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256  # pack() stamps the sequence; send() would bump it
        return frame

    def decode(self, datagram: bytes) -> list[mavlink.MAVLink_message]:
        """Decode every valid MAVLink 2 frame of one datagram, in order.

        Parameters
        ----------
        datagram : bytes
            One UDP payload; may hold several frames back to back.

        Returns
        -------
        list of MAVLink_message
            The valid frames; everything else is counted in :attr:`bad_frames`.
        """
        out: list[mavlink.MAVLink_message] = []
        mav = self._mav
        for part in fastframes.split(datagram):
            if isinstance(part, mavlink.MAVLink_message):
                mav.total_packets_received += 1  # as pymavlink's parser would count it
                mav.total_bytes_received += len(part.get_msgbuf())
                out.append(part)
            else:
                self._decode_slow(part, out)
        self.frames_in += len(out)
        return out

    def _decode_slow(self, chunk: bytes | bytearray, out: list[mavlink.MAVLink_message]) -> None:
        """Let pymavlink parse ``chunk`` (whole frames, or a cut-off tail) and reset it."""
        try:
            parsed = self._mav.parse_buffer(chunk) or []
        except Exception:  # pymavlink may still raise on pathological input
            parsed = []
            self.bad_frames += 1
        for msg in parsed:
            bad = isinstance(msg, mavlink.MAVLink_bad_data)
            if bad or msg.get_msgbuf()[0] != _MAVLINK2_MARKER:
                self.bad_frames += 1
            else:
                out.append(msg)
        if self._mav.buf_len() > 0:
            # A frame cut off at the end of the datagram: UDP never continues it.
            self.bad_frames += 1
        self._reset_parser()

    def _reset_parser(self) -> None:
        self._mav.buf = bytearray()
        self._mav.buf_index = 0
        self._mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        self._mav.have_prefix_error = False
