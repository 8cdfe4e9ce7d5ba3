"""pymavlink's own cost per message: encode (pack) and parse, MAVLink 2, no signing."""

from __future__ import annotations

import time


def _mav():
    from pymavlink.dialects.v20 import common

    return common, common.MAVLink(None, srcSystem=1, srcComponent=1)


def encode_us(n: int = 20000) -> float:
    common, mav = _mav()
    t0 = time.perf_counter()
    for i in range(n):
        mav.attitude_encode(i, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03).pack(mav)
    return (time.perf_counter() - t0) / n * 1e6


def parse_us(kind: str = "attitude", n: int = 20000) -> float:
    common, mav = _mav()
    if kind == "attitude":
        buf = mav.attitude_encode(1, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03).pack(mav)
    else:
        buf = mav.set_attitude_target_encode(1, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5).pack(mav)
    rx = common.MAVLink(None)
    rx.robust_parsing = True
    t0 = time.perf_counter()
    for _ in range(n):
        rx.parse_buffer(buf)
    return (time.perf_counter() - t0) / n * 1e6
