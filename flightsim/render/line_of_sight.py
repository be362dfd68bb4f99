"""Whether the scene's tree crowns hide the intruder from the camera: pure NumPy, no GL.

The simulated onboard tracker (``autopilot_bridge.tracker_model``) works from the projected truth,
which sees through trees; a real one does not. This answers "how much of the intruder is behind a
crown" from the same trees the renderer draws (``flightsim.render.scene``): each crown is the
template's own solids, scaled by the tree's height and width (a conifer: two cones; a broadleaf: an
ellipsoid), and a line of sight is hidden when a point along it lies inside one. Trunks (a few
centimetres of a 6-18 m tree) and the terrain are left out: at the chase's 2-40 m the crowns are
what hides an intruder (``chase losses`` on the vision runs). The check is against the near-level
models (the renderer draws trees beyond ``SceneConfig.tree_lod_m`` as 4-sided cones: close enough).
"""

from __future__ import annotations

import math

import numpy as np

from flightsim.render.scene import (BROADLEAF_CROWN, CONIFER_CROWN_CONES, TREE_BASE_SINK_M, TREE_RADIUS_PER_WIDTH,
                                   Trees)

# The scene's crowns as solids. Its radii are the models' vertices'; a hexagonal cone's faces lie at
# 0.87 of that and an icosahedron's at 0.79, so the solids here take the mean of the two (0.93, 0.90).
_HEX, _ICO = 0.93, 0.90
CONIFER_CONES = tuple((z0, z1, r0 * _HEX) for z0, z1, r0 in CONIFER_CROWN_CONES)
BROADLEAF_ELLIPSOID = (BROADLEAF_CROWN[0], BROADLEAF_CROWN[1] * _ICO, BROADLEAF_CROWN[2] * _ICO)
MAX_SAMPLES = 400


