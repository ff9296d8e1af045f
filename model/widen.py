"""A wider network that starts as a trained one: every channel copied `factor` times.

The `cpu` preset underfits (docs/RESULTS.md, "The refinement head's size"), and training a wider
network from random weights costs the hours of stages 1-9 again. Widening keeps what was learned:
each residual, hidden and attention channel becomes `factor` copies of itself, and every weight is
set so the wider network computes the same logits (Net2Net's function-preserving widening):

- a layer reading copied channels divides its weights by `factor` (it sums `factor` copies);
- LayerNorm over copied channels is unchanged (each copy repeats the mean and the variance);
- attention's dot products grow `factor`-fold over copied channels while its scale falls only by
  sqrt(factor), so the query weights are divided by sqrt(factor);
- depthwise convolutions and per-head parameters are copied as they are.

Copies that start equal get equal gradients and stay equal, so `noise` (relative to each weight
tensor's spread) breaks the tie; with noise 0 the logits match the original's to rounding.
"""
from __future__ import annotations

import torch
from torch import nn

from model.network import (LayerGPSA, LeFF, NetworkConfig, RayPathAttention, Resample,
                           SymmetryAttentionBlock, VirtualPointNet, WindowAttention)


def widened_config(config: NetworkConfig, factor: int) -> NetworkConfig:
    if factor < 2:
        raise ValueError(f"factor must be 2 or more, not {factor}")
    for c in config.channels:
        if c % config.gpsa_heads:
            raise ValueError(f"{c} channels do not split into {config.gpsa_heads} attention heads")
    return config.model_copy(update={"channels": tuple(c * factor for c in config.channels),
                                     "name": f"{config.name}-x{factor}"})


def widen_network(network: VirtualPointNet, factor: int = 2, noise: float = 0.0,
                  seed: int = 0) -> VirtualPointNet:
    """A new network `factor` times as wide whose logits equal `network`'s (up to `noise`)."""
    wide = VirtualPointNet(widened_config(network.config, factor))
    generator = torch.Generator().manual_seed(seed)
    widener = _Widener(factor, noise, generator)
    with torch.no_grad():
        widener.linear(wide.embed, network.embed, out_index=_tile(network.embed.out_features, factor), in_index=None)
        if network.stem is not None:
            widener.resample(wide.stem, network.stem)
            widener.resample(wide.unstem, network.unstem)
            widener.fuse(wide.fuse_full, network.fuse_full)
        for wide_block, block in zip(wide.blocks, network.blocks):
            widener.block(wide_block, block)
        for wide_down, down in zip(wide.downs, network.downs):
            widener.resample(wide_down, down)
        for wide_up, up in zip(wide.ups, network.ups):
            widener.resample(wide_up, up)
        for wide_fuse, fuse in zip(wide.fuse, network.fuse):
            widener.fuse(wide_fuse, fuse)
        widener.linear(wide.head, network.head, out_index=None, in_index=_tile(network.head.in_features, factor))
    wide.train(network.training)
    return wide


def _tile(channels: int, factor: int) -> torch.Tensor:
    """Old channel of each new channel: the new vector is [x, x, ...]."""
    return torch.arange(channels * factor) % channels


def _per_head(parts: int, heads: int, head_dim: int, factor: int) -> torch.Tensor:
    """Old index of each new one in a (parts, heads, head_dim) layout whose head_dim is copied."""
    part = torch.arange(parts)[:, None, None]
    head = torch.arange(heads)[None, :, None]
    dim = torch.arange(head_dim * factor)[None, None, :] % head_dim
    return (part * heads * head_dim + head * head_dim + dim).reshape(-1)


