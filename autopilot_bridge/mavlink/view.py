"""What the MAVLink face reads from one autopilot, in one place.

The autopilot core's contract (docs/ARCHITECTURE.md) is the source of truth; optional extras that a
given core version may not offer (pre-arm status, the current guided target) are read here with
safe fallbacks, so the message builders never guess attribute names themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flightsim.geodesy import GeoPoint, ned_to_geodetic
from flightsim.state import VehicleState

MODE_LAND, MODE_RTL = 9, 6


@dataclass(slots=True)
class Battery:
    """SITL's simple battery (BATT_MONITOR=4 on SIM_BATT_VOLTAGE): sag with current, mAh used."""

    voltage_full: float = 12.6
    capacity_mah: float = 3300.0
    internal_ohm: float = 0.03
    consumed_mah: float = 0.0
    consumed_wh: float = 0.0
    current_a: float = 0.0
    _last_t: float | None = None

    def update(self, now_s: float, mean_throttle: float) -> None:
        if self._last_t is not None and now_s > self._last_t:
            dt = now_s - self._last_t
            self.consumed_mah += self.current_a * dt / 3.6
            self.consumed_wh += self.current_a * self.voltage * dt / 3600.0
        self._last_t = now_s
        # ~7 A at hover for a 1.5 kg Iris on 3S; idle electronics 0.3 A.
        self.current_a = 0.3 + 38.0 * max(0.0, mean_throttle - 0.1) ** 1.5

    @property
    def voltage(self) -> float:
        rest = self.voltage_full - 1.6 * min(1.0, self.consumed_mah / self.capacity_mah)
        return rest - self.internal_ohm * self.current_a

    @property
    def remaining_pct(self) -> int:
        return int(max(0.0, min(100.0, 100.0 * (1.0 - self.consumed_mah / self.capacity_mah))))

    def reset(self) -> None:
        self.consumed_mah = self.consumed_wh = self.current_a = 0.0
        self._last_t = None


class _CoreBattery:
    """Adapter: the autopilot's battery (voltage_v, current_a, consumed_mah, remaining_pct)."""

    def __init__(self, core: Any) -> None:
        self._b = core

    def update(self, now_s: float, mean_throttle: float) -> None:
        """The core integrates its own battery."""

    @property
    def voltage(self) -> float:
        return float(self._b.voltage_v)

    @property
    def current_a(self) -> float:
        return float(self._b.current_a)

    @property
    def consumed_mah(self) -> float:
        return float(self._b.consumed_mah)

    @property
    def consumed_wh(self) -> float:
        return float(getattr(self._b, "consumed_wh", self.consumed_mah * self.voltage / 1000.0))

    @property
    def remaining_pct(self) -> int:
        return int(self._b.remaining_pct)


