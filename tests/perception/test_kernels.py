"""The inference kernels: numpy (small calls) and torch (batches) give the same answers."""

import numpy as np
import pytest

from perception.kernels import KNN_CANDIDATE_BLOCK, SMALL_BATCH, FoldedMLP, NeighbourIndex, RBFExpansion

BATCH = SMALL_BATCH + 500  # takes the torch path


def _layers(rng, dims=(45, 64, 32, 16)):
    return [(rng.normal(0, 1 / np.sqrt(a), (a, b)).astype(np.float32), rng.normal(0, 0.1, b).astype(np.float32))
            for a, b in zip(dims[:-1], dims[1:])]


def _reference_mlp(layers, X, slope):
    h = X.astype(np.float64)
    for i, (W, b) in enumerate(layers):
        h = h @ W + b
        if i < len(layers) - 1:
            h = np.where(h > 0, h, slope * h)
    return h / np.linalg.norm(h, axis=1, keepdims=True)


def test_folded_mlp_batch_and_small_paths_agree_with_the_float64_forward():
    rng = np.random.default_rng(0)
    layers = _layers(rng)
    X = rng.normal(size=(BATCH, 45)).astype(np.float32)
    mlp = FoldedMLP(layers, slope=0.01)
    batch = mlp(X)
    small = np.concatenate([mlp(X[i:i + 100]) for i in range(0, BATCH, 100)])
    ref = _reference_mlp(layers, X, 0.01)
    np.testing.assert_allclose(batch, ref, atol=2e-5)
    np.testing.assert_allclose(small, ref, atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(batch, axis=1), 1.0, rtol=1e-5)


def _brute_force_sets(refs, X, k):
    d = ((X[:, None, :].astype(np.float64) - refs[None, :, :]) ** 2).sum(axis=2)
    return [set(row) for row in np.argsort(d, axis=1)[:, :k]]


@pytest.mark.parametrize("n_refs", [5, 3 * KNN_CANDIDATE_BLOCK + 17, 2000])
def test_blocked_neighbour_search_is_exact(n_refs):
    rng = np.random.default_rng(n_refs)
    # clustered references, as trained embeddings are: the k nearest often share a block
    centres = rng.normal(size=(8, 16))
    refs = (centres[rng.integers(0, 8, n_refs)] + 0.3 * rng.normal(size=(n_refs, 16))).astype(np.float32)
    X = (centres[rng.integers(0, 8, BATCH)] + 0.3 * rng.normal(size=(BATCH, 16))).astype(np.float32)
    index = NeighbourIndex(refs)
    expected = _brute_force_sets(refs, X, 5)
    batch = index.query(X, 5)
    small = index.query(X[:200], 5)
    assert batch.shape == (BATCH, 5)
    assert [set(r) for r in batch] == expected
    assert [set(r) for r in small] == expected[:200]


def test_rbf_expansion_paths_agree_with_the_float64_formula():
    rng = np.random.default_rng(1)
    centres = rng.normal(size=(700, 16))
    coef = rng.normal(size=(700, 6))
    intercept = rng.normal(size=6)
    X = rng.normal(size=(BATCH, 16))
    expansion = RBFExpansion(centres, 0.1, coef, intercept)
    ref = intercept + np.exp(-0.1 * ((X[:, None, :] - centres[None]) ** 2).sum(axis=2)) @ coef
    np.testing.assert_allclose(expansion(X), ref, atol=1e-3)
    np.testing.assert_allclose(expansion(X[:300]), ref[:300], atol=1e-3)
    assert expansion(X).dtype == np.float64
