"""The scene's trees as obstacles a flight path must clear: pure NumPy, no GL.

A drone cannot fly through a tree, so a generated intruder path (``missions.builder``'s random walk)
steers round them or climbs over. Each tree is taken as a vertical cylinder as wide as its widest
crown (the models' vertex radius, a little outside the drawn faces) from the ground to its top:
coarser than the crowns ``flightsim.render.line_of_sight`` tests sight lines against, and on the
safe side for a path, which must also clear the trunk under a broadleaf's crown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightsim.render.scene import (BROADLEAF_CROWN, CONIFER_CROWN_CONES, TREE_BASE_SINK_M, TREE_RADIUS_PER_WIDTH,
                                   Trees)

# Widest crown radius as a share of the tree's width (the conifer's lower cone, the broadleaf's ellipsoid).
CROWN_REACH_PER_WIDTH = max(max(r for _z0, _z1, r in CONIFER_CROWN_CONES), BROADLEAF_CROWN[1])


@dataclass(frozen=True)
class TreeObstacles:
    """Trees as cylinders: centres ``ne`` (T x 2, m about home), ``radius_m`` and ``top_up_m`` (the top's
    height above home, m). Methods take NED points (m, down positive) and a clearance in metres."""

    ne: np.ndarray
    radius_m: np.ndarray
    top_up_m: np.ndarray

    @classmethod
    def from_trees(cls, trees: Trees) -> "TreeObstacles":
        width = np.asarray(trees.radius, dtype=float) / TREE_RADIUS_PER_WIDTH
        top = -(np.asarray(trees.base_down, dtype=float) + TREE_BASE_SINK_M) + np.asarray(trees.height, dtype=float)
        return cls(np.asarray(trees.ne, dtype=float).reshape(-1, 2), width * CROWN_REACH_PER_WIDTH, top)

    def __len__(self) -> int:
        return len(self.radius_m)

    def blocking(self, p0_ned: np.ndarray, p1_ned: np.ndarray, clearance_m: float = 0.0) -> np.ndarray:
        """Indices of the trees the straight segment p0 -> p1 comes within ``clearance_m`` of."""
        p0, p1 = np.asarray(p0_ned, dtype=float), np.asarray(p1_ned, dtype=float)
        reach = self.radius_m + clearance_m
        d = p1[:2] - p0[:2]
        length2 = float(d @ d)
        rel = self.ne - p0[:2]
        s = np.clip(rel @ d / length2, 0.0, 1.0) if length2 > 1e-12 else np.zeros(len(rel))
        closest = np.sqrt(np.sum((rel - s[:, None] * d) ** 2, axis=1))
        near = np.flatnonzero(closest < reach)
        if not len(near):
            return near
        # The part of the segment inside each inflated circle, and the lowest height it flies there.
        if length2 > 1e-12:
            half = np.sqrt(np.maximum(reach[near] ** 2 - closest[near] ** 2, 0.0)) / np.sqrt(length2)
            lo, hi = np.clip(s[near] - half, 0.0, 1.0), np.clip(s[near] + half, 0.0, 1.0)
        else:
            lo, hi = np.zeros(len(near)), np.ones(len(near))
        up0, up1 = -p0[2], -p1[2]
        lowest = np.minimum(up0 + lo * (up1 - up0), up0 + hi * (up1 - up0))
        return near[lowest < self.top_up_m[near] + clearance_m]

    def blocked(self, p0_ned: np.ndarray, p1_ned: np.ndarray, clearance_m: float = 0.0) -> bool:
        return bool(len(self.blocking(p0_ned, p1_ned, clearance_m)))

    def corner_blocked(self, a_ned: np.ndarray, vertex_ned: np.ndarray, b_ned: np.ndarray,
                       clearance_m: float = 0.0) -> bool:
        """Whether a path rounding the corner a -> vertex -> b inside the triangle may touch a tree: the
        chord a -> b blocked, or a tree standing inside the triangle (the two edges are checked apart)."""
        a, v, b = (np.asarray(p, dtype=float) for p in (a_ned, vertex_ned, b_ned))
        if self.blocked(a, b, clearance_m):
            return True
        # barycentric test of the tree centres against the triangle's horizontal footprint
        e1, e2, rel = a[:2] - v[:2], b[:2] - v[:2], self.ne - v[:2]
        det = e1[0] * e2[1] - e1[1] * e2[0]
        if abs(det) < 1e-9:
            return False
        s = (rel[:, 0] * e2[1] - rel[:, 1] * e2[0]) / det
        t = (e1[0] * rel[:, 1] - e1[1] * rel[:, 0]) / det
        within = (s >= 0) & (t >= 0) & (s + t <= 1)
        lowest = min(-a[2], -v[2], -b[2])
        return bool(np.any(within & (self.top_up_m + clearance_m > lowest)))

    def ceiling_up(self, p0_ned: np.ndarray, p1_ned: np.ndarray, clearance_m: float = 0.0) -> float:
        """Height above home (m) that clears, by ``clearance_m``, every tree under the segment's track."""
        a, b = np.array(p0_ned, dtype=float), np.array(p1_ned, dtype=float)
        a[2] = b[2] = 1e6  # far below ground: every tree the track passes counts
        idx = self.blocking(a, b, clearance_m)
        return float(self.top_up_m[idx].max() + clearance_m) if len(idx) else -np.inf

    def inside(self, points_ned: np.ndarray, clearance_m: float = 0.0) -> np.ndarray:
        """Per point (N x 3, NED): within ``clearance_m`` of a tree's cylinder."""
        pts = np.asarray(points_ned, dtype=float).reshape(-1, 3)
        out = np.zeros(len(pts), dtype=bool)
        for k in range(0, len(pts), 512):  # bounded memory: chunks x trees
            chunk = pts[k:k + 512]
            dist = np.sqrt(((chunk[:, None, :2] - self.ne[None]) ** 2).sum(axis=2))
            within = (dist < self.radius_m + clearance_m) & (-chunk[:, None, 2] < self.top_up_m + clearance_m)
            out[k:k + 512] = within.any(axis=1)
        return out
