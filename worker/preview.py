"""The preview picture: the scan in ERP (nearest return per pixel, grey by range), before and
after cleaning, with the removed (virtual) points in red."""
from __future__ import annotations

import io

import numpy as np
from PIL import Image

from model.projection import project

VIRTUAL_RGB = (230, 30, 30)


def preview_png(points: np.ndarray, labels: np.ndarray, height: int = 256, width: int = 1024) -> bytes:
    """A PNG of two ERP panels, `height` x `width` each: every point with the virtual ones red, then
    only the points that stay. `points` are in the sensor frame."""
    projection = project(points, height, width)
    kept = np.flatnonzero(projection.kept)
    rows, cols, ranges = projection.v[kept], projection.u[kept], projection.ranges[kept]
    virtual = labels[kept].astype(bool)
    scale = float(np.percentile(ranges, 98)) if ranges.size else 1.0
    grey = (40 + 200 * (1.0 - np.clip(ranges / max(scale, 1e-6), 0.0, 1.0))).astype(np.uint8)
    colours = np.repeat(grey[:, None], 3, axis=1)
    # Painted far to near, so each pixel ends with its nearest point's colour.
    order = np.argsort(-ranges.astype(np.float32))

    def panel(show: np.ndarray, paint: np.ndarray) -> np.ndarray:
        image = np.zeros((height, width, 3), dtype=np.uint8)
        filled = np.zeros((height, width), dtype=bool)
        chosen = order[show[order]]
        image[rows[chosen], cols[chosen]] = paint[chosen]
        filled[rows[chosen], cols[chosen]] = True
        # A scanner coarser than the picture leaves empty columns between its rays (stripes):
        # an empty pixel takes its left neighbour's colour, once.
        gaps = ~filled & np.roll(filled, 1, axis=1)
        image[gaps] = np.roll(image, 1, axis=1)[gaps]
        return image

    marked = colours.copy()
    marked[virtual] = VIRTUAL_RGB
    before = panel(np.ones_like(virtual), marked)
    after = panel(~virtual, colours)
    gap = np.full((4, width, 3), 255, dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(np.concatenate([before, gap, after])).save(buffer, format="PNG", compress_level=3)
    return buffer.getvalue()
