"""The parameter table: ArduCopter names, units, types and defaults, saved per SITL instance.

ArduCopter keeps parameters in EEPROM; SITL writes ``eeprom.bin`` in its working directory and
``-w`` wipes it. Here each instance saves a MAVProxy-style ``.parm`` text file (``NAME VALUE`` per
line) that MAVProxy's ``param load`` also reads. Only values that differ from the defaults are
written, so a changed default in a new release takes effect.

Values are plain floats (MAVLink carries them as C-cast REAL32, ArduPilot's PARAM_FLOAT
capability); integer-typed parameters are rounded on set.
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator

log = logging.getLogger(__name__)

# MAV_PARAM_TYPE values (mavlink common.xml); kept here so flightsim-side tests need no pymavlink.
INT8, INT16, INT32, REAL32 = 2, 4, 6, 9
_INT_RANGES = {INT8: (-128, 127), INT16: (-32768, 32767), INT32: (-(2**31), 2**31 - 1)}


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter: its ArduCopter name, default, MAVLink type, bounds and unit."""

    name: str
    default: float
    ptype: int = REAL32
    minimum: float = -math.inf
    maximum: float = math.inf
    units: str = ""
    description: str = ""
    readonly: bool = False


def _p(name: str, default: float, ptype: int = REAL32, lo: float = -math.inf, hi: float = math.inf,
       units: str = "", desc: str = "", readonly: bool = False) -> ParamDef:
    return ParamDef(name, float(default), ptype, lo, hi, units, desc, readonly)


