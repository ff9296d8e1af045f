"""Ray-Path-Aware Attention: the sparse formulation against the dense reference, and its contract
(empty rows give zero, attention reads only a row's own keys)."""

from __future__ import annotations

import pytest
import torch

from model.path_attention import (
    PathCSR,
    dense_path_attention,
    keys_to_csr,
    sparse_path_attention,
)

# pytest resets warning filters per test, undoing the module's own filter for torch's CSR beta notice.
pytestmark = pytest.mark.filterwarnings("ignore:Sparse CSR tensor support is in beta state")


def random_keys(pixels: int, max_keys: int, generator: torch.Generator) -> torch.Tensor:
    """Padded keys with every kind of row: empty, a single key, full, repeated keys."""
    keys = torch.randint(0, pixels, (pixels, max_keys), generator=generator)
    lengths = torch.randint(0, max_keys + 1, (pixels,), generator=generator)
    lengths[:3] = torch.tensor([0, 1, max_keys])
    keys[torch.arange(max_keys) >= lengths[:, None]] = -1
    keys[3, :] = 0  # one row whose keys are all the same pixel
    # Padding interleaved with keys, not only trailing: keys_to_csr must not assume an order.
    return keys[:, torch.randperm(max_keys, generator=generator)]


def random_features(pixels: int, heads: int, dim: int, dtype: torch.dtype, generator: torch.Generator):
    return [torch.randn(pixels, heads, dim, dtype=dtype, generator=generator) for _ in range(3)]


def test_keys_to_csr_hand_example() -> None:
    keys = torch.tensor([[2, -1, 0], [-1, -1, -1], [1, 1, -1], [3, 0, 2]])
    csr = keys_to_csr(keys)
    assert csr.num_pixels == 4
    assert csr.crow.tolist() == [0, 2, 2, 3, 6]
    assert csr.col.tolist() == [0, 2, 1, 0, 2, 3]  # sorted within each row, the repeated 1 once
    assert csr.row.tolist() == [0, 0, 2, 3, 3, 3]
    assert all(t.dtype == torch.int64 for t in (csr.crow, csr.col, csr.row))

    transposed, perm = csr.transposed
    assert transposed.crow.tolist() == [0, 2, 3, 5, 6]  # key 0 is read by queries 0 and 3, ...
    assert transposed.col.tolist() == [0, 3, 2, 0, 3, 3]
    assert transposed.row.tolist() == [0, 0, 1, 2, 2, 3]
    assert torch.equal(csr.col[perm], transposed.row) and torch.equal(csr.row[perm], transposed.col)


def test_csr_built_directly_with_unsorted_rows() -> None:
    """model.prepare builds PathCSRs itself: keys need only be grouped by query, not sorted."""
    gen = torch.Generator().manual_seed(4)
    keys = random_keys(80, 7, gen)
    csr = keys_to_csr(keys)
    shuffle = torch.argsort(csr.row + torch.rand(csr.num_edges, generator=gen) * 0.5)  # within rows
    unsorted = PathCSR(csr.crow, csr.col[shuffle], csr.row[shuffle], csr.num_pixels)
    q, k, v = (t.requires_grad_() for t in random_features(80, 2, 3, torch.float64, gen))

    out = sparse_path_attention(q, k, v, unsorted)

    reference = dense_path_attention(q, k, v, keys)
    torch.testing.assert_close(out, reference, rtol=1e-12, atol=1e-12)
    grad_out = torch.randn_like(out)
    got = torch.autograd.grad(out, (q, k, v), grad_out)
    want = torch.autograd.grad(reference, (q, k, v), grad_out)
    torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(
    "keys",
    [torch.tensor([[0, 2]]), torch.tensor([[-2, 0], [0, 1]]), torch.zeros(2, 2), torch.zeros(4)],
    ids=["key-out-of-range", "below-padding", "float-keys", "not-2d"],
)
def test_keys_to_csr_rejects_invalid_keys(keys: torch.Tensor) -> None:
    with pytest.raises(ValueError):
        keys_to_csr(keys)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("seed", range(4))
def test_sparse_forward_equals_dense(seed: int, dtype: torch.dtype) -> None:
    gen = torch.Generator().manual_seed(seed)
    pixels, max_keys, heads, dim = (int(torch.randint(lo, hi, (), generator=gen)) for lo, hi in
                                    [(8, 300), (1, 40), (1, 6), (1, 17)])
    keys = random_keys(pixels, max_keys, gen)
    q, k, v = random_features(pixels, heads, dim, dtype, gen)

    sparse = sparse_path_attention(q, k, v, keys_to_csr(keys))

    tol = 1e-5 if dtype == torch.float32 else 1e-12
    torch.testing.assert_close(sparse, dense_path_attention(q, k, v, keys), rtol=tol, atol=tol)
    assert sparse.dtype == dtype and sparse.shape == q.shape and sparse.is_contiguous()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_large_logits_stay_finite_and_exact(dtype: torch.dtype) -> None:
    """Logits beyond exp's range, and rows whose logits lie far apart, need the per-row shift."""
    gen = torch.Generator().manual_seed(7)
    pixels, heads, dim = 60, 3, 4
    keys = random_keys(pixels, 8, gen)
    q, k, v = random_features(pixels, heads, dim, dtype, gen)
    q = q * torch.where(torch.arange(pixels) % 2 == 0, 400.0, -400.0).to(dtype)[:, None, None]

    sparse = sparse_path_attention(q, k, v, keys_to_csr(keys))

    assert torch.isfinite(sparse).all()
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    torch.testing.assert_close(sparse, dense_path_attention(q, k, v, keys), rtol=tol, atol=tol)


