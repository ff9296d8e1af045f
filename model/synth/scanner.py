"""The simulated terrestrial laser scanner: its parameters, their randomization, and its pulse directions.

The scanner stands at the origin and sweeps the full 360 degrees of azimuth and an elevation band
(default -40..+60 degrees) on a regular angular grid with a small Gaussian jitter per pulse.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np


@dataclass(frozen=True)
class ScannerParams:
    """Everything that shapes a simulated scan (distances in metres, angles in degrees).

    step_deg: angular step in azimuth and elevation (real scanners 0.02-0.5).
    elevation_min_deg / elevation_max_deg: the vertical field of view.
    jitter_deg: standard deviation of the Gaussian angular jitter added to each pulse direction.
    range_noise_a / range_noise_b: range noise sigma = a + b * range (metres, metres per metre).
    min_range / max_range: returns outside [min_range, max_range] are not recorded.
    intensity_ref_range: intensity falls off as 1 / (1 + (range / ref)^2).
    intensity_noise: sigma of the multiplicative log-normal intensity noise.
    detection_threshold: returns weaker than this (before noise) are not detected.
    echo_separation: two returns of one pulse closer than this merge into one echo at their
        intensity-weighted mean range.
    max_echoes: at most this many echoes per pulse are kept (the first ones, by range).
    max_bounces: specular bounces followed per pulse (1 = single reflections only).
    min_path_energy: a ray carrying less than this share of the pulse energy is not followed.
    """

    step_deg: float = 0.3
    elevation_min_deg: float = -40.0
    elevation_max_deg: float = 60.0
    jitter_deg: float = 0.01
    range_noise_a: float = 0.002
    range_noise_b: float = 1e-4
    min_range: float = 0.5
    max_range: float = 120.0
    intensity_ref_range: float = 20.0
    intensity_noise: float = 0.08
    detection_threshold: float = 5e-4
    echo_separation: float = 0.8
    max_echoes: int = 4
    max_bounces: int = 3
    min_path_energy: float = 1e-3

    def __post_init__(self) -> None:
        if not 0.0 < self.step_deg <= 10.0:
            raise ValueError(f"step_deg must be in (0, 10], got {self.step_deg}")
        if not -90.0 <= self.elevation_min_deg < self.elevation_max_deg <= 90.0:
            raise ValueError("need -90 <= elevation_min_deg < elevation_max_deg <= 90")
        if not 0.0 <= self.min_range < self.max_range:
            raise ValueError("need 0 <= min_range < max_range")
        if self.max_echoes < 1 or self.max_bounces < 0:
            raise ValueError("need max_echoes >= 1 and max_bounces >= 0")
        if self.echo_separation < 0.0:
            raise ValueError("echo_separation must be >= 0")

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(rows, columns) of the pulse grid: elevations x azimuths (columns = round(360 / step))."""
        rows = int(np.floor((self.elevation_max_deg - self.elevation_min_deg) / self.step_deg)) + 1
        columns = int(round(360.0 / self.step_deg))
        return rows, columns

    @property
    def pulse_count(self) -> int:
        rows, columns = self.grid_shape
        return rows * columns

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ScannerRanges:
    """Ranges (uniform, low..high) that `randomize` draws a scan's parameters from.

    jitter_step_fraction is the jitter sigma as a share of the angular step. The other fields of
    ScannerParams (field of view, max range, max echoes, bounces) stay those of the base params.
    """

    step_deg: tuple[float, float] = (0.15, 0.5)
    jitter_step_fraction: tuple[float, float] = (0.0, 0.1)
    range_noise_a: tuple[float, float] = (0.001, 0.006)
    range_noise_b: tuple[float, float] = (0.5e-4, 3e-4)
    echo_separation: tuple[float, float] = (0.4, 1.6)
    intensity_noise: tuple[float, float] = (0.03, 0.15)
    detection_threshold: tuple[float, float] = (2e-4, 1e-3)   # drawn log-uniformly
    # The vertical field of view: None keeps the base params' (-40..+60, a Riegl VZ's). Drawn last,
    # so that scans of the same seed draw every other parameter as they did before it existed.
    elevation_min_deg: tuple[float, float] | None = None
    elevation_max_deg: tuple[float, float] | None = None

    def with_fixed_step(self, step_deg: float) -> "ScannerRanges":
        return replace(self, step_deg=(step_deg, step_deg))

    def with_wide_field_of_view(self) -> "ScannerRanges":
        """Fields of view from a Riegl VZ's to a phase-based scanner's: the lowest elevation
        -72..-40 degrees (Trimble X7 -72, Z+F 5016 -70, FARO Focus and Leica RTC360 -60, Leica
        P50 -55), the highest +60..+90 (most reach the zenith)."""
        return replace(self, elevation_min_deg=(-72.0, -40.0), elevation_max_deg=(60.0, 90.0))

    def with_fixed_field_of_view(self, low_deg: float, high_deg: float) -> "ScannerRanges":
        return replace(self, elevation_min_deg=(low_deg, low_deg), elevation_max_deg=(high_deg, high_deg))


def randomize(rng: np.random.Generator, base: ScannerParams | None = None,
              ranges: ScannerRanges | None = None) -> ScannerParams:
    """Draw a scan's scanner from `ranges`, keeping the other fields of `base`."""
    base = base or ScannerParams()
    ranges = ranges or ScannerRanges()
    step = float(rng.uniform(*ranges.step_deg))
    low, high = np.log(ranges.detection_threshold)
    params = replace(
        base,
        step_deg=step,
        jitter_deg=float(step * rng.uniform(*ranges.jitter_step_fraction)),
        range_noise_a=float(rng.uniform(*ranges.range_noise_a)),
        range_noise_b=float(rng.uniform(*ranges.range_noise_b)),
        echo_separation=float(rng.uniform(*ranges.echo_separation)),
        intensity_noise=float(rng.uniform(*ranges.intensity_noise)),
        detection_threshold=float(np.exp(rng.uniform(low, high))),
    )
    if ranges.elevation_min_deg is not None:
        params = replace(params, elevation_min_deg=float(rng.uniform(*ranges.elevation_min_deg)))
    if ranges.elevation_max_deg is not None:
        params = replace(params, elevation_max_deg=float(rng.uniform(*ranges.elevation_max_deg)))
    return params


def pulse_directions(params: ScannerParams, rng: np.random.Generator | None = None) -> np.ndarray:
    """Unit direction of every pulse, (rows * columns, 3) float64, row-major (elevation, azimuth).

    Azimuth 0 is +x, increasing toward +y, in 360 / columns steps (step_deg rounded so that the
    circle closes evenly); elevation 0 is horizontal, positive up (+z). With an rng
    and jitter_deg > 0 each direction is perturbed by Gaussian noise of jitter_deg in both angles.
    """
    rows, columns = params.grid_shape
    elevation = np.radians(params.elevation_min_deg + params.step_deg * np.arange(rows))
    azimuth = 2.0 * np.pi * np.arange(columns) / columns   # closes the circle evenly
    elevation, azimuth = np.meshgrid(elevation, azimuth, indexing="ij")
    elevation, azimuth = elevation.ravel(), azimuth.ravel()
    if rng is not None and params.jitter_deg > 0.0:
        sigma = np.radians(params.jitter_deg)
        azimuth = azimuth + rng.normal(0.0, sigma, azimuth.shape)
        elevation = elevation + rng.normal(0.0, sigma, elevation.shape)
    cos_el = np.cos(elevation)
    return np.stack([cos_el * np.cos(azimuth), cos_el * np.sin(azimuth), np.sin(elevation)], axis=1)
