"""Ray-Path-Aware Attention (paper Sec. 3.3): each query pixel attends only to the pixels on its
projected reflection path ("path keys"), per head.

The key sets are tiny (tens of keys) compared with the image (10^5 pixels), and most pixels have no
path at all, so the attention matrix is a sparse pattern. `sparse_path_attention` works on that
pattern only: sampled dot products on the E edges (SDDMM), a softmax per row, and a sparse x dense
product, with a hand-written backward. `dense_path_attention` is the straightforward reference that
gathers every padded key into a (P, K, Hh, d) tensor; it is kept for tests and benchmarks.

Layout and kernels were chosen by measurement on a 2-core CPU (docs/perf_attention.md): heads are
processed one at a time in a (Hh, P, d) copy, because torch's CPU sparse kernels (MKL SpMM,
sampled_addmm) are fastest on 2-D CSR matrices with contiguous dense operands, and one head's
working set stays in cache while its SDDMM, softmax and SpMM run back to back.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import cached_property

import torch

__all__ = ["PathCSR", "keys_to_csr", "sparse_path_attention", "dense_path_attention"]

# torch tags every CSR tensor as beta; the two kernels used here (MKL SpMM, sampled_addmm) are pinned
# by tests/test_path_attention.py, so the notice would only be noise in the CLI's output.
warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta state")

# |score| below which exp(score) needs no shift: half the exponent range (float32: exp(+-44), i.e.
# 1e19 / 8e-20), so the other half is left for summing a row and for the products with V and dO.
_SAFE_EXP_BOUND = {
    dtype: 0.5 * math.log(torch.finfo(dtype).max) for dtype in (torch.float32, torch.float64)
}


@dataclass(frozen=True, eq=False)  # eq=False: tensors do not compare as booleans; identity is what matters
class PathCSR:
    """Compressed rows of the path key sets, built once per U-Net level and reused by every block.

    Edge e connects query pixel `row[e]` to key pixel `col[e]`; the edges of query p are
    `crow[p]:crow[p + 1]`. That grouping is all the kernels need: keys_to_csr also sorts each row's
    keys and drops repeats, but a PathCSR built directly (model.prepare.batch_csr) may do neither.
    """

    crow: torch.Tensor  # (P+1,) int64 row offsets into col/row
    col: torch.Tensor  # (E,) int64 key pixel of each edge
    row: torch.Tensor  # (E,) int64 query pixel of each edge (crow expanded, for per-edge gathers)
    num_pixels: int

    @property
    def num_edges(self) -> int:
        return self.col.numel()

    @cached_property
    def transposed(self) -> tuple[PathCSR, torch.Tensor]:
        """The pattern transposed (rows = key pixels) and the edge permutation that maps it.

        Edge i of the transposed pattern is edge perm[i] of this one. The backward pass needs it for
        dK = dS^T Q and dV = A^T dO; it is cached because every block of a level shares the pattern,
        and torch would otherwise convert a transposed CSR through a slow general path.
        """
        perm = torch.argsort(self.col, stable=True)  # stable: queries stay sorted within a key's row
        counts = torch.bincount(self.col, minlength=self.num_pixels)
        return PathCSR(_offsets(counts), self.row[perm], self.col[perm], self.num_pixels), perm

    @cached_property
    def kernel_indices(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(crow, col) in the index type torch's CPU sparse kernels use without conversion.

        MKL takes 32-bit indices: given int64 ones, torch converts both arrays on every product,
        i.e. several times per head and block, so the conversion is done once here.
        """
        fits_int32 = self.num_edges < 2**31 and self.num_pixels < 2**31
        dtype = torch.int32 if fits_int32 else torch.int64
        return self.crow.to(dtype), self.col.to(dtype)


