"""The network's configuration, apart from the network so that reading it needs no torch: `vpr
clean` reads a model file's settings and projects the scan while torch is still being imported
(model/bundle_loader.py)."""
from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

AttentionKind = Literal["ray_path", "none", "h_window", "hv_window", "global"]


class NetworkConfig(BaseModel):
    """One configuration object for the network; `preset()` gives the paper's and the CPU one."""

    name: str = "cpu"
    in_features: int = 8
    num_layers: int = Field(32, description="L: the layers of the map")
    channels: tuple[int, ...] = Field((8, 16, 24, 32, 48, 32, 24, 16, 8),
                                      description="per-layer channels of the nine blocks")
    gpsa_heads: int = 1
    leff_expansion: int = 2
    attention: AttentionKind = Field("ray_path", description="spatial attention (ablations use the others)")
    window: int = Field(8, description="window size for the h_window / hv_window ablations")
    layer_group: int = Field(1, ge=1, description="adjacent layers merged into one token")
    stem_stride: Literal[1, 2] = Field(1, description="2: the blocks start at half resolution")

    @property
    def depth(self) -> int:
        """Number of downsamplings: nine blocks are four down, a bottleneck, four up."""
        return len(self.channels) // 2

    @property
    def tokens(self) -> int:
        if self.num_layers % self.layer_group:
            raise ValueError("num_layers must be divisible by layer_group")
        return self.num_layers // self.layer_group

    @property
    def path_levels(self) -> list[int]:
        """The grid levels (0 = full resolution) the blocks run at, finest first."""
        first = 0 if self.stem_stride == 1 else 1
        return list(range(first, first + self.depth + 1))

    @classmethod
    def preset(cls, name: str, **overrides) -> "NetworkConfig":
        presets = {
            "paper": dict(name="paper", channels=(32, 64, 128, 256, 512, 256, 128, 64, 32), gpsa_heads=2),
            "cpu": dict(name="cpu", layer_group=4, stem_stride=2, channels=(16, 24, 32, 48, 64, 48, 32, 24, 16)),
        }
        if name not in presets:
            raise ValueError(f"unknown network preset {name!r}; choose one of {sorted(presets)}")
        return cls(**{**presets[name], **overrides})
