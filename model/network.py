"""The Virtual Point Removal Network: a U-Net of nine Symmetry Attention Blocks.

Tensors are (B, T, H, W, C): every pixel holds T layer tokens of C channels, T = L / layer_group
(the paper: one token per layer; the CPU preset merges groups of adjacent layers into one token,
which cuts the token count where almost every layer repeats its neighbour). A Symmetry Attention
Block mixes them three ways, each a pre-norm residual step:
- GPSA across the L layers of one pixel (ConViT's gated positional self-attention: content
  attention and a learned attention on the relative layer offset, mixed by a per-head gate);
- Ray-Path-Aware Attention across pixels: a token attends only to the same layer of its pixel's
  path keys (model.path_attention, a sparse formulation with its own backward);
- LeFF (Uformer): linear up, depthwise 3 x 3 convolution over the image, GELU, linear down.
The ERP wraps around in azimuth, so every spatial convolution pads the width circularly.

`stem_stride` 2 (the CPU preset) runs the nine blocks from half resolution: a strided convolution
embeds the map, a transposed one brings the last block back to full resolution, where it is fused
with the full-resolution embedding so each cell's own features reach the head.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

# NetworkConfig lives in its own torch-free module; imported from here too, as it always was.
from model.network_config import AttentionKind, NetworkConfig  # noqa: F401
from model.path_attention import PathCSR, sparse_path_attention


def _circular_conv(conv: nn.Conv2d, x: torch.Tensor, pad: int) -> torch.Tensor:
    """`conv` (its own padding 0) over images (N, H, W, C) padded circularly in width (azimuth)
    and with zeros in height; returns (N, H', W', C').

    The tokens are channels-last, so the images stay so: the width is wrapped by one concatenation
    in that layout, the conv pads the height itself, and a channels-last input gives a channels-last
    output, which is (N, H', W', C') again without a copy. Padding an (N, C, H, W) view with F.pad
    and permuting back took four full copies per conv, a sixth of the wide network's inference."""
    if pad:
        x = torch.cat([x[:, :, -pad:], x, x[:, :, :pad]], dim=2)
    y = F.conv2d(x.permute(0, 3, 1, 2), conv.weight, conv.bias, conv.stride, (pad, 0), conv.dilation, conv.groups)
    return y.permute(0, 2, 3, 1)


class LeFF(nn.Module):
    """Uformer's locally-enhanced feed-forward, shared over layers (each layer an image)."""

    def __init__(self, channels: int, expansion: int):
        super().__init__()
        hidden = channels * expansion
        self.up = nn.Linear(channels, hidden)
        self.depthwise = nn.Conv2d(hidden, hidden, 3, groups=hidden)
        self.down = nn.Linear(hidden, channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, L, H, W, C) channels-last tokens
        b, l, h, w, c = x.shape
        y = F.gelu(_circular_conv(self.depthwise, self.up(x).reshape(b * l, h, w, -1), 1))
        return self.down(y.reshape(b, l, h, w, -1))


class LayerGPSA(nn.Module):
    """ConViT's gated positional self-attention over the L layer tokens of each pixel.

    Positional scores are v_h . (delta, delta^2) for the layer offset delta; initialised local
    (attending to neighbouring layers), the gate sigmoid(lambda_h) lets each head move to content.
    """

    def __init__(self, channels: int, heads: int, num_tokens: int):
        super().__init__()
        self.heads = heads
        self.head_dim = max(channels // heads, 1)
        self.qk = nn.Linear(channels, 2 * heads * self.head_dim, bias=False)
        self.v = nn.Linear(channels, heads * self.head_dim, bias=False)
        self.proj = nn.Linear(heads * self.head_dim, channels)
        offsets = torch.arange(num_tokens, dtype=torch.float32)
        delta = offsets[None, :] - offsets[:, None]
        self.register_buffer("rel", torch.stack([delta, delta ** 2], dim=-1), persistent=False)
        self.pos = nn.Parameter(torch.tensor([[0.0, -1.0]] * heads))
        self.gate = nn.Parameter(torch.ones(heads))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, L, H, W, C)
        b, l, h, w, c = x.shape
        tokens = x.permute(0, 2, 3, 1, 4).reshape(b * h * w, l, c)
        q, k = self.qk(tokens).reshape(-1, l, 2, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        v = self.v(tokens).reshape(-1, l, self.heads, self.head_dim).transpose(1, 2)
        content = torch.softmax(q @ k.transpose(-1, -2) * self.head_dim ** -0.5, dim=-1)
        positional = torch.softmax(torch.einsum("ijr,hr->hij", self.rel[:l, :l], self.pos), dim=-1)
        g = torch.sigmoid(self.gate)[None, :, None, None]
        attn = (1.0 - g) * content + g * positional[None]
        out = (attn @ v).transpose(1, 2).reshape(-1, l, self.heads * self.head_dim)
        return self.proj(out).reshape(b, h, w, l, c).permute(0, 3, 1, 2, 4)


class RayPathAttention(nn.Module):
    """Each token attends to the same layer at its pixel's path keys; heads are the L layers."""

    def __init__(self, channels: int):
        super().__init__()
        self.qkv = nn.Linear(channels, 3 * channels, bias=False)
        self.proj = nn.Linear(channels, channels)

    def forward(self, x: torch.Tensor, csr: PathCSR) -> torch.Tensor:  # (B, L, H, W, C)
        b, l, h, w, c = x.shape
        qkv = self.qkv(x).permute(0, 2, 3, 1, 4).reshape(b * h * w, l, 3, c)
        out = sparse_path_attention(qkv[:, :, 0], qkv[:, :, 1], qkv[:, :, 2], csr)
        return self.proj(out.reshape(b, h, w, l, c).permute(0, 3, 1, 2, 4))


class WindowAttention(nn.Module):
    """Ablation: self-attention inside horizontal (and optionally vertical) windows, or global."""

    def __init__(self, channels: int, window: int, kind: AttentionKind):
        super().__init__()
        self.window, self.kind = window, kind
        self.qkv = nn.Linear(channels, 3 * channels, bias=False)
        self.proj = nn.Linear(channels, channels)

    def _attend(self, x: torch.Tensor) -> torch.Tensor:  # (N, T, C)
        q, k, v = self.qkv(x).chunk(3, dim=-1)
        return F.scaled_dot_product_attention(q, k, v)

    # "global" attends over the whole grid only where it is small enough (the paper's ViT row runs
    # at low resolution); finer levels fall back to horizontal + vertical windows.
    GLOBAL_MAX_PIXELS = 4096

    def forward(self, x: torch.Tensor, csr: PathCSR | None = None) -> torch.Tensor:
        b, l, h, w, c = x.shape
        if self.kind == "global" and h * w <= self.GLOBAL_MAX_PIXELS:
            return self.proj(self._attend(x.reshape(b * l, h * w, c)).reshape(b, l, h, w, c))
        win = min(self.window, w)
        rows = x.reshape(b * l * h, w // win, win, c).reshape(-1, win, c)
        out = self._attend(rows).reshape(b, l, h, w, c)
        if self.kind in ("hv_window", "global"):
            win_v = min(self.window, h)
            cols = x.permute(0, 1, 3, 2, 4).reshape(-1, win_v, c)
            out = out + self._attend(cols).reshape(b, l, w, h, c).permute(0, 1, 3, 2, 4)
        return self.proj(out)


class SymmetryAttentionBlock(nn.Module):
    def __init__(self, channels: int, config: NetworkConfig):
        super().__init__()
        self.norm_layers = nn.LayerNorm(channels)
        self.gpsa = LayerGPSA(channels, config.gpsa_heads, config.tokens)
        self.norm_spatial = nn.LayerNorm(channels) if config.attention != "none" else None
        if config.attention == "ray_path":
            self.spatial = RayPathAttention(channels)
        elif config.attention != "none":
            self.spatial = WindowAttention(channels, config.window, config.attention)
        self.norm_ff = nn.LayerNorm(channels)
        self.leff = LeFF(channels, config.leff_expansion)

    def forward(self, x: torch.Tensor, csr: PathCSR | None) -> torch.Tensor:
        x = x + self.gpsa(self.norm_layers(x))
        if self.norm_spatial is not None:
            x = x + self.spatial(self.norm_spatial(x), csr)
        return x + self.leff(self.norm_ff(x))


class Resample(nn.Module):
    """Strided conv down (x 1/2) or transposed conv up (x 2), per layer image."""

    def __init__(self, c_in: int, c_out: int, down: bool):
        super().__init__()
        self.down = down
        self.conv = (nn.Conv2d(c_in, c_out, 4, stride=2) if down
                     else nn.ConvTranspose2d(c_in, c_out, 2, stride=2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, L, H, W, C)
        b, l, h, w, c = x.shape
        y = x.reshape(b * l, h, w, c)
        y = _circular_conv(self.conv, y, 1) if self.down else self.conv(y.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)
        return y.reshape(b, l, y.shape[1], y.shape[2], -1)


class VirtualPointNet(nn.Module):
    """Map features (B, L, F, H, W) and path keys per block level -> logits (B, L, H, W)."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        ch, depth = config.channels, config.depth
        if len(ch) != 2 * depth + 1:
            raise ValueError("channels must list an odd number of blocks: down, bottleneck, up")
        group_features = config.in_features * config.layer_group
        self.embed = nn.Linear(group_features, ch[0])
        self.stem = Resample(ch[0], ch[0], down=True) if config.stem_stride == 2 else None
        self.blocks = nn.ModuleList(SymmetryAttentionBlock(c, config) for c in ch)
        self.downs = nn.ModuleList(Resample(ch[i], ch[i + 1], down=True) for i in range(depth))
        self.ups = nn.ModuleList(Resample(ch[depth + i], ch[depth + i + 1], down=False) for i in range(depth))
        self.fuse = nn.ModuleList(nn.Linear(2 * ch[depth + i + 1], ch[depth + i + 1]) for i in range(depth))
        if self.stem is not None:
            self.unstem = Resample(ch[-1], ch[-1], down=False)
            self.fuse_full = nn.Linear(2 * ch[-1], ch[-1])
        self.head = nn.Linear(ch[-1], config.layer_group)

    def forward(self, features: torch.Tensor, paths: list[PathCSR | None],
                return_features: bool = False):
        """Logits (B, L, H, W); with `return_features` also the last tokens (B, T, H, W, C), which
        the per-point refinement head reads. `paths[i]` holds the keys of block level i."""
        cfg, depth = self.config, self.config.depth
        if len(paths) < depth + 1:
            raise ValueError(f"need path keys for {depth + 1} levels, got {len(paths)}")
        b, num_layers, f, h, w = features.shape
        tokens = features.reshape(b, cfg.tokens, cfg.layer_group, f, h, w).permute(0, 1, 4, 5, 2, 3)
        full = self.embed(tokens.reshape(b, cfg.tokens, h, w, cfg.layer_group * f))
        x = self.stem(full) if self.stem is not None else full
        skips = []
        for level in range(depth):
            x = self.blocks[level](x, paths[level])
            skips.append(x)
            x = self.downs[level](x)
        x = self.blocks[depth](x, paths[depth])
        for i in range(depth):
            level = depth - 1 - i
            x = self.ups[i](x)
            x = self.fuse[i](torch.cat([x, skips[level]], dim=-1))
            x = self.blocks[depth + 1 + i](x, paths[level])
        if self.stem is not None:
            x = self.fuse_full(torch.cat([self.unstem(x), full], dim=-1))
        logits = self.head(x)  # (B, T, H, W, group)
        logits = logits.permute(0, 1, 4, 2, 3).reshape(b, num_layers, h, w)
        return (logits, x) if return_features else logits
