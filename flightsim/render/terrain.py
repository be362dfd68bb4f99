"""Terrain from a seed: rolling hills, a ring of mountains, a flat home pad and a road corridor.

``Terrain.height_down(n, e)`` is analytic and vectorised, so physics can use it for ground contact
without any mesh: it returns the NED *down* coordinate of the ground (negative on hills). Within
``flat_half_m`` of home (|n| and |e| both below it) the ground is exactly down = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def smoothstep(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass(frozen=True)
class RoadLine:
    """A straight road: the point nearest home, a unit direction (both NED north/east) and half width."""

    origin_ne: tuple[float, float]
    direction_ne: tuple[float, float]
    half_width_m: float = 4.0

    def along_across(self, n: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dn, de = np.asarray(n) - self.origin_ne[0], np.asarray(e) - self.origin_ne[1]
        ux, uy = self.direction_ne
        return dn * ux + de * uy, -dn * uy + de * ux

    def point(self, s: np.ndarray, offset: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        ux, uy = self.direction_ne
        s = np.asarray(s, dtype=float)
        return self.origin_ne[0] + s * ux - offset * uy, self.origin_ne[1] + s * uy + offset * ux


@dataclass(frozen=True)
class TerrainParams:
    hill_k: np.ndarray  # (K, 2) wave vectors, rad/m
    hill_amp: np.ndarray  # (K,)
    hill_phase: np.ndarray  # (K,)
    mtn_centre: np.ndarray  # (J, 2)
    mtn_height: np.ndarray  # (J,)
    mtn_sigma: np.ndarray  # (J, 2) along / across the ridge axis
    mtn_axis: np.ndarray  # (J,) ridge axis angle
    road: RoadLine
    flat_half_m: float = 60.0
    blend_m: float = 120.0


def sample_terrain(rng: np.random.Generator, *, extent_m: float, flat_half_m: float = 60.0) -> TerrainParams:
    """Draw hills, mountains and the road for one scene."""
    k = 10
    wavelength = rng.uniform(150.0, 900.0, k)
    ang = rng.uniform(0.0, 2.0 * np.pi, k)
    hill_k = (2.0 * np.pi / wavelength)[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    roughness = rng.uniform(0.006, 0.02)  # amplitude per metre of wavelength
    hill_amp = roughness * wavelength * rng.uniform(0.5, 1.0, k)
    hill_phase = rng.uniform(0.0, 2.0 * np.pi, k)

    road_dir_ang = rng.uniform(0.0, np.pi)
    direction = (float(np.cos(road_dir_ang)), float(np.sin(road_dir_ang)))
    offset = rng.uniform(30.0, 90.0) * rng.choice([-1.0, 1.0])
    origin = (-offset * direction[1], offset * direction[0])  # perpendicular from home
    road = RoadLine(origin, direction, half_width_m=float(rng.uniform(3.5, 5.0)))

    centres, heights, sigmas, axes = [], [], [], []
    n_mtn = int(rng.integers(5, 10))
    tries = 0
    while len(centres) < n_mtn and tries < 200:
        tries += 1
        r = rng.uniform(700.0, min(2600.0, extent_m * 0.9))
        a = rng.uniform(0.0, 2.0 * np.pi)
        c = np.array([r * np.cos(a), r * np.sin(a)])
        sig = rng.uniform(150.0, 450.0, 2)
        _, across = road.along_across(c[0], c[1])
        if abs(across) < 2.5 * sig.max():  # keep mountains off the road
            continue
        centres.append(c)
        heights.append(rng.uniform(100.0, 420.0))
        sigmas.append(sig)
        axes.append(rng.uniform(0.0, np.pi))
    return TerrainParams(hill_k, hill_amp, hill_phase, np.array(centres).reshape(-1, 2), np.array(heights),
                         np.array(sigmas).reshape(-1, 2), np.array(axes), road, flat_half_m=flat_half_m)


class Terrain:
    """The ground surface of one scene."""

    def __init__(self, params: TerrainParams) -> None:
        self.params = params

    def _natural_up(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Hills + mountains, flattened around home (height up, metres)."""
        p = self.params
        phase = n[..., None] * p.hill_k[:, 0] + e[..., None] * p.hill_k[:, 1] + p.hill_phase
        h = (np.sin(phase) * p.hill_amp).sum(axis=-1)
        for c, H, sig, ax in zip(p.mtn_centre, p.mtn_height, p.mtn_sigma, p.mtn_axis):
            dn, de = n - c[0], e - c[1]
            a = (dn * np.cos(ax) + de * np.sin(ax)) / sig[0]
            b = (-dn * np.sin(ax) + de * np.cos(ax)) / sig[1]
            r2 = a * a + b * b
            ridges = 1.0 + 0.18 * np.sin(3.1 * a + 1.7 * b + H) * np.sin(2.3 * b - 1.1 * a)
            h = h + H * np.exp(-r2) * ridges
        cheb = np.maximum(np.abs(n), np.abs(e))
        return h * smoothstep(p.flat_half_m, p.flat_half_m + p.blend_m, cheb)

    def height_up(self, n: np.ndarray | float, e: np.ndarray | float) -> np.ndarray | float:
        """Ground height above home (m, up): the ``ground_height(north, east)`` hook physics takes."""
        h = self._height_up(np.asarray(n, dtype=float), np.asarray(e, dtype=float))
        return float(h) if np.ndim(h) == 0 else h

    def _height_up(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        e = np.asarray(e, dtype=float)
        road = self.params.road
        along, across = road.along_across(n, e)
        natural = self._natural_up(n, e)
        on_road = self.road_height_up(along)  # the road keeps its centreline's height across its width
        w = 1.0 - smoothstep(road.half_width_m + 3.0, road.half_width_m + 25.0, np.abs(across))
        return natural * (1.0 - w) + on_road * w

    def height_down(self, n: np.ndarray | float, e: np.ndarray | float) -> np.ndarray | float:
        """Ground level as NED down (metres): 0 at home, negative on hills."""
        h = -self._height_up(np.asarray(n, dtype=float), np.asarray(e, dtype=float))
        return float(h) if np.ndim(h) == 0 else h

    def road_height_up(self, s: np.ndarray) -> np.ndarray:
        """The road's height at station s (m along from the point nearest home).

        Level wherever the road corridor passes the home pad, so the pad stays exactly flat."""
        p = self.params
        level = smoothstep(p.flat_half_m * 1.5, p.flat_half_m * 1.5 + p.blend_m, np.abs(np.asarray(s, dtype=float)))
        return self._natural_up(*p.road.point(s)) * level

    def normals_ned(self, n: np.ndarray, e: np.ndarray, eps: float = 1.0) -> np.ndarray:
        """Unit surface normals pointing up (NED, so negative z)."""
        n, e = np.asarray(n, dtype=float), np.asarray(e, dtype=float)
        dhdn = (self._height_up(n + eps, e) - self._height_up(n - eps, e)) / (2 * eps)
        dhde = (self._height_up(n, e + eps) - self._height_up(n, e - eps)) / (2 * eps)
        nrm = np.stack([-dhdn, -dhde, -np.ones_like(dhdn)], axis=-1)  # up-normal of down = -h(n, e)
        return nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