# ArduCopter 4.5/4.6 defaults plus Tools/autotest/default_params/copter.parm where SITL differs.
# Units follow the ArduPilot parameter docs (cm, cm/s, cdeg, s). Grouped as ArduPilot's docs group them.
DEFAULT_PARAMS: tuple[ParamDef, ...] = (
    # identity and format
    _p("FORMAT_VERSION", 120, INT16, readonly=True, desc="Eeprom format version number"),
    _p("SYSID_THISMAV", 1, INT16, 1, 255, desc="MAVLink system ID of this vehicle"),
    _p("SYSID_MYGCS", 255, INT16, 1, 255, desc="My ground station number"),
    _p("FRAME_CLASS", 1, INT8, 0, 20, desc="Frame class (1 = Quad)"),
    _p("FRAME_TYPE", 1, INT8, 0, 19, desc="Frame type (1 = X)"),
    _p("SYSID_SW_TYPE", 10, INT8, readonly=True, desc="Software type (10 = ArduCopter)"),
    # flight modes (RC channel 5 selects; SITL's default ch5=1800 selects FLTMODE6)
    _p("FLTMODE_CH", 5, INT8, 0, 16),
    _p("FLTMODE1", 7, INT8, 0, 30), _p("FLTMODE2", 9, INT8, 0, 30), _p("FLTMODE3", 6, INT8, 0, 30),
    _p("FLTMODE4", 3, INT8, 0, 30), _p("FLTMODE5", 5, INT8, 0, 30), _p("FLTMODE6", 0, INT8, 0, 30),
    # waypoint navigation / position controller limits used by GUIDED
    _p("WPNAV_SPEED", 1000, REAL32, 10, 2000, "cm/s", "Waypoint horizontal speed target"),
    _p("WPNAV_SPEED_UP", 250, REAL32, 10, 1000, "cm/s", "Waypoint climb speed target"),
    _p("WPNAV_SPEED_DN", 150, REAL32, 10, 500, "cm/s", "Waypoint descent speed target"),
    _p("WPNAV_ACCEL", 250, REAL32, 50, 500, "cm/s/s", "Waypoint acceleration"),
    _p("WPNAV_ACCEL_Z", 100, REAL32, 50, 500, "cm/s/s", "Waypoint vertical acceleration"),
    _p("WPNAV_RADIUS", 200, REAL32, 5, 1000, "cm", "Waypoint radius"),
    _p("WPNAV_JERK", 1, REAL32, 1, 20, "m/s/s/s"),
    _p("PSC_JERK_XY", 5, REAL32, 1, 20, "m/s/s/s", "Jerk limit for the horizontal kinematic input shaping"),
    _p("PSC_JERK_Z", 5, REAL32, 5, 50, "m/s/s/s", "Jerk limit for the vertical kinematic input shaping"),
    _p("PSC_ANGLE_MAX", 0, REAL32, 0, 45, "deg", "Position controller maximum lean angle (0 = ANGLE_MAX)"),
    _p("PSC_POSXY_P", 1.0, REAL32, 0.5, 2.0),
    _p("PSC_VELXY_P", 2.0, REAL32, 0.1, 6.0),
    _p("PSC_VELXY_I", 1.0, REAL32, 0.02, 1.0),
    _p("PSC_VELXY_D", 0.5, REAL32, 0.0, 1.0),
    # Velocity feed-forward (AC_PID_2D FF; ArduCopter default 0): set to the flightsim Iris' linear
    # drag per unit mass, so a steady velocity needs no integrator wind-up to hold
    _p("PSC_VELXY_FF", 0.3, REAL32, 0.0, 6.0),
    _p("PSC_POSZ_P", 1.0, REAL32, 1.0, 3.0),
    _p("PSC_VELZ_P", 5.0, REAL32, 1.0, 8.0),
    # Vertical velocity feed-forward (AC_PID_Basic FF): ArduCopter default; a drag feed-forward here
    # only moved the takeoff overshoot up
    _p("PSC_VELZ_FF", 0.0, REAL32, 0.0, 1.0),
    _p("PSC_ACCZ_P", 0.5, REAL32, 0.2, 1.5),
    _p("PSC_ACCZ_I", 1.0, REAL32, 0.0, 3.0),
    _p("ANGLE_MAX", 3000, INT16, 1000, 8000, "cdeg", "Maximum lean angle in all flight modes"),
    # attitude controller
    _p("ATC_SLEW_YAW", 6000, REAL32, 500, 18000, "cdeg/s", "Yaw target slew rate"),
    _p("ATC_RATE_Y_MAX", 0, REAL32, 0, 1080, "deg/s", "Yaw rate limit (0 = off)"),
    _p("ATC_RATE_R_MAX", 0, REAL32, 0, 1080, "deg/s"),
    _p("ATC_RATE_P_MAX", 0, REAL32, 0, 1080, "deg/s"),
    _p("ATC_ACCEL_Y_MAX", 27000, REAL32, 0, 72000, "cdeg/s/s", "Yaw acceleration limit"),
    _p("ATC_ACCEL_R_MAX", 110000, REAL32, 0, 180000, "cdeg/s/s"),
    _p("ATC_ACCEL_P_MAX", 110000, REAL32, 0, 180000, "cdeg/s/s"),
    _p("ATC_ANG_RLL_P", 4.5, REAL32, 3.0, 12.0),
    _p("ATC_ANG_PIT_P", 4.5, REAL32, 3.0, 12.0),
    _p("ATC_ANG_YAW_P", 4.5, REAL32, 3.0, 12.0),
    _p("ATC_RAT_RLL_P", 0.135, REAL32, 0.01, 0.5),
    _p("ATC_RAT_RLL_I", 0.135, REAL32, 0.01, 2.0),
    _p("ATC_RAT_RLL_D", 0.0036, REAL32, 0.0, 0.05),
    _p("ATC_RAT_PIT_P", 0.135, REAL32, 0.01, 0.5),
    _p("ATC_RAT_PIT_I", 0.135, REAL32, 0.01, 2.0),
    _p("ATC_RAT_PIT_D", 0.0036, REAL32, 0.0, 0.05),
    # Yaw rate gains tuned for the flightsim Iris (ArduCopter defaults 0.18 / 0.018): its rotor drag
    # gives ~4 rad/s^2 per unit of yaw demand, several times less than ArduPilot's SITL frame, and the
    # default P left a 0.7 rad/s rate-loop bandwidth that let the yaw angle loop oscillate.
    _p("ATC_RAT_YAW_P", 1.0, REAL32, 0.1, 2.5),
    _p("ATC_RAT_YAW_I", 0.1, REAL32, 0.01, 1.0),
    _p("ATC_RAT_YAW_D", 0.0, REAL32, 0.0, 0.02),
    _p("ATC_RAT_RLL_IMAX", 0.5, REAL32, 0.0, 1.0),
    _p("ATC_RAT_PIT_IMAX", 0.5, REAL32, 0.0, 1.0),
    _p("ATC_RAT_YAW_IMAX", 0.5, REAL32, 0.0, 1.0),
    _p("ATC_INPUT_TC", 0.15, REAL32, 0.0, 1.0, "s", "Attitude control input time constant"),
    _p("ATC_THR_MIX_MIN", 0.1, REAL32, 0.1, 0.25, desc="Throttle mix minimum (landing)"),
    _p("ATC_THR_MIX_MAX", 0.5, REAL32, 0.5, 0.9, desc="Throttle mix maximum (flight)"),
    # motors
    _p("MOT_SPIN_ARM", 0.10, REAL32, 0.0, 0.2, desc="Motor spin when armed"),
    _p("MOT_SPIN_MIN", 0.15, REAL32, 0.0, 0.3, desc="Motor spin minimum"),
    _p("MOT_SPIN_MAX", 0.95, REAL32, 0.9, 1.0, desc="Motor spin maximum"),
    _p("MOT_THST_HOVER", 0.35, REAL32, 0.125, 0.6875, desc="Thrust hover value (learned)"),
    _p("MOT_THST_EXPO", 0.65, REAL32, -1.0, 1.0),
    _p("MOT_HOVER_LEARN", 2, INT8, 0, 2),
    _p("MOT_SPOOL_TIME", 0.5, REAL32, 0.05, 2.0, "s", "Time to spool the motors up to full range"),
    _p("MOT_YAW_HEADROOM", 200, INT16, 0, 500, "PWM", "Headroom reserved for yaw control"),
    _p("TKOFF_SLEW_TIME", 2.0, REAL32, 0.25, 5.0, "s", "Throttle slew time during takeoff"),
    _p("TKOFF_THR_MAX", 0.9, REAL32, 0.0, 1.0, desc="Maximum throttle before liftoff is assumed"),
    # GUIDED
    _p("GUID_TIMEOUT", 3.0, REAL32, 0.1, 5.0, "s", "Guided mode timeout for velocity/acceleration/angle targets"),
    _p("GUID_OPTIONS", 0, INT32, 0, 2**16 - 1, desc="Guided mode options bitmask"),
    _p("WP_YAW_BEHAVIOR", 2, INT8, 0, 3, desc="Yaw behaviour (2 = face next waypoint / direction of travel)"),
    # takeoff, land, RTL, loiter
    _p("PILOT_SPEED_UP", 250, INT16, 50, 500, "cm/s"),
    _p("PILOT_SPEED_DN", 0, INT16, 0, 500, "cm/s"),
    _p("PILOT_TKOFF_ALT", 0, REAL32, 0, 1000, "cm"),
    _p("LAND_SPEED", 50, INT16, 30, 200, "cm/s", "Land speed in the final stage"),
    _p("LAND_SPEED_HIGH", 0, INT16, 0, 500, "cm/s", "Land speed high (0 = WPNAV_SPEED_DN)"),
    _p("LAND_ALT_LOW", 1000, INT16, 100, 10000, "cm", "Altitude below which LAND_SPEED is used"),
    _p("RTL_ALT", 1500, INT32, 200, 300000, "cm"),
    _p("RTL_ALT_FINAL", 0, INT32, 0, 1000, "cm"),
    _p("RTL_SPEED", 0, INT16, 0, 2000, "cm/s"),
    _p("RTL_LOIT_TIME", 5000, INT32, 0, 60000, "ms"),
    _p("RTL_CLIMB_MIN", 0, INT16, 0, 3000, "cm"),
    _p("RTL_CONE_SLOPE", 3.0, REAL32, 0.0, 10.0, desc="RTL cone slope (0 = off)"),
    _p("LOIT_SPEED", 1250, REAL32, 20, 3500, "cm/s"),
    _p("LOIT_ACC_MAX", 500, REAL32, 100, 981, "cm/s/s"),
    _p("LOIT_BRK_ACCEL", 250, REAL32, 25, 250, "cm/s/s"),
    _p("LOIT_BRK_DELAY", 1.0, REAL32, 0, 2, "s"),
    _p("LOIT_BRK_JERK", 500, REAL32, 500, 5000, "cm/s/s/s"),
    # arming
    _p("ARMING_CHECK", 1, INT32, 0, 2**31 - 1, desc="Arm checks to perform (bitmask, 1 = all)"),
    _p("DISARM_DELAY", 10, INT8, 0, 127, "s", "Disarm delay after landing (0 = off)"),
    # failsafes
    _p("FS_GCS_ENABLE", 0, INT8, 0, 7, desc="Ground station failsafe enable"),
    _p("FS_GCS_TIMEOUT", 5, REAL32, 2, 120, "s"),
    _p("FS_OPTIONS", 16, INT32, 0, 2**31 - 1),
    _p("FS_THR_ENABLE", 1, INT8, 0, 7),
    _p("FS_THR_VALUE", 975, INT16, 910, 1100, "PWM"),
    _p("FS_EKF_ACTION", 1, INT8, 1, 3),
    _p("FS_EKF_THRESH", 0.8, REAL32, 0.6, 1.0),
    _p("FS_VIBE_ENABLE", 1, INT8, 0, 1),
    _p("FS_CRASH_CHECK", 1, INT8, 0, 2),
    _p("FS_DR_ENABLE", 2, INT8, 0, 6),
    # battery (SITL: BATT_MONITOR=4, SIM_BATT_VOLTAGE 12.6 V)
    _p("BATT_MONITOR", 4, INT8, 0, 30),
    _p("BATT_CAPACITY", 3300, INT32, 0, 1_000_000, "mAh"),
    _p("BATT_LOW_VOLT", 10.5, REAL32, 0, 100, "V"),
    _p("BATT_LOW_TIMER", 10, INT8, 0, 120, "s", "Low voltage timeout before the failsafe triggers"),
    _p("BATT_CRT_VOLT", 0, REAL32, 0, 100, "V"),
    _p("BATT_FS_LOW_ACT", 0, INT8, 0, 6),
    _p("BATT_FS_CRT_ACT", 0, INT8, 0, 6),
    # fence (off by default)
    _p("FENCE_ENABLE", 0, INT8, 0, 1),
    _p("FENCE_TYPE", 7, INT8, 0, 15),
    _p("FENCE_ACTION", 1, INT8, 0, 7),
    _p("FENCE_ALT_MAX", 100, REAL32, 10, 1000, "m"),
    _p("FENCE_RADIUS", 150, REAL32, 30, 10000, "m"),
    _p("FENCE_MARGIN", 2, REAL32, 1, 10, "m"),
    # avoidance (AC_Avoid): bit 0 stops GUIDED velocity targets at the fence (autopilot_bridge/fence.py)
    _p("AVOID_ENABLE", 3, INT8, 0, 7),
    _p("AVOID_BEHAVE", 0, INT8, 0, 1, desc="0 slide (modelled), 1 stop (not modelled: slides)"),
    # telemetry stream rates on SERIAL0 (Copter default 0 Hz for every group)
    *(_p(f"SR{link}_{group}", 0, INT16, 0, 400, "Hz")
      for link in (0, 1, 2)
      for group in ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2",
                    "EXTRA3", "PARAMS", "ADSB")),
    # serial ports (SITL map)
    _p("SERIAL0_PROTOCOL", 2, INT8, -1, 50, desc="MAVLink2"),
    _p("SERIAL1_PROTOCOL", 2, INT8, -1, 50),
    _p("SERIAL2_PROTOCOL", 2, INT8, -1, 50),
    # simulation
    _p("SIM_SPEEDUP", -1, REAL32, -1, 1000, desc="Simulation speedup (-1 = command line)"),
    _p("SIM_RATE_HZ", 400, INT16, 50, 2000, "Hz", "Physics rate"),
    _p("SIM_GPS_NUMSATS", 10, INT8, 0, 40),
    _p("SIM_BATT_VOLTAGE", 12.6, REAL32, 0, 100, "V"),
    _p("SIM_WIND_SPD", 0, REAL32, 0, 40, "m/s"),
    _p("SIM_WIND_DIR", 180, REAL32, 0, 360, "deg"),
    _p("SIM_WIND_TURB", 0, REAL32, 0, 10, "m/s"),
    _p("SIM_WIND_DIR_Z", 0, REAL32, -90, 90, "deg"),
    _p("SIM_EKF_SETTLE", 5.0, REAL32, 0, 120, "s",
       "Emulator only: simulated estimator settling time before arming is allowed"),
)


