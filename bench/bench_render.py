"""Rendering speed of the chaser's camera: frames/s at 160x120, 320x240, 640x480, against raw pyrender.

    python3 bench/bench_render.py [--frames 150] [--seed 0]

For each resolution, a chase (the chaser circling near home, the intruder weaving ahead, cars moving)
is rendered by ``ChaseRenderer`` and, in the same process and GL context, by stock pyrender with its
default flags (lit shading, 4x MSAA, depth read-back) over the same scene geometry with one node per
moving object: the "raw pyrender" baseline. Prints wall-clock frames/s, frames per CPU-second
(steadier on a shared machine), the ratio, plus truth-only (projection, no GL) and render+JPEG rates.
Figures only: nothing is asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pyrender  # noqa: E402
from pyrender.constants import RenderFlags  # noqa: E402
from pyrender.renderer import Renderer  # noqa: E402

from flightsim.render import gl  # noqa: E402
from flightsim.render.camera import CameraConfig, camera_pose  # noqa: E402
from flightsim.render.frames import euler_to_matrix, pose_matrix  # noqa: E402
from flightsim.render.geometry import face_normals  # noqa: E402
from flightsim.render.intruder import quad_soup  # noqa: E402
from flightsim.render.renderer import ChaseRenderer  # noqa: E402
from flightsim.render.scene import SceneConfig, car_soup  # noqa: E402
from flightsim.state import Pose  # noqa: E402

RESOLUTIONS = [(160, 120), (320, 240), (640, 480)]


def chase(k: int, fps: float = 15.0) -> tuple[Pose, Pose, float]:
    t = k / fps
    yaw = 0.15 * t
    chaser = Pose((20 * math.sin(0.1 * t), 20 * math.cos(0.1 * t) - 20, -10.0), (0.05 * math.sin(t), -0.05, yaw))
    ahead = np.array([math.cos(yaw), math.sin(yaw), 0.0]) * (5 + 2 * math.sin(0.3 * t))
    pos = np.array(chaser.position_ned) + ahead + np.array([0.0, math.sin(0.7 * t), -0.5 + 0.3 * math.cos(0.5 * t)])
    return chaser, Pose(tuple(map(float, pos)), (0.1 * math.sin(t), 0.1, yaw + 0.3)), t


def timed(fn, frames: int) -> tuple[float, float]:  # noqa: ANN001
    fn(0)
    wall, cpu = time.perf_counter(), time.process_time()
    for k in range(frames):
        fn(k)
    return frames / (time.perf_counter() - wall), frames / max(time.process_time() - cpu, 1e-9)


def _smooth_normals(pos: np.ndarray, idx: np.ndarray) -> np.ndarray:
    fn = face_normals(pos[idx].astype(np.float64))
    vn = np.zeros_like(pos, dtype=np.float64)
    for c in range(3):
        np.add.at(vn, idx[:, c], fn)
    return (vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)).astype(np.float32)


class RawPyrender:
    """Stock pyrender (default flags) over the same geometry: normals, a sun, one node per mover."""

    def __init__(self, chase_renderer: ChaseRenderer, width: int, height: int) -> None:
        scene = chase_renderer.scene
        light = scene.lighting
        self.scene = scene
        self.camera = chase_renderer.camera
        pr = pyrender.Scene(bg_color=[*light.sky_horizon_rgb, 1.0], ambient_light=list(light.ambient_rgb))
        for name in ("terrain", "road", "forest", "sky"):
            pos, col, idx = scene.meshes[name]
            normals = _smooth_normals(pos, idx.astype(np.int64))
            mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1, 1, 1, 1], metallicFactor=0.0, roughnessFactor=1.0)
            node = pr.add(pyrender.Mesh([pyrender.Primitive(positions=pos, normals=normals, color_0=col,
                                                             indices=idx, material=mat)]), name=name)
            if name == "sky":
                self.sky = node
        self.cars = [pr.add(self._soup_mesh(car_soup(c.color))) for c in scene.cars]
        self.quad = pr.add(self._soup_mesh(quad_soup(scene.palette)))
        sun = np.asarray(light.sun_dir_ned)
        z = -sun  # a directional light shines along its node's -z
        x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        pr.add(pyrender.DirectionalLight(color=list(light.sun_rgb), intensity=3.0),
               pose=pose_matrix(np.stack([x, np.cross(-z, x) * -1, -z], axis=1), np.zeros(3)))
        c = self.camera
        self.cam = pr.add(pyrender.IntrinsicsCamera(c.fx, c.fy, c.cx, c.cy, znear=c.znear_m, zfar=c.zfar_m))
        self.pr = pr
        self.renderer = Renderer(width, height)  # pyrender's own: 4x MSAA, depth read-back

    @staticmethod
    def _soup_mesh(soup) -> pyrender.Mesh:  # noqa: ANN001
        tris = soup.tris.reshape(-1, 3).astype(np.float32)
        normals = np.repeat(face_normals(soup.tris), 3, axis=0).astype(np.float32)
        colours = np.concatenate([np.repeat(soup.albedo, 3, axis=0), np.ones((len(tris), 1))], axis=1).astype(np.float32)
        mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1, 1, 1, 1], metallicFactor=0.0, roughnessFactor=1.0)
        return pyrender.Mesh([pyrender.Primitive(positions=tris, normals=normals, color_0=colours, material=mat)])

    def render(self, chaser: Pose, intruder: Pose, time_s: float) -> np.ndarray:
        cam = camera_pose(self.camera, chaser)
        self.pr.set_pose(self.cam, cam.gl_matrix)
        self.pr.set_pose(self.sky, pose_matrix(np.eye(3), cam.position_ned))
        self.pr.set_pose(self.quad, pose_matrix(euler_to_matrix(intruder.euler), np.asarray(intruder.position_ned)))
        for node, m in zip(self.cars, self.scene.car_matrices(time_s)):
            self.pr.set_pose(node, m)
        color, _ = self.renderer.render(self.pr, RenderFlags.OFFSCREEN)
        return color


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"pyrender {pyrender.__version__}, LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', '(default)')}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    gl.shared_offscreen(16, 16)
    from OpenGL import GL

    print(f"GL renderer: {GL.glGetString(GL.GL_RENDERER).decode()}")
    header = f"{'size':>9} {'ours f/s':>9} {'ours f/cpu-s':>13} {'raw f/s':>8} {'raw f/cpu-s':>12} {'ratio':>6}"
    print(header)
    for w, h in RESOLUTIONS:
        cam = CameraConfig(width=w, height=h)
        ours = ChaseRenderer(SceneConfig(seed=args.seed), cam)
        o_wall, o_cpu = timed(lambda k: ours.render(*chase(k)), args.frames)
        raw = RawPyrender(ours, w, h)
        ctx = gl.shared_offscreen(w, h)  # same context, pyrender's stock Renderer on it
        ctx._platform.make_current()
        r_wall, r_cpu = timed(lambda k: raw.render(*chase(k)), max(20, args.frames // 3))
        print(f"{w:>4}x{h:<4} {o_wall:>9.1f} {o_cpu:>13.1f} {r_wall:>8.1f} {r_cpu:>12.1f} {o_cpu / r_cpu:>5.1f}x")
        raw.renderer.delete()  # its framebuffers and programs; the context stays
        if (w, h) == (320, 240):
            t_wall, _ = timed(lambda k: ours.truth(*chase(k)[:2]), 2000)
            enc = lambda k: cv2.imencode(".jpg", ours.render(*chase(k)).rgb, [cv2.IMWRITE_JPEG_QUALITY, 80])  # noqa: E731
            j_wall, j_cpu = timed(enc, args.frames)
            keep = (t_wall, j_wall, j_cpu)
    t_wall, j_wall, j_cpu = keep
    print(f"320x240 truth only (projection, no GL): {t_wall:.0f} /s")
    print(f"320x240 render + JPEG q80: {j_wall:.1f} f/s ({j_cpu:.1f} per CPU-second)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
