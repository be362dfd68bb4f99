"""The geofence (autopilot_bridge.fence) on the real JSBSim vehicle: off by default; on, GUIDED
velocity stops short of the circle and the ceiling (AC_Avoid), and without avoidance a breach
switches to RTL with ArduCopter's texts; pre-arm and MAVLink status."""

from __future__ import annotations

import math

import numpy as np

from autopilot_sim import NO_YAW, Sim

from autopilot_bridge.fence import BREACH_BOUNDARY, TYPE_CIRCLE, fence_names, sqrt_controller
from autopilot_bridge.modes import ModeNumber


def _fenced(**extra: float) -> Sim:
    sim = Sim(FENCE_ENABLE=1, FENCE_RADIUS=30, FENCE_ALT_MAX=20, **extra)
    sim.hover(10.0)
    return sim


def test_names_and_the_sqrt_controller_match_arducopter() -> None:
    assert fence_names(2) == "Circle fence" and fence_names(3) == "Max Alt and Circle fences"
    assert sqrt_controller(0.5, 1.0, 1.0, 0.02) == 0.5  # linear inside accel / p^2 = 1 m
    assert math.isclose(sqrt_controller(10.0, 1.0, 1.0, 0.02), math.sqrt(2 * (10 - 0.5)))
    assert sqrt_controller(-10.0, 1.0, 1.0, 0.02) == -sqrt_controller(10.0, 1.0, 1.0, 0.02)


def test_off_by_default_a_chase_flies_straight_through() -> None:
    sim = Sim(FENCE_RADIUS=30)
    sim.hover(10.0)
    sim.send_vel((6.0, 0.0, 0.0), 9.0)
    assert sim.s.position_ned[0] > 40.0 and sim.ap.mode == ModeNumber.GUIDED
    assert sim.ap.fence.breaches == 0 and "breached" not in " ".join(sim.texts())


def test_guided_velocity_stops_short_of_the_circle_and_slides_along_it() -> None:
    sim = _fenced()
    far = []
    sim.send_vel((6.0, 0.0, 0.0), 12.0, each=lambda: far.append(float(np.hypot(*sim.s.position_ned[:2]))))
    assert 26.5 < far[-1] <= 28.2 and max(far) < 29.0  # FENCE_RADIUS 30 - FENCE_MARGIN 2, never breached
    assert sim.ap.mode == ModeNumber.GUIDED and sim.ap.fence.breaches == 0
    sim.ap.guided.set_velaccel(np.array([6.0, 0.0, 0.0]), None, NO_YAW)
    sim.run(0.05)
    assert sim.ap.fence.limiting  # what FENCE_STATUS reports as its mitigation (velocity limited)
    east0 = sim.s.position_ned[1]
    sim.send_vel((6.0, 3.0, 0.0), 4.0)  # outwards and along: it slides round the circle
    assert sim.s.position_ned[1] - east0 > 4.0 and float(np.hypot(*sim.s.position_ned[:2])) < 29.0
    before = float(np.hypot(*sim.s.position_ned[:2]))
    sim.send_vel((-3.0, 0.0, 0.0), 2.0)  # inwards is never limited
    assert float(np.hypot(*sim.s.position_ned[:2])) < before - 2.5


def test_a_climb_stops_under_the_ceiling() -> None:
    sim = _fenced()
    home_down = sim.ap.home_ned[2]
    sim.send_vel((0.0, 0.0, -3.0), 12.0)
    alt = -(sim.s.position_ned[2] - home_down)
    assert 16.5 < alt <= 18.3 and sim.ap.fence.breaches == 0  # FENCE_ALT_MAX 20 - margin 2


def test_without_avoidance_a_breach_switches_to_rtl_with_arducopters_texts() -> None:
    sim = _fenced(AVOID_ENABLE=0)
    sim.texts()
    sim.send_vel((6.0, 0.0, 0.0), 8.0)
    texts = sim.texts()
    fence = sim.ap.fence
    assert sim.ap.mode == ModeNumber.RTL and sim.ap.armed
    assert "Circle fence breached" in texts and "Manual recovery started" in texts
    assert fence.breaches == TYPE_CIRCLE and fence.breach_count == 1 and fence.breach_type() == BREACH_BOUNDARY
    sim.run(25.0)  # RTL flies home: back inside, the breach clears
    assert fence.breaches == 0 and "Fence breach cleared" in sim.texts()
    assert float(np.hypot(*sim.s.position_ned[:2])) < 25.0


def test_report_only_keeps_guided_and_the_backup_fence_reports_again() -> None:
    sim = _fenced(AVOID_ENABLE=0, FENCE_ACTION=0)
    sim.send_vel((6.0, 0.0, 0.0), 10.0)  # to ~55 m: 30 m breached, then the backup 20 m farther
    texts = sim.texts()
    assert sim.ap.mode == ModeNumber.GUIDED
    assert texts.count("Circle fence breached") == 2 and sim.ap.fence.breach_count == 2


def test_pre_arm_wants_a_position_for_the_circle() -> None:
    sim = Sim(FENCE_ENABLE=1)
    assert "Fence requires position" in sim.ap.arming.prearm_failures(0.0)
    sim.run(sim.params["SIM_EKF_SETTLE"] + 0.1)
    assert "Fence requires position" not in sim.ap.arming.prearm_failures(sim.t)


def test_far_outside_it_lands_and_on_the_ground_it_disarms() -> None:
    sim = Sim(FENCE_RADIUS=30)
    sim.hover(10.0)
    sim.ap.place((200.0, 0.0, -10.0), 0.0, airborne=True)  # home stays where it was
    sim.params.set("FENCE_ENABLE", 1, persist=False)  # switched on 200 m out: 170 m past the circle
    sim.run(0.5)
    assert sim.ap.mode == ModeNumber.LAND and "Circle fence breached" in sim.texts()
    ground = Sim(FENCE_ALT_MAX=10)
    ground.arm_guided()  # armed on the ground, home here
    ground.params.set("FENCE_ALT_MAX", 10, persist=False)
    ground.ap.home_ned = (0.0, 0.0, ground.ap.home_ned[2] + 15.0)  # home 15 m below: already over the ceiling
    ground.params.set("FENCE_ENABLE", 1, persist=False)
    ground.run(0.5)
    assert not ground.ap.armed and "Disarming motors" in ground.texts()