class ParameterError(ValueError):
    """A parameter name or value that the table refuses."""


class ParameterStore:
    """Current values of the parameter table, with bounds, change listeners and persistence."""

    def __init__(self, definitions: Iterable[ParamDef] = DEFAULT_PARAMS, save_path: Path | None = None) -> None:
        self._defs: dict[str, ParamDef] = {}
        for d in definitions:
            if len(d.name) > 16:
                raise ParameterError(f"parameter name longer than 16 characters: {d.name}")
            self._defs[d.name] = d
        self._names: list[str] = list(self._defs)  # index order for PARAM_VALUE.param_index
        self._index = {n: i for i, n in enumerate(self._names)}
        self._values: dict[str, float] = {n: d.default for n, d in self._defs.items()}
        self._listeners: list[Callable[[str, float], None]] = []
        self.save_path = save_path
        if save_path is not None and save_path.exists():
            self.load_file(save_path, persist=False)

    # --- lookup -------------------------------------------------------------------------------
    def __contains__(self, name: object) -> bool:
        return name in self._defs

    def __len__(self) -> int:
        return len(self._names)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get(self, name: str, default: float | None = None) -> float | None:
        return self._values.get(name, default)

    def definition(self, name: str) -> ParamDef:
        return self._defs[name]

    def index_of(self, name: str) -> int:
        return self._index[name]

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    # --- change ------------------------------------------------------------------------------
    def on_change(self, listener: Callable[[str, float], None]) -> None:
        """Call ``listener(name, value)`` after every accepted change."""
        self._listeners.append(listener)

    def set(self, name: str, value: float, *, persist: bool = True) -> float:
        """Set a value, clamped to its bounds and rounded for integer types; returns the stored value.

        Raises ParameterError for an unknown name, a non-finite value or a read-only parameter.
        """
        d = self._defs.get(name)
        if d is None:
            raise ParameterError(f"unknown parameter {name!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{name}: value must be finite, got {value}")
        if d.readonly:
            raise ParameterError(f"{name} is read-only")
        if d.ptype in _INT_RANGES:
            lo, hi = _INT_RANGES[d.ptype]
            value = float(min(max(round(value), lo), hi))
        value = min(max(value, d.minimum), d.maximum)
        self._values[name] = value
        if persist:
            self.save()
        for listener in self._listeners:
            listener(name, value)
        return value

    def reset_defaults(self) -> None:
        for n, d in self._defs.items():
            self._values[n] = d.default
        self.save()

    # --- persistence -------------------------------------------------------------------------
    def load_file(self, path: Path, *, persist: bool = True) -> int:
        """Load a ``.parm`` file (``NAME VALUE`` or ``NAME,VALUE`` per line, ``#`` comments).

        Unknown names are logged and skipped, as ArduPilot does with a defaults file. Returns how many
        values were applied.
        """
        applied = 0
        for lineno, raw in enumerate(Path(path).read_text().splitlines(), start=1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.replace(",", " ").split()
            if len(parts) < 2:
                raise ParameterError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw!r}")
            name, text = parts[0], parts[1]
            try:
                value = float(text)
            except ValueError as exc:
                raise ParameterError(f"{path}:{lineno}: {name}: not a number: {text!r}") from exc
            if name not in self._defs:
                log.warning("%s:%d: unknown parameter %s ignored", path, lineno, name)
                continue
            if self._defs[name].readonly:
                continue
            self.set(name, value, persist=False)
            applied += 1
        if persist:
            self.save()
        return applied

    def save(self) -> None:
        """Write the non-default values atomically (a crash mid-write keeps the old file)."""
        if self.save_path is None:
            return
        self.save_path.parent.mkdir(parents=True, exist_ok=True)
        lines = [f"{n} {self._format(n)}\n" for n in self._names
                 if self._values[n] != self._defs[n].default]
        fd, tmp = tempfile.mkstemp(dir=self.save_path.parent, prefix=".params-")
        with os.fdopen(fd, "w") as fh:
            fh.writelines(lines)
        os.replace(tmp, self.save_path)

    def _format(self, name: str) -> str:
        value = self._values[name]
        return str(int(value)) if self._defs[name].ptype in _INT_RANGES else repr(value)
