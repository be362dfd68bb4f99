"""Body-rate loop (AC_AttitudeControl_Multi::rate_controller_run): three PIDs, every physics step.

The three AC_PID axes (target filter, error filter, filtered derivative, clamped integrator that stops
growing while the mixer saturates that axis) are written out inline in ``update``: this runs at the
physics rate for every vehicle, and one Python call per axis would cost more than the arithmetic.
``pid.PID`` is the same algorithm, used (and unit-tested) at the outer-loop rate.
"""

from __future__ import annotations

from autopilot_bridge.control.motors import MotorLimits
from autopilot_bridge.control.pid import PIDGains, lowpass_alpha


class RateControl:
    """Gyro rates in, normalised roll/pitch/yaw actuator demands (-1..1) out."""

    def __init__(self, roll: PIDGains, pitch: PIDGains, yaw: PIDGains, dt: float = 0.0025) -> None:
        self.dt = dt
        self.gains = (roll, pitch, yaw)
        # per-axis state: filtered target, filtered error, derivative, integrator
        self.tgt = [0.0, 0.0, 0.0]
        self.err = [0.0, 0.0, 0.0]
        self.der = [0.0, 0.0, 0.0]
        self.integ = [0.0, 0.0, 0.0]
        self._reset = True
        self.set_gains(roll, pitch, yaw)

    def set_gains(self, roll: PIDGains, pitch: PIDGains, yaw: PIDGains) -> None:
        self.gains = (roll, pitch, yaw)
        dt = self.dt
        # flat coefficients per axis: (alpha_t, alpha_e, alpha_d, kp, ki*dt, kd, imax, kff)
        self._k = tuple((lowpass_alpha(dt, g.filt_t_hz), lowpass_alpha(dt, g.filt_e_hz),
                         lowpass_alpha(dt, g.filt_d_hz), g.kp, g.ki * dt, g.kd, g.imax, g.kff)
                        for g in (roll, pitch, yaw))
        for i, g in enumerate(self.gains):
            self.integ[i] = max(-g.imax, min(g.imax, self.integ[i]))

    def set_dt(self, dt: float) -> None:
        self.dt = dt
        self.set_gains(*self.gains)

    def reset(self) -> None:
        """Clear integrators and filters (on the ground, as reset_rate_controller_I_terms)."""
        self.integ[0] = self.integ[1] = self.integ[2] = 0.0
        self._reset = True

    def reset_i_smoothly(self, factor: float) -> None:
        """Decay the integrators while landed (reset_rate_controller_I_terms_smoothly)."""
        i = self.integ
        i[0] *= factor
        i[1] *= factor
        i[2] *= factor

    def update(self, target: tuple[float, float, float], p: float, q: float, r: float,
               limit: MotorLimits) -> tuple[float, float, float]:
        tgt, err, der, integ = self.tgt, self.err, self.der, self.integ
        if self._reset:
            self._reset = False
            tgt[0], tgt[1], tgt[2] = target
            err[0], err[1], err[2] = target[0] - p, target[1] - q, target[2] - r
            der[0] = der[1] = der[2] = 0.0
        inv_dt = 1.0 / self.dt
        (at0, ae0, ad0, kp0, ki0, kd0, im0, ff0), (at1, ae1, ad1, kp1, ki1, kd1, im1, ff1), \
            (at2, ae2, ad2, kp2, ki2, kd2, im2, ff2) = self._k
        # roll
        t = tgt[0] + at0 * (target[0] - tgt[0])
        last = err[0]
        e = last + ae0 * ((t - p) - last)
        d = der[0] + ad0 * ((e - last) * inv_dt - der[0])
        tgt[0], err[0], der[0] = t, e, d
        i = integ[0]
        if not limit.roll or (i > 0.0) != (e > 0.0):
            i += e * ki0
            i = im0 if i > im0 else -im0 if i < -im0 else i
            integ[0] = i
        o0 = e * kp0 + i + d * kd0 + t * ff0
        # pitch
        t = tgt[1] + at1 * (target[1] - tgt[1])
        last = err[1]
        e = last + ae1 * ((t - q) - last)
        d = der[1] + ad1 * ((e - last) * inv_dt - der[1])
        tgt[1], err[1], der[1] = t, e, d
        i = integ[1]
        if not limit.pitch or (i > 0.0) != (e > 0.0):
            i += e * ki1
            i = im1 if i > im1 else -im1 if i < -im1 else i
            integ[1] = i
        o1 = e * kp1 + i + d * kd1 + t * ff1
        # yaw
        t = tgt[2] + at2 * (target[2] - tgt[2])
        last = err[2]
        e = last + ae2 * ((t - r) - last)
        d = der[2] + ad2 * ((e - last) * inv_dt - der[2])
        tgt[2], err[2], der[2] = t, e, d
        i = integ[2]
        if not limit.yaw or (i > 0.0) != (e > 0.0):
            i += e * ki2
            i = im2 if i > im2 else -im2 if i < -im2 else i
            integ[2] = i
        o2 = e * kp2 + i + d * kd2 + t * ff2
        return o0, o1, o2
