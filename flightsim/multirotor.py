"""A JSBSim quadcopter driven by four rotor thrusts: motor commands in, local NED state out.

Conventions (see also docs/ARCHITECTURE.md):

- Motor order is ArduPilot Quad-X: 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW),
  4 rear-right (CW). Body frame x forward, y right, z down.
- A motor command ``u`` in 0..1 is the actuator output (ArduPilot's normalised PWM). It first passes a
  first-order lag (``motor_tau_up_s`` when rising, ``motor_tau_down_s`` when falling), then the
  thrust curve of ArduPilot's SITL motor (SIM_Motor pwm_to_command + calc_thrust):
  ``r = clip((u - spin_min) / (spin_max - spin_min), 0, 1)``, ``T = max_thrust_n * ((1 - e) r + e r^2)``
  with ``e = thrust_expo``. Defaults are ArduCopter's MOT_SPIN_MIN 0.15, MOT_SPIN_MAX 0.95,
  MOT_THST_EXPO 0.65, so a mixer applying the same thrust_to_actuator gets thrust linear in its demand.
  ``config.hover_throttle`` is the actuator command that hovers; ``config.hover_thrust_fraction``
  (= 1 / thrust-to-weight) is the same point in thrust units, i.e. the right MOT_THST_HOVER.
- Each rotor also yields a drag torque ``yaw_torque_coeff_m * T`` on the body: CCW rotors (1, 2) push
  the body clockwise seen from above (positive yaw), CW rotors (3, 4) counter-clockwise.
- Wind enters as JSBSim's atmospheric wind (``atmosphere/wind-*-fps``); the model's linear drag acts
  on the air-relative body velocity, so a vehicle hovering in wind drifts downwind towards wind speed.
- Position: local NED metres about ``home``, from JSBSim's geodetic latitude, longitude and altitude
  (the altitude its terrain and contacts use) through the same flat-earth formulas as
  :mod:`flightsim.geodesy` rather than an ECEF tangent plane: the flat ground is then exactly at
  down = 0 (home altitude) everywhere, not curving away by d^2/2R, and
  ``ned_to_geodetic(home, *state.position_ned)`` gives back JSBSim's own lat/lon/alt. A
  ``ground_height`` hook raises the terrain under the vehicle (flat locally, updated every step). The
  reported position is the centre of gravity, which rests ``config.rest_height_m`` above the ground
  when landed. Arm length and mass come from the config; the inertia and the rotor-hub contacts are
  the model file's (Iris).
- Input is validated before it reaches JSBSim (one NaN poisons its state for good). Should the state
  still go non-finite, ``step`` raises :class:`SimulationDiverged` and keeps refusing until ``reset``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import jsbsim
import numpy as np

from flightsim.geodesy import CMAC, GeoPoint, _radii
from flightsim.state import VehicleState

log = logging.getLogger(__name__)

GRAVITY = 9.80665
FT = 0.3048  # m per ft
LBF = 4.4482216152605  # N per lbf
LB = 0.45359237  # kg per lb
SLUG = LBF / FT  # kg per slug
_N_TO_LBF = 1.0 / LBF
_NM_TO_LBFFT = 1.0 / (LBF * FT)
_DRAG_TO_LBS_FPS = FT / LBF  # N per (m/s) -> lbf per (ft/s)
_TWO_PI = 2.0 * math.pi

FRAME_MASS_KG = 1.0  # the model's <emptywt>; the rest of mass_kg is the 'battery' point mass
GEAR_DROP_M = 0.10  # feet below the CG in iris.xml
GEAR_SPRING_N_M = 3000.0  # per foot, iris.xml
MAX_WIND_MPS = 60.0
MAX_RESET_SPEED_MPS = 50.0

# Rotor positions as unit multiples of arm/sqrt(2) in the body frame (x forward, y right).
MOTOR_XY = ((1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0))
# Rotor drag torque sign about body z (down): CCW rotors push the body clockwise from above.
MOTOR_YAW_SIGN = (1.0, 1.0, -1.0, -1.0)


def models_dir() -> Path:
    """The JSBSim root directory shipped with the package (holds ``aircraft/iris/iris.xml``)."""
    return Path(str(resources.files("flightsim") / "models"))


@dataclass(frozen=True)
class MultirotorConfig:
    """Physical parameters of the quad. Defaults are an Iris: 1.5 kg, thrust-to-weight 1.9."""

    mass_kg: float = 1.5
    arm_length_m: float = 0.25
    max_thrust_n: float = 1.9 * 1.5 * GRAVITY / 4.0  # per motor
    thrust_expo: float = 0.65  # MOT_THST_EXPO: curvature of thrust vs command
    spin_min: float = 0.15  # MOT_SPIN_MIN: command below which a motor gives no thrust
    spin_max: float = 0.95  # MOT_SPIN_MAX: command at which thrust saturates at max_thrust_n
    motor_tau_up_s: float = 0.0125
    motor_tau_down_s: float = 0.025
    yaw_torque_coeff_m: float = 0.016  # rotor drag torque per newton of thrust
    drag_xy_n_per_mps: float = 0.6  # linear drag on air-relative body x/y velocity
    drag_z_n_per_mps: float = 0.8
    angular_drag_nm_per_rads: float = 0.003  # small rotational damping about each body axis
    model: str = "iris"

    def __post_init__(self) -> None:
        positive = {
            "mass_kg": self.mass_kg,
            "arm_length_m": self.arm_length_m,
            "max_thrust_n": self.max_thrust_n,
            "motor_tau_up_s": self.motor_tau_up_s,
            "motor_tau_down_s": self.motor_tau_down_s,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        non_negative = {
            "yaw_torque_coeff_m": self.yaw_torque_coeff_m,
            "drag_xy_n_per_mps": self.drag_xy_n_per_mps,
            "drag_z_n_per_mps": self.drag_z_n_per_mps,
            "angular_drag_nm_per_rads": self.angular_drag_nm_per_rads,
        }
        for name, value in non_negative.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if not 0.0 <= self.thrust_expo <= 1.0:
            raise ValueError(f"thrust_expo must be in [0, 1], got {self.thrust_expo!r}")
        if not 0.0 <= self.spin_min < self.spin_max <= 1.0:
            raise ValueError(f"need 0 <= spin_min < spin_max <= 1, got {self.spin_min!r}, {self.spin_max!r}")
        if self.mass_kg < FRAME_MASS_KG:
            raise ValueError(f"mass_kg must be >= the frame's {FRAME_MASS_KG} kg, got {self.mass_kg!r}")
        if self.thrust_to_weight <= 1.0:
            raise ValueError(f"4 * max_thrust_n must exceed the weight (thrust-to-weight {self.thrust_to_weight:.2f})")

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY

    @property
    def thrust_to_weight(self) -> float:
        return 4.0 * self.max_thrust_n / self.weight_n

    @property
    def hover_thrust_fraction(self) -> float:
        """Per-motor thrust that hovers, as a fraction of ``max_thrust_n`` (1 / thrust-to-weight)."""
        return 1.0 / self.thrust_to_weight

    @property
    def hover_throttle(self) -> float:
        """The motor command (0..1) at which the four motors together carry the weight."""
        return self.command_for_thrust_fraction(self.hover_thrust_fraction)

    @property
    def rest_height_m(self) -> float:
        """Height of the CG above the ground when the vehicle rests on its feet."""
        return GEAR_DROP_M - self.weight_n / (4.0 * GEAR_SPRING_N_M)

    def thrust_fraction(self, command: float) -> float:
        """Steady-state thrust of one motor, as a fraction of ``max_thrust_n``, for a command 0..1."""
        r = (command - self.spin_min) / (self.spin_max - self.spin_min)
        r = 0.0 if r < 0.0 else 1.0 if r > 1.0 else r
        e = self.thrust_expo
        return (1.0 - e) * r + e * r * r

    def command_for_thrust_fraction(self, fraction: float) -> float:
        """Inverse of :meth:`thrust_fraction` (ArduPilot's thrust_to_actuator) for fraction in [0, 1]."""
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"thrust fraction must be in [0, 1], got {fraction!r}")
        e = self.thrust_expo
        if e == 0.0:
            r = fraction
        else:
            r = ((e - 1.0) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * fraction)) / (2.0 * e)
        return self.spin_min + (self.spin_max - self.spin_min) * r


