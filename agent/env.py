"""``ChaseEnv``: the paper's chase as a Gymnasium environment, over MAVLink only.

- Observation: (5, 8) float32 from ``agent.observation`` (box normalised to the image, the chaser's
  heading-frame velocity over the action limits, relative yaw over pi; 5 steps stacked).
- Action: (4,) in [-1, 1] -> forward, lateral, vertical velocity and yaw rate (``agent.action``),
  sent each step as one SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_OFFSET_NED.
- Reward and ends: ``agent.reward`` (R_align + R_track + P; terminated after 50 steps out of view
  with -200; truncated at 750 steps). Ground truth for the collision penalty and ``info`` comes
  from the intruder's own telemetry (sysid 2), never from the observation.
- Also terminated (``info["failure"]``) when the chaser leaves GUIDED or disarms (failsafe, crash).
- Time: in lockstep one step = CMD_ADVANCE(control period, default 100 ms of simulated time), and
  the step's messages (telemetry, tracker reports, frames) all arrive before its ack, so a seed
  gives the same episode every time. Without lockstep a step waits for the next wall-clock tick.
- Reset: CMD_RESET(seed, airborne): the simulator's mission player draws the start poses (-5..5 m
  per axis) and the intruder's speed (1-5 m/s) from the seed; then one control period is simulated
  so the first observation is fresh.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from agent import mavlink_numbers as wc
from agent.action import ACTION_DIM, ActionScale, AltitudeFloor, clip_action, scale_action
from agent.boxsource import WEAK_THRESHOLD, BoxSource, TrackerSource, VisionSource
from agent.frames import DEFAULT_JPEG_QUALITY
from agent.kinematics import image_position, in_camera_view
from agent.level_box import BOX_FRAMES, level_box
from agent.observation import HISTORY, STEP_SIZE, ObservationBuilder, observation_bounds
from agent.reward import EpisodeRewards, RewardConfig, align_error
from agent.vehicle import MavlinkVehicle, Telemetry, VehicleConfig, VehicleError, VehicleTimeout

log = logging.getLogger(__name__)

EARTH_RADIUS_M = 6_378_137.0


@dataclass
class EnvConfig:
    url: str = "udpin:0.0.0.0:14550"
    sysid: int | None = wc.CHASER_SYSID
    intruder_sysid: int = wc.INTRUDER_SYSID
    control_period_s: float = 0.1  # simulated seconds per step (the paper's ROS loop ran slower)
    lockstep: bool = True
    airborne_reset: bool = True
    source: str = "tracker"  # "tracker" (CAMERA_TRACKING_IMAGE_STATUS) or "vision" (frames + detector)
    action_scale: ActionScale = field(default_factory=ActionScale)
    # off by default so that evaluations match the paper's unconstrained chaser; `chase fly` sets 3 m
    altitude_floor: AltitudeFloor = field(default_factory=AltitudeFloor)
    reward: RewardConfig = field(default_factory=RewardConfig)
    telemetry_hz: float | None = None  # None: one report per control period
    tracker_hz: float = 15.0
    jpg_quality: int = DEFAULT_JPEG_QUALITY  # vision: asked of the camera; the training frames' own
    detector_weights: str | None = None  # vision: None = the shipped detector
    detector_input: tuple[int, int] | None = None  # vision: detector input WxH (None: the model's, 320x240)
    detector_threshold: float | None = None  # vision: None = the model's tuned one (0.5 at a larger input)
    detector_refiner: bool = True  # vision: the second stage detector.json names, if any (False: first stage alone)
    weak_threshold: float | None = WEAK_THRESHOLD  # vision: low threshold of the box filter's second association (None: off)
    box_filter: tuple[tuple[str, Any], ...] = ()  # vision: BoxFilterConfig fields overridden (--box-filter)
    roi_zoom: float = 0.0  # vision: zoom of a second detector pass around a small tracked box (0: none)
    ego_motion: bool = True  # vision: turn the box filter's track by the camera's rotation between frames
    camera_sysid: int = wc.CHASER_SYSID
    camera_compid: int = wc.CAMERA_COMPID
    connect_timeout_s: float = 20.0
    max_box_age_steps: int = 1
    reset_settle_steps: int = 1  # control periods simulated after CMD_RESET before the first observation
    # The camera's geometry, for ``info["truly_in_view"]`` (ground truth, never the observation) and
    # the vision path's ego-motion warp (the SITL camera's defaults; match ``chase sitl --camera-hfov``).
    camera_hfov_deg: float = 90.0
    # the camera's tilt up from the body's x axis (the SITL's --camera-pitch): the ego-motion warp
    # and the ground truth's frustum (truly in view, the true image position) use it
    camera_mount_pitch_deg: float = 0.0
    camera_aspect: float = 4.0 / 3.0
    true_view_range_m: float = 40.0
    # the observation's box: "camera" (the paper's, as the body-fixed camera sees it) or "level" (the
    # chaser's roll and pitch taken out, agent.level_box); the reward and the logs use the camera's
    box_frame: str = "camera"
    level_hold_down_deg: float = 0.0  # "level": the held camera's pitch, degrees nose down (0: level)

    def __post_init__(self) -> None:
        if self.source not in ("tracker", "vision"):
            raise ValueError(f"source must be 'tracker' or 'vision', got {self.source!r}")
        if self.box_frame not in BOX_FRAMES:
            raise ValueError(f"box_frame must be one of {BOX_FRAMES}, got {self.box_frame!r}")
        if not 0.001 <= self.control_period_s <= 10:
            raise ValueError(f"control period must be in 1 ms..10 s, got {self.control_period_s}")


def _norm(vec: np.ndarray | None) -> float | None:
    return None if vec is None else float(np.linalg.norm(vec))


def relative_ned(chaser: Telemetry, intruder: Telemetry) -> np.ndarray | None:
    """Intruder minus chaser in NED metres: from GLOBAL_POSITION_INT when both have it (robust to
    two EKF origins), else from LOCAL_POSITION_NED (our simulator shares one origin)."""
    if None not in (chaser.lat_deg, intruder.lat_deg, chaser.alt_amsl_m, intruder.alt_amsl_m):
        lat0 = math.radians(chaser.lat_deg)
        dn = math.radians(intruder.lat_deg - chaser.lat_deg) * EARTH_RADIUS_M
        de = math.radians(intruder.lon_deg - chaser.lon_deg) * EARTH_RADIUS_M * math.cos(lat0)
        return np.array([dn, de, chaser.alt_amsl_m - intruder.alt_amsl_m])
    if chaser.position_ned is not None and intruder.position_ned is not None:
        return intruder.position_ned - chaser.position_ned
    return None


def make_source(cfg: EnvConfig, detector: Any = None) -> BoxSource:
    if cfg.source == "tracker":
        aspect = 4.0 / 3.0
        return TrackerSource(cfg.camera_sysid, cfg.camera_compid, cfg.tracker_hz, cfg.max_box_age_steps, aspect)
    from agent.vision.ego_motion import EgoMotionConfig
    from agent.vision.roi_zoom import zoom_from_factor

    near_detector = None
    if detector is None:
        from agent.vision.cnn_detector import detector_pair

        detector, near_detector = detector_pair(cfg.detector_weights, cfg.detector_input, cfg.detector_threshold,
                                                refiner=cfg.detector_refiner)
    from agent.vision.box_filter import BoxFilter
    from agent.vision_args import box_filter_config

    return VisionSource(detector, near_detector=near_detector, box_filter=BoxFilter(box_filter_config(cfg.box_filter)),
                        camera_sysid=cfg.camera_sysid, camera_compid=cfg.camera_compid,
                        jpg_quality=cfg.jpg_quality, max_age_steps=cfg.max_box_age_steps,
                        zoom=zoom_from_factor(cfg.roi_zoom), weak_threshold=cfg.weak_threshold,
                        ego_motion=EgoMotionConfig(cfg.camera_hfov_deg, cfg.camera_mount_pitch_deg)
                        if cfg.ego_motion else None)


class ChaseEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, config: EnvConfig | None = None, *, vehicle: MavlinkVehicle | None = None,
                 detector: Any = None) -> None:
        super().__init__()
        self.config = cfg = config or EnvConfig()
        low, high = observation_bounds(HISTORY)
        self.observation_space = gym.spaces.Box(low, high, shape=(HISTORY, STEP_SIZE), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        self._period_ms = int(round(cfg.control_period_s * 1000))
        self._owns_vehicle = vehicle is None
        self.vehicle = vehicle or MavlinkVehicle(config=VehicleConfig(
            url=cfg.url, sysid=cfg.sysid, intruder_sysid=cfg.intruder_sysid, lockstep=cfg.lockstep,
            lockstep_step_ms=self._period_ms, heartbeat_timeout_s=cfg.connect_timeout_s))
        self.builder = ObservationBuilder(cfg.action_scale, HISTORY)
        self.rewards = EpisodeRewards(cfg.reward)
        self.source = make_source(cfg, detector)
        self._connected = False
        self._obs: np.ndarray | None = None
        self._pending_step = False
        self._setpoint: tuple[float, float, float, float] | None = None  # the last one sent
        self._next_tick = 0.0
        self.episode_seed: int | None = None
        self.sitl: Any = None  # the SITL child process when one was started for this env

    # -- connection -------------------------------------------------------------------------------
    def connect(self) -> None:
        """Find the chaser and the intruder, ask for telemetry and camera reports (idempotent)."""
        if self._connected:
            return
        v, cfg = self.vehicle, self.config
        if v.telemetry is None:
            v.wait_heartbeat()
        hz = cfg.telemetry_hz or 1.0 / cfg.control_period_s
        if v.intruder is None:
            try:
                v.wait_intruder(timeout_s=5.0)
            except VehicleTimeout:
                log.warning("no intruder heartbeat (sysid %d): no ground truth, distance unknown", cfg.intruder_sysid)
        v.request_streams(hz)
        self.source.attach(v)
        self._connected = True

    # -- Gymnasium API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.connect()
        if self._pending_step:  # a step begun and never collected: collect it, then start afresh
            self._pending_step = False
            if self.config.lockstep:
                self.vehicle.finish_advance()
        options = options or {}
        cfg, v = self.config, self.vehicle
        if "sim_seed" in options:
            sim_seed = int(options["sim_seed"])
        elif seed is not None:
            sim_seed = int(seed) % (wc.MAX_SEED + 1)
        else:
            sim_seed = int(self.np_random.integers(0, wc.MAX_SEED + 1))
        self.episode_seed = sim_seed
        if cfg.lockstep:
            v.reset(sim_seed, airborne=bool(options.get("airborne", cfg.airborne_reset)))
        self.source.reset()
        self.rewards.reset()
        for _ in range(max(1, cfg.reset_settle_steps)):
            self._wait_one_period()
        t = v.telemetry
        for _ in range(20):  # telemetry may lag the reset by a report interval
            if t.velocity_ned is not None and t.attitude is not None:
                break
            self._wait_one_period()
        if t.velocity_ned is None or t.attitude is None:
            raise VehicleError("no ATTITUDE/LOCAL_POSITION_NED from the chaser after reset")
        box = self.source.box()
        self._obs = self.builder.reset(self.observed_box(box), t.velocity_ned, t.yaw)
        return self._obs, self._info(box, self.relative_position(), None)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.step_async(action)
        return self.step_wait()

    def step_async(self, action: np.ndarray) -> None:
        """Send the action (and, in lockstep, the span's CMD_ADVANCE) without waiting: the caller may
        work (a DDPG update) while the simulator runs; ``step_wait`` returns what ``step`` would."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        if self._pending_step:
            raise RuntimeError("step_async() twice without step_wait()")
        cmd = self.config.altitude_floor.limit(scale_action(clip_action(action), self.config.action_scale),
                                               self.vehicle.telemetry.altitude_m)
        setpoint = (cmd.forward_mps, cmd.right_mps, cmd.down_mps, cmd.yaw_rate_rads)
        self._setpoint = setpoint
        if self.config.lockstep:
            self.vehicle.begin_advance(self._period_ms, setpoint=setpoint)
        else:
            self.vehicle.send_velocity_body(*setpoint)
        self._pending_step = True

    def step_wait(self) -> tuple[np.ndarray, float, bool, bool, dict]:
        if not self._pending_step:
            raise RuntimeError("step_wait() without step_async()")
        self._pending_step = False
        v = self.vehicle
        if self.config.lockstep:
            v.finish_advance()
        else:
            self._wait_one_period()
        t = v.telemetry
        box = self.source.box()
        rel = self.relative_position()  # once a step: the reward, the distance and the true view share it
        outcome = self.rewards.step(box, _norm(rel))
        vel = t.velocity_ned if t.velocity_ned is not None else np.zeros(3)
        self._obs = self.builder.step(self.observed_box(box), vel, t.yaw if t.yaw is not None else 0.0)
        failure = v.flight_problem()
        terminated = outcome.terminated or failure is not None
        truncated = outcome.truncated and not terminated
        info = self._info(box, rel, outcome)
        info["failure"] = failure
        info["setpoint"] = self._setpoint  # what was sent for this step: forward, right, down m/s, yaw rate rad/s
        return self._obs, float(outcome.terms.total), bool(terminated), bool(truncated), info

    def close(self) -> None:
        if self._owns_vehicle:
            try:
                self.source.detach(self.vehicle)
            finally:
                self.vehicle.close()
        super().close()

    # -- pieces -----------------------------------------------------------------------------------
    def _wait_one_period(self) -> None:
        v = self.vehicle
        if self.config.lockstep:
            v.advance(self._period_ms)
            return
        now = time.monotonic()
        self._next_tick = max(self._next_tick + self.config.control_period_s, now)
        v.pump(max(0.0, self._next_tick - now))
        v.check_link()

    def observed_box(self, box: Any) -> Any:
        """The box as the observation holds it (``box_frame``): the camera's, or the level camera's."""
        cfg = self.config
        if cfg.box_frame != "level":
            return box
        return level_box(box, self.vehicle.telemetry.attitude, hfov_deg=cfg.camera_hfov_deg,
                         aspect=cfg.camera_aspect, mount_pitch_deg=cfg.camera_mount_pitch_deg,
                         hold_down_deg=cfg.level_hold_down_deg)

    def distance_m(self) -> float | None:
        return _norm(self.relative_position())

    def relative_position(self) -> np.ndarray | None:
        if self.vehicle.intruder is None or self.vehicle.telemetry is None:
            return None
        return relative_ned(self.vehicle.telemetry, self.vehicle.intruder)

    def truly_in_view(self, rel: np.ndarray | None) -> bool | None:
        """Ground truth: is any part of the intruder, at ``rel`` (``relative_position()``), inside the
        camera's field of view (geometry from both vehicles' telemetry, no occlusion;
        ``camera_hfov_deg`` and ``camera_mount_pitch_deg`` must match the camera's)? In vision mode
        the box can be a false alarm or a miss, so the evaluation scores this too."""
        t = self.vehicle.telemetry
        if rel is None or t is None or t.attitude is None:
            return None
        cfg = self.config
        return in_camera_view(rel, t.attitude, hfov_rad=math.radians(cfg.camera_hfov_deg), aspect=cfg.camera_aspect,
                              max_range_m=cfg.true_view_range_m, mount_pitch_rad=math.radians(cfg.camera_mount_pitch_deg))

    def true_image_position(self, rel: np.ndarray | None) -> tuple[float, float] | None:
        """Ground truth: the intruder's centre in the image, normalised (``kinematics.image_position``)."""
        t = self.vehicle.telemetry
        if rel is None or t is None or t.attitude is None:
            return None
        cfg = self.config
        return image_position(rel, t.attitude, hfov_rad=math.radians(cfg.camera_hfov_deg), aspect=cfg.camera_aspect,
                              mount_pitch_rad=math.radians(cfg.camera_mount_pitch_deg))

    def _info(self, box: Any, rel: np.ndarray | None, outcome: Any) -> dict[str, Any]:
        v = self.vehicle
        t, it = v.telemetry, v.intruder
        info: dict[str, Any] = {
            "seed": self.episode_seed,
            "sim_time_s": None if v.sim_time_ms is None else v.sim_time_ms / 1000.0,
            "box": box,
            "in_view": box is not None,
            "truly_in_view": self.truly_in_view(rel),
            "true_centre": self.true_image_position(rel),
            "centring_error": None if box is None else align_error(box),
            "distance_m": _norm(rel),
            "chaser_position_ned": None if t is None or t.position_ned is None else t.position_ned.copy(),
            "intruder_position_ned": None if it is None or it.position_ned is None else it.position_ned.copy(),
            "chaser_attitude": None if t is None or t.attitude is None else t.attitude.copy(),  # roll, pitch, yaw (rad)
            "true_box": None,  # the simulator does not publish the true box over MAVLink (yet)
        }
        if outcome is not None:
            terms = outcome.terms
            info.update(step=outcome.step, steps_out_of_view=outcome.steps_out_of_view, align=terms.align,
                        track=terms.track, penalty=terms.penalty, collision=terms.collision, lost=terms.lost)
        return info
