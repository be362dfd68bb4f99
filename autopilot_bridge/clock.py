"""Simulated time and its relation to the wall clock.

Every autopilot and MAVLink timer runs in simulated seconds (ArduPilot SITL drives its HAL clock
from the physics timestamp). The wall clock matters in two places only: pacing a free-running
simulation at ``speedup`` times real time, and the Unix time reported as GPS/RTC time and written
to the tlog, which is the wall time at start plus all simulated time since (monotonic across
episode resets, which restart the world's own clock at zero).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

log = logging.getLogger(__name__)


@dataclass(slots=True)
class SimClock:
    """Unix time of simulated instants; survives episode resets."""

    epoch_unix: float = field(default_factory=time.time)
    offset_s: float = 0.0  # simulated time of the finished episodes

    def unix_time(self, sim_s: float) -> float:
        return self.epoch_unix + self.offset_s + sim_s

    def episode_reset(self, sim_end_s: float) -> None:
        """The world clock restarts at 0 after ``sim_end_s`` of the current episode."""
        self.offset_s += sim_end_s


class RealTimePacer:
    """Holds a free-running simulation at ``speedup`` x real time (``Aircraft::sync_frame_time``).

    When the machine cannot keep up, simulated time simply runs slower: a lag beyond ``max_lag_s``
    re-bases the schedule instead of racing to catch up.
    """

    def __init__(self, speedup: float = 1.0, max_lag_s: float = 0.25) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup!r}")
        self.speedup = float(speedup)
        self.max_lag_s = max_lag_s
        self._wall0 = time.monotonic()
        self._sim0 = 0.0
        self.rebases = 0

    def reset(self, sim_s: float) -> None:
        self._wall0 = time.monotonic()
        self._sim0 = sim_s

    def wait_s(self, sim_s: float) -> float:
        """Wall seconds to wait before simulating past ``sim_s`` (0 when behind)."""
        target = self._wall0 + (sim_s - self._sim0) / self.speedup
        now = time.monotonic()
        if now - target > self.max_lag_s:
            self.rebases += 1
            if self.rebases in (1, 10, 100) or self.rebases % 1000 == 0:
                log.warning("simulation is slower than %.1fx real time (%d re-bases)", self.speedup, self.rebases)
            self.reset(sim_s)
            return 0.0
        return max(0.0, target - now)
