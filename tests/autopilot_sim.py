"""One JSBSim vehicle and its autopilot stepped in-process, for the flight-behaviour tests."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from autopilot_bridge.autopilot import Autopilot
from autopilot_bridge.modes import ModeNumber
from autopilot_bridge.modes.yaw import YawRequest
from autopilot_bridge.parameters import ParameterStore
from flightsim.geodesy import CMAC
from flightsim.multirotor import Multirotor

NO_YAW = YawRequest()


class Sim:
    """One vehicle + autopilot stepped in lockstep; ``run`` advances simulated seconds."""

    def __init__(self, **params: float) -> None:
        self.vehicle = Multirotor()
        self.params = ParameterStore()
        for name, value in params.items():
            self.params.set(name, value, persist=False)
        self.ap = Autopilot(self.vehicle, self.params, CMAC, "chaser")
        self.t = 0.0

    @property
    def s(self):
        return self.vehicle.state

    def run(self, seconds: float, each: Callable[[], None] | None = None,
            until: Callable[[], bool] | None = None) -> float:
        dt = self.vehicle.dt
        for _ in range(int(round(seconds / dt))):
            self.vehicle.step(self.ap.update(self.t))
            self.t += dt
            if each is not None:
                each()
            if until is not None and until():
                break
        return self.t

    def arm_guided(self) -> None:
        self.run(self.params["SIM_EKF_SETTLE"] + 0.1)
        assert self.ap.request_mode(ModeNumber.GUIDED).accepted
        assert self.ap.arm().accepted

    def hover(self, alt: float = 10.0) -> None:
        self.ap.place((0.0, 0.0, -alt), 0.0, airborne=True)
        self.run(0.5)

    def send_vel(self, vel: tuple[float, float, float], seconds: float, yaw: YawRequest = NO_YAW,
                 each: Callable[[], None] | None = None) -> None:
        """Stream a velocity setpoint at 4 Hz, as a client would."""
        for _ in range(int(round(seconds / 0.25))):
            self.ap.guided.set_velaccel(np.array(vel), None, yaw)
            self.run(0.25, each)

    def texts(self) -> list[str]:
        """The STATUSTEXTs queued since the last call."""
        return [text for _, text in self.ap.pop_statustexts()]

    def speed(self) -> float:
        return float(math.hypot(self.s.velocity_ned[0], self.s.velocity_ned[1]))


