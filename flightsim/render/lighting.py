"""Lighting and sky that vary between seeds: sun direction and colour, ambient light, haze, sky colours."""

from __future__ import annotations

import numpy as np

from flightsim.render.geometry import Lighting


def sample_lighting(rng: np.random.Generator) -> Lighting:
    """Clear (60 %), hazy (25 %) or overcast (15 %) weather, the sun anywhere 12-70 degrees up."""
    weather = rng.choice(["clear", "hazy", "overcast"], p=[0.6, 0.25, 0.15])
    elev = np.radians(rng.uniform(12.0, 70.0))
    azim = rng.uniform(0.0, 2.0 * np.pi)
    sun_dir = (float(np.cos(elev) * np.cos(azim)), float(np.cos(elev) * np.sin(azim)), float(-np.sin(elev)))
    low = float(np.clip(1.0 - (np.degrees(elev) - 12.0) / 30.0, 0.0, 1.0))  # 1 near the horizon
    warm = np.array([1.0, 0.96, 0.90]) * (1 - low) + np.array([1.0, 0.78, 0.55]) * low
    jitter = lambda scale: rng.uniform(-scale, scale, 3)  # noqa: E731
    if weather == "clear":
        sun = warm * rng.uniform(0.85, 1.05)
        ambient = np.array([0.80, 0.88, 1.0]) * rng.uniform(0.32, 0.45)
        zenith = np.array([0.22, 0.42, 0.82]) + jitter(0.06)
        horizon = np.array([0.74, 0.82, 0.92]) + jitter(0.04)
        visibility = rng.uniform(4000.0, 9000.0)
    elif weather == "hazy":
        sun = warm * rng.uniform(0.6, 0.8)
        ambient = np.array([0.85, 0.88, 0.95]) * rng.uniform(0.42, 0.55)
        zenith = np.array([0.45, 0.58, 0.78]) + jitter(0.05)
        horizon = np.array([0.78, 0.80, 0.83]) + jitter(0.03)
        visibility = rng.uniform(1500.0, 3000.0)
    else:
        sun = warm * rng.uniform(0.2, 0.35)
        ambient = np.array([0.92, 0.93, 0.95]) * rng.uniform(0.6, 0.75)
        zenith = np.array([0.58, 0.60, 0.64]) + jitter(0.04)
        horizon = np.array([0.70, 0.71, 0.73]) + jitter(0.03)
        visibility = rng.uniform(1200.0, 2500.0)
    horizon = horizon * (1 - 0.3 * low) + np.array([0.95, 0.75, 0.55]) * 0.3 * low  # warm dusk horizon
    c = lambda v: tuple(float(x) for x in np.clip(v, 0.0, 1.0))  # noqa: E731
    return Lighting(sun_dir, c(sun), c(ambient), c(zenith), c(horizon), float(visibility))
