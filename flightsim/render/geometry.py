"""Triangle soups with per-face colours: the building blocks of every mesh in the scene.

A soup is (T, 3, 3) float vertex positions plus (T, 3) float RGB albedo per face. Faces are oriented
counter-clockwise seen from outside (outward normals), which back-face culling and lighting rely on.
Lighting is baked into vertex colours on the CPU (Lambert sun + ambient, optional distance haze), so
the GL side can draw with pyrender's FLAT shader: no per-pixel lighting on a CPU rasteriser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Soup:
    tris: np.ndarray  # (T, 3, 3) positions
    albedo: np.ndarray  # (T, 3) RGB in 0..1

    @staticmethod
    def empty() -> "Soup":
        return Soup(np.zeros((0, 3, 3)), np.zeros((0, 3)))

    @staticmethod
    def concat(parts: list["Soup"]) -> "Soup":
        parts = [p for p in parts if len(p.tris)]
        if not parts:
            return Soup.empty()
        return Soup(np.concatenate([p.tris for p in parts]), np.concatenate([p.albedo for p in parts]))

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Soup":
        return Soup(self.tris @ R.T + t, self.albedo.copy())

    @property
    def vertices(self) -> np.ndarray:
        return self.tris.reshape(-1, 3)


def face_normals(tris: np.ndarray) -> np.ndarray:
    n = np.cross(tris[..., 1, :] - tris[..., 0, :], tris[..., 2, :] - tris[..., 0, :])
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    return n / np.maximum(length, 1e-12)


def orient_outward(tris: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Flip faces whose normal points towards ``centre`` (valid for convex pieces)."""
    n = face_normals(tris)
    inward = np.einsum("...j,...j->...", n, tris.mean(axis=-2) - centre) < 0
    out = tris.copy()
    out[inward] = out[inward][:, [0, 2, 1]]
    return out


def _coloured(tris: np.ndarray, color: tuple[float, float, float]) -> Soup:
    return Soup(tris, np.tile(np.asarray(color, dtype=float), (len(tris), 1)))


def box(centre: tuple[float, float, float], size: tuple[float, float, float], color: tuple[float, float, float]) -> Soup:
    c = np.asarray(centre, dtype=float)
    h = np.asarray(size, dtype=float) / 2.0
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float) * h + c
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([[corners[a], corners[b], corners[cc]] for q in quads for a, b, cc in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
    return _coloured(orient_outward(tris, c), color)


def prism(p0: tuple[float, float, float], p1: tuple[float, float, float], radius: float, sides: int,
          color: tuple[float, float, float], radius1: float | None = None, caps: bool = True) -> Soup:
    """A cylinder (or a cone/frustum when radius1 differs) between p0 and p1; caps=False leaves the ends open."""
    a, b = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    axis = b - a
    axis_n = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis_n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis_n, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis_n, u)
    r1 = radius if radius1 is None else radius1
    ang = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
    bottom, top = a + radius * ring, b + r1 * ring
    tris = []
    for i in range(sides):
        j = (i + 1) % sides
        if radius > 0 and caps:
            tris.append([a, bottom[j], bottom[i]])
        if r1 > 0:
            if caps:
                tris.append([b, top[i], top[j]])
            tris.append([bottom[i], bottom[j], top[j]])
            if radius > 0:
                tris.append([bottom[i], top[j], top[i]])
        else:
            tris.append([bottom[i], bottom[j], b])
    tris = np.array(tris)
    return _coloured(orient_outward(tris, (a + b) / 2.0), color)


def icosahedron(centre: tuple[float, float, float], radii: tuple[float, float, float], color: tuple[float, float, float]) -> Soup:
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
    v /= np.linalg.norm(v[0])
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    c = np.asarray(centre, dtype=float)
    pts = v * np.asarray(radii, dtype=float) + c
    return _coloured(orient_outward(pts[np.array(f)], c), color)


@dataclass(frozen=True)
class Lighting:
    """One scene's light: a sun (unit vector towards it, NED), its colour and the ambient sky light."""

    sun_dir_ned: tuple[float, float, float]
    sun_rgb: tuple[float, float, float]
    ambient_rgb: tuple[float, float, float]
    sky_zenith_rgb: tuple[float, float, float]
    sky_horizon_rgb: tuple[float, float, float]
    visibility_m: float  # distance at which haze covers ~63 % of a colour

    def shade(self, normals: np.ndarray, albedo: np.ndarray, sun_dir: np.ndarray | None = None) -> np.ndarray:
        """Lambert + ambient (hemispherical: up-facing surfaces see more sky)."""
        s = np.asarray(self.sun_dir_ned if sun_dir is None else sun_dir, dtype=float)
        lambert = np.clip(normals @ s, 0.0, None)[..., None]
        sky = (0.75 + 0.25 * np.clip(-normals[..., 2], -1.0, 1.0))[..., None]  # NED: up is -z
        light = np.asarray(self.ambient_rgb) * sky + np.asarray(self.sun_rgb) * lambert
        return np.clip(albedo * light, 0.0, 1.0)

    def haze(self, rgb: np.ndarray, distance_m: np.ndarray) -> np.ndarray:
        """Aerial perspective: blend towards the horizon colour with distance (baked from the home point)."""
        k = (1.0 - np.exp(-np.asarray(distance_m, dtype=float) / self.visibility_m))[..., None]
        return rgb * (1.0 - k) + np.asarray(self.sky_horizon_rgb) * k


def bake_soup(soup: Soup, lighting: Lighting, *, haze: bool = False, sun_dir: np.ndarray | None = None,
              haze_origin: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Soup -> (positions (N,3) float32, colours (N,4) float32, indices (T,3) uint32) for a pyrender Primitive."""
    n = face_normals(soup.tris)
    rgb = lighting.shade(n, soup.albedo, sun_dir)
    if haze:
        centre = soup.tris.mean(axis=1)
        origin = np.zeros(3) if haze_origin is None else haze_origin
        rgb = lighting.haze(rgb, np.linalg.norm(centre[:, :2] - origin[:2], axis=1))
    colours = np.concatenate([np.repeat(rgb, 3, axis=0), np.ones((len(rgb) * 3, 1))], axis=1)
    positions = soup.tris.reshape(-1, 3)
    indices = np.arange(len(positions), dtype=np.uint32).reshape(-1, 3)
    return positions.astype(np.float32), colours.astype(np.float32), indices


def weld(soup: Soup) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Share coincident vertices: (V, 3) positions, (F, 3) indices, (V, 3) albedo (smooth shading).

    Fewer vertices matter on a CPU rasteriser, where vertex processing is a large part of a frame."""
    flat = soup.tris.reshape(-1, 3)
    uniq, inverse = np.unique(np.round(flat, 6), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    albedo = np.zeros((len(uniq), 3))
    albedo[faces.reshape(-1)] = np.repeat(soup.albedo, 3, axis=0)
    return uniq, faces, albedo


def vertex_normals(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals for (V, 3) or a batch (T, V, 3) of meshes sharing faces (F, 3)."""
    batch = verts[None] if verts.ndim == 2 else verts
    tri = batch[:, faces]  # (T, F, 3, 3)
    fn = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])  # (T, F, 3)
    incidence = np.zeros((len(faces), batch.shape[1]))  # (F, V): which faces touch which vertex
    for k in range(3):
        incidence[np.arange(len(faces)), faces[:, k]] = 1.0
    vn = np.einsum("fv,tfc->tvc", incidence, fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=-1, keepdims=True), 1e-12)
    return vn[0] if verts.ndim == 2 else vn