class VehicleView:
    """Read-only view of an Autopilot for the telemetry builders."""

    def __init__(self, autopilot: Any, origin: GeoPoint) -> None:
        self.ap = autopilot
        self.origin = origin  # EKF origin: the world's home; LOCAL_POSITION_NED is relative to it
        core = getattr(autopilot, "battery", None)
        # The core's own battery model when it has one (it drives the failsafe), else a local one.
        self.battery: Any = _CoreBattery(core) if core is not None else Battery()

    # --- core contract ------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        return self.ap.state

    @property
    def mode(self) -> int:
        return int(self.ap.mode)

    @property
    def armed(self) -> bool:
        return bool(self.ap.armed)

    @property
    def land_complete(self) -> bool:
        return bool(self.ap.land_complete)

    def boot_ms(self, now_s: float) -> int:
        return max(0, int((now_s - float(getattr(self.ap, "boot_time_s", 0.0))) * 1000.0)) & 0xFFFFFFFF

    def boot_us(self, now_s: float) -> int:
        return max(0, int((now_s - float(getattr(self.ap, "boot_time_s", 0.0))) * 1e6))

    def position_ok(self, now_s: float) -> bool:
        return bool(self.ap.position_ok(now_s))

    def failsafe(self) -> bool:
        return bool(self.ap.failsafe_active())

    def home(self) -> GeoPoint | None:
        return self.ap.home if getattr(self.ap, "home_set", False) else None

    # --- optional extras ----------------------------------------------------------------------
    def prearm_ok(self, now_s: float) -> bool:
        for name in ("prearm_checks_pass", "prearm_ok", "pre_arm_checks_pass"):
            fn = getattr(self.ap, name, None)
            if callable(fn):
                try:
                    return bool(fn(now_s))
                except TypeError:
                    return bool(fn())
        return self.position_ok(now_s)

    def is_landing(self) -> bool:
        fn = getattr(self.ap, "is_landing", None)
        if callable(fn):
            return bool(fn())
        return self.mode == MODE_LAND

    def taking_off(self) -> bool:
        return bool(getattr(self.ap, "takeoff_running", False))

    def target(self) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, float | None, float | None]:
        """(pos_ned, vel_ned, acc_ned, yaw_rad, yaw_rate) GUIDED is tracking (None where not used).

        From the core's ``position_target()`` (None outside GUIDED) and its type_mask.
        """
        fn = getattr(self.ap, "position_target", None)
        t = fn() if callable(fn) else None
        if t is None:
            return None, None, None, None, None
        mask = int(t.type_mask)

        def pick(vec: Any, bits: int) -> np.ndarray | None:
            if mask & bits:
                return None
            a = np.asarray(vec, dtype=float)
            return a if np.all(np.isfinite(a)) else None
        return pick(t.position_ned, 0x7), pick(t.velocity_ned, 0x38), pick(t.accel_ned, 0x1C0), None, None

    def attitude_target(self) -> tuple[tuple[float, float, float], tuple[float, float, float], float] | None:
        """(roll, pitch, yaw) the attitude controller is steering to, its body-rate target, and the
        collective it was given (ATTITUDE_TARGET); None for a core without an attitude controller."""
        att = getattr(self.ap, "att", None)
        if att is None:
            return None
        return ((float(att.roll_t), float(att.pitch_t), float(att.yaw_t)),
                tuple(float(v) for v in att.body_rate_target), float(att.throttle_in))

    def throttle(self) -> float:
        """Collective 0..1 (VFR_HUD throttle, the battery model's load)."""
        fn = getattr(self.ap, "throttle_pct", None)
        if callable(fn):
            return float(fn()) / 100.0
        return float(np.mean(self.state.motor_outputs)) if self.armed else 0.0

    def system_status(self, now_s: float) -> int | None:
        fn = getattr(self.ap, "system_status", None)
        return int(fn(now_s)) if callable(fn) else None

    def landed_state(self) -> int | None:
        fn = getattr(self.ap, "landed_state", None)
        return int(fn()) if callable(fn) else None

    def home_version(self) -> object:
        """Changes whenever home is set or moved (the core counts; else the home value itself)."""
        v = getattr(self.ap, "home_version", None)
        return v if v is not None else self.home()

    # --- geodesy ------------------------------------------------------------------------------
    def lat_lon_alt(self) -> tuple[float, float, float]:
        p = self.state.position_ned
        return ned_to_geodetic(self.origin, float(p[0]), float(p[1]), float(p[2]))

    def relative_alt_m(self) -> float:
        home = self.home() or self.origin
        _, _, alt = self.lat_lon_alt()
        return alt - home.alt_m


def euler_to_quaternion(euler: tuple[float, float, float]) -> list[float]:
    """(roll, pitch, yaw) rad -> [w, x, y, z] body->NED, as MAVLink's attitude quaternions carry it."""
    r, p, y = (v / 2 for v in euler)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def wrap_2pi(a: float) -> float:
    a = math.fmod(a, 2.0 * math.pi)
    return a + 2.0 * math.pi if a < 0 else a