class SimulationDiverged(RuntimeError):
    """JSBSim produced a non-finite state; only ``Multirotor.reset()`` brings the vehicle back."""


class _JSBSimToLogging(jsbsim.FGLogger):
    """Routes JSBSim's errors to Python logging and drops everything else (the banner included)."""

    _KEEP = {jsbsim.LogLevel.ERROR: logging.ERROR, jsbsim.LogLevel.FATAL: logging.CRITICAL}

    def __init__(self) -> None:
        super().__init__()
        self._level: int | None = None
        self._parts: list[str] = []

    def set_level(self, level: jsbsim.LogLevel) -> None:
        self._level = self._KEEP.get(level)
        self._parts.clear()

    def file_location(self, filename: str, line: int) -> None:
        if self._level is not None:
            self._parts.append(f"{filename}:{line}: ")

    def message(self, message: str) -> None:
        if self._level is not None:
            self._parts.append(message)

    def format(self, format: jsbsim.LogFormat) -> None:  # noqa: A002 - JSBSim's name
        pass

    def flush(self) -> None:
        if self._level is not None and self._parts:
            text = "".join(self._parts).strip()
            if text:
                logging.getLogger("jsbsim").log(self._level, "%s", text)
        self._parts.clear()


_LOGGER = _JSBSimToLogging()


