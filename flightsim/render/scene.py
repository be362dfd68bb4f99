"""A world to look at, drawn from a seed: terrain, forest, a road with moving cars, sky, light.

Everything here is NumPy: geometry comes out as arrays (positions, baked colours, indices) that the
renderer uploads once per scene. Static geometry is merged into a handful of meshes (terrain, road,
forest, sky) because on a CPU rasteriser every draw call costs Python work.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flightsim.render.geometry import Lighting, Soup, box, face_normals, icosahedron, prism, vertex_normals, weld
from flightsim.render.intruder import PALETTES, QuadPalette
from flightsim.render.lighting import sample_lighting
from flightsim.render.terrain import Terrain, sample_terrain, smoothstep

MeshArrays = tuple[np.ndarray, np.ndarray, np.ndarray]  # positions (N,3) f32, colours (N,4) f32, indices (T,3) u32


@dataclass(frozen=True)
class SceneConfig:
    seed: int = 0
    extent_m: float = 3000.0  # terrain half size
    grid_along: int = 100
    grid_across_side: int = 48
    flat_half_m: float = 60.0  # |n|, |e| below this: ground at down = 0
    clearing_half_m: float = 25.0  # no trees this close to home
    n_trees: int = 1500
    forest_radius_m: float = 450.0  # trees drawn within this of home; forest beyond is a canopy tint
    tree_lod_m: float = 200.0  # trees farther from home than this get the 4-triangle model
    n_cars: int = 8
    road_length_m: float = 3000.0  # cars wrap around on [-L/2, L/2]


@dataclass(frozen=True)
class CarTrack:
    """A car driving along the road: station s(t) = s0 + speed * t, wrapped onto the road length."""

    s0: float
    speed: float  # m/s, signed along the road direction
    lane_offset: float  # m, to the right of the road direction
    color: tuple[float, float, float]


# The near tree models' crowns in unit height (z up from the base) and unit width, shared with the
# line-of-sight check (flightsim.render.line_of_sight): the conifer's two cones (z0, z1, radius at
# z0) and the broadleaf's icosahedron (centre z, horizontal radius, vertical radius).
CONIFER_CROWN_CONES = ((0.15, 0.7, 0.33), (0.45, 1.0, 0.24))
BROADLEAF_CROWN = (0.68, 0.34, 0.32)
TREE_BASE_SINK_M = 0.3  # each tree's base is sunk this far into the ground (slopes)
TREE_RADIUS_PER_WIDTH = 0.3  # Trees.radius as a share of the tree's width


@dataclass
class Trees:
    """Where the trees stand, for line-of-sight checks (``flightsim.render.line_of_sight``):
    (n, e), base_down (the ground under each), height, radius (0.3 x the width) and which are conifers."""

    ne: np.ndarray
    base_down: np.ndarray
    height: np.ndarray
    radius: np.ndarray
    conifer: np.ndarray | None = None  # bool per tree; None: unknown (treated as conifers)


@dataclass
class Scene:
    config: SceneConfig
    terrain: Terrain
    lighting: Lighting
    trees: Trees
    cars: list[CarTrack]
    palette: QuadPalette
    stations: np.ndarray  # road stations (m along), shared by the road and terrain meshes
    station_up: np.ndarray  # ground height at each station (up, m)
    meshes: dict[str, MeshArrays] = field(default_factory=dict)

    def terrain_height(self, n: np.ndarray | float, e: np.ndarray | float) -> np.ndarray | float:
        """Ground level as NED down at (n, e) metres: 0 around home, negative on hills."""
        return self.terrain.height_down(n, e)

    def car_matrices(self, time_s: float) -> list[np.ndarray]:
        """4x4 car-to-world (NED) transforms at ``time_s``."""
        road = self.terrain.params.road
        half = self.config.road_length_m / 2.0
        out = []
        for car in self.cars:
            s = (car.s0 + car.speed * time_s + half) % (2 * half) - half
            n, e = road.point(s, car.lane_offset)
            up = float(np.interp(s, self.stations, self.station_up))
            heading = np.arctan2(road.direction_ne[1], road.direction_ne[0]) + (0.0 if car.speed >= 0 else np.pi)
            c, si = np.cos(heading), np.sin(heading)
            m = np.eye(4)
            m[:3, :3] = [[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]]
            m[:3, 3] = [float(n), float(e), -up]
            out.append(m)
        return out


@dataclass(frozen=True)
class ForestField:
    """Where forest grows: a smooth field; trees are drawn near home, a dark canopy tint beyond."""

    k: np.ndarray  # (4, 2) wave vectors
    phase: np.ndarray  # (4,)

    @staticmethod
    def sample(rng: np.random.Generator) -> "ForestField":
        return ForestField(rng.uniform(0.006, 0.02, (4, 2)) * rng.choice([-1, 1], (4, 2)), rng.uniform(0, 2 * np.pi, 4))

    def cover(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        """0 (open ground) .. 1 (dense forest)."""
        d = sum(np.sin(n * self.k[i, 0] + e * self.k[i, 1] + self.phase[i]) for i in range(4)) / 2.0
        return smoothstep(-0.3, 0.5, d)


def _mapped(n: int, half: float, linear: float) -> np.ndarray:
    """n+1 samples on [0, half], dense near 0: half * (c u + (1 - c) u^3)."""
    u = np.linspace(0.0, 1.0, n + 1)
    return half * (linear * u + (1.0 - linear) * u ** 3)


def _terrain_grid(cfg: SceneConfig, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """Grid lines in road coordinates: along stations and across offsets.

    The grid follows the road so the flat road corridor falls exactly between two grid lines: the
    road's quads are then coplanar with the terrain under them (no z-fighting, no buried road)."""
    hw = terrain.params.road.half_width_m + 3.0
    half_a = _mapped(cfg.grid_along // 2, cfg.extent_m, 0.2)
    along = np.concatenate([-half_a[:0:-1], half_a])
    side = hw + _mapped(cfg.grid_across_side, cfg.extent_m, 0.1)
    across = np.concatenate([-side[::-1], side])
    return along, across


def _terrain_mesh(cfg: SceneConfig, terrain: Terrain, light: Lighting, rng: np.random.Generator,
                  along: np.ndarray, across: np.ndarray, forest: ForestField) -> MeshArrays:
    road = terrain.params.road
    S, A = np.meshgrid(along, across, indexing="ij")
    N, E = road.point(S, A)
    up = terrain.height_up(N, E)
    # Normals from the grid itself (what is drawn), rotated from road axes into north/east.
    dh_ds, dh_da = np.gradient(up, along, across)
    ux, uy = road.direction_ne
    dh_dn, dh_de = dh_ds * ux - dh_da * uy, dh_ds * uy + dh_da * ux
    normals = np.stack([-dh_dn, -dh_de, -np.ones_like(up)], axis=-1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    # Albedo: grass that varies in patches, rock on steep slopes, snow high up, a gravel shoulder.
    grass = np.array([rng.uniform(0.22, 0.40), rng.uniform(0.38, 0.46), rng.uniform(0.12, 0.22)])
    dry = grass * np.array([1.35, 1.05, 1.2])
    k = rng.uniform(0.004, 0.02, (3, 2)) * rng.choice([-1, 1], (3, 2))
    ph = rng.uniform(0, 2 * np.pi, 3)
    patch = sum(np.sin(N * k[i, 0] + E * k[i, 1] + ph[i]) for i in range(3)) / 3.0
    fine = np.sin(N * 0.37 + E * 0.21) * np.sin(N * 0.13 - E * 0.41)
    t = smoothstep(-0.4, 0.6, patch + 0.15 * fine)[..., None]
    albedo = (grass * (1 - t) + dry * t) * rng.uniform(0.9, 1.1, t.shape)  # mottled, not flat
    # Forest: darker ground under the drawn trees, and beyond them (where single trees would be
    # sub-pixel) the canopy itself as a tint: distant forest for no triangles.
    r = np.hypot(N, E)
    canopy = forest.cover(N, E) * (0.35 + 0.65 * smoothstep(cfg.forest_radius_m * 0.8, cfg.forest_radius_m, r))
    canopy = (canopy * (up < 260.0))[..., None]
    albedo = albedo * (1 - canopy) + np.array([0.10, 0.22, 0.09]) * rng.uniform(0.85, 1.15, t.shape) * canopy
    slope = np.sqrt(np.maximum(0.0, 1.0 / normals[..., 2] ** 2 - 1.0))
    rock = smoothstep(0.45, 0.8, slope)[..., None]
    albedo = albedo * (1 - rock) + np.array([0.40, 0.38, 0.36]) * rock
    snowline = rng.uniform(220.0, 380.0)
    snow = (smoothstep(snowline, snowline + 40.0, up) * (1 - 0.7 * rock[..., 0]))[..., None]
    albedo = albedo * (1 - snow) + np.array([0.92, 0.93, 0.96]) * snow
    shoulder = (1.0 - smoothstep(road.half_width_m + 0.5, road.half_width_m + 3.0, np.abs(A)))[..., None]
    albedo = albedo * (1 - shoulder) + np.array([0.42, 0.40, 0.35]) * shoulder
    rgb = light.shade(normals, albedo)
    rgb = light.haze(rgb, np.hypot(N, E))
    pos = np.stack([N, E, -up], axis=-1).reshape(-1, 3)
    na, nc = S.shape
    i = np.arange(na - 1)[:, None] * nc + np.arange(nc - 1)[None, :]
    quads = np.stack([i, i + nc, i + nc + 1, i + 1], axis=-1).reshape(-1, 4)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    # Orient upwards (NED: normal z < 0) so back-face culling keeps the top side.
    fn = face_normals(pos[tris])
    flip = fn[:, 2] > 0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    colours = np.concatenate([rgb.reshape(-1, 3), np.ones((len(pos), 1))], axis=1)
    return pos.astype(np.float32), colours.astype(np.float32), tris.astype(np.uint32)


def _road_mesh(terrain: Terrain, light: Lighting, rng: np.random.Generator, stations: np.ndarray,
               station_up: np.ndarray) -> MeshArrays:
    road = terrain.params.road
    hw = road.half_width_m
    # Lift grows with distance from home to stay ahead of depth-buffer precision.
    lift = 0.06 + 0.0012 * np.abs(stations)
    asphalt = np.full(3, rng.uniform(0.16, 0.26))
    tris, cols = [], []

    def strip(a0: float, a1: float, colour: np.ndarray, extra: float, mask: np.ndarray | None = None) -> None:
        n0, e0 = road.point(stations, a0)
        n1, e1 = road.point(stations, a1)
        d = -(station_up + lift + extra)
        p0 = np.stack([n0, e0, d], axis=1)
        p1 = np.stack([n1, e1, d], axis=1)
        t = np.concatenate([np.stack([p0[:-1], p1[:-1], p1[1:]], axis=1), np.stack([p0[:-1], p1[1:], p0[1:]], axis=1)])
        keep = np.ones(len(t), dtype=bool) if mask is None else np.concatenate([mask, mask])
        tris.append(t[keep])
        cols.append(np.tile(colour, (int(keep.sum()), 1)))

    strip(-hw, hw, asphalt, 0.0)
    paint = np.array([0.85, 0.85, 0.80])
    near = np.abs(stations[:-1]) < 1500.0
    strip(-hw + 0.25, -hw + 0.4, paint, 0.02, near)
    strip(hw - 0.4, hw - 0.25, paint, 0.02, near)
    soup = Soup(np.concatenate(tris), np.concatenate(cols))
    n = face_normals(soup.tris)
    n[n[:, 2] > 0] *= -1.0
    up_first = face_normals(soup.tris)[:, 2] > 0
    soup.tris[up_first] = soup.tris[up_first][:, [0, 2, 1]]
    rgb = light.haze(light.shade(n, soup.albedo), np.linalg.norm(soup.tris.mean(axis=1)[:, :2], axis=1))
    pos = soup.tris.reshape(-1, 3)
    colours = np.concatenate([np.repeat(rgb, 3, axis=0), np.ones((len(pos), 1))], axis=1)
    return pos.astype(np.float32), colours.astype(np.float32), np.arange(len(pos), dtype=np.uint32).reshape(-1, 3)


def _tree_templates(near: bool) -> list[tuple[Soup, np.ndarray]]:
    """Unit-height trees in a z-up frame (conifer, broadleaf), each with a mask of foliage faces.

    Far trees are a few pixels tall: a 4-sided cone (4 triangles) is enough there."""
    trunk = (0.30, 0.22, 0.14)
    leaf = (1.0, 1.0, 1.0)  # placeholder albedo, replaced by the tree's foliage colour
    if near:
        (z0, z1, r0), (z2, z3, r2) = CONIFER_CROWN_CONES
        zc, rh, rv = BROADLEAF_CROWN
        conifer = Soup.concat([
            prism((0, 0, 0), (0, 0, 0.22), 0.05, 3, trunk, caps=False),
            prism((0, 0, z0), (0, 0, z1), r0, 6, leaf, radius1=0.0),
            prism((0, 0, z2), (0, 0, z3), r2, 6, leaf, radius1=0.0, caps=False),
        ])
        broadleaf = Soup.concat([
            prism((0, 0, 0), (0, 0, 0.45), 0.06, 3, trunk, caps=False),
            icosahedron((0, 0, zc), (rh, rh, rv), leaf),
        ])
    else:
        conifer = prism((0, 0, 0.0), (0, 0, 1.0), 0.3, 4, leaf, radius1=0.0, caps=False)
        broadleaf = Soup.concat([prism((0, 0, 0.35), (0, 0, 1.0), 0.33, 4, leaf, radius1=0.0, caps=False),
                                 prism((0, 0, 0.35), (0, 0, 0.0), 0.33, 4, leaf, radius1=0.0, caps=False)])
    return [(t, np.all(t.albedo == 1.0, axis=1)) for t in (conifer, broadleaf)]


def _forest(cfg: SceneConfig, terrain: Terrain, light: Lighting, rng: np.random.Generator,
            field_: ForestField) -> tuple[MeshArrays, Trees]:
    road = terrain.params.road
    m = cfg.n_trees * 4
    r = cfg.forest_radius_m * np.sqrt(rng.uniform(0.0, 1.0, m))
    a = rng.uniform(0.0, 2 * np.pi, m)
    n, e = r * np.cos(a), r * np.sin(a)
    _, across = road.along_across(n, e)
    keep = (
        (rng.uniform(0, 1, m) < field_.cover(n, e))
        & (np.abs(across) > road.half_width_m + 8.0)
        & (np.maximum(np.abs(n), np.abs(e)) > cfg.clearing_half_m)
    )
    n, e = n[keep], e[keep]
    up = terrain.height_up(n, e)
    slope = 1.0 / np.abs(terrain.normals_ned(n, e)[:, 2])  # 1/cos: no trees on cliffs or above the tree line
    idx = np.flatnonzero((slope < 1.5) & (up < 260.0))[: cfg.n_trees]
    n, e, up = n[idx], e[idx], up[idx]
    t = len(idx)
    height = rng.uniform(6.0, 18.0, t)
    width = height * rng.uniform(0.8, 1.2, t)
    yaw = rng.uniform(0, 2 * np.pi, t)
    kind = (rng.uniform(0, 1, t) < 0.3).astype(int)
    foliage = np.array([[0.10, 0.24, 0.10], [0.20, 0.34, 0.12]])
    tint = rng.uniform(0.75, 1.2, (t, 1)) * (1 + rng.uniform(-0.08, 0.08, (t, 3)))
    near = np.hypot(n, e) < cfg.tree_lod_m
    positions, colours, indices, base = [], [], [], 0
    for kk, lod in ((0, True), (1, True), (0, False), (1, False)):
        sel = np.flatnonzero((kind == kk) & (near == lod))
        if not len(sel):
            continue
        template, _ = _tree_templates(lod)[kk]
        verts, faces, albedo = weld(template)  # shared vertices: a third of the vertex work
        leaf = np.all(albedo == 1.0, axis=1)
        c, si = np.cos(yaw[sel])[:, None], np.sin(yaw[sel])[:, None]
        x, y = verts[:, 0] * width[sel, None], verts[:, 1] * width[sel, None]
        world = np.stack([
            n[sel, None] + c * x - si * y,
            e[sel, None] + si * x + c * y,
            -up[sel, None] + TREE_BASE_SINK_M - verts[:, 2] * height[sel, None],  # z up -> down; base sunk into slopes
        ], axis=-1)  # (T, V, 3)
        faces = faces[:, [0, 2, 1]]  # the z flip mirrors the geometry: keep faces counter-clockwise outward
        alb = np.where(leaf[None, :, None], foliage[kk][None, None] * tint[sel, None, :], albedo[None])
        rgb = light.shade(vertex_normals(world, faces), alb)
        rgb = light.haze(rgb, np.hypot(world[..., 0], world[..., 1]))
        positions.append(world.reshape(-1, 3))
        colours.append(rgb.reshape(-1, 3))
        offsets = base + np.arange(len(sel))[:, None, None] * len(verts)
        indices.append((faces[None] + offsets).reshape(-1, 3))
        base += len(sel) * len(verts)
    pos = np.concatenate(positions)
    rgba = np.concatenate([np.concatenate(colours), np.ones((len(pos), 1))], axis=1)
    mesh = (pos.astype(np.float32), rgba.astype(np.float32), np.concatenate(indices).astype(np.uint32))
    trees = Trees(np.stack([n, e], axis=1), -up, height, width * TREE_RADIUS_PER_WIDTH, kind == 0)
    return mesh, trees


def sky_dome(light: Lighting, radius: float = 5000.0, n_az: int = 32, n_el: int = 16) -> MeshArrays:
    """An inward-facing sphere about the camera, coloured horizon -> zenith, with a glow round the sun."""
    el = np.linspace(-np.pi / 2, np.pi / 2, n_el + 1)
    el = np.sign(el) * (np.abs(el) / (np.pi / 2)) ** 1.5 * (np.pi / 2)  # rings bunched at the horizon
    az = np.linspace(0, 2 * np.pi, n_az + 1)
    EL, AZ = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(EL) * np.cos(AZ), np.cos(EL) * np.sin(AZ), -np.sin(EL)], axis=-1)
    zen, hor = np.asarray(light.sky_zenith_rgb), np.asarray(light.sky_horizon_rgb)
    t = (np.clip(np.sin(EL), 0, 1) ** 0.5)[..., None]
    rgb = hor * (1 - t) + zen * t
    sun = np.clip(d @ np.asarray(light.sun_dir_ned), 0, 1)[..., None]
    rgb = np.clip(rgb + np.asarray(light.sun_rgb) * (0.35 * sun ** 24 + 0.12 * sun ** 4), 0, 1)
    pos = (d * radius).reshape(-1, 3)
    nc = n_az + 1
    i = np.arange(n_el)[:, None] * nc + np.arange(n_az)[None, :]
    quads = np.stack([i, i + 1, i + nc + 1, i + nc], axis=-1).reshape(-1, 4)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    fn = face_normals(pos[tris])
    outward = np.einsum("ij,ij->i", fn, pos[tris].mean(axis=1)) > 0
    tris[outward] = tris[outward][:, [0, 2, 1]]  # seen from inside
    colours = np.concatenate([rgb.reshape(-1, 3), np.ones((len(pos), 1))], axis=1)
    return pos.astype(np.float32), colours.astype(np.float32), tris.astype(np.uint32)


