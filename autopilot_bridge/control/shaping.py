"""Kinematic input shaping as ArduPilot's AP_Math/control.cpp (4.5/4.6), in plain floats.

These functions move a *desired trajectory* (position, velocity, acceleration of the target, not of
the vehicle) toward an input with acceleration and jerk limits. The position controller then tracks
that trajectory with its PID loops. SI units (m, m/s, m/s^2, m/s^3) everywhere; the ArduPilot
originals work in cm, which does not change any formula because every gain is a rate (1/s).

Plain Python floats on purpose: with 2-element vectors, numpy's per-call overhead costs more than the
arithmetic, and the whole per-step path has a budget of a few microseconds.
"""

from __future__ import annotations

import math

_sqrt = math.sqrt
_hypot = math.hypot


def constrain(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """Proportional near zero, square-root (constant deceleration) far away; never overshoots in dt."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = _sqrt(2.0 * second_ord_lim * abs(error))
        if error < 0.0:
            rate = -rate
    else:
        linear_dist = second_ord_lim / (p * p)
        if error > linear_dist:
            rate = _sqrt(2.0 * second_ord_lim * (error - linear_dist * 0.5))
        elif error < -linear_dist:
            rate = -_sqrt(2.0 * second_ord_lim * (-error - linear_dist * 0.5))
        else:
            rate = error * p
    if dt > 0.0:
        lim = abs(error) / dt
        if rate > lim:
            return lim
        if rate < -lim:
            return -lim
    return rate


def sqrt_controller_xy(ex: float, ey: float, p: float, second_ord_lim: float,
                       dt: float) -> tuple[float, float]:
    """The 2-D sqrt controller: shapes the error vector's length, keeps its direction."""
    length = _hypot(ex, ey)
    if length <= 0.0:
        return 0.0, 0.0
    if second_ord_lim <= 0.0:
        rate = length * p
    elif p == 0.0:
        rate = _sqrt(2.0 * second_ord_lim * length)
    else:
        linear_dist = second_ord_lim / (p * p)
        rate = _sqrt(2.0 * second_ord_lim * (length - linear_dist * 0.5)) if length > linear_dist \
            else length * p
    if dt > 0.0 and rate > length / dt:
        rate = length / dt
    scale = rate / length
    return ex * scale, ey * scale


def inv_sqrt_controller(output: float, p: float, d_max: float) -> float:
    """Error that makes sqrt_controller produce ``output`` (stopping distance for a speed)."""
    if d_max > 0.0 and p == 0.0:
        return output * output / (2.0 * d_max)
    if d_max <= 0.0 and p != 0.0:
        return output / p
    if d_max <= 0.0 and p == 0.0:
        return 0.0
    linear_velocity = d_max / p
    if abs(output) < linear_velocity:
        return output / p
    linear_dist = d_max / (p * p)
    stopping = linear_dist * 0.5 + output * output / (2.0 * d_max)
    return stopping if output > 0.0 else -stopping


def shape_accel(accel_input: float, accel: float, jerk_max: float, dt: float) -> float:
    """Jerk-limited step of ``accel`` toward ``accel_input``; returns the new acceleration."""
    if jerk_max <= 0.0 or dt <= 0.0:
        return accel
    step = jerk_max * dt
    delta = accel_input - accel
    if delta > step:
        delta = step
    elif delta < -step:
        delta = -step
    return accel + delta


def shape_vel_accel(vel_input: float, accel_input: float, vel: float, accel: float,
                    accel_min: float, accel_max: float, jerk_max: float, dt: float,
                    limit_total_accel: bool) -> float:
    """1-D: the jerk-limited acceleration that brings ``vel`` to ``vel_input``."""
    if accel_min >= 0.0 or accel_max <= 0.0:
        return accel
    vel_error = vel_input - vel
    kpa = jerk_max / accel_max if vel_error > 0.0 else jerk_max / -accel_min
    accel_target = sqrt_controller(vel_error, kpa, jerk_max, dt)
    accel_target = constrain(accel_target, accel_min, accel_max) + accel_input
    if limit_total_accel:
        accel_target = constrain(accel_target, accel_min, accel_max)
    return shape_accel(accel_target, accel, jerk_max, dt)


def shape_pos_vel_accel(pos_input: float, vel_input: float, accel_input: float,
                        pos: float, vel: float, accel: float,
                        vel_min: float, vel_max: float, accel_min: float, accel_max: float,
                        jerk_max: float, dt: float, limit_total: bool) -> float:
    """1-D: the jerk-limited acceleration that brings (pos, vel) to (pos_input, vel_input)."""
    if accel_min >= 0.0 or accel_max <= 0.0:
        return accel
    pos_error = pos_input - pos
    # CONTROL_TIME_CONSTANT_RATIO = 2: the position loop plans with half the acceleration
    kpv = 0.5 * jerk_max / max(-accel_min, accel_max)
    accel_tc_max = 0.5 * min(-accel_min, accel_max)
    vel_target = sqrt_controller(pos_error, kpv, accel_tc_max, dt)
    if vel_min < 0.0 and vel_max > 0.0:
        vel_target = constrain(vel_target, vel_min, vel_max)
    vel_target += vel_input
    if limit_total and vel_min < 0.0 and vel_max > 0.0:
        vel_target = constrain(vel_target, vel_min, vel_max)
    return shape_vel_accel(vel_target, accel_input, vel, accel, accel_min, accel_max, jerk_max, dt,
                           limit_total)


def limit_length_xy(x: float, y: float, max_length: float) -> tuple[float, float, bool]:
    """Scale (x, y) down to ``max_length``; the flag says whether it was limited."""
    length = _hypot(x, y)
    if max_length > 0.0 and length > max_length:
        s = max_length / length
        return x * s, y * s, True
    return x, y, False


def shape_accel_xy(ax_in: float, ay_in: float, ax: float, ay: float, jerk_max: float,
                   dt: float) -> tuple[float, float]:
    if jerk_max <= 0.0 or dt <= 0.0:
        return ax, ay
    dx, dy, _ = limit_length_xy(ax_in - ax, ay_in - ay, jerk_max * dt)
    return ax + dx, ay + dy


def shape_vel_accel_xy(vx_in: float, vy_in: float, ax_in: float, ay_in: float,
                       vx: float, vy: float, ax: float, ay: float,
                       accel_max: float, jerk_max: float, dt: float,
                       limit_total_accel: bool) -> tuple[float, float]:
    """2-D: jerk-limited acceleration that brings (vx, vy) to the input velocity."""
    if accel_max <= 0.0:
        return ax, ay
    kpa = jerk_max / accel_max
    tx, ty = sqrt_controller_xy(vx_in - vx, vy_in - vy, kpa, jerk_max, dt)
    tx, ty = _limit_accel_corner_xy(vx, vy, tx, ty, accel_max)
    tx += ax_in
    ty += ay_in
    if limit_total_accel:
        tx, ty, _ = limit_length_xy(tx, ty, accel_max)
    return shape_accel_xy(tx, ty, ax, ay, jerk_max, dt)


def _limit_accel_corner_xy(vx: float, vy: float, ax: float, ay: float,
                           accel_max: float) -> tuple[float, float]:
    """Limit the correction acceleration, giving priority to the component along the velocity.

    As AP_Math limit_accel_corner_xy: while turning, the along-track (braking/accelerating) part keeps
    its share and the cross-track part gets what is left, so a turn never loses braking authority.
    """
    length = _hypot(ax, ay)
    if length <= accel_max:
        return ax, ay
    speed = _hypot(vx, vy)
    if speed <= 0.0:
        s = accel_max / length
        return ax * s, ay * s
    ux, uy = vx / speed, vy / speed
    along = ax * ux + ay * uy
    cx, cy = ax - along * ux, ay - along * uy
    along = constrain(along, -accel_max, accel_max)
    cross_max = _sqrt(max(accel_max * accel_max - along * along, 0.0))
    cx, cy, _ = limit_length_xy(cx, cy, cross_max)
    return along * ux + cx, along * uy + cy


def shape_pos_vel_accel_xy(px_in: float, py_in: float, vx_in: float, vy_in: float,
                           ax_in: float, ay_in: float, px: float, py: float,
                           vx: float, vy: float, ax: float, ay: float,
                           vel_max: float, accel_max: float, jerk_max: float, dt: float,
                           limit_total: bool) -> tuple[float, float]:
    """2-D: jerk-limited acceleration that brings (pos, vel) to (pos_input, vel_input)."""
    if accel_max <= 0.0 or jerk_max <= 0.0:
        return ax, ay
    kpv = 0.5 * jerk_max / accel_max
    accel_tc_max = 0.5 * accel_max
    tx, ty = sqrt_controller_xy(px_in - px, py_in - py, kpv, accel_tc_max, dt)
    if vel_max > 0.0:
        tx, ty, _ = limit_length_xy(tx, ty, vel_max)
    tx += vx_in
    ty += vy_in
    if limit_total and vel_max > 0.0:
        tx, ty, _ = limit_length_xy(tx, ty, vel_max)
    return shape_vel_accel_xy(tx, ty, ax_in, ay_in, vx, vy, ax, ay, accel_max, jerk_max, dt,
                              limit_total)


def wrap_pi(angle: float) -> float:
    """Wrap to [-pi, pi)."""
    if -math.pi <= angle < math.pi:
        return angle
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
