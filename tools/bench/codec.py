"""Codec micro-benchmark: the hot-message fast path against pymavlink, in the same run.

Run ``python -m tools.bench.codec [--repeats 7] [--number 20000]``. For every hot message of a
lockstep cycle it times :class:`mavwire.codec.Codec` in the direction each program uses it (the
emulator encodes telemetry and decodes the setpoint, the companion the reverse):

* **encode**: ``Codec.encode(msg)`` (the ``struct`` fast path) against ``msg.pack(mav)`` plus the
  sequence bump, pymavlink's own path for the same frame;
* **decode**: ``Codec.decode(datagram)`` against the codec's pymavlink path over the same
  datagram (``_decode_slow``: ``parse_buffer``, classification and parser reset);

and the CRC alone: ``fastcrc``'s ``mcrf4xx`` called directly against pymavlink's ``x25crc``
object, over one frame's header and payload plus the CRC extra.

Fast and baseline are timed alternately in every repeat; each speed-up is the median of the
per-repeat ratios, so a host that slows down during the run affects both sides alike. Times are
µs per call (per datagram for decode), the median over the repeats. The output is a Markdown
table.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import struct
import sys
import timeit
from collections.abc import Callable, Sequence

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

from mavwire.codec import Codec

Case = tuple[str, str, Callable[[], object], Callable[[], object]]


def _telemetry() -> list[mavlink.MAVLink_message]:
    """One aircraft's four hot telemetry messages, with flight-like values."""
    return [
        mavlink.MAVLink_local_position_ned_message(
            123_456, 812.25, -40.5, -101.75, 17.9, 1.2, -0.3
        ),
        mavlink.MAVLink_attitude_message(123_456, 0.21, 0.05, 1.37, 0.02, -0.01, 0.15),
        mavlink.MAVLink_attitude_quaternion_message(
            123_456, 0.77, 0.08, 0.02, 0.63, 0.02, -0.01, 0.15, (0, 0, 0, 0)
        ),
        mavlink.MAVLink_global_position_int_message(
            123_456, 473_977_420, 85_455_940, 589_000, 101_750, 1790, 120, -30, 7850
        ),
    ]


def _setpoint() -> mavlink.MAVLink_set_attitude_target_message:
    return mavlink.MAVLink_set_attitude_target_message(
        123_456, 1, 1, 7, [0.99, 0.1, 0.03, 0.01], 0.0, 0.0, 0.0, 0.45
    )


def _pymav_encode(mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> Callable[[], object]:
    def run() -> object:
        frame = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return frame

    return run


def _pymav_decode(codec: Codec, datagram: bytes) -> Callable[[], object]:
    return lambda: codec._decode_slow(datagram, [])


def cases() -> list[Case]:
    """(program, operation, fast callable, baseline callable) for every row."""
    out: list[Case] = []
    emu = Codec(1, 1)
    comp = Codec(191, 191)
    peer = mavlink.MAVLink(None, 1, 1)
    for msg in _telemetry():
        name = msg.get_type()
        out.append(
            ("emulator", f"encode {name}", lambda m=msg: emu.encode(m), _pymav_encode(emu.mav, msg))
        )
    setpoint_frame = _setpoint().pack(mavlink.MAVLink(None, 191, 191))
    out.append(
        ("emulator", "decode SET_ATTITUDE_TARGET", lambda: emu.decode(setpoint_frame),
         _pymav_decode(emu, setpoint_frame))
    )  # fmt: skip
    sp = _setpoint()
    out.append(
        ("companion", "encode SET_ATTITUDE_TARGET", lambda: comp.encode(sp),
         _pymav_encode(comp.mav, sp))
    )  # fmt: skip
    frames = [m.pack(peer) for m in _telemetry()]
    for msg, frame in zip(_telemetry(), frames, strict=True):
        out.append(
            ("companion", f"decode {msg.get_type()}", lambda f=frame: comp.decode(f),
             _pymav_decode(comp, frame))
        )  # fmt: skip
    batch = b"".join(frames)
    out.append(
        ("companion", "decode one aircraft's frame (4 messages)", lambda: comp.decode(batch),
         _pymav_decode(comp, batch))
    )  # fmt: skip
    body = bytes(frames[0][1:-2])
    extra = bytes((mavlink.MAVLink_local_position_ned_message.crc_extra,))

    def x25() -> int:
        crc = mavlink.x25crc(body)
        crc.accumulate(struct.pack("B", extra[0]))
        return crc.crc

    out.append(
        ("both", "CRC of a 38-byte frame", lambda: mcrf4xx(extra, mcrf4xx(body, 0xFFFF)), x25)
    )
    return out


def _per_call_us(fn: Callable[[], object], number: int) -> float:
    return timeit.timeit(fn, number=number) / number * 1e6


def measure(case: Case, repeats: int, number: int) -> tuple[float, float, float]:
    """(fast µs, baseline µs, median of per-repeat baseline/fast ratios)."""
    _, _, fast, base = case
    fast_us, base_us, ratios = [], [], []
    for _ in range(repeats):
        f = _per_call_us(fast, number)
        b = _per_call_us(base, number)
        fast_us.append(f)
        base_us.append(b)
        ratios.append(b / f)
    return statistics.median(fast_us), statistics.median(base_us), statistics.median(ratios)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the Markdown table of every case."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--repeats", type=int, default=7, help="alternating repeats; medians are reported"
    )
    p.add_argument("--number", type=int, default=20_000, help="calls per timing")
    args = p.parse_args(argv)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}"
    )
    print(f"command: python -m tools.bench.codec --repeats {args.repeats} --number {args.number}\n")
    print("| program | operation | fast µs | pymavlink µs | speed-up |")
    print("|---|---|---:|---:|---:|")
    for case in cases():
        fast_us, base_us, ratio = measure(case, args.repeats, args.number)
        print(f"| {case[0]} | {case[1]} | {fast_us:.2f} | {base_us:.2f} | {ratio:.1f}× |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