def keys_to_csr(keys: torch.Tensor) -> PathCSR:
    """Compress padded key sets `keys` (P, K), padding -1, into a PathCSR over the P pixels."""
    keys = _canonical_keys(keys)
    valid = keys >= 0
    row, slot = valid.nonzero(as_tuple=True)  # row-major: edges come grouped by query, keys ascending
    return PathCSR(_offsets(valid.sum(dim=1)), keys[row, slot], row, keys.shape[0])


def sparse_path_attention(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, csr: PathCSR
) -> torch.Tensor:
    """Per-head softmax attention of every pixel over its path keys; q, k, v and the result are (P, Hh, d).

    Rows without keys give exactly zero. Supports autograd (its own sparse backward); when no grad is
    needed nothing is saved.
    """
    _check_features(q, k, v, csr.num_pixels)
    if torch.is_grad_enabled() and (q.requires_grad or k.requires_grad or v.requires_grad):
        return _SparsePathAttention.apply(q, k, v, csr)
    return _sparse_forward(q, k, v, csr)[0]


def dense_path_attention(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, keys: torch.Tensor
) -> torch.Tensor:
    """Reference: gather the padded keys into (P, K, Hh, d) and apply a masked softmax over K."""
    _check_features(q, k, v, keys.shape[0])
    keys = _canonical_keys(keys)
    valid = keys >= 0
    gather = keys.clamp_min(0)  # padding reads pixel 0; the mask removes it
    scores = torch.einsum("phd,pkhd->pkh", q, k[gather]) * q.shape[-1] ** -0.5
    # finfo.min rather than -inf: a row with no keys then softmaxes to finite values (masked to zero
    # below) instead of NaN, which would also poison its gradients.
    scores = scores.masked_fill(~valid[..., None], torch.finfo(scores.dtype).min)
    weights = torch.softmax(scores, dim=1) * valid[..., None]
    return torch.einsum("pkh,pkhd->phd", weights, v[gather])


class _SparsePathAttention(torch.autograd.Function):
    @staticmethod
    def forward(ctx, q, k, v, csr):  # type: ignore[override]
        out, saved = _sparse_forward(q, k, v, csr, keep_for_backward=True)
        ctx.csr = csr
        ctx.save_for_backward(*saved)
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable  # the sparse kernels below are not differentiable
    def backward(ctx, grad_out):  # type: ignore[override]
        dq, dk, dv = _sparse_backward(grad_out, ctx.csr, *ctx.saved_tensors)
        return dq, dk, dv, None


def _sparse_forward(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, csr: PathCSR, keep_for_backward: bool = False
) -> tuple[torch.Tensor, tuple[torch.Tensor, ...]]:
    """Returns the output (P, Hh, d) and, if asked, what _sparse_backward needs."""
    pixels, heads, dim = q.shape
    scale = dim**-0.5
    qh, kh = _swap_pixels_and_heads(q), _swap_pixels_and_heads(k)
    # A ones column appended to V makes the SpMM also return each row's softmax denominator, so no
    # separate segment sum (a scatter over all edges) is needed.
    vh1 = torch.empty(heads, pixels, dim + 1, dtype=v.dtype)
    vh1[..., :dim].copy_(v.permute(1, 0, 2))
    vh1[..., dim] = 1.0
    # Inference keeps one head's scores at a time; training keeps all heads' for the backward.
    exp_scores = torch.empty(heads if keep_for_backward else 1, csr.num_edges, dtype=q.dtype)
    out1 = torch.empty(heads, pixels, dim + 1, dtype=q.dtype)
    sddmm = _SDDMM(csr, q.dtype)
    for h in range(heads):
        scores = exp_scores[h if keep_for_backward else 0]
        sddmm(qh[h], kh[h], alpha=scale, out=scores)
        _shift_by_row_max_if_needed(scores, csr)
        scores.exp_()
        _spmm(csr, scores, vh1[h], out=out1[h])
    # Rows without keys have a zero numerator and denominator; clamping makes them exactly 0.
    inv_denominator = out1[..., dim].clamp_min(torch.finfo(q.dtype).tiny).reciprocal_()
    out = torch.empty_like(q)  # written through a permuted view, so the result is contiguous (P, Hh, d)
    torch.mul(out1[..., :dim], inv_denominator[..., None], out=out.permute(1, 0, 2))
    saved = (qh, kh, vh1, exp_scores, inv_denominator, out) if keep_for_backward else ()
    return out, saved