def car_soup(color: tuple[float, float, float]) -> Soup:
    """A ~4.4 m car in its own frame: x forward, y right, z down, wheels on z = 0."""
    glass = (0.10, 0.12, 0.15)
    dark = (0.05, 0.05, 0.05)
    parts = [box((0, 0, -0.65), (4.4, 1.8, 0.7), color), box((-0.3, 0, -1.25), (2.3, 1.6, 0.5), glass)]
    for x in (-1.4, 1.4):
        for y in (-0.8, 0.8):
            parts.append(box((x, y, -0.33), (0.65, 0.25, 0.65), dark))
    return Soup.concat(parts)


def _cars(cfg: SceneConfig, terrain: Terrain, rng: np.random.Generator) -> list[CarTrack]:
    palette = [(0.75, 0.1, 0.1), (0.85, 0.85, 0.85), (0.1, 0.2, 0.6), (0.1, 0.1, 0.1), (0.6, 0.6, 0.62), (0.85, 0.7, 0.1), (0.2, 0.45, 0.25)]
    hw = terrain.params.road.half_width_m
    cars = []
    for i in range(cfg.n_cars):
        forward = i % 2 == 0
        speed = rng.uniform(12.0, 30.0) * (1 if forward else -1)
        lane = hw / 2 if forward else -hw / 2
        colour = palette[int(rng.integers(len(palette)))]
        cars.append(CarTrack(float(rng.uniform(-cfg.road_length_m / 2, cfg.road_length_m / 2)), float(speed), float(lane), colour))
    return cars


