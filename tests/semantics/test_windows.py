import array_api_compat.torch as xpt
import numpy as np
import pytest
import torch

from stlopt.semantics.windows import sliding_max, sliding_min


def naive(x, w, n, op, fill):
    out = np.full((*x.shape[:-1], n), fill)
    for i in range(n):
        seg = x[..., i : i + w]
        if seg.shape[-1]:
            out[..., i] = op(seg, axis=-1)
    return out


@pytest.mark.parametrize("w", [1, 2, 3, 7, 50, 200, 1025, 3000])
@pytest.mark.parametrize("n", [1, 5, 49, 100, 7000])
def test_sliding_matches_naive(w, n):
    rng = np.random.default_rng(w * 1000 + n)
    for m in {0, 1, n, n + w - 1, n + w + 3}:
        x = rng.normal(size=(2, m))
        np.testing.assert_array_equal(sliding_max(np, x, w, n), naive(x, w, n, np.max, -np.inf))
        np.testing.assert_array_equal(sliding_min(np, x, w, n), naive(x, w, n, np.min, np.inf))


def test_torch_matches_numpy_and_has_gradients():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(3, 40))
    xt = torch.tensor(x, requires_grad=True)
    out = sliding_max(xpt, xt, 6, 40)
    np.testing.assert_array_equal(out.detach().numpy(), sliding_max(np, x, 6, 40))
    out[..., :35].sum().backward()
    # each finite window passes gradient 1 to exactly its maximiser
    assert xt.grad.sum().item() == pytest.approx(3 * 35)
