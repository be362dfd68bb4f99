"""The simulated estimator: truth from the physics, gated by a settling time after boot.

Real SITL refuses to arm for tens of seconds while the EKF converges (MAVLINK.md). Here the
estimate is the physics truth, but attitude and position only count as usable SIM_EKF_SETTLE seconds
after boot; until then pre-arm checks fail and LOCAL_POSITION_NED must not be sent.
"""

from __future__ import annotations

from autopilot_bridge.parameters import ParameterStore


class Estimator:
    def __init__(self, params: ParameterStore, boot_time_s: float) -> None:
        self._params = params
        self.boot_time_s = boot_time_s

    def reboot(self, now_s: float) -> None:
        self.boot_time_s = now_s

    def force_settled(self, now_s: float) -> None:
        """A world reset straight into flight: the estimate counts as converged already."""
        self.boot_time_s = min(self.boot_time_s, now_s - self.settle_time_s())

    def settle_time_s(self) -> float:
        return max(0.0, float(self._params["SIM_EKF_SETTLE"]))

    def position_ok(self, now_s: float) -> bool:
        return now_s - self.boot_time_s >= self.settle_time_s()

    def prearm_failure(self, now_s: float) -> str | None:
        """The first estimator-related pre-arm failure text, or None once settled."""
        since = now_s - self.boot_time_s
        settle = self.settle_time_s()
        if since >= settle:
            return None
        if since < 0.5 * settle:
            return "AHRS: waiting for home"
        return "EKF3 still initialising"
