"""A PID with target/error/derivative filters and a clamped integrator, as ArduPilot's AC_PID."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(slots=True)
class PIDGains:
    """Gains and filter corner frequencies (Hz, 0 = no filter) of one PID."""

    kp: float
    ki: float
    kd: float
    kff: float = 0.0
    imax: float = 0.0
    filt_t_hz: float = 0.0
    filt_e_hz: float = 0.0
    filt_d_hz: float = 0.0


def lowpass_alpha(dt: float, cutoff_hz: float) -> float:
    """First-order low-pass coefficient; 1 (no filtering) for a zero cutoff."""
    if cutoff_hz <= 0.0 or dt <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


class PID:
    """One axis. ``update`` returns P + I + D + FF; the integrator only grows while not ``limit``ed."""

    __slots__ = ("g", "target", "error", "derivative", "integrator", "_reset", "_dt",
                 "_at", "_ae", "_ad", "p_out", "d_out")

    def __init__(self, gains: PIDGains) -> None:
        self.g = gains
        self.target = 0.0
        self.error = 0.0
        self.derivative = 0.0
        self.integrator = 0.0
        self.p_out = 0.0
        self.d_out = 0.0
        self._reset = True
        self._dt = -1.0
        self._at = self._ae = self._ad = 1.0

    def set_gains(self, gains: PIDGains) -> None:
        self.g = gains
        self._dt = -1.0  # recompute filter coefficients
        self.integrator = max(-gains.imax, min(gains.imax, self.integrator))

    def reset_filter(self) -> None:
        self._reset = True

    def reset_i(self) -> None:
        self.integrator = 0.0

    def update(self, target: float, measurement: float, dt: float, limit: bool = False) -> float:
        g = self.g
        if dt != self._dt:  # cache the filter coefficients: dt is constant in a run
            self._dt = dt
            self._at = lowpass_alpha(dt, g.filt_t_hz)
            self._ae = lowpass_alpha(dt, g.filt_e_hz)
            self._ad = lowpass_alpha(dt, g.filt_d_hz)
        if self._reset:
            self._reset = False
            self.target = target
            self.error = target - measurement
            self.derivative = 0.0
        else:
            last = self.error
            self.target += self._at * (target - self.target)
            self.error += self._ae * ((self.target - measurement) - self.error)
            if dt > 0.0:
                self.derivative += self._ad * ((self.error - last) / dt - self.derivative)
        err = self.error
        if g.ki != 0.0 and dt > 0.0:
            i = self.integrator
            # as AC_PID::update_i: integrate unless saturated in the direction that grows it
            if not limit or (i > 0.0 and err < 0.0) or (i < 0.0 and err > 0.0):
                i += err * g.ki * dt
                imax = g.imax
                i = imax if i > imax else -imax if i < -imax else i
                self.integrator = i
        else:
            self.integrator = 0.0
        self.p_out = err * g.kp
        self.d_out = self.derivative * g.kd
        return self.p_out + self.integrator + self.d_out + self.target * g.kff
