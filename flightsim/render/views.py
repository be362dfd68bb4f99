"""Chase moments to render: where the chaser is, where the intruder is relative to its camera.

Used by the dataset (many random views) and the snapshot (one typical view). Distances are measured
from the camera's optical centre along the ray to the intruder's origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightsim.render.camera import CameraConfig, camera_pose
from flightsim.render.scene import Scene
from flightsim.state import Pose


@dataclass(frozen=True)
class ViewConfig:
    min_distance_m: float = 1.0
    max_distance_m: float = 45.0
    # Mixture over distance: (weight, low, high), log-uniform inside each; the middle one is the
    # 2-15 m range a chase spends most of its time in.
    distance_mix: tuple[tuple[float, float, float], ...] = ((0.15, 1.0, 2.0), (0.6, 2.0, 15.0), (0.25, 15.0, 45.0))
    edge_margin: float = 0.05  # intruder centres up to this fraction outside the frame: partial views
    partial_fraction: float = 0.2  # share of in-view samples drawn with that margin
    home_radius_m: float = 300.0  # chaser positions, half of them within 80 m of home
    # Share of in-view samples whose intruder sits near the chaser's own height (the ray to it within
    # level_max_deg of horizontal), where a chase spends most of its time and the intruder is seen
    # against the treeline and hills: the shipped detector's weakest views (held-out recall 0.65 at
    # -10..0 deg, 0.97 above +10 deg). 0 keeps the uniform-pixel sampling and its bytes per seed.
    level_fraction: float = 0.0
    level_max_deg: float = 10.0
    level_tries: int = 24
    # The chaser's height above the ground, log-uniform in (low, high). A chase over the paper's
    # mission flies at 6-17 m (5-95 %), at the treetops: ``chase dataset --agl 6-17`` draws only those.
    agl_m: tuple[float, float] = (1.5, 60.0)


def sample_distance(rng: np.random.Generator, cfg: ViewConfig) -> float:
    weights = np.array([m[0] for m in cfg.distance_mix])
    k = int(rng.choice(len(weights), p=weights / weights.sum()))
    _, lo, hi = cfg.distance_mix[k]
    lo, hi = max(lo, cfg.min_distance_m), min(hi, cfg.max_distance_m)
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def sample_chaser(rng: np.random.Generator, scene: Scene, cfg: ViewConfig) -> Pose:
    radius = 80.0 if rng.uniform() < 0.5 else cfg.home_radius_m
    r, a = radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
    n, e = r * math.cos(a), r * math.sin(a)
    agl = math.exp(rng.uniform(math.log(cfg.agl_m[0]), math.log(cfg.agl_m[1])))
    down = float(scene.terrain_height(n, e)) - agl
    roll, pitch = np.clip(rng.normal(0.0, math.radians(8.0), 2), -math.radians(25), math.radians(25))
    return Pose((n, e, down), (float(roll), float(pitch), float(rng.uniform(-math.pi, math.pi))))


def intruder_attitude(rng: np.random.Generator) -> tuple[float, float, float]:
    roll, pitch = np.clip(rng.normal(0.0, math.radians(12.0), 2), -math.radians(35), math.radians(35))
    return float(roll), float(pitch), float(rng.uniform(-math.pi, math.pi))


def intruder_at_pixel(camera: CameraConfig, chaser: Pose, u: float, v: float, distance: float,
                      euler: tuple[float, float, float]) -> Pose:
    """The intruder whose origin projects to continuous pixel (u, v) at ``distance`` from the camera."""
    origin, ray = pixel_ray(camera, chaser, u, v)
    return Pose(tuple(map(float, origin + distance * ray)), euler)


def pixel_ray(camera: CameraConfig, chaser: Pose, u: float, v: float) -> tuple[np.ndarray, np.ndarray]:
    """(camera centre, unit direction) in NED of the ray through continuous pixel (u, v)."""
    cam = camera_pose(camera, chaser)
    ray_gl = np.array([(u - camera.cx) / camera.fx, -(v - camera.cy) / camera.fy, -1.0])
    return cam.position_ned, cam.R_world_gl @ (ray_gl / np.linalg.norm(ray_gl))


def sample_target_pixel(rng: np.random.Generator, out_size: tuple[int, int], cfg: ViewConfig) -> tuple[float, float]:
    """Where the intruder's centre goes in the output image: anywhere, plus a margin for partial views."""
    w, h = out_size
    m = cfg.edge_margin
    if rng.uniform() < cfg.partial_fraction:
        return float(rng.uniform(-m, 1 + m) * w), float(rng.uniform(-m, 1 + m) * h)
    return float(rng.uniform(0.0, 1.0) * w), float(rng.uniform(0.0, 1.0) * h)


def ray_elevation(camera: CameraConfig, chaser: Pose, u: float, v: float) -> float:
    """Elevation (radians, positive up) of the camera ray through continuous pixel (u, v)."""
    _, ray = pixel_ray(camera, chaser, u, v)
    return float(math.asin(max(-1.0, min(1.0, -ray[2]))))


def sample_hidden_intruder(rng: np.random.Generator, camera: CameraConfig, chaser: Pose, distance: float,
                           euler: tuple[float, float, float]) -> Pose:
    """An intruder more than 60 degrees off the optical axis (behind included): not in view."""
    cam = camera_pose(camera, chaser)
    while True:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        if direction @ cam.forward_ned < 0.5:
            return Pose(tuple(map(float, cam.position_ned + distance * direction)), euler)


def typical_chase(scene: Scene) -> tuple[Pose, Pose, float]:
    """A typical chase moment: chaser 12 m up near home looking obliquely towards the road (and a
    car on it), the intruder ~5 m ahead, a little right and above the optical axis."""
    road = scene.terrain.params.road
    yaw = math.atan2(road.origin_ne[1], road.origin_ne[0]) + 0.6
    chaser = Pose((0.0, 0.0, -12.0), (0.0, math.radians(-8.0), yaw))
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    right = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    pos = np.array(chaser.position_ned) + 5.0 * fwd + 0.8 * right + np.array([0.0, 0.0, -0.2])
    intruder = Pose(tuple(map(float, pos)), (math.radians(8.0), math.radians(-6.0), yaw + 0.6))
    time_s = 12.0
    if scene.cars:
        # Where the view ray from home meets the road; time the first car to be there.
        ux, uy = road.direction_ne
        on, oe = road.origin_ne
        det = fwd[0] * uy - fwd[1] * ux
        if abs(det) > 1e-6:
            s_hit = (on * fwd[1] - oe * fwd[0]) / det
            car = scene.cars[0]
            length = scene.config.road_length_m
            time_s = float(((s_hit - car.s0) / car.speed) % (length / abs(car.speed)))
    return chaser, intruder, time_s
