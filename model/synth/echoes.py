"""Echo formation: from raw returns to the echoes a multi-target scanner records.

In order, per pulse:
1. returns outside [min_range, max_range] or weaker than the detection threshold are not detected;
2. returns closer than `echo_separation` to the previous one merge (chained, as overlapping
   pulse shapes do) into one echo at the intensity-weighted mean range with the summed intensity;
   its label is the label carrying the larger share of that intensity (the share itself is kept:
   an echo between 0 and 1 mixes a real surface and a ghost the receiver could not separate);
3. at most `max_echoes` echoes are kept, the first ones by range (a discrete-return receiver);
4. range noise sigma = a + b * range and multiplicative log-normal intensity noise are added.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from model.synth.raytrace import Returns
from model.synth.scanner import ScannerParams


@dataclass(frozen=True)
class Echoes:
    """Recorded echoes sorted by (pulse, range): pulse index, range, intensity, label, echo number,
    and the share of the echo's energy that virtual returns brought (0 or 1 unless it merged both)."""

    pulse: np.ndarray
    range: np.ndarray
    intensity: np.ndarray
    label: np.ndarray
    echo: np.ndarray
    virtual_share: np.ndarray

    def __len__(self) -> int:
        return int(len(self.pulse))


def merge_close_returns(pulse: np.ndarray, distance: np.ndarray, intensity: np.ndarray,
                        label: np.ndarray, separation: float):
    """Merge returns of one pulse closer than `separation`; inputs sorted by (pulse, distance).

    Returns (pulse, distance, intensity, label, virtual_share) of the merged echoes, still sorted;
    virtual_share is the share of each echo's intensity that came from virtual returns.
    """
    if len(pulse) == 0:
        return pulse, distance, intensity, label, label.astype(np.float64)
    starts = np.ones(len(pulse), bool)
    starts[1:] = (pulse[1:] != pulse[:-1]) | (np.diff(distance) >= separation)
    first = np.flatnonzero(starts)
    weight = np.maximum(intensity, 1e-30)
    total = np.add.reduceat(weight, first)
    merged_distance = np.add.reduceat(weight * distance, first) / total
    virtual_weight = np.add.reduceat(weight * label, first)
    merged_label = (2.0 * virtual_weight > total).astype(np.uint8)
    return pulse[first], merged_distance, np.add.reduceat(intensity, first), merged_label, virtual_weight / total


def echo_numbers(pulse: np.ndarray) -> np.ndarray:
    """0-based number of each echo within its pulse, for `pulse` sorted."""
    if len(pulse) == 0:
        return np.zeros(0, np.int64)
    starts = np.ones(len(pulse), bool)
    starts[1:] = pulse[1:] != pulse[:-1]
    first_index = np.maximum.accumulate(np.where(starts, np.arange(len(pulse)), 0))
    return np.arange(len(pulse)) - first_index


def form_echoes(returns: Returns, params: ScannerParams, rng: np.random.Generator) -> Echoes:
    """Detection, merging, the echo cap and measurement noise (see the module docstring)."""
    detected = ((returns.range >= params.min_range) & (returns.range <= params.max_range)
                & (returns.intensity >= params.detection_threshold))
    pulse, distance = returns.pulse[detected], returns.range[detected]
    intensity, label = returns.intensity[detected], returns.label[detected]
    order = np.lexsort((distance, pulse))
    pulse, distance, intensity, label, share = merge_close_returns(
        pulse[order], distance[order], intensity[order], label[order], params.echo_separation)

    echo = echo_numbers(pulse)
    kept = echo < params.max_echoes
    pulse, distance, intensity, label, echo, share = (
        a[kept] for a in (pulse, distance, intensity, label, echo, share))

    sigma = params.range_noise_a + params.range_noise_b * distance
    distance = distance + rng.normal(0.0, 1.0, len(distance)) * sigma
    s = params.intensity_noise
    intensity = intensity * np.exp(rng.normal(0.0, 1.0, len(intensity)) * s - 0.5 * s * s)
    valid = distance > 0.0
    return Echoes(pulse[valid], distance[valid], intensity[valid], label[valid],
                  echo[valid].astype(np.uint8), share[valid].astype(np.float32))
