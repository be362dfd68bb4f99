"""The intruder: an Iris-like quadcopter mesh in its body frame (x forward, y right, z down, metres).

Motor-to-motor diagonal 0.45 m, 0.22 m props: about 0.55 m across, like a 3DR Iris / F450.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightsim.render.geometry import Soup, box, prism

ARM_DIAGONAL_M = 0.45
PROP_RADIUS_M = 0.11


@dataclass(frozen=True)
class QuadPalette:
    body: tuple[float, float, float]
    arms: tuple[float, float, float]
    motors: tuple[float, float, float]
    props: tuple[float, float, float]
    gear: tuple[float, float, float]
    front: tuple[float, float, float]  # the coloured front arms most quads carry for orientation


PALETTES = (
    QuadPalette((0.10, 0.10, 0.11), (0.06, 0.06, 0.06), (0.35, 0.35, 0.37), (0.16, 0.16, 0.17), (0.05, 0.05, 0.05), (0.10, 0.25, 0.60)),
    QuadPalette((0.22, 0.22, 0.24), (0.08, 0.08, 0.09), (0.45, 0.45, 0.45), (0.20, 0.20, 0.22), (0.07, 0.07, 0.07), (0.70, 0.12, 0.10)),
    QuadPalette((0.06, 0.07, 0.10), (0.12, 0.12, 0.13), (0.30, 0.30, 0.32), (0.12, 0.12, 0.12), (0.10, 0.10, 0.10), (0.75, 0.75, 0.78)),
    QuadPalette((0.30, 0.31, 0.30), (0.10, 0.10, 0.10), (0.50, 0.50, 0.52), (0.24, 0.24, 0.25), (0.08, 0.08, 0.08), (0.85, 0.45, 0.08)),
)


def quad_soup(palette: QuadPalette = PALETTES[0]) -> Soup:
    """Body, canopy, four arms, motors, prop discs and two landing skids."""
    parts: list[Soup] = [
        box((0.0, 0.0, 0.0), (0.20, 0.12, 0.07), palette.body),
        box((0.01, 0.0, -0.05), (0.13, 0.09, 0.03), palette.body),  # canopy / GPS mast base
        box((0.105, 0.0, 0.0), (0.012, 0.05, 0.04), palette.front),  # nose marker
    ]
    half = ARM_DIAGONAL_M / 2.0
    for k, ang in enumerate(np.radians([45.0, 135.0, 225.0, 315.0])):
        d = np.array([np.cos(ang), np.sin(ang), 0.0])
        tip = d * half
        arm_colour = palette.front if d[0] > 0 else palette.arms
        parts.append(prism(tuple(d * 0.06), tuple(tip), 0.013, 6, arm_colour))
        motor_base = tip + np.array([0.0, 0.0, -0.01])
        parts.append(prism(tuple(motor_base), tuple(motor_base + [0.0, 0.0, -0.035]), 0.02, 8, palette.motors))
        hub = motor_base + np.array([0.0, 0.0, -0.04])
        # A spinning prop reads as a thin disc.
        parts.append(prism(tuple(hub), tuple(hub + [0.0, 0.0, -0.004]), PROP_RADIUS_M, 16, palette.props))
    for side in (-1.0, 1.0):
        y = 0.085 * side
        for x in (-0.06, 0.06):
            parts.append(prism((x, 0.045 * side, 0.03), (x, y, 0.15), 0.006, 4, palette.gear))
        parts.append(prism((-0.11, y, 0.15), (0.11, y, 0.15), 0.007, 4, palette.gear))
    return Soup.concat(parts)


def hull_points(soup: Soup) -> np.ndarray:
    """Unique vertices of the mesh (body frame): the points whose projection bounds the silhouette."""
    return np.unique(np.round(soup.vertices, 6), axis=0)


def mesh_edges(soup: Soup, points: np.ndarray) -> np.ndarray:
    """(E, 2) indices into ``points`` of the mesh's unique edges (for near-plane clipping)."""
    lookup = {tuple(p): i for i, p in enumerate(np.round(points, 6))}
    idx = np.array([[lookup[tuple(v)] for v in tri] for tri in np.round(soup.tris, 6)])
    edges = np.concatenate([idx[:, [0, 1]], idx[:, [1, 2]], idx[:, [2, 0]]])
    edges.sort(axis=1)
    return np.unique(edges, axis=0)
