"""A mission's wind, drawn for one episode, as the world's ``WindConfig``."""

from __future__ import annotations

import numpy as np

from flightsim.wind import WindConfig
from missions.schema import WindSpec


def draw_wind(spec: WindSpec, rng: np.random.Generator) -> WindConfig:
    """Fixed values as given, ranges drawn uniformly (in field order, so a seed gives one wind)."""
    return WindConfig(
        speed_mps=spec.speed_mps.draw(rng),
        direction_deg=spec.from_deg.draw(rng) % 360.0,
        vertical_mps=spec.vertical_mps,
        gust_amplitude_mps=spec.gust_mps.draw(rng),
        gust_time_scale_s=spec.gust_time_scale_s,
    )
