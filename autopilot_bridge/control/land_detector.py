"""Land detector (ArduCopter land_detector.cpp): decides ``land_complete`` from motor and motion cues.

Landed when, for LAND_DETECTOR_TRIGGER_SEC (1 s) in a row: the motors sit at their lower limit with
the throttle mix at its minimum (or at ground idle), no large lean is requested, the attitude error is
small, the 1 Hz-filtered earth-frame acceleration is under 1 m/s^2 and the vertical speed under 1 m/s.
``land_complete_maybe`` comes after 0.2 s of the same. Disarmed always counts as landed.
"""

from __future__ import annotations

import math

from autopilot_bridge.control.pid import lowpass_alpha

TRIGGER_S = 1.0
MAYBE_TRIGGER_S = 0.2
ACCEL_MAX = 1.0  # m/s^2
VEL_Z_MAX = 1.0  # m/s
LARGE_ANGLE_REQUEST = math.radians(15.0)
ANGLE_ERROR_MAX = math.radians(30.0)
ACCEL_FILTER_HZ = 1.0
ACCEL_MOVING = 3.0  # LAND_CHECK_ACCEL_MOVING: throttle-mix decision


class LandDetector:
    def __init__(self) -> None:
        self.land_complete = True
        self.land_complete_maybe = True
        self._count_s = 0.0
        self._dt = -1.0
        self._alpha = 1.0
        self.acc_n = self.acc_e = self.acc_up = 0.0  # 1 Hz filtered accel (also used by crash check)

    @property
    def filtered_accel(self) -> float:
        return math.sqrt(self.acc_n * self.acc_n + self.acc_e * self.acc_e + self.acc_up * self.acc_up)

    def filter_accel(self, an: float, ae: float, au: float, dt: float) -> None:
        if dt != self._dt:
            self._dt = dt
            self._alpha = lowpass_alpha(dt, ACCEL_FILTER_HZ)
        a = self._alpha
        self.acc_n += a * (an - self.acc_n)
        self.acc_e += a * (ae - self.acc_e)
        self.acc_up += a * (au - self.acc_up)

    def reset(self, landed: bool) -> None:
        self.land_complete = self.land_complete_maybe = landed
        self._count_s = 0.0
        self.acc_n = self.acc_e = self.acc_up = 0.0

    def not_landed(self) -> None:
        """Flying with the motors above their lower limit: the landed criteria fail at once."""
        self._count_s = 0.0
        self.land_complete_maybe = False

    def update(self, dt: float, *, armed: bool, taking_off: bool, motors_unlimited: bool,
               throttle_out: float, non_takeoff_throttle: float, motor_at_lower_limit: bool,
               throttle_mix_min: bool, lean_request: float, angle_error: float, climb: float) -> None:
        if not armed:
            self.land_complete = True
            self._count_s = 0.0
        elif self.land_complete:
            # a high throttle outside a takeoff means we are flying after all
            if not taking_off and motors_unlimited and throttle_out > non_takeoff_throttle:
                self.land_complete = False
                self._count_s = 0.0
        else:
            if (motor_at_lower_limit and throttle_mix_min and lean_request <= LARGE_ANGLE_REQUEST
                    and angle_error <= ANGLE_ERROR_MAX and self.filtered_accel <= ACCEL_MAX
                    and abs(climb) < VEL_Z_MAX):
                self._count_s += dt
                if self._count_s >= TRIGGER_S:
                    self.land_complete = True
            else:
                self._count_s = 0.0
        self.land_complete_maybe = self.land_complete or self._count_s >= MAYBE_TRIGGER_S
