"""The return's intensity as the model reads it: its rank among the scan's returns of about the
same range.

Scanners write intensity on scales of their own (8 or 16 bit integers, floats of 0..1, dB), some
compensate the fall-off with range and some do not. A ghost seen in glass comes back with the
small share of the pulse that the pane reflects, a room behind the pane with the share it lets
through, at about the same range: what tells them apart is which of the two is brighter among
returns from that far away. The rank within a range band keeps exactly that. It is the same for
every calibration that keeps the order of the values (any scale, offset, gamma, integer or float
encoding); a range compensation reorders returns only within a band's span of ranges (a mean
change of 0.03 for 1 + (r / 20 m)^2, tests/test_intensity.py).
"""
from __future__ import annotations

import numpy as np

# Range bands of a constant ratio: 1.25 puts a band's near and far returns within a fall-off of
# 1.56 (1 / r^2) of each other, and a 1M-point scan has thousands of returns in most bands.
BAND_RATIO = 1.25
MIN_BAND_RANGE_M = 0.5


def usable(intensity: np.ndarray | None) -> bool:
    """Whether a scan's intensity says anything: present, one value a point, not all equal
    (a format's empty field is written as zeros)."""
    if intensity is None or intensity.size == 0:
        return False
    values = np.asarray(intensity)
    if not np.issubdtype(values.dtype, np.floating):   # integers: no non-finite values, and no copy
        return bool(values.min() < values.max())
    finite = np.isfinite(values)
    if not finite.any():
        return False
    return float(np.min(values, where=finite, initial=np.inf)) < float(np.max(values, where=finite, initial=-np.inf))


def range_bands(points: np.ndarray) -> np.ndarray:
    """(N,) int16 band of each point's range from the sensor (points in the sensor's frame; a
    band of 1.25 x: 16 bits hold every range a float32 can)."""
    distance = np.maximum(np.linalg.norm(np.asarray(points, dtype=np.float32), axis=1), np.float32(MIN_BAND_RANGE_M))
    return np.floor(np.log(distance / np.float32(MIN_BAND_RANGE_M)) / np.float32(np.log(BAND_RATIO))).astype(np.int16)


def range_rank(points: np.ndarray, intensity: np.ndarray) -> np.ndarray:
    """(N,) float32 in [0, 1]: each point's intensity rank among the points of its range band
    (0 the dimmest, 1 the brightest, 0.5 alone in its band). Equal values share their mean rank,
    so a coarse integer scale adds no order of its own; non-finite values rank lowest. Values are
    compared as float32 (exact for every 16-bit integer scale), and the per-point arithmetic is
    float32: a 10M-point scan's ranks cost a few arrays of 40 MB, not of 80."""
    values = np.asarray(intensity, dtype=np.float32)
    if values.shape != (len(points),):
        raise ValueError(f"intensity has shape {values.shape}, expected ({len(points)},)")
    values = np.where(np.isfinite(values), values, np.float32(-np.inf))
    band = range_bands(points)
    # Sorted by (band, value): by value, then stably by band (a 16-bit band sorts by radix);
    # three times faster than np.lexsort. Ties' order does not matter: they share a mean rank.
    # The order as int32 where the scan allows: at 10M points each index array of int64 is 80 MB.
    order = np.argsort(values)
    order = order.astype(np.int32) if order.size < 2**31 else order
    order = order[np.argsort(band[order], kind="stable")]
    n = order.size
    if n == 0:
        return np.zeros(0, np.float32)
    sorted_band, sorted_value = band[order], values[order]
    del values, band
    # Groups of equal (band, value) and the bands themselves, as start positions in sorted order.
    new_band = np.ones(n, bool)
    new_band[1:] = sorted_band[1:] != sorted_band[:-1]
    new_group = new_band.copy()
    new_group[1:] |= sorted_value[1:] != sorted_value[:-1]
    del sorted_band, sorted_value
    group_start = np.flatnonzero(new_group)
    group_size = np.diff(np.append(group_start, n))
    band_start = np.flatnonzero(new_band)
    band_size = np.diff(np.append(band_start, n))
    band_of_group = np.searchsorted(band_start, group_start, side="right") - 1   # per group, not per point
    # Per group (fewer than points): its mean rank within its band, then spread to its points.
    span = (band_size - 1)[band_of_group]
    group_rank = np.where(span > 0, (group_start - band_start[band_of_group] + (group_size - 1) / 2.0)
                          / np.maximum(span, 1), 0.5).astype(np.float32)
    out = np.empty(n, np.float32)
    out[order] = np.repeat(group_rank, group_size)
    return out


def sorted_rank(prepared, intensity: np.ndarray | None) -> np.ndarray | None:
    """range_rank of a prepared map's kept points in its sorted order (what the intensity heads
    read), from the intensity of every input point; None where the intensity says nothing
    (`usable`)."""
    if not usable(intensity):
        return None
    intensity = np.asarray(intensity)
    layer_map = prepared.layer_map
    if intensity.shape != (layer_map.projection.kept.size,):
        raise ValueError(f"intensity has shape {intensity.shape}, expected ({layer_map.projection.kept.size},)")
    return range_rank(prepared.points, intensity[layer_map.order])