class CrownOcclusion:
    """``hidden_share(eye, points)``: the share of ``points`` whose line of sight from ``eye`` passes
    through a crown. Lines are sampled every ``step_m`` metres (a crown is metres across)."""

    def __init__(self, trees: Trees, step_m: float = 0.2) -> None:
        if not step_m > 0:
            raise ValueError(f"step_m must be > 0, got {step_m!r}")
        self.step_m = float(step_m)
        self.ne = np.asarray(trees.ne, dtype=float).reshape(-1, 2)
        self.height = np.asarray(trees.height, dtype=float)
        self.width = np.asarray(trees.radius, dtype=float) * (1.0 / TREE_RADIUS_PER_WIDTH)
        # the up coordinate of each tree's (sunk) base
        self.base_up = -(np.asarray(trees.base_down, dtype=float) + TREE_BASE_SINK_M)
        conifer = trees.conifer if trees.conifer is not None else np.ones(len(self.height), dtype=bool)
        self.conifer = np.asarray(conifer, dtype=bool)
        self.reach = self.width * max(CONIFER_CONES[0][2], BROADLEAF_ELLIPSOID[1])  # widest crown radius
        low = np.where(self.conifer, CONIFER_CONES[0][0], BROADLEAF_ELLIPSOID[0] - BROADLEAF_ELLIPSOID[2])
        self.crown_bottom_up = self.base_up + low * self.height
        self.top_up = self.base_up + self.height

    def hidden_share(self, eye_ned: np.ndarray | tuple[float, float, float], points_ned: np.ndarray) -> float:
        """Share (0..1) of ``points_ned`` (N x 3, NED metres) hidden from ``eye_ned`` by a crown."""
        eye = np.asarray(eye_ned, dtype=float).reshape(3)
        pts = np.asarray(points_ned, dtype=float).reshape(-1, 3)
        if not len(pts) or not (np.all(np.isfinite(eye)) and np.all(np.isfinite(pts))):
            return 0.0
        candidates = self._candidates(eye, pts)
        if not len(candidates):
            return 0.0
        hidden = self._hidden(eye, pts, candidates)
        return float(np.count_nonzero(hidden)) / len(pts)

    def _candidates(self, eye: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Trees whose crown can reach any of the lines (2-D distance to the segment's hull, heights)."""
        lo_ne = np.minimum(eye[:2], pts[:, :2].min(axis=0))
        hi_ne = np.maximum(eye[:2], pts[:, :2].max(axis=0))
        inside_box = np.all((self.ne >= lo_ne - self.reach[:, None]) & (self.ne <= hi_ne + self.reach[:, None]), axis=1)
        lowest_up = -max(eye[2], pts[:, 2].max())  # the lowest point of any line (up)
        highest_up = -min(eye[2], pts[:, 2].min())
        idx = np.flatnonzero(inside_box & (self.top_up >= lowest_up) & (self.crown_bottom_up <= highest_up))
        if not len(idx):
            return idx
        # the 2-D distance from each tree to the segment eye -> mean point
        centre = pts[:, :2].mean(axis=0)
        d = centre - eye[:2]
        length2 = float(d @ d)
        rel = self.ne[idx] - eye[:2]
        t = np.clip(rel @ d / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(idx))
        dist = np.hypot(*(rel - t[:, None] * d).T)
        spread = float(np.max(np.hypot(*(pts[:, :2] - centre).T)))
        return idx[dist <= self.reach[idx] + spread]

    def _hidden(self, eye: np.ndarray, pts: np.ndarray, trees: np.ndarray) -> np.ndarray:
        """(N,) bool: each point's line of sight passes through one of ``trees``' crowns. A crown the
        eye is inside does not count: the renderer culls its faces from within, so the camera's
        frames see through it, and this stands in for them."""
        trees = trees[~self._inside(eye[None], trees)[0]]
        if not len(trees):
            return np.zeros(len(pts), dtype=bool)
        longest = float(np.max(np.linalg.norm(pts - eye, axis=1)))
        # at most MAX_SAMPLES along a line: a far intruder (100 m: 0.25 m steps) stays a few ms
        k = min(max(2, int(math.ceil(longest / self.step_m))), MAX_SAMPLES)
        s = (np.arange(k) + 0.5) / k  # fractions along each line (the end points themselves left out)
        samples = eye + s[None, :, None] * (pts - eye)[:, None, :]  # (N, K, 3) NED
        return self._inside(samples, trees).any(axis=(1, 2))

    def _inside(self, points: np.ndarray, trees: np.ndarray) -> np.ndarray:
        """(..., T) bool: each point (..., 3 NED) inside each of ``trees``' crowns."""
        n = points[..., 0, None] - self.ne[trees, 0]
        e = points[..., 1, None] - self.ne[trees, 1]
        rho = np.hypot(n, e) / self.width[trees]  # horizontal distance in tree widths
        z = (-points[..., 2, None] - self.base_up[trees]) / self.height[trees]  # height in tree heights
        inside = np.zeros(rho.shape, dtype=bool)
        conifer = self.conifer[trees]
        for z0, z1, r0 in CONIFER_CONES:
            inside |= conifer & (z >= z0) & (z <= z1) & (rho <= r0 * (z1 - z) / (z1 - z0))
        zc, rh, rv = BROADLEAF_ELLIPSOID
        inside |= ~conifer & ((rho / rh) ** 2 + ((z - zc) / rv) ** 2 <= 1.0)
        return inside


def outline_points(points_body: np.ndarray) -> np.ndarray:
    """Nine body-frame points that stand for a mesh's outline: its centre and its extremes along
    eight directions in the body's x-y plane (for a quad: the arm tips and the gaps between)."""
    pts = np.asarray(points_body, dtype=float).reshape(-1, 3)
    centre = pts.mean(axis=0)
    out = [centre]
    for a in np.arange(8) * (np.pi / 4):
        u = np.array([math.cos(a), math.sin(a), 0.0])
        out.append(pts[int(np.argmax((pts - centre) @ u))])
    return np.array(out)
