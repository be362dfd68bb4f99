"""Telemetry log (.tlog) in MAVProxy's format: per packet an 8-byte big-endian microsecond
timestamp followed by the raw MAVLink packet; pymavlink's ``mavlink_connection(path)`` and
``mavlogdump.py`` read it back.

Timestamps are Unix time of the *simulated* clock (the wall time at start plus the simulated time
elapsed, summed over episode resets), so a lockstep run at 100x still reads back at its own pace.
As MAVProxy does, the two low bits of the timestamp carry the link number.
"""

from __future__ import annotations

import logging
import struct
import time
from pathlib import Path

log = logging.getLogger(__name__)
_TS = struct.Struct(">Q")


class TlogWriter:
    """Append-only writer, buffered, flushed on :meth:`flush` and :meth:`close`."""

    def __init__(self, path: Path, *, flush_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb", buffering=1 << 16)  # noqa: SIM115 - closed in close()
        self._flush_interval = flush_interval_s
        self._last_flush = time.monotonic()
        self.packets = 0
        log.info("telemetry log %s", self.path)

    def write(self, unix_time_s: float, packet: bytes, link_index: int = 0) -> None:
        if self._fh is None:
            return
        usec = (int(unix_time_s * 1e6) & ~3) | (link_index & 3)
        self._fh.write(_TS.pack(usec))
        self._fh.write(packet)
        self.packets += 1

    def maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval:
            self.flush()

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.flush()
            self._fh.close()
            self._fh = None
