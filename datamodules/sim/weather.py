"""Weather and lighting presets, numbered as LMDrive's ``weather_id`` (CARLA preset names).

Ids 12, 13 and 20 are LMDrive's validation weathers, so a weather-held-out split of the
embedded data mirrors LMDrive's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from datamodules.sim.errors import SimError


@dataclass(frozen=True)
class Weather:
    """One lighting preset. Colours are linear RGB in [0, 1]; fog is exp² density per metre."""

    weather_id: int
    name: str
    sun_altitude_deg: float
    sun_azimuth_deg: float
    sun_color: tuple[float, float, float]
    ambient: tuple[float, float, float]
    zenith: tuple[float, float, float]
    horizon: tuple[float, float, float]
    fog_density: float
    wetness: float
    cloudiness: float
    precipitation: float
    night: bool = False

    @property
    def sun_direction(self) -> tuple[float, float, float]:
        """Unit vector towards the sun (x east, y north, z up)."""
        alt = math.radians(max(self.sun_altitude_deg, 2.0))
        az = math.radians(self.sun_azimuth_deg)
        return (math.cos(alt) * math.sin(az), math.cos(alt) * math.cos(az), math.sin(alt))

    def as_carla_dict(self) -> dict[str, float]:
        """The ``weather`` dict of LMDrive's measurements (CARLA WeatherParameters keys)."""
        return {
            "cloudiness": self.cloudiness,
            "precipitation": self.precipitation,
            "precipitation_deposits": round(self.wetness * 50.0, 2),
            "wind_intensity": 10.0,
            "sun_azimuth_angle": self.sun_azimuth_deg,
            "sun_altitude_angle": self.sun_altitude_deg,
            "fog_density": round(self.fog_density * 1e4, 3),
            "fog_distance": round(1.0 / max(self.fog_density, 1e-6) ** 0.5, 2),
            "wetness": round(self.wetness * 100.0, 2),
            "fog_falloff": 1.0,
        }


WEATHERS: tuple[Weather, ...] = (
    Weather(
        0,
        "ClearNoon",
        70,
        150,
        (1.0, 0.97, 0.9),
        (0.42, 0.46, 0.52),
        (0.25, 0.45, 0.8),
        (0.7, 0.8, 0.92),
        1.2e-5,
        0.0,
        10,
        0,
    ),
    Weather(
        1,
        "ClearSunset",
        8,
        250,
        (1.0, 0.6, 0.35),
        (0.32, 0.28, 0.32),
        (0.22, 0.3, 0.55),
        (0.95, 0.6, 0.4),
        1.6e-5,
        0.0,
        15,
        0,
    ),
    Weather(
        2,
        "CloudyNoon",
        60,
        120,
        (0.55, 0.55, 0.55),
        (0.55, 0.56, 0.58),
        (0.55, 0.58, 0.62),
        (0.78, 0.79, 0.8),
        2e-5,
        0.0,
        80,
        0,
    ),
    Weather(
        4,
        "WetNoon",
        55,
        200,
        (0.85, 0.83, 0.78),
        (0.42, 0.44, 0.48),
        (0.35, 0.45, 0.62),
        (0.7, 0.74, 0.8),
        1.5e-5,
        0.8,
        30,
        0,
    ),
    Weather(
        10,
        "HardRainNoon",
        45,
        90,
        (0.3, 0.3, 0.32),
        (0.4, 0.41, 0.44),
        (0.36, 0.38, 0.42),
        (0.55, 0.56, 0.58),
        1.6e-4,
        1.0,
        95,
        90,
    ),
    Weather(
        12,
        "SoftRainNoon",
        50,
        300,
        (0.5, 0.5, 0.5),
        (0.46, 0.47, 0.5),
        (0.45, 0.48, 0.54),
        (0.68, 0.7, 0.72),
        4e-5,
        0.6,
        70,
        30,
    ),
    Weather(
        13,
        "SoftRainSunset",
        10,
        260,
        (0.75, 0.45, 0.3),
        (0.3, 0.27, 0.3),
        (0.28, 0.28, 0.38),
        (0.7, 0.5, 0.42),
        5e-5,
        0.6,
        65,
        30,
    ),
    Weather(
        14,
        "ClearNight",
        -90,
        0,
        (0.05, 0.06, 0.1),
        (0.06, 0.07, 0.1),
        (0.01, 0.015, 0.04),
        (0.05, 0.06, 0.1),
        1.5e-5,
        0.0,
        5,
        0,
        True,
    ),
    Weather(
        20,
        "HardRainNight",
        -90,
        0,
        (0.03, 0.03, 0.05),
        (0.05, 0.05, 0.07),
        (0.02, 0.02, 0.03),
        (0.06, 0.06, 0.08),
        1.2e-4,
        1.0,
        95,
        90,
        True,
    ),
)

WEATHER_BY_ID = {w.weather_id: w for w in WEATHERS}


def get_weather(weather_id: int) -> Weather:
    try:
        return WEATHER_BY_ID[int(weather_id)]
    except (KeyError, ValueError):
        known = ", ".join(f"{w.weather_id} ({w.name})" for w in WEATHERS)
        raise SimError(f"unknown weather id {weather_id!r}", f"choose one of: {known}") from None