class _Widener:
    def __init__(self, factor: int, noise: float, generator: torch.Generator):
        self.factor, self.noise, self.generator = factor, noise, generator

    def _set(self, target: torch.Tensor, value: torch.Tensor, jitter: bool = True) -> None:
        if jitter and self.noise > 0 and value.numel() > 1:
            spread = value.std().clamp_min(1e-8)
            value = value + self.noise * spread * torch.randn(value.shape, generator=self.generator)
        target.copy_(value)

    def linear(self, wide: nn.Linear, old: nn.Linear, out_index: torch.Tensor | None,
               in_index: torch.Tensor | None, out_scale: torch.Tensor | None = None) -> None:
        """`out_index`/`in_index`: the old row/column of each new one (None: not widened)."""
        weight = old.weight
        if out_index is not None:
            weight = weight[out_index]
        if in_index is not None:
            weight = weight[:, in_index] / self.factor
        if out_scale is not None:
            weight = weight * out_scale[:, None]
        self._set(wide.weight, weight)
        if old.bias is not None:
            bias = old.bias if out_index is None else old.bias[out_index]
            self._set(wide.bias, bias if out_scale is None else bias * out_scale, jitter=False)

    def norm(self, wide: nn.LayerNorm, old: nn.LayerNorm) -> None:
        index = _tile(old.normalized_shape[0], self.factor)
        wide.weight.copy_(old.weight[index])
        wide.bias.copy_(old.bias[index])

    def block(self, wide: SymmetryAttentionBlock, old: SymmetryAttentionBlock) -> None:
        self.norm(wide.norm_layers, old.norm_layers)
        self.gpsa(wide.gpsa, old.gpsa)
        if old.norm_spatial is not None:
            self.norm(wide.norm_spatial, old.norm_spatial)
            self.spatial(wide.spatial, old.spatial)
        self.norm(wide.norm_ff, old.norm_ff)
        self.leff(wide.leff, old.leff)

    def gpsa(self, wide: LayerGPSA, old: LayerGPSA) -> None:
        channels = old.proj.out_features
        residual = _tile(channels, self.factor)
        qk_index = _per_head(2, old.heads, old.head_dim, self.factor)
        query = torch.arange(len(qk_index)) < len(qk_index) // 2
        self.linear(wide.qk, old.qk, out_index=qk_index, in_index=residual,
                    out_scale=self._query_scale(query))
        heads_index = _per_head(1, old.heads, old.head_dim, self.factor)
        self.linear(wide.v, old.v, out_index=heads_index, in_index=residual)
        self.linear(wide.proj, old.proj, out_index=residual, in_index=heads_index)
        wide.pos.copy_(old.pos)
        wide.gate.copy_(old.gate)

    def spatial(self, wide: RayPathAttention | WindowAttention, old: RayPathAttention | WindowAttention) -> None:
        channels = old.proj.out_features
        residual = _tile(channels, self.factor)
        qkv_index = _per_head(3, 1, channels, self.factor)
        query = torch.arange(len(qkv_index)) < len(qkv_index) // 3
        self.linear(wide.qkv, old.qkv, out_index=qkv_index, in_index=residual, out_scale=self._query_scale(query))
        self.linear(wide.proj, old.proj, out_index=residual, in_index=residual)

    def _query_scale(self, is_query: torch.Tensor) -> torch.Tensor:
        # q . k over copied channels is factor x larger; the scale 1/sqrt(dim) takes only sqrt(factor).
        return torch.where(is_query, self.factor ** -0.5, 1.0)

    def leff(self, wide: LeFF, old: LeFF) -> None:
        residual = _tile(old.up.in_features, self.factor)
        hidden = _tile(old.up.out_features, self.factor)
        self.linear(wide.up, old.up, out_index=hidden, in_index=residual)
        # Depthwise: each new channel reads one copy of its own input channel, so nothing is divided.
        self._set(wide.depthwise.weight, old.depthwise.weight[hidden])
        wide.depthwise.bias.copy_(old.depthwise.bias[hidden])
        self.linear(wide.down, old.down, out_index=residual, in_index=hidden)

    def resample(self, wide: Resample, old: Resample) -> None:
        conv, wide_conv = old.conv, wide.conv
        out_index, in_index = _tile(conv.out_channels, self.factor), _tile(conv.in_channels, self.factor)
        if old.down:   # Conv2d weight (out, in, kh, kw)
            weight = conv.weight[out_index][:, in_index] / self.factor
        else:          # ConvTranspose2d weight (in, out, kh, kw)
            weight = conv.weight[in_index][:, out_index] / self.factor
        self._set(wide_conv.weight, weight)
        wide_conv.bias.copy_(conv.bias[out_index])

    def fuse(self, wide: nn.Linear, old: nn.Linear) -> None:
        """A linear layer over cat([x, skip]) of two copied vectors of `channels` each."""
        channels = old.out_features
        self.linear(wide, old, out_index=_tile(channels, self.factor), in_index=_per_head(2, 1, channels, self.factor))
