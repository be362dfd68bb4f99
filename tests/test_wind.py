"""Wind field: steady direction convention, gust statistics, determinism, off by default."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightsim.wind import Wind, WindConfig


def test_off_by_default() -> None:
    wind = Wind(WindConfig(), np.random.default_rng(1))
    assert not WindConfig().enabled
    assert np.array_equal(wind.sample(12.3, (4.0, 5.0, -6.0)), np.zeros(3))


def test_steady_wind_blows_from_its_direction() -> None:
    # 10 m/s from the west (270 deg) moves the air east; an updraft is negative down.
    wind = Wind(WindConfig(speed_mps=10.0, direction_deg=270.0, vertical_mps=1.0), 0)
    assert np.allclose(wind.sample(0.0, (0.0, 0.0, 0.0)), (0.0, 10.0, -1.0), atol=1e-12)
    wind = Wind(WindConfig(speed_mps=4.0, direction_deg=0.0), 0)
    assert np.allclose(wind.sample(3.0, (1.0, 2.0, 3.0)), (-4.0, 0.0, 0.0), atol=1e-12)


def test_gusts_have_the_configured_rms_and_zero_mean() -> None:
    cfg = WindConfig(speed_mps=3.0, direction_deg=90.0, gust_amplitude_mps=1.5, gust_time_scale_s=1.0)
    samples = []
    for seed in range(6):
        wind = Wind(cfg, np.random.default_rng(seed))
        samples.append(np.array([wind.sample(t, (0.0, 0.0, 0.0)) for t in np.arange(0.0, 600.0, 0.25)]))
    gust = np.concatenate(samples) - cfg.steady_ned
    assert np.allclose(gust.mean(axis=0), 0.0, atol=0.3)
    rms = np.sqrt((gust**2).mean(axis=0))
    assert rms[0] == pytest.approx(1.5, rel=0.25)
    assert rms[1] == pytest.approx(1.5, rel=0.25)
    assert rms[2] == pytest.approx(0.75, rel=0.25)


def test_gusts_are_smooth_and_deterministic() -> None:
    cfg = WindConfig(gust_amplitude_mps=2.0, gust_time_scale_s=2.0)
    a = Wind(cfg, np.random.default_rng(7))
    b = Wind(cfg, np.random.default_rng(7))
    c = Wind(cfg, np.random.default_rng(8))
    times = np.arange(0.0, 20.0, 1.0 / 400.0)
    wa = np.array([a.sample(t, (1.0, 2.0, 0.0)) for t in times[::40]])
    wb = np.array([b.sample(t, (1.0, 2.0, 0.0)) for t in times[::40]])
    assert np.array_equal(wa, wb)
    assert not np.allclose(wa, np.array([c.sample(t, (1.0, 2.0, 0.0)) for t in times[::40]]))
    # Pure function of (time, position): sampling order does not matter.
    assert np.array_equal(a.sample(times[::40][50], (1.0, 2.0, 0.0)), wb[50])
    step = np.abs(np.diff(np.array([a.sample(t, (0.0, 0.0, 0.0)) for t in times[:800]]), axis=0)).max()
    assert step < 0.05  # no jumps between physics steps


def test_nearby_points_feel_similar_gusts() -> None:
    wind = Wind(WindConfig(gust_amplitude_mps=2.0, gust_time_scale_s=2.0), np.random.default_rng(3))
    times = np.arange(0.0, 300.0, 0.5)
    here = np.array([wind.sample(t, (0.0, 0.0, 0.0)) for t in times])
    near = np.array([wind.sample(t, (0.5, 0.0, 0.0)) for t in times])
    far = np.array([wind.sample(t, (300.0, 300.0, 0.0)) for t in times])
    corr_near = np.corrcoef(here[:, 0], near[:, 0])[0, 1]
    corr_far = np.corrcoef(here[:, 0], far[:, 0])[0, 1]
    assert corr_near > 0.9
    assert abs(corr_far) < corr_near - 0.3


@pytest.mark.parametrize(
    "kwargs",
    [{"speed_mps": -1.0}, {"speed_mps": math.nan}, {"gust_time_scale_s": 0.0}, {"gust_amplitude_mps": 50.0},
     {"direction_deg": math.inf}],
)
def test_bad_config_raises(kwargs) -> None:
    with pytest.raises(ValueError):
        WindConfig(**kwargs)


def test_bad_sample_raises() -> None:
    wind = Wind(WindConfig(gust_amplitude_mps=1.0), 0)
    with pytest.raises(ValueError):
        wind.sample(math.nan, (0.0, 0.0, 0.0))