def _scene_rng(config: SceneConfig) -> np.random.Generator:
    return np.random.default_rng([int(config.seed), 0x5CE9E])


def scene_terrain(config: SceneConfig) -> Terrain:
    """Just the ground of a scene (no meshes): ``scene_terrain(cfg).height_down(n, e)`` for physics.

    The terrain is the first thing drawn from the scene's random stream, so this matches
    ``build_scene(cfg).terrain`` exactly at a fraction of the cost."""
    return Terrain(sample_terrain(_scene_rng(config), extent_m=config.extent_m, flat_half_m=config.flat_half_m))


def build_scene(config: SceneConfig) -> Scene:
    """Draw every random choice of a scene from its seed, then build its static meshes."""
    rng = _scene_rng(config)
    params = sample_terrain(rng, extent_m=config.extent_m, flat_half_m=config.flat_half_m)
    terrain = Terrain(params)
    light = sample_lighting(rng)
    palette = PALETTES[int(rng.integers(len(PALETTES)))]
    forest = ForestField.sample(rng)
    along, across = _terrain_grid(config, terrain)
    station_up = terrain.road_height_up(along)
    meshes: dict[str, MeshArrays] = {"terrain": _terrain_mesh(config, terrain, light, rng, along, across, forest)}
    meshes["road"] = _road_mesh(terrain, light, rng, along, station_up)
    meshes["forest"], trees = _forest(config, terrain, light, rng, forest)
    meshes["sky"] = sky_dome(light)
    cars = _cars(config, terrain, rng)
    return Scene(config, terrain, light, trees, cars, palette, along, station_up, meshes)