def _finite3(name: str, value: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    try:
        a, b, c = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be 3 numbers, got {value!r}") from exc
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a, b, c


class Multirotor:
    """One JSBSim quadcopter. ``step()`` advances ``dt`` seconds; ``state`` is the latest truth."""

    def __init__(
        self,
        config: MultirotorConfig | None = None,
        dt: float = 1.0 / 400.0,
        home: GeoPoint = CMAC,
        *,
        ground_height: Callable[[float, float], float] | None = None,
    ) -> None:
        """``ground_height(north_m, east_m)`` gives the terrain height above home (m, up); None = flat."""
        if not (math.isfinite(dt) and 0.0 < dt <= 0.02):
            raise ValueError(f"dt must be in (0, 0.02] s, got {dt!r}")
        self.config = config if config is not None else MultirotorConfig()
        self.dt = float(dt)
        self.home = home
        self._ground_height = ground_height
        self._lat0 = math.radians(home.lat_deg)
        self._lon0 = math.radians(home.lon_deg)
        r_m, r_n = _radii(self._lat0)
        self._r_north = r_m
        self._r_east = r_n * math.cos(self._lat0)
        cfg = self.config
        self._alpha_up = 1.0 - math.exp(-self.dt / cfg.motor_tau_up_s)
        self._alpha_down = 1.0 - math.exp(-self.dt / cfg.motor_tau_down_s)
        self._thrust_lbf = cfg.max_thrust_n * _N_TO_LBF  # rescaled by _calibrate_gravity()
        self._yaw_lbfft_per_lbf = cfg.yaw_torque_coeff_m / FT  # (lbf*ft) per lbf of thrust
        self._hover = cfg.hover_throttle

        jsbsim.set_logger(_LOGGER)  # before construction: silences the banner
        self.fdm = jsbsim.FGFDMExec(str(models_dir()))
        self.fdm.set_debug_level(0)
        if not self.fdm.load_model(cfg.model):
            raise RuntimeError(f"JSBSim could not load model {cfg.model!r} from {models_dir()}")
        self.fdm.set_dt(self.dt)
        self._pm = self.fdm.get_property_manager()
        self._bind_nodes()
        self._apply_config()

        self._motor = [0.0, 0.0, 0.0, 0.0]  # lagged commands (rotor state)
        self._commands = np.zeros(4)
        self._wind = (0.0, 0.0, 0.0)
        self._diverged = False
        self._t0 = 0.0  # clock = _t0 + _steps * dt: no float drift over long runs
        self._steps = 0
        self._state = VehicleState()
        self.local_gravity_mps2 = GRAVITY
        self._hsl_minus_geod_ft = 0.0
        self._calibrate()
        self.reset((0.0, 0.0, 0.0), 0.0, airborne=False, time_s=0.0)

    # --- set-up -----------------------------------------------------------------------------------

    def _node(self, name: str) -> jsbsim.FGPropertyNode:
        node = self._pm.get_node(name, False)
        if node is None:  # a misspelt name would otherwise be created silently
            raise RuntimeError(f"JSBSim property {name!r} does not exist in model {self.config.model!r}")
        return node

    def _bind_nodes(self) -> None:
        n = self._node
        self._n_thrust = [n(f"external_reactions/m{i}/magnitude") for i in range(1, 5)]
        self._n_yaw = n("external_reactions/yaw/magnitude-lbsft")
        self._n_wind = [n("atmosphere/wind-north-fps"), n("atmosphere/wind-east-fps"), n("atmosphere/wind-down-fps")]
        self._n_terrain = n("position/terrain-elevation-asl-ft")
        self._read_nodes = [n(name) for name in (
            "position/lat-geod-rad", "position/long-gc-rad", "position/geod-alt-ft",
            "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
            "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
            "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec",
            "forces/fbx-total-lbs", "forces/fby-total-lbs", "forces/fbz-total-lbs",
            "forces/fbx-gear-lbs", "forces/fby-gear-lbs", "forces/fbz-gear-lbs",
        )]
        self._n_mass = n("inertia/mass-slugs")
        self._ic = {
            key: n(f"ic/{key}")
            for key in (
                "lat-geod-rad", "long-gc-rad", "h-sl-ft", "terrain-elevation-ft", "phi-rad", "theta-rad",
                "psi-true-rad", "vn-fps", "ve-fps", "vd-fps", "p-rad_sec", "q-rad_sec", "r-rad_sec",
            )
        }

    def _apply_config(self) -> None:
        """Write the config's geometry, mass and drag into the loaded model."""
        cfg = self.config
        n = self._node
        half_arm_in = cfg.arm_length_m / math.sqrt(2.0) / FT * 12.0
        for i, (fx, fy) in enumerate(MOTOR_XY, start=1):
            n(f"external_reactions/m{i}/location-x-in").set_double_value(-fx * half_arm_in)  # structural x is aft
            n(f"external_reactions/m{i}/location-y-in").set_double_value(fy * half_arm_in)
            n(f"external_reactions/m{i}/location-z-in").set_double_value(0.0)
        n("inertia/pointmass-weight-lbs").set_double_value((cfg.mass_kg - FRAME_MASS_KG) / LB)
        k_xy = -cfg.drag_xy_n_per_mps * _DRAG_TO_LBS_FPS
        k_z = -cfg.drag_z_n_per_mps * _DRAG_TO_LBS_FPS
        k_ang = -cfg.angular_drag_nm_per_rads * _NM_TO_LBFFT
        for key, value in (("kx-lbs_fps", k_xy), ("ky-lbs_fps", k_xy), ("kz-lbs_fps", k_z),
                           ("kp-lbsft_rps", k_ang), ("kq-lbsft_rps", k_ang), ("kr-lbsft_rps", k_ang)):
            n(f"aero/linear/{key}").set_double_value(value)

    def _calibrate(self) -> None:
        """Measure JSBSim's altitude offset and local gravity at home, once.

        Altitude: JSBSim's terrain (and so its contacts) is referred to the geodetic altitude, which
        differs from its h-sl by millimetres; the state uses the geodetic one so that the ground is at
        exactly down = 0, and the initial condition (only settable as h-sl) is corrected by the offset.

        Gravity: rotor thrust is scaled by JSBSim's local apparent gravity over standard gravity.

        JSBSim's rotating WGS-84 earth gives ~9.796 m/s^2 at CMAC, not 9.80665; without this the
        vehicle would climb at ``config.hover_throttle``. Thrusts are therefore in units of standard
        weight at home, which keeps ``config.hover_throttle`` and thrust-to-weight exact for any home.
        """
        self.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
        self._hsl_minus_geod_ft = (self._node("position/h-sl-ft").get_double_value()
                                   - self._node("position/geod-alt-ft").get_double_value())
        self.reset((0.0, 0.0, -10.0), 0.0, airborne=True)
        wdot = self._node("accelerations/wdot-ft_sec2").get_double_value() * FT
        g_local = wdot - float(self._state.accel_body[2])  # kinematic accel minus specific force
        if not 9.0 < g_local < 10.5:
            raise RuntimeError(f"implausible JSBSim gravity {g_local} m/s^2 at home {self.home}")
        self.local_gravity_mps2 = g_local
        self._thrust_lbf = self.config.max_thrust_n * _N_TO_LBF * g_local / GRAVITY

    # --- public API -------------------------------------------------------------------------------

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def time_s(self) -> float:
        return self._t0 + self._steps * self.dt

    @property
    def motor_thrusts_n(self) -> np.ndarray:
        """Current rotor thrusts after lag and thrust curve (N), Quad-X order."""
        f = self.config.thrust_fraction
        return np.array([self.config.max_thrust_n * f(u) for u in self._motor])

    def ground_down(self, north_m: float, east_m: float) -> float:
        """Down coordinate of the ground under (north, east): 0 unless a ground_height hook is given."""
        if self._ground_height is None:
            return 0.0
        h = float(self._ground_height(north_m, east_m))
        if not math.isfinite(h):
            raise ValueError(f"ground_height returned {h!r} at ({north_m}, {east_m})")
        return -h

    def reset(
        self,
        position_ned: Sequence[float] | np.ndarray,
        yaw: float,
        *,
        airborne: bool,
        velocity_ned: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        time_s: float | None = None,
    ) -> VehicleState:
        """Place the vehicle level at ``yaw`` (rad); the clock goes on unless ``time_s`` restarts it.

        airborne: at ``position_ned`` with ``velocity_ned``, motors spun up to hover thrust so it does
        not drop. Otherwise on its feet at (north, east), resting on the ground (the down coordinate
        given is ignored; ``velocity_ned`` must be zero), motors stopped, settled on its contacts.
        """
        north, east, down = _finite3("position_ned", position_ned)
        vn, ve, vd = _finite3("velocity_ned", velocity_ned)
        yaw = float(yaw)
        if not math.isfinite(yaw):
            raise ValueError(f"yaw must be finite, got {yaw!r}")
        if time_s is not None and not (math.isfinite(time_s) and time_s >= 0.0):
            raise ValueError(f"time_s must be finite and >= 0, got {time_s!r}")
        if math.sqrt(vn * vn + ve * ve + vd * vd) > MAX_RESET_SPEED_MPS:
            raise ValueError(f"velocity_ned faster than {MAX_RESET_SPEED_MPS} m/s: {velocity_ned!r}")
        ground = self.ground_down(north, east)
        if airborne:
            if down > ground - self.config.rest_height_m:
                raise ValueError(f"airborne reset at down={down} is at or below the ground (down={ground})")
            motor = self._hover
        else:
            if (vn, ve, vd) != (0.0, 0.0, 0.0):
                raise ValueError("velocity_ned must be zero for a reset on the ground")
            down = ground - self.config.rest_height_m
            motor = 0.0

        lat = self._lat0 + north / self._r_north
        lon = self._lon0 + east / self._r_east
        alt_m = self.home.alt_m - down
        ic = self._ic
        ic["terrain-elevation-ft"].set_double_value((self.home.alt_m - ground) / FT)
        ic["lat-geod-rad"].set_double_value(lat)
        ic["long-gc-rad"].set_double_value(lon)
        ic["h-sl-ft"].set_double_value(alt_m / FT + self._hsl_minus_geod_ft)  # ic/geod-alt-ft is read-only
        ic["phi-rad"].set_double_value(0.0)
        ic["theta-rad"].set_double_value(0.0)
        ic["psi-true-rad"].set_double_value(yaw % _TWO_PI)
        ic["vn-fps"].set_double_value(vn / FT)
        ic["ve-fps"].set_double_value(ve / FT)
        ic["vd-fps"].set_double_value(vd / FT)
        for key in ("p-rad_sec", "q-rad_sec", "r-rad_sec"):
            ic[key].set_double_value(0.0)
        self._set_wind(0.0, 0.0, 0.0)
        self._motor = [motor] * 4
        self._commands = np.full(4, motor)
        self._write_rotors()
        if not self.fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")
        self._diverged = False
        self._accel_scale = LBF / (self._n_mass.get_double_value() * SLUG)  # lbf -> m/s^2 specific force
        self._n_terrain.set_double_value((self.home.alt_m - ground) / FT)
        if not airborne:
            for _ in range(int(round(0.1 / self.dt))):  # let the springs take the weight (no trim)
                self.fdm.run()
        if time_s is not None:
            self._t0, self._steps = float(time_s), 0
        self._state = self._read_state()
        return self._state

    def step(self, motor_commands: np.ndarray | Sequence[float], wind_ned: np.ndarray | None = None) -> VehicleState:
        """Advance one ``dt`` with ``motor_commands`` (4 values in 0..1) and wind (NED m/s, None = calm)."""
        if self._diverged:
            raise SimulationDiverged("the vehicle's JSBSim state diverged earlier; reset() it first")
        try:
            # Python floats from here on: numpy scalars would make every later operation ~5x slower.
            c0, c1, c2, c3 = (motor_commands.tolist() if isinstance(motor_commands, np.ndarray)
                              else map(float, motor_commands))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"motor_commands must be 4 values, got {motor_commands!r}") from exc
        # Chained comparisons are False for NaN, so this also rejects NaN and inf.
        if not (0.0 <= c0 <= 1.0 and 0.0 <= c1 <= 1.0 and 0.0 <= c2 <= 1.0 and 0.0 <= c3 <= 1.0):
            raise ValueError(f"motor_commands must be finite and in [0, 1], got {motor_commands!r}")
        if wind_ned is not None:
            try:
                wn, we, wd = wind_ned.tolist() if isinstance(wind_ned, np.ndarray) else map(float, wind_ned)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"wind_ned must be 3 values, got {wind_ned!r}") from exc
            if not (-MAX_WIND_MPS <= wn <= MAX_WIND_MPS and -MAX_WIND_MPS <= we <= MAX_WIND_MPS
                    and -MAX_WIND_MPS <= wd <= MAX_WIND_MPS):
                raise ValueError(f"wind_ned must be finite and within +-{MAX_WIND_MPS} m/s, got {wind_ned!r}")
            if (wn, we, wd) != self._wind:
                self._set_wind(wn, we, wd)
        elif self._wind != (0.0, 0.0, 0.0):
            self._set_wind(0.0, 0.0, 0.0)
        if self._ground_height is not None:
            n, e = self._state.position_ned[0], self._state.position_ned[1]
            self._n_terrain.set_double_value((self.home.alt_m - self.ground_down(n, e)) / FT)

        m = self._motor
        up, down = self._alpha_up, self._alpha_down
        for i, c in enumerate((c0, c1, c2, c3)):
            u = m[i]
            m[i] = u + (up if c > u else down) * (c - u)
        self._commands = np.array((c0, c1, c2, c3))
        self._write_rotors()
        self.fdm.run()
        self._steps += 1
        self._state = self._read_state()
        return self._state

    # --- internals --------------------------------------------------------------------------------

    def _set_wind(self, wn: float, we: float, wd: float) -> None:
        self._wind = (wn, we, wd)
        self._n_wind[0].set_double_value(wn / FT)
        self._n_wind[1].set_double_value(we / FT)
        self._n_wind[2].set_double_value(wd / FT)

    def _write_rotors(self) -> None:
        cfg = self.config
        e = cfg.thrust_expo
        lin = 1.0 - e
        lo = cfg.spin_min
        inv_span = 1.0 / (cfg.spin_max - lo)
        scale = self._thrust_lbf
        t = []
        for u in self._motor:
            r = (u - lo) * inv_span
            r = 0.0 if r < 0.0 else 1.0 if r > 1.0 else r
            t.append(scale * (lin * r + e * r * r))
        for node, thrust in zip(self._n_thrust, t):
            node.set_double_value(thrust)
        self._n_yaw.set_double_value(self._yaw_lbfft_per_lbf * (t[0] + t[1] - t[2] - t[3]))

    def _read_state(self) -> VehicleState:
        # One pass over the cached nodes, one numpy buffer, and the state's vectors as views of it:
        # about half the cost of building seven arrays.
        (lat, lon, alt_ft, vn, ve, vd, phi, theta, psi, p, q, r,
         fx, fy, fz, gx, gy, gz) = [node.get_double_value() for node in self._read_nodes]
        if not math.isfinite(lat + lon + alt_ft + vn + ve + vd + phi + theta + psi + p + q + r + fx + fy + fz):
            self._diverged = True
            raise SimulationDiverged(f"JSBSim state is no longer finite at t={self.time_s:.4f} s; reset() the vehicle")
        dlon = lon - self._lon0
        if dlon >= math.pi:
            dlon -= _TWO_PI
        elif dlon < -math.pi:
            dlon += _TWO_PI
        yaw = psi - _TWO_PI if psi >= math.pi else psi
        hr, hp, hy = 0.5 * phi, 0.5 * theta, 0.5 * yaw
        cr, sr = math.cos(hr), math.sin(hr)
        cp, sp = math.cos(hp), math.sin(hp)
        cy, sy = math.cos(hy), math.sin(hy)
        k = self._accel_scale
        buf = np.array((
            (lat - self._lat0) * self._r_north, dlon * self._r_east, self.home.alt_m - alt_ft * FT,
            vn * FT, ve * FT, vd * FT,
            phi, theta, yaw,
            cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            p, q, r,
            fx * k, fy * k, fz * k,
        ))
        return VehicleState(
            time_s=self._t0 + self._steps * self.dt,
            position_ned=buf[0:3],
            velocity_ned=buf[3:6],
            euler=buf[6:9],
            quaternion=buf[9:13],
            body_rates=buf[13:16],
            accel_body=buf[16:19],
            # gear/wow only counts BOGEY feet; the summed contact force also sees the STRUCTURE hubs.
            on_ground=gx != 0.0 or gy != 0.0 or gz != 0.0,
            motor_outputs=self._commands,
        )