def _sparse_backward(
    grad_out: torch.Tensor,
    csr: PathCSR,
    qh: torch.Tensor,
    kh: torch.Tensor,
    vh1: torch.Tensor,
    exp_scores: torch.Tensor,
    inv_denominator: torch.Tensor,
    out: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Gradients from the tensors the forward saved (head-major, scores already exponentiated).

    With A = exp_scores * inv_denominator[row] and dO' = dO * inv_denominator (per query row):
      dV = A^T dO = exp_scores^T dO'
      dS = A * (dA - rowsum(A * dA)) with dA_e = dO[row].V[col] and rowsum(A * dA) = dO.O, so
      dS = exp_scores * ([dO', -dO'.O] . [V, 1]): one SDDMM against the ones-augmented V of the
      forward, with no per-edge gather of the row term.
      dQ = scale * dS K,  dK = scale * dS^T Q   (the SDDMM's alpha applies the scale once)
    """
    heads, pixels, dim1 = vh1.shape
    dim = dim1 - 1
    transposed, perm = csr.transposed
    g1 = torch.empty(heads, pixels, dim1, dtype=grad_out.dtype)
    torch.mul(grad_out.permute(1, 0, 2), inv_denominator[..., None], out=g1[..., :dim])
    row_term = torch.einsum("phd,phd->ph", grad_out, out)  # pixel-major: no transposed copies
    torch.mul(row_term.t(), inv_denominator, out=g1[..., dim]).neg_()
    # Per-edge buffers reused by every head: dS in row order, dS and exp_scores in transposed order.
    grad_scores, grad_scores_t, exp_scores_t = (exp_scores.new_empty(csr.num_edges) for _ in range(3))
    dqh, dkh, dvh = (torch.empty_like(kh) for _ in range(3))
    sddmm = _SDDMM(csr, grad_out.dtype)
    for h in range(heads):
        sddmm(g1[h], vh1[h], alpha=dim**-0.5, out=grad_scores)
        grad_scores.mul_(exp_scores[h])
        # index_select: about 3x faster than x[perm] for a 1-D gather on CPU.
        torch.index_select(grad_scores, 0, perm, out=grad_scores_t)
        torch.index_select(exp_scores[h], 0, perm, out=exp_scores_t)
        _spmm(csr, grad_scores, kh[h], out=dqh[h])
        _spmm(transposed, grad_scores_t, qh[h], out=dkh[h])
        _spmm(transposed, exp_scores_t, g1[h, :, :dim], out=dvh[h])
    return _swap_pixels_and_heads(dqh), _swap_pixels_and_heads(dkh), _swap_pixels_and_heads(dvh)


class _SDDMM:
    """out[e] = alpha * a[row[e]] . b[col[e]] for every edge of `csr`, written in place.

    sampled_addmm computes beta * input + alpha * (a @ b^T) on the pattern of `input`; even with
    beta=0 a NaN or inf in the input would leak into the result (0 * inf), so the input is a zero
    pattern shared by all heads and the result goes straight into the caller's buffer.
    """

    def __init__(self, csr: PathCSR, dtype: torch.dtype) -> None:
        self.csr = csr
        self.zero = _csr_matrix(csr, torch.zeros(csr.num_edges, dtype=dtype))

    def __call__(self, a: torch.Tensor, b: torch.Tensor, alpha: float, out: torch.Tensor) -> None:
        torch.sparse.sampled_addmm(self.zero, a, b.mT, beta=0.0, alpha=alpha, out=_csr_matrix(self.csr, out))


def _spmm(csr: PathCSR, values: torch.Tensor, dense: torch.Tensor, out: torch.Tensor) -> None:
    """out = CSR(values) @ dense, with rows without edges set to zero."""
    torch.addmm(out, _csr_matrix(csr, values), dense, beta=0.0, out=out)


def _csr_matrix(csr: PathCSR, values: torch.Tensor) -> torch.Tensor:
    n = csr.num_pixels
    crow, col = csr.kernel_indices
    return torch.sparse_csr_tensor(crow, col, values, (n, n), check_invariants=False)


def _shift_by_row_max_if_needed(scores: torch.Tensor, csr: PathCSR) -> None:
    """Make exp(scores) safe: subtract each row's max unless no score can over- or underflow exp.

    Softmax is invariant to a per-row shift and, without one, exact to rounding as long as every
    |score| stays far from log(finfo.max). Typical attention logits are a few units, so the segment
    max (a scatter plus a gather over all edges) is only paid for when it matters.
    """
    if scores.numel() == 0:
        return
    low, high = torch.aminmax(scores)  # one pass, no temporary |scores|
    if max(-low.item(), high.item()) <= _SAFE_EXP_BOUND[scores.dtype]:
        return
    row_max = scores.new_full((csr.num_pixels,), -math.inf)
    row_max.scatter_reduce_(0, csr.row, scores, reduce="amax")
    scores.sub_(row_max.index_select(0, csr.row))


def _swap_pixels_and_heads(x: torch.Tensor) -> torch.Tensor:
    """(P, Hh, d) <-> (Hh, P, d) as a contiguous copy.

    Head-major makes each head a dense row-major (P, d) matrix, the operand MKL wants.
    """
    out = torch.empty(x.shape[1], x.shape[0], x.shape[2], dtype=x.dtype)
    out.copy_(x.permute(1, 0, 2))
    return out


def _canonical_keys(keys: torch.Tensor) -> torch.Tensor:
    """Validate padded keys and return them sorted per row with repeats turned into padding.

    A key set is a set: a pixel that two path samples hit is attended once, in both the sparse and
    the dense version, so the two always agree.
    """
    if keys.dim() != 2 or keys.dtype.is_floating_point or keys.dtype == torch.bool:
        raise ValueError(f"keys must be an integer tensor (P, K), got {keys.dtype} {tuple(keys.shape)}")
    keys = keys.to(torch.int64).sort(dim=1).values
    if keys.numel() and (keys[:, 0].min() < -1 or keys[:, -1].max() >= keys.shape[0]):
        raise ValueError(f"keys must be -1 (padding) or pixel indices in [0, {keys.shape[0]})")
    repeat = torch.zeros_like(keys, dtype=torch.bool)
    repeat[:, 1:] = keys[:, 1:] == keys[:, :-1]
    return keys.masked_fill(repeat, -1)


def _check_features(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, num_pixels: int) -> None:
    if not (q.shape == k.shape == v.shape and q.dim() == 3 and q.shape[0] == num_pixels):
        raise ValueError(
            f"q, k, v must all be (P={num_pixels}, heads, d); got {tuple(q.shape)}, {tuple(k.shape)}, {tuple(v.shape)}"
        )
    if not (q.dtype == k.dtype == v.dtype and q.dtype in _SAFE_EXP_BOUND):
        raise ValueError(f"q, k, v must share dtype float32 or float64; got {q.dtype}, {k.dtype}, {v.dtype}")
    if q.device.type != "cpu":
        raise ValueError(f"path attention runs on CPU; got tensors on {q.device}")


def _offsets(counts: torch.Tensor) -> torch.Tensor:
    """Row offsets (n+1,) from per-row counts (n,)."""
    crow = torch.zeros(counts.numel() + 1, dtype=torch.int64)
    torch.cumsum(counts, dim=0, out=crow[1:])
    return crow
