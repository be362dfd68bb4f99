"""Controller configurations from the ArduCopter parameters (cm, cdeg, deg -> SI)."""

from __future__ import annotations

import math

from autopilot_bridge.control.attitude import AttitudeConfig
from autopilot_bridge.control.motors import MotorConfig
from autopilot_bridge.control.pid import PIDGains
from autopilot_bridge.control.position import PosConfig
from autopilot_bridge.parameters import ParameterStore

_CDEG = math.pi / 18000.0
_DEG = math.pi / 180.0

# Filters ArduCopter uses by default (ATC_RAT_*_FLTT/FLTE/FLTD, PSC_*_FLT*); not exposed as params.
RATE_RP_FILT_HZ = 20.0
RATE_Y_FILT_T_HZ = 20.0
RATE_Y_FILT_E_HZ = 2.5
VEL_XY_FILT_HZ = 5.0
ACCEL_Z_FILT_E_HZ = 20.0
ACCEL_Z_IMAX = 0.8  # PSC_ACCZ_IMAX 800 in throttle x 1000


def lean_angle_max(p: ParameterStore) -> float:
    """PSC_ANGLE_MAX (deg, 0 = use ANGLE_MAX), never above ANGLE_MAX (cdeg)."""
    angle_max = p["ANGLE_MAX"] * _CDEG
    psc = p["PSC_ANGLE_MAX"] * _DEG
    return min(psc, angle_max) if psc > 0.0 else angle_max


def pos_config(p: ParameterStore) -> PosConfig:
    return PosConfig(
        speed_xy=p["WPNAV_SPEED"] * 0.01,
        accel_xy=p["WPNAV_ACCEL"] * 0.01,
        jerk_xy=p["PSC_JERK_XY"],
        speed_up=p["WPNAV_SPEED_UP"] * 0.01,
        speed_down=abs(p["WPNAV_SPEED_DN"]) * 0.01,
        accel_z=p["WPNAV_ACCEL_Z"] * 0.01,
        # AC_PosControl: jerk_z also limited by the accel-z filter's bandwidth (2*pi*20 Hz / 5)
        jerk_z=min(p["PSC_JERK_Z"], min(9.80665, p["WPNAV_ACCEL_Z"] * 0.01) * 2.0 * math.pi * 20.0 / 5.0),
        angle_max=lean_angle_max(p),
        pos_xy_p=p["PSC_POSXY_P"],
        vel_xy=PIDGains(p["PSC_VELXY_P"], p["PSC_VELXY_I"], p["PSC_VELXY_D"], kff=p["PSC_VELXY_FF"], imax=10.0,
                        filt_e_hz=VEL_XY_FILT_HZ, filt_d_hz=VEL_XY_FILT_HZ),
        pos_z_p=p["PSC_POSZ_P"],
        vel_z_p=p["PSC_VELZ_P"],
        vel_z_ff=p["PSC_VELZ_FF"],
        # PSC_ACCZ_P/I act on cm/s^2 and give throttle x 1000: x 0.1 for m/s^2 -> throttle
        accel_z_pid=PIDGains(p["PSC_ACCZ_P"] * 0.1, p["PSC_ACCZ_I"] * 0.1, 0.0, imax=ACCEL_Z_IMAX,
                             filt_e_hz=ACCEL_Z_FILT_E_HZ),
    )


def attitude_config(p: ParameterStore) -> AttitudeConfig:
    return AttitudeConfig(
        ang_p_roll=p["ATC_ANG_RLL_P"], ang_p_pitch=p["ATC_ANG_PIT_P"], ang_p_yaw=p["ATC_ANG_YAW_P"],
        accel_roll_max=p["ATC_ACCEL_R_MAX"] * _CDEG, accel_pitch_max=p["ATC_ACCEL_P_MAX"] * _CDEG,
        accel_yaw_max=p["ATC_ACCEL_Y_MAX"] * _CDEG,
        rate_roll_max=p["ATC_RATE_R_MAX"] * _DEG, rate_pitch_max=p["ATC_RATE_P_MAX"] * _DEG,
        rate_yaw_max=p["ATC_RATE_Y_MAX"] * _DEG,
        slew_yaw=p["ATC_SLEW_YAW"] * _CDEG,
        input_tc=p["ATC_INPUT_TC"],
        angle_max=p["ANGLE_MAX"] * _CDEG,
    )


def rate_gains(p: ParameterStore) -> tuple[PIDGains, PIDGains, PIDGains]:
    def axis(name: str, filt_t: float, filt_e: float, filt_d: float) -> PIDGains:
        return PIDGains(p[f"ATC_RAT_{name}_P"], p[f"ATC_RAT_{name}_I"], p[f"ATC_RAT_{name}_D"],
                        imax=p[f"ATC_RAT_{name}_IMAX"], filt_t_hz=filt_t, filt_e_hz=filt_e,
                        filt_d_hz=filt_d)
    return (axis("RLL", RATE_RP_FILT_HZ, 0.0, RATE_RP_FILT_HZ),
            axis("PIT", RATE_RP_FILT_HZ, 0.0, RATE_RP_FILT_HZ),
            axis("YAW", RATE_Y_FILT_T_HZ, RATE_Y_FILT_E_HZ, 0.0))


def motor_config(p: ParameterStore) -> MotorConfig:
    return MotorConfig(spin_arm=p["MOT_SPIN_ARM"], spin_min=p["MOT_SPIN_MIN"], spin_max=p["MOT_SPIN_MAX"],
                       thrust_expo=p["MOT_THST_EXPO"], spool_time_s=p["MOT_SPOOL_TIME"],
                       yaw_headroom=p["MOT_YAW_HEADROOM"] * 0.001)
