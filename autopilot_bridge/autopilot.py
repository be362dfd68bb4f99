"""One ArduCopter-like flight controller for one simulated vehicle (MAVLink-agnostic).

``Autopilot.update(now_s)`` runs once per physics step and returns the four motor commands:

- every step (400 Hz): body-rate PIDs -> motor mixer (spool states, saturation, thrust curve);
- every ``outer_div`` steps (50 Hz by default, ``OUTER_HZ``): estimator snapshot, flight mode
  (position controller + input shaping), attitude controller, throttle mix, land detector, hover
  learning, auto-disarm; failsafes, battery and the pre-arm report at 10 Hz.

Why 50 Hz outside the rate loop: the Python budget is ~10 us per vehicle step for 50x real time with
two vehicles. ArduCopter runs these loops at 400 Hz, but every outer-loop bandwidth here is below
5 rad/s (angle P 4.5, position P 1, velocity P 2), so a 20 ms update adds a few degrees of phase.
Measured on the JSBSim Iris, 100 Hz -> 50 Hz -> 25 Hz: takeoff to 9.5 m 8.31 / 8.31 / 8.32 s,
0 -> 2 m/s to 90 % 1.27 / 1.29 / 1.36 s, GUID_TIMEOUT stop 1.36 / 1.37 / 1.39 s, 90 deg yaw step peak
97.2 / 97.4 deg; the flight tests (tests/test_autopilot_flight.py) run at the default.

Times are the world's simulated seconds. The world may restart its clock (a reset): a time that goes
backwards re-bases every timer. The local frame is NED about ``home`` as given (the EKF origin); the
*home* the autopilot reports moves to the vehicle's position at each arming, as ArduCopter's does.
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from autopilot_bridge.arming import (
    ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    SEVERITY_INFO,
    SEVERITY_WARNING,
    Arming,
    CommandOutcome,
)
from autopilot_bridge.battery import Battery
from autopilot_bridge.control.attitude import AttitudeControl
from autopilot_bridge.control.config import attitude_config, motor_config, pos_config, rate_gains
from autopilot_bridge.control.land_detector import ACCEL_MOVING, LARGE_ANGLE_REQUEST, LandDetector
from autopilot_bridge.control.motors import DesiredSpool, Motors, SpoolState
from autopilot_bridge.control.pid import lowpass_alpha
from autopilot_bridge.control.position import GRAVITY, PosControl
from autopilot_bridge.control.rate import RateControl
from autopilot_bridge.estimator import Estimator
from autopilot_bridge.failsafe import Failsafes
from autopilot_bridge.fence import Fence
from autopilot_bridge.modes import MODE_NAMES, ModeNumber
from autopilot_bridge.mission_items import MissionCommand
from autopilot_bridge.modes.auto import ModeAuto
from autopilot_bridge.modes.base import Mode, NavState
from autopilot_bridge.modes.brake import ModeBrake
from autopilot_bridge.modes.guided import ModeGuided, SubMode
from autopilot_bridge.modes.guided_nogps import ModeGuidedNoGPS
from autopilot_bridge.modes.land import ModeLand
from autopilot_bridge.modes.loiter import ModeLoiter
from autopilot_bridge.modes.rtl import ModeRTL
from autopilot_bridge.modes.stabilize import ModeStabilize, throttle_control_in
from autopilot_bridge.modes.yaw import AutoYaw, YawRequest
from autopilot_bridge.parameters import ParameterStore
from flightsim.geodesy import GeoPoint, ned_to_geodetic
from flightsim.multirotor import Multirotor
from flightsim.state import VehicleState

__all__ = ["Autopilot", "CommandOutcome", "PositionTarget", "YawRequest"]

OUTER_HZ = 50.0
HOUSEKEEPING_HZ = 10.0
BOOT_TIME_S = 1.5  # system_status BOOT until "initialised" (SITL takes a moment too)
THROTTLE_CUTOFF_HZ = 2.0  # POSCONTROL_THROTTLE_CUTOFF_FREQ_HZ: motors' throttle filter
MAX_TEXTS = 200
MAX_TAKEOFF_ALT_M = 10000.0

# MAV_STATE / MAV_LANDED_STATE (common.xml)
MAV_STATE_BOOT, MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL = 1, 3, 4, 5
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4
# POSITION_TARGET_TYPEMASK bits
_TM_POS = 0x1 | 0x2 | 0x4
_TM_VEL = 0x8 | 0x10 | 0x20
_TM_ACC = 0x40 | 0x80 | 0x100
_TM_YAW = 0x400 | 0x800


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """What POSITION_TARGET_LOCAL_NED reports in GUIDED (GCS_MAVLINK_Copter::send_position_target_*)."""

    type_mask: int
    position_ned: tuple[float, float, float]
    velocity_ned: tuple[float, float, float]
    accel_ned: tuple[float, float, float]


class Autopilot:
    """See the module docstring; the public API is listed in docs/ARCHITECTURE.md."""

    def __init__(self, vehicle: Multirotor, params: ParameterStore, home: GeoPoint,
                 name: str = "vehicle", *, boot_time_s: float = 0.0,
                 outer_hz: float = OUTER_HZ) -> None:
        self.vehicle = vehicle
        self.params = params
        self.origin = home
        self.name = name
        self.log = logging.getLogger(f"{__name__}.{name}")
        self._dt = float(getattr(vehicle, "dt", 1.0 / 400.0))
        self._div = max(1, int(round(1.0 / (self._dt * outer_hz))))
        self.outer_dt = self._div * self._dt
        self._house_div = max(1, int(round(outer_hz / HOUSEKEEPING_HZ)))
        hover = self._initial_hover()
        self.motors = Motors(motor_config(params))
        self.pos = PosControl(pos_config(params), hover)
        self.att = AttitudeControl(attitude_config(params))
        self.rate = RateControl(*rate_gains(params), dt=self._dt)
        self.auto_yaw = AutoYaw(self.att, self.pos)
        self.land_detector = LandDetector()
        self.estimator = Estimator(params, boot_time_s)
        self.battery = Battery(params)
        self.failsafe = Failsafes(self)
        self.fence = Fence(self)
        self.arming = Arming(self)
        self.nav = NavState()
        self.rc: list[int] = [1500, 1500, 1000, 1500, 1800, 1000, 1000, 1000]  # SITL RC defaults
        self.armed = False
        self.now = boot_time_s
        self.boot_time_s = boot_time_s
        self.home = home
        self.home_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.home_set = False
        self.home_version = 0  # bumps whenever home is set or moved (send HOME_POSITION)
        self.pos_active_until = -math.inf
        self.mission: list[MissionCommand] = []  # item 0 = home; flown by AUTO
        self.mission_current = 0  # MISSION_CURRENT seq
        self.mission_reached: list[int] = []  # seqs reached since the MAVLink layer last looked
        self.modes: dict[ModeNumber, Mode] = {
            m.number: m for m in (ModeStabilize(self), ModeGuided(self), ModeLoiter(self),
                                  ModeBrake(self), ModeLand(self), ModeRTL(self), ModeGuidedNoGPS(self),
                                  ModeAuto(self))
        }
        self.guided: ModeGuided = self.modes[ModeNumber.GUIDED]  # type: ignore[assignment]
        self.auto: ModeAuto = self.modes[ModeNumber.AUTO]  # type: ignore[assignment]
        self.flightmode: Mode = self.modes[ModeNumber.STABILIZE]
        self._texts: list[tuple[int, str]] = []
        self._params_dirty = False
        self._cache_params()
        # a weak reference: a store outlives the autopilots of many episodes and must not keep
        # them (and their JSBSim executives) alive
        ref = weakref.ref(self)

        def _on_change(name: str, value: float) -> None:
            ap = ref()
            if ap is not None:
                ap._params_dirty = True
        params.on_change(_on_change)
        self._tick = 0
        self._house_tick = 0
        self._throttle_mix = params["ATC_THR_MIX_MIN"]
        self._throttle_filt = 0.0
        self._thr_alpha = lowpass_alpha(self._dt, THROTTLE_CUTOFF_HZ)
        self._auto_disarm_begin = boot_time_s
        self._last_good = [0.0, 0.0, 0.0, 0.0]
        self._guard_trips = 0
        self._read_nav(vehicle.state)
        self.att.reset(self.nav.roll, self.nav.pitch, self.nav.yaw)

    # ============================================================================================
    # per-step entry point
    # ============================================================================================
    @property
    def outer_due(self) -> bool:
        """True when the next ``update`` runs the outer loop, the only place setpoints are read."""
        return self._tick <= 1

    def update(self, now_s: float) -> np.ndarray:
        """One physics step: returns the four motor commands (0..1, Quad-X order)."""
        if now_s < self.now - 1e-9:
            self._shift_time(now_s - self.now)
        st = self.vehicle.state
        self._tick -= 1
        if self._tick <= 0:
            self._tick = self._div
            self._outer(now_s, st)
        p, q, r = st.body_rates.tolist()
        motors = self.motors
        roll, pitch, yaw = self.rate.update(self.att.body_rate_target, p, q, r, motors.limit)
        self._throttle_filt += self._thr_alpha * (self.att.throttle_out - self._throttle_filt)
        out = motors.output(roll, pitch, yaw, self._throttle_filt, self._dt)
        o0, o1, o2, o3 = out
        # envelope guard: chained comparisons are False for NaN
        if not (0.0 <= o0 <= 1.0 and 0.0 <= o1 <= 1.0 and 0.0 <= o2 <= 1.0 and 0.0 <= o3 <= 1.0):
            o0, o1, o2, o3 = self._guard_trip("motor outputs", out)
        else:
            lg = self._last_good
            lg[0], lg[1], lg[2], lg[3] = o0, o1, o2, o3
        return np.array((o0, o1, o2, o3))

    # ============================================================================================
    # outer loop
    # ============================================================================================
    def _outer(self, now_s: float, st: VehicleState) -> None:
        self.now = now_s
        dt = self.outer_dt
        if self._params_dirty:
            self._apply_params()
        if not self._read_nav(st):
            self._guard_trip("vehicle state", st)
            return
        nav = self.nav
        ld = self.land_detector
        ld.filter_accel(nav.acc_n, nav.acc_e, nav.acc_up, dt)
        self.flightmode.run(dt)
        if not self.armed:
            self.motors.desired = DesiredSpool.SHUT_DOWN
        self.att.update(nav.qw, nav.qx, nav.qy, nav.qz, dt)
        if not (math.isfinite(self.att.throttle_out) and all(map(math.isfinite, self.att.body_rate_target))):
            self._guard_trip("controller", None)
        self.pos.update_althold_lean_max(self.att.throttle_in, self.motors._throttle_thrust_max, dt)
        self._update_throttle_mix(dt)
        self.motors.throttle_hover = self.pos.throttle_hover
        self.motors.throttle_rpy_mix = self._throttle_mix
        self._update_land_detector(dt)
        self._learn_hover(dt)
        self._auto_disarm_check(now_s)
        self.fence.update(now_s)  # 25 Hz, as Copter's scheduler runs fence_check
        self._house_tick -= 1
        if self._house_tick <= 0:
            self._house_tick = self._house_div
            hdt = self._house_div * dt
            t = self.motors.thrust
            self.battery.update(t[0] + t[1] + t[2] + t[3], self.armed, hdt)
            self.failsafe.update(now_s, hdt)
            self.arming.update(now_s)
            self._check_home(now_s)

    def _read_nav(self, st: VehicleState) -> bool:
        """Copy the truth state into plain floats; False if any value is not finite."""
        n = self.nav
        pn, pe, pd = st.position_ned.tolist()
        vn, ve, vd = st.velocity_ned.tolist()
        roll, pitch, yaw = st.euler.tolist()
        qw, qx, qy, qz = st.quaternion.tolist()
        fx, fy, fz = st.accel_body.tolist()
        # earth-frame acceleration = R * specific force + gravity (NED)
        an = (1 - 2 * (qy * qy + qz * qz)) * fx + 2 * (qx * qy - qw * qz) * fy + 2 * (qx * qz + qw * qy) * fz
        ae = 2 * (qx * qy + qw * qz) * fx + (1 - 2 * (qx * qx + qz * qz)) * fy + 2 * (qy * qz - qw * qx) * fz
        ad = 2 * (qx * qz - qw * qy) * fx + 2 * (qy * qz + qw * qx) * fy + (1 - 2 * (qx * qx + qy * qy)) * fz
        vals = (pn, pe, pd, vn, ve, vd, roll, pitch, yaw, qw, qx, qy, qz, an, ae, ad)
        if not all(map(math.isfinite, vals)):
            return False
        n.pn, n.pe, n.pd, n.vn, n.ve, n.vd = pn, pe, pd, vn, ve, vd
        n.roll, n.pitch, n.yaw = roll, pitch, yaw
        n.qw, n.qx, n.qy, n.qz = qw, qx, qy, qz
        n.acc_n, n.acc_e, n.acc_up = an, ae, -(ad + GRAVITY)
        n.cos_tilt = 1.0 - 2.0 * (qx * qx + qy * qy)
        return True

    def _update_throttle_mix(self, dt: float) -> None:
        """Copter::update_throttle_mix: favour attitude in flight, throttle when landing/landed."""
        lo, hi = self.mix_min, self.mix_max
        if not self.armed or self.land_complete:
            desired = lo
        elif self.flightmode.has_manual_throttle:
            desired = hi if self.att.throttle_in > 0.0 else lo
        else:
            lean_req = math.hypot(self.att.roll_t, self.att.pitch_t)
            moving = self.land_detector.filtered_accel > ACCEL_MOVING
            descent_not_demanded = self.pos.vel_des_z >= 0.0
            landing = self.flightmode.is_landing()
            if ((lean_req > LARGE_ANGLE_REQUEST and not landing) or self.att.angle_error > math.radians(30.0)
                    or moving or descent_not_demanded):
                desired = hi
            else:
                desired = lo
        m = self._throttle_mix
        if m < desired:
            m = min(m + 2.0 * dt, desired)
        elif m > desired:
            m = max(m - 0.5 * dt, desired)
        self._throttle_mix = max(0.1, min(1.0, m))

    def _update_land_detector(self, dt: float) -> None:
        ld = self.land_detector
        mot = self.motors
        mix_min = self._throttle_mix < 1.25 * self.mix_min
        at_lower = (mot.limit.throttle_lower and mix_min) or mot.state == SpoolState.GROUND_IDLE
        if self.armed and not ld.land_complete and not at_lower:
            ld.not_landed()  # the common in-flight case, without the full check
            return
        was = ld.land_complete
        ld.update(dt, armed=self.armed, taking_off=self.flightmode.is_taking_off(),
                  motors_unlimited=mot.state == SpoolState.THROTTLE_UNLIMITED,
                  throttle_out=mot.throttle_out, non_takeoff_throttle=max(0.0, self.pos.throttle_hover * 0.5),
                  motor_at_lower_limit=at_lower, throttle_mix_min=mix_min,
                  lean_request=math.hypot(self.att.roll_t, self.att.pitch_t),
                  angle_error=self.att.angle_error, climb=self.nav.climb)
        if ld.land_complete != was:
            self.log.debug("land_complete -> %s", ld.land_complete)

    def _learn_hover(self, dt: float) -> None:
        if (self.hover_learn == 0 or not self.armed or self.land_complete
                or self.motors.state != SpoolState.THROTTLE_UNLIMITED):
            return
        n = self.nav
        if abs(n.roll) < math.radians(5.0) and abs(n.pitch) < math.radians(5.0):
            self.pos.learn_hover(self.motors.throttle_out, n.climb, dt)

    def _auto_disarm_check(self, now_s: float) -> None:
        delay = self.disarm_delay
        if not self.armed or delay <= 0:
            self._auto_disarm_begin = now_s
            return
        throttle_zero = throttle_control_in(self.rc[2]) <= 0.0
        if not throttle_zero or not self.land_complete:
            self._auto_disarm_begin = now_s
        elif now_s - self._auto_disarm_begin >= delay:
            self.disarm_internal("DISARMDELAY")

    def _check_home(self, now_s: float) -> None:
        """AHRS sets home once the estimator has a position (before arming resets it)."""
        if not self.home_set and self.estimator.position_ok(now_s):
            self._set_home_here()

    # ============================================================================================
    # envelope guard
    # ============================================================================================
    def _guard_trip(self, what: str, detail: object) -> tuple[float, float, float, float]:
        """Non-finite or out-of-range numbers: re-initialise the controllers, keep the last outputs."""
        self._guard_trips += 1
        if self._guard_trips <= 5 or self._guard_trips % 1000 == 0:
            self.log.error("envelope guard (%s): non-finite/out-of-range %r, controllers reset (trip %d)",
                           what, detail, self._guard_trips)
        n = self.nav
        self.rate.reset()
        self.att.reset(n.roll, n.pitch, n.yaw)
        self.pos.init_xy(n.pn, n.pe, n.vn, n.ve, 0.0, 0.0, n.roll, n.pitch, n.yaw)
        self.pos.init_z(n.alt, n.climb, 0.0, self.pos.throttle_hover if self.armed else 0.0)
        self.att.set_throttle_out(self.pos.throttle, n.cos_tilt)
        self._throttle_filt = self.att.throttle_out
        if self.flightmode.number == ModeNumber.GUIDED:
            self.guided.init(True)
        lg = self._last_good
        return lg[0], lg[1], lg[2], lg[3]

    # ============================================================================================
    # parameters
    # ============================================================================================
    def _cache_params(self) -> None:
        """Per-tick parameters as attributes (a dict lookup each tick is measurable here)."""
        p = self.params
        self.mix_min = float(p["ATC_THR_MIX_MIN"])
        self.mix_max = float(p["ATC_THR_MIX_MAX"])
        self.disarm_delay = float(p["DISARM_DELAY"])
        self.hover_learn = int(p["MOT_HOVER_LEARN"])
        self.guid_timeout = max(float(p["GUID_TIMEOUT"]), 0.1)

    def _apply_params(self) -> None:
        self._params_dirty = False
        self._cache_params()
        p = self.params
        self.motors.cfg = motor_config(p)
        self.att.cfg = attitude_config(p)
        self.rate.set_gains(*rate_gains(p))
        self.apply_pos_config()

    def apply_pos_config(self) -> None:
        """Position-controller limits: the parameters, as the current mode adjusts them."""
        base = pos_config(self.params)
        adjust = getattr(self.flightmode, "pos_config", None)
        self.pos.set_config(adjust(base) if adjust is not None else base)

    def _initial_hover(self) -> float:
        """MOT_THST_HOVER if it was changed from the default, else the model's true hover thrust."""
        p = self.params
        if p["MOT_THST_HOVER"] != p.definition("MOT_THST_HOVER").default:
            return float(p["MOT_THST_HOVER"])
        cfg = getattr(self.vehicle, "config", None)
        hover = getattr(cfg, "hover_thrust_fraction", None)
        return float(hover) if hover is not None else float(p["MOT_THST_HOVER"])

    # ============================================================================================
    # state the MAVLink layer reads
    # ============================================================================================
    @property
    def mode(self) -> ModeNumber:
        return self.flightmode.number

    @property
    def mode_name(self) -> str:
        return self.flightmode.name

    @property
    def state(self) -> VehicleState:
        return self.vehicle.state

    @property
    def land_complete(self) -> bool:
        return self.land_detector.land_complete

    @property
    def land_complete_maybe(self) -> bool:
        return self.land_detector.land_complete_maybe

    @property
    def takeoff_running(self) -> bool:
        return self.flightmode.is_taking_off()

    def set_land_complete(self, landed: bool) -> None:
        self.land_detector.land_complete = landed
        if not landed:
            self.land_detector.land_complete_maybe = False

    def failsafe_active(self) -> bool:
        return self.failsafe.active()

    def position_ok(self, now_s: float | None = None) -> bool:
        return self.estimator.position_ok(self.now if now_s is None else now_s)

    def initialised(self, now_s: float | None = None) -> bool:
        now = self.now if now_s is None else now_s
        return now - self.estimator.boot_time_s >= BOOT_TIME_S

    def prearm_ok(self, now_s: float | None = None) -> bool:
        return self.arming.prearm_ok(self.now if now_s is None else now_s)

    def system_status(self, now_s: float | None = None) -> int:
        """MAV_STATE as GCS_MAVLINK_Copter::vehicle_system_status."""
        if self.failsafe_active():
            return MAV_STATE_CRITICAL
        if not self.initialised(now_s):
            return MAV_STATE_BOOT
        if self.land_complete:
            return MAV_STATE_STANDBY
        return MAV_STATE_ACTIVE

    def landed_state(self) -> int:
        """MAV_LANDED_STATE for EXTENDED_SYS_STATE."""
        if self.land_complete:
            return LANDED_ON_GROUND
        if self.flightmode.is_landing():
            return LANDED_LANDING
        if self.flightmode.is_taking_off():
            return LANDED_TAKEOFF
        return LANDED_IN_AIR

    def alt_above_home(self) -> float:
        return self.nav.alt + self.home_ned[2]

    def throttle_pct(self) -> int:
        """VFR_HUD throttle: the collective the motors apply, 0..100."""
        return int(round(max(0.0, min(1.0, self.motors.throttle_out)) * 100.0))

    def battery_voltage(self) -> float:
        return self.battery.voltage_v

    def battery_current(self) -> float:
        return self.battery.current_a

    def battery_remaining(self) -> int:
        return self.battery.remaining_pct

    def battery_consumed_mah(self) -> float:
        return self.battery.consumed_mah

    def position_target(self) -> PositionTarget | None:
        """The GUIDED target for POSITION_TARGET_LOCAL_NED (None outside GUIDED)."""
        if self.flightmode is not self.guided:
            return None
        g = self.guided
        pn, pe, pu = g.pos_target
        vn, ve, vu = g.vel_target
        an, ae, au = g.acc_target
        sub = g.submode
        if sub is SubMode.ANGLE:  # ArduCopter has no local target in angle mode and sends none
            return None
        if sub is SubMode.TAKEOFF:  # the climb's end point above where the trajectory is
            pos = (self.pos.pos_n, self.pos.pos_e, -g.takeoff.complete_alt)
            return PositionTarget(_TM_VEL | _TM_ACC | _TM_YAW, pos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if sub is SubMode.POS:
            return PositionTarget(_TM_VEL | _TM_ACC | _TM_YAW, (pn, pe, -pu), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if sub is SubMode.POSVELACCEL:
            return PositionTarget(_TM_YAW, (pn, pe, -pu), (vn, ve, -vu), (an, ae, -au))
        if sub is SubMode.VELACCEL:
            return PositionTarget(_TM_POS | _TM_YAW, (0.0, 0.0, 0.0), (vn, ve, -vu), (an, ae, -au))
        return PositionTarget(_TM_POS | _TM_VEL | _TM_YAW, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (an, ae, -au))

    def in_guided_mode(self) -> bool:
        return self.flightmode is self.guided

    def set_mission(self, commands: list[MissionCommand]) -> None:
        """A new mission (upload or clear). AUTO carries on at the same index, as AP_Mission does."""
        self.mission = list(commands)
        self.auto.mission_changed()
        if self.auto.current >= len(self.mission):
            self.auto.current = 0
            self.mission_current = 0

    def mission_status(self) -> tuple[int, int, int, int]:
        """(seq, total, MISSION_STATE, mission_mode) for MISSION_CURRENT (GCS_Common send_mission_current)."""
        n = len(self.mission)
        in_auto = self.flightmode is self.auto
        # GCS_MAVLINK::mission_state: leaving AUTO stops the mission (NOT_STARTED again); PAUSED is
        # only DO_PAUSE_CONTINUE's, which this emulator does not implement
        if n <= 1:
            state = 1  # MISSION_STATE_NO_MISSION
        elif self.auto.complete:
            state = 5  # COMPLETE
        elif in_auto:
            state = 3  # ACTIVE
        else:
            state = 2  # NOT_STARTED
        return self.mission_current, max(n - 1, 0), state, 1 if in_auto else 0

    def set_mission_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: the next command AUTO flies (1..N-1)."""
        if not 1 <= seq < len(self.mission):
            return False
        if self.flightmode is self.auto:
            self.auto.restart(seq)
        else:
            self.auto.current = self.mission_current = seq
            self.auto.complete = False
        return True

    def start_mission(self) -> CommandOutcome:
        """MAV_CMD_MISSION_START: switch to AUTO; a finished mission starts again from item 1."""
        out = self.request_mode(ModeNumber.AUTO)
        if out.result == 0 and self.auto.complete:
            self.auto.restart(1)
        return out

    def in_guided_nogps(self) -> bool:
        return self.flightmode.number == ModeNumber.GUIDED_NOGPS

    def is_landing(self) -> bool:
        """LAND, or RTL's final landing stage (EXTENDED_SYS_STATE LANDING)."""
        return self.flightmode.is_landing()

    # ============================================================================================
    # status texts
    # ============================================================================================
    def send_text(self, severity: int, text: str) -> None:
        self.log.info("%s", text)
        if len(self._texts) >= MAX_TEXTS:
            del self._texts[0]
        self._texts.append((severity, text))

    def pop_statustexts(self) -> list[tuple[int, str]]:
        texts, self._texts = self._texts, []
        return texts

    # ============================================================================================
    # commands
    # ============================================================================================
    def request_mode(self, mode: int) -> CommandOutcome:
        """DO_SET_MODE / SET_MODE: ACCEPTED, or FAILED with ArduCopter's warning text."""
        try:
            number = ModeNumber(int(mode))
        except (ValueError, TypeError, OverflowError):
            text = f"No such mode {mode}"
            self.send_text(SEVERITY_WARNING, text)
            return CommandOutcome(MAV_RESULT_FAILED, text)
        if number == self.flightmode.number:
            return ACCEPTED
        reason = self._mode_change_failure(number)
        if reason is not None:
            return CommandOutcome(MAV_RESULT_FAILED, reason)
        return ACCEPTED

    def _mode_change_failure(self, number: ModeNumber, *, ignore_checks: bool | None = None) -> str | None:
        new = self.modes.get(number)
        if new is None:  # an ArduCopter mode this emulator does not build (mode_from_mode_num nullptr)
            text = f"No such mode {int(number)}"
            self.send_text(SEVERITY_WARNING, text)
            return text
        ignore = (not self.armed) if ignore_checks is None else ignore_checks
        reason = None
        if not ignore and new.requires_position and not self.position_ok():
            reason = "requires position"
        elif (not ignore and not self.position_ok() and self.flightmode.has_manual_throttle
              and not new.has_manual_throttle):
            reason = "need alt estimate"
        else:
            prev = self.flightmode
            self.flightmode = new  # init() may read the mode's own limits through apply_pos_config
            reason = new.init(ignore)
            if reason is not None:
                self.flightmode = prev
            else:
                prev.exit()
        if reason is not None:
            text = f"Mode change to {MODE_NAMES[int(number)]} failed: {reason}"
            self.send_text(SEVERITY_WARNING, text)
            return text
        self.log.info("mode %s", new.name)
        self.fence.manual_recovery_start(self.now)  # any mode change after a breach (Copter::set_mode)
        return None

    def set_mode_internal(self, number: ModeNumber) -> bool:
        """A mode change the autopilot makes itself (failsafes)."""
        if number == self.flightmode.number:
            return True
        return self._mode_change_failure(number) is None

    def set_mode_land_with_pause(self) -> None:
        if self.set_mode_internal(ModeNumber.LAND):
            self.modes[ModeNumber.LAND].pause_descent()  # type: ignore[attr-defined]

    def arm(self, force: bool = False) -> CommandOutcome:
        return self.arming.arm(force, self.now)

    def disarm(self, force: bool = False) -> CommandOutcome:
        return self.arming.disarm(force)

    def arm_internal(self) -> None:
        self.armed = True
        self.send_text(SEVERITY_INFO, "Arming motors")
        self._set_home_here()
        n = self.nav
        self.rate.reset()
        self.att.reset(n.roll, n.pitch, n.yaw)
        self._auto_disarm_begin = self.now
        self.failsafe._crash_s = 0.0

    def disarm_internal(self, reason: str) -> None:
        if not self.armed:
            return
        self.armed = False
        self.motors.shut_down()
        self._throttle_filt = 0.0
        self.att.set_throttle_out(0.0, self.nav.cos_tilt)
        self.set_land_complete(True)
        self.send_text(SEVERITY_INFO, "Disarming motors")
        self.log.info("disarmed (%s)", reason)
        for m in self.modes.values():
            takeoff = getattr(m, "takeoff", None)
            if takeoff is not None:
                takeoff.stop()
        if self.guided.submode is SubMode.TAKEOFF:
            self.guided.init(True)

    def user_takeoff(self, alt_above_home_m: float) -> CommandOutcome:
        """NAV_TAKEOFF (param7 m above home): FAILED when disarmed, flying, unsupported or downward."""
        try:
            alt = float(alt_above_home_m)
        except (TypeError, ValueError):
            return CommandOutcome(MAV_RESULT_DENIED, None)
        if not math.isfinite(alt) or abs(alt) > MAX_TAKEOFF_ALT_M:
            return CommandOutcome(MAV_RESULT_DENIED, None)
        if not self.armed or not self.land_complete or not self.flightmode.has_user_takeoff:
            return CommandOutcome(MAV_RESULT_FAILED, None)
        if alt <= self.alt_above_home():
            return CommandOutcome(MAV_RESULT_FAILED, None)
        if not self.flightmode.do_user_takeoff_start(-self.home_ned[2] + alt):
            return CommandOutcome(MAV_RESULT_FAILED, None)
        return ACCEPTED

    def condition_yaw(self, angle_deg: float, rate_dps: float, direction: float,
                      relative: float | bool) -> CommandOutcome:
        """CONDITION_YAW: p1 0..360, p2 deg/s (0 = slew limit), p3 -1/+1, p4 0 absolute / 1 relative."""
        vals = (angle_deg, rate_dps, direction, float(relative))
        if not all(math.isfinite(float(v)) for v in vals):
            return CommandOutcome(MAV_RESULT_FAILED, None)
        rel = float(relative)
        if not (0.0 <= angle_deg <= 360.0) or rel not in (0.0, 1.0):
            return CommandOutcome(MAV_RESULT_FAILED, None)
        d = int(direction)
        self.auto_yaw.set_fixed_yaw(float(angle_deg), float(rate_dps), 1 if d > 0 else -1 if d < 0 else 0,
                                    rel > 0.0)
        return ACCEPTED

    def change_speed(self, speed_type: float, speed: float) -> CommandOutcome:
        """DO_CHANGE_SPEED: p1 0/1 ground speed, 2 climb, 3 descent; p2 m/s (must be > 0)."""
        try:
            st, sp = float(speed_type), float(speed)
        except (TypeError, ValueError):
            return CommandOutcome(MAV_RESULT_FAILED, None)
        if not (math.isfinite(st) and math.isfinite(sp)) or sp <= 0.0 or sp > 100.0:
            return CommandOutcome(MAV_RESULT_FAILED, None)
        m = self.flightmode
        ok = m.set_speed_down(sp) if st > 2.9 else m.set_speed_up(sp) if st > 1.9 else m.set_speed_xy(sp)
        return ACCEPTED if ok else CommandOutcome(MAV_RESULT_FAILED, None)

    def gcs_heartbeat(self, now_s: float | None = None) -> None:
        """A HEARTBEAT / RC override / MANUAL_CONTROL from SYSID_MYGCS arrived (arms the GCS failsafe)."""
        self.failsafe.gcs_heartbeat(self.now if now_s is None else now_s)

    def set_rc(self, channels: Sequence[int]) -> None:
        """RC_CHANNELS_OVERRIDE-style input (PWM; 0 or 65535 = leave the channel as it is)."""
        for i, v in enumerate(channels[: len(self.rc)]):
            if 800 <= int(v) <= 2200:
                self.rc[i] = int(v)

    # ============================================================================================
    # world control
    # ============================================================================================
    def place(self, position_ned: Sequence[float], yaw: float, *, airborne: bool,
              reboot: bool = False) -> None:
        """World reset of this vehicle (also resets the physics through ``vehicle.reset``).

        airborne: hovering at rest, armed, GUIDED holding position, the estimator converged, home
        set (kept if already set, else the ground under the EKF origin). Otherwise on the ground, disarmed, STABILIZE.
        ``reboot`` also restarts the estimator's settling time and forgets home (a fresh boot) at the
        next ``update``'s time.
        """
        self.vehicle.reset(position_ned, yaw, airborne=airborne)
        self._read_nav(self.vehicle.state)
        n = self.nav
        self.failsafe.reset()
        self.fence.reset()
        self.battery.reset()
        self.arming.reset()
        self.rate.reset()
        self.att.reset(n.roll, n.pitch, n.yaw)
        self.pos_active_until = -math.inf
        if reboot:
            self.home_set = False
            self.estimator.reboot(self.now)
        if airborne:
            self.estimator.force_settled(self.now)
            if not self.home_set:
                rest = getattr(getattr(self.vehicle, "config", None), "rest_height_m", 0.0)
                self._set_home(0.0, 0.0, -float(rest))
            self.armed = True
            self.land_detector.reset(False)
            self.motors.force_unlimited()
            self.flightmode = self.guided
            self.guided.init(True)
            hover = self.pos.throttle_hover
            self.pos.init_z(n.alt, 0.0, 0.0, hover)
            self.att.set_throttle_out(hover, n.cos_tilt)
            self._throttle_filt = self.att.throttle_out
            self._throttle_mix = self.params["ATC_THR_MIX_MAX"]
        else:
            self.armed = False
            self.motors.shut_down()
            self.land_detector.reset(True)
            self.flightmode = self.modes[ModeNumber.STABILIZE]
            self._throttle_filt = 0.0
            self.att.set_throttle_out(0.0, n.cos_tilt)
            self._throttle_mix = self.params["ATC_THR_MIX_MIN"]
        self._auto_disarm_begin = self.now
        self._tick = 0

    def _shift_time(self, delta: float) -> None:
        """The world clock jumped by ``delta`` (negative after a reset): move every timer with it."""
        self.now += delta
        self.estimator.boot_time_s += delta
        self.boot_time_s = self.estimator.boot_time_s
        self._auto_disarm_begin += delta
        self.pos_active_until += delta
        self.arming._next_prearm_report += delta
        fs = self.failsafe
        if fs.gcs_last_seen is not None:
            fs.gcs_last_seen += delta
        if fs._low_since is not None:
            fs._low_since += delta
        self.guided.update_time += delta
        for m in self.modes.values():
            for attr in ("_loiter_until",):
                if hasattr(m, attr):
                    setattr(m, attr, getattr(m, attr) + delta)
            lander = getattr(m, "lander", None)
            if lander is not None:
                lander.pause_until += delta

    def _set_home_here(self) -> None:
        n = self.nav
        self._set_home(n.pn, n.pe, n.pd)

    def _set_home(self, pn: float, pe: float, pd: float) -> None:
        lat, lon, alt = ned_to_geodetic(self.origin, pn, pe, pd)
        self.home = GeoPoint(lat, lon, alt, math.degrees(self.nav.yaw) % 360.0)
        self.home_ned = (pn, pe, pd)
        self.home_set = True
        self.home_version += 1