@pytest.mark.parametrize("scale", [1.0, 300.0], ids=["plain", "large-logits"])
def test_sparse_gradients_equal_dense(scale: float) -> None:
    gen = torch.Generator().manual_seed(3)
    pixels, heads, dim = 150, 4, 5
    keys = random_keys(pixels, 12, gen)
    q, k, v = random_features(pixels, heads, dim, torch.float64, gen)
    q = q * scale
    grad_out = torch.randn(pixels, heads, dim, dtype=torch.float64, generator=gen)

    def grads(attention, pattern) -> tuple[torch.Tensor, ...]:
        inputs = [t.clone().requires_grad_() for t in (q, k, v)]
        return torch.autograd.grad(attention(*inputs, pattern), inputs, grad_out)

    sparse = grads(sparse_path_attention, keys_to_csr(keys))
    dense = grads(dense_path_attention, keys)
    for got, want, name in zip(sparse, dense, "qkv"):
        torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-10, msg=f"d{name} differs")


def test_gradcheck_tiny() -> None:
    gen = torch.Generator().manual_seed(0)
    keys = torch.tensor([[1, 2, -1], [-1, -1, -1], [0, -1, -1], [0, 1, 3], [4, 2, -1]])
    csr = keys_to_csr(keys)
    q, k, v = (t.requires_grad_() for t in random_features(5, 2, 3, torch.float64, gen))
    assert torch.autograd.gradcheck(lambda q, k, v: sparse_path_attention(q, k, v, csr), (q, k, v))


def test_row_without_keys_is_zero_and_passes_no_gradient() -> None:
    gen = torch.Generator().manual_seed(1)
    pixels, heads, dim = 40, 3, 4
    keys = random_keys(pixels, 6, gen)
    empty = (keys < 0).all(dim=1)
    assert empty.any()
    q, k, v = (t.requires_grad_() for t in random_features(pixels, heads, dim, torch.float32, gen))

    out = sparse_path_attention(q, k, v, keys_to_csr(keys))
    assert torch.equal(out[empty], torch.zeros_like(out[empty]))

    # Nothing upstream of an empty row's output receives gradient through it ...
    grads = torch.autograd.grad(out[empty].sum(), (q, k, v), retain_graph=True)
    assert all(torch.equal(g, torch.zeros_like(g)) for g in grads)
    # ... and an empty row's own query gets none from the other rows either.
    (grad_q,) = torch.autograd.grad(out, q, torch.randn_like(out))
    assert torch.equal(grad_q[empty], torch.zeros_like(grad_q[empty]))


@pytest.mark.parametrize("which", ["k", "v"])
def test_attention_reads_only_the_row_keys(which: str) -> None:
    gen = torch.Generator().manual_seed(5)
    pixels, heads, dim = 50, 2, 4
    keys = torch.full((pixels, 4), -1)
    keys[10] = torch.tensor([3, 17, 29, -1])
    csr = keys_to_csr(keys)
    features = dict(zip("qkv", random_features(pixels, heads, dim, torch.float32, gen)))
    before = sparse_path_attention(**features, csr=csr)[10]

    def out_row_10_after_changing(pixel: int) -> torch.Tensor:
        changed = dict(features)
        changed[which] = features[which].clone()
        changed[which][pixel] = torch.randn(heads, dim, generator=gen)
        return sparse_path_attention(**changed, csr=csr)[10]

    for outside in (0, 10, 18, 49):  # 10 itself is not among its own keys
        assert torch.equal(out_row_10_after_changing(outside), before)
    for inside in (3, 17, 29):
        assert not torch.allclose(out_row_10_after_changing(inside), before)


def test_no_grad_gives_same_values_and_records_nothing() -> None:
    gen = torch.Generator().manual_seed(2)
    keys = random_keys(30, 5, gen)
    csr = keys_to_csr(keys)
    q, k, v = (t.requires_grad_() for t in random_features(30, 2, 3, torch.float32, gen))
    with torch.no_grad():
        inference = sparse_path_attention(q, k, v, csr)
    assert inference.grad_fn is None and not inference.requires_grad
    torch.testing.assert_close(inference, sparse_path_attention(q, k, v, csr), rtol=0, atol=0)


def test_rejects_mismatched_features() -> None:
    csr: PathCSR = keys_to_csr(torch.tensor([[1], [0]]))
    q = torch.randn(2, 2, 3)
    with pytest.raises(ValueError, match="P=2"):
        sparse_path_attention(q, q, torch.randn(2, 2, 4), csr)
    with pytest.raises(ValueError, match="P=2"):
        sparse_path_attention(torch.randn(3, 2, 3), torch.randn(3, 2, 3), torch.randn(3, 2, 3), csr)
    with pytest.raises(ValueError, match="dtype"):
        sparse_path_attention(q, q, q.double(), csr)
