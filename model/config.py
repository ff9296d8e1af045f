"""The pipeline's settings apart from the network: map size, layers, normals, paths, unprojection."""
from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from model.ray_paths import PathConfig


class RegionGate(BaseModel):
    """Which flagged points make a ghost region (model/ghost_regions.py): regions of at least
    `min_size`, and smaller ones within `near_steps` of such a region or, with None, anywhere in a
    scan that has one."""
    model_config = ConfigDict(frozen=True)

    min_size: float = Field(gt=0.0)
    # "points": returns in the region; "deg2": the solid angle it covers (returns x step squared),
    # the same for one ghost whether the scanner sampled it at 0.15 or at 0.5 degrees.
    unit: Literal["points", "deg2"] = "deg2"
    near_steps: float | None = Field(None, gt=0.0)
    # With a margin, the size test is made on the region's core, the points at threshold + margin
    # (model.ghost_regions.core_level), and a region of the points at the threshold goes whole
    # when it holds core points the test lets go; a region with no such core stays. None: the
    # test is made on the points at the threshold, and those it lets go are what goes.
    core_margin: float | None = Field(None, gt=0.0, lt=1.0)

    def describe(self) -> str:
        unit = "points" if self.unit == "points" else "square degrees"
        near = "anywhere in a scan with one" if self.near_steps is None else f"within {self.near_steps:g} steps of one"
        text = f"regions of {self.min_size:g} {unit} or more, smaller ones {near}"
        if self.core_margin is not None:
            text = (f"{text}, counted on the points {self.core_margin:g} above the threshold; a region "
                    "at the threshold goes with the core points it holds")
        return text


class PipelineConfig(BaseModel):
    height: int = Field(256, description="ERP rows (elevation)")
    width: int = Field(512, description="ERP columns (azimuth)")
    num_layers: int = Field(32, description="L reference distances d_i = spacing * i")
    layer_spacing: float = Field(5.0, description="metres between reference distances (uniform scheme)")
    # The paper spaces d_i uniformly (5 ... 160 m). Ghosts behind indoor glass lie a few metres
    # behind real surfaces, where 5 m layers sample one return of many: geometric spacing from
    # `first_layer_distance` to the same farthest distance raises what perfect cell labels reach
    # from 0.90 to 0.95 F1 at 128 x 256 (docs/RESULTS.md, "Layer spacing").
    layer_scheme: Literal["uniform", "geometric"] = Field("uniform", description="how d_i are spaced")
    first_layer_distance: float = Field(2.0, gt=0.0, description="d_1 of the geometric scheme, metres")
    projection: Literal["layerwise", "interval"] = "layerwise"
    normals: Literal["pca", "gradient"] = "pca"
    paths: PathConfig = PathConfig()
    unprojection: Literal["eq5", "nearest_sampled", "refined", "voted"] = "nearest_sampled"
    threshold: float = Field(0.5, ge=0.0, le=1.0)
    # Test-time flip: the network also judges the horizontally flipped map (the map of the cloud
    # mirrored in y, as training flips half its samples), and its cell probabilities and last
    # tokens are the mean of the two. The network is not mirror-symmetric, so the two judgements
    # differ where it is unsure; costs one more network pass (docs/RESULTS.md, "Flip averaging").
    flip_average: bool = Field(False, description="average the network over the map and its mirror image")
    # Robustness ablations of the paper's Table 2b only; both 0 in every shipped model.
    normal_noise_deg: float = Field(0.0, ge=0.0, description="tilt every normal by U[0, this] degrees")
    normal_outliers: float = Field(0.0, ge=0.0, le=1.0, description="share of normals tilted 30-50 degrees")
    # The elevations of the scans the network was trained on (model/elevation_band.py): points
    # outside are kept unjudged, out of the map. None (model files from before it was recorded):
    # the whole sphere.
    elevation_band_deg: tuple[float, float] | None = Field(
        None, description="lowest and highest elevation judged, degrees; None: all")
    # A point at or above the threshold is removed only as part of a ghost region
    # (model/ghost_regions.py; docs/RESULTS.md, "The region gate"). None: every such point goes
    # (model files from before it, and the ablations).
    region_gate: RegionGate | None = Field(None, description="what makes a ghost region; None: no gate")

    @property
    def farthest_layer_distance(self) -> float:
        """d_L, the same in both schemes: layer_spacing x num_layers (160 m by default)."""
        return self.layer_spacing * self.num_layers

    @property
    def ref_dists(self):
        import numpy as np

        if self.layer_scheme == "geometric" and self.num_layers > 1:
            return np.geomspace(self.first_layer_distance, self.farthest_layer_distance, self.num_layers)
        return self.layer_spacing * np.arange(1, self.num_layers + 1, dtype=np.float64)

    def check_grid(self, depth: int) -> None:
        """The U-Net halves the grid `depth` times: H and W must divide by 2**depth."""
        step = 2 ** depth
        if self.height % step or self.width % step:
            raise ValueError(f"ERP size {self.height} x {self.width} must be divisible by {step}")

    @model_validator(mode="after")
    def _positive(self):
        if self.height < 2 or self.width < 2 or self.num_layers < 1:
            raise ValueError("height, width and num_layers must be positive")
        band = self.elevation_band_deg
        if band is not None and not -90.0 <= band[0] < band[1] <= 90.0:
            raise ValueError(f"elevation_band_deg must satisfy -90 <= low < high <= 90, got {band}")
        if self.layer_scheme == "geometric" and self.first_layer_distance >= self.farthest_layer_distance:
            raise ValueError("first_layer_distance must be nearer than the farthest layer "
                             "(layer_spacing x num_layers)")
        return self
