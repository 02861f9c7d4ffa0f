"""Batched inference kernels shared by the embedding and the KNN/SVM heads.

Models keep their parameters as plain numpy arrays (that is what they save
and load); the heavy products run here, on torch tensors that share that
memory. Measured on the 2-core reference machine: torch's MKL sgemm with
both cores reaches ~83 GFLOP/s — the FMA peak of the CPU — against ~66 for
numpy's OpenBLAS on the embedding, and torch's threaded ``exp``/``topk``
make the SVM and KNN heads 2.5–4.5x faster than their numpy versions.

Dispatch: a call on at most :data:`SMALL_BATCH` rows (a mission's frame
by frame inference) runs in numpy on one BLAS thread, where per-call
overhead is lowest; larger batches run in torch on all of its threads.
torch is imported on first use, not at import time, so commands that never
infer (``diverid validate``) start quickly.
"""

from __future__ import annotations

import numpy as np

SMALL_BATCH = 1024
"""Inference on at most this many rows runs on one thread: on a busy 2-core
machine worker threads spin-wait for a core, and a 50-row forward pass
measured 2.4 ms on one thread against 164 ms on two."""
EMBED_BLOCK = 512
"""Rows per block of the embedding's forward pass: a (512, 1024) float32
activation stays in L2; 512–1024 measured fastest, 50,000 at once 17 % slower."""
HEAD_BLOCK = 256
"""Query rows per block of the KNN/SVM heads: the (256, n_train) distance
block stays near the cache; 1,024-row blocks measured up to 35 % slower."""
KNN_CANDIDATE_BLOCK = 64
"""References per block in the exact KNN search (see :func:`nearest_neighbours`)."""

_torch = None
_all_threads = 0


def torch_module():
    """torch, imported on first use."""
    global _torch, _all_threads
    if _torch is None:
        import torch

        _torch = torch
        _all_threads = torch.get_num_threads()
    return _torch


class torch_threads:
    """Context manager: torch's intra-op thread count (training runs, one-thread inference)."""

    def __init__(self, n: int):
        self.n = n

    def __enter__(self):
        torch = torch_module()
        self._saved = torch.get_num_threads()
        if self.n != self._saved:
            torch.set_num_threads(self.n)
        return self

    def __exit__(self, *exc):
        torch = torch_module()
        if torch.get_num_threads() != self._saved:
            torch.set_num_threads(self._saved)
        return False


class single_blas_thread:
    """Context manager: numpy's BLAS on one thread (no-op without threadpoolctl).

    Switching costs a few µs, so it can wrap every small inference call;
    nested uses cost nothing (the outermost one switches and restores).
    """

    _controllers = None
    _depth = 0  # active (outermost-switching or nested) contexts

    def __init__(self, active: bool = True):
        self.active = active
        self._saved: list[tuple[object, int]] = []

    @classmethod
    def _blas(cls):
        if cls._controllers is None:
            try:
                from threadpoolctl import ThreadpoolController

                cls._controllers = ThreadpoolController().select(user_api="blas").lib_controllers
            except Exception:  # threadpoolctl missing or unable to inspect the BLAS: leave it alone
                cls._controllers = []
        return cls._controllers

    def __enter__(self):
        if self.active:
            if single_blas_thread._depth == 0:
                for c in self._blas():
                    if c.num_threads != 1:
                        self._saved.append((c, c.num_threads))
                        c.set_num_threads(1)
            single_blas_thread._depth += 1
        return self

    def __exit__(self, *exc):
        if self.active:
            single_blas_thread._depth -= 1
        for c, n in self._saved:
            c.set_num_threads(n)
        self._saved.clear()
        return False


class inference:
    """Context for one inference call on ``n_rows`` rows.

    ``torch.inference_mode`` plus the thread policy above (one thread for
    small calls, all for batches; numpy's BLAS follows the same rule).
    """

    def __init__(self, n_rows: int):
        self.small = n_rows <= SMALL_BATCH

    def __enter__(self):
        torch = torch_module()
        self._mode = torch.inference_mode()
        self._mode.__enter__()
        self._threads = torch_threads(1 if self.small else _all_threads)
        self._threads.__enter__()
        self._blas = single_blas_thread(self.small)
        self._blas.__enter__()
        return self

    def __exit__(self, *exc):
        self._blas.__exit__(*exc)
        self._threads.__exit__(*exc)
        self._mode.__exit__(*exc)
        return False


def tensor(a: np.ndarray):
    """A float32 C-contiguous torch view of ``a`` (copied only if needed)."""
    return torch_module().from_numpy(np.ascontiguousarray(a, dtype=np.float32))


class _SizeDispatch:
    """Runs ``_numpy`` on at most :data:`SMALL_BATCH` rows (one BLAS thread), ``_torch`` on more."""

    def __call__(self, X: np.ndarray, *args) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=np.float32)
        if len(X) <= SMALL_BATCH:
            with single_blas_thread():
                return self._numpy(X, *args)
        return self._torch(X, *args)


class FoldedMLP(_SizeDispatch):
    """``[(W^T, b), ...]`` as Linear–LeakyReLU–…–Linear, then rows scaled to unit length.

    At most :data:`SMALL_BATCH` rows run in numpy on one BLAS thread (a
    mission's frame: 0.10 ms against 0.23 ms through torch's call
    overheads); larger batches run in torch on all threads.
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], slope: float):
        self.layers = [(np.ascontiguousarray(W, dtype=np.float32), np.asarray(b, dtype=np.float32))
                       for W, b in layers]
        self.slope = float(slope)
        self.output_dim = self.layers[-1][0].shape[1]
        self._torch_layers = None

    def _numpy(self, X: np.ndarray) -> np.ndarray:
        slope = np.float32(self.slope)
        h = X
        last = len(self.layers) - 1
        for i, (Wt, b) in enumerate(self.layers):
            h = h @ Wt
            h += b
            if i < last:
                np.maximum(h, h * slope, out=h)
        h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), np.float32(1e-12))
        return h

    def _torch(self, X: np.ndarray) -> np.ndarray:
        torch = torch_module()
        F = torch.nn.functional
        if self._torch_layers is None:
            self._torch_layers = [(tensor(W), tensor(b)) for W, b in self.layers]
        out = np.empty((len(X), self.output_dim), dtype=np.float32)
        last = len(self._torch_layers) - 1
        with inference(len(X)):
            Xt, Ot = tensor(X), torch.from_numpy(out)
            for start in range(0, len(X), EMBED_BLOCK):
                h = Xt[start:start + EMBED_BLOCK]
                for i, (Wt, b) in enumerate(self._torch_layers):
                    h = torch.addmm(b, h, Wt)
                    if i < last:
                        F.leaky_relu(h, self.slope, inplace=True)
                Ot[start:start + EMBED_BLOCK] = F.normalize(h, dim=1, eps=1e-12)
        return out


class NeighbourIndex(_SizeDispatch):
    """Exact Euclidean k-nearest-neighbour search over fixed reference rows.

    Small queries run in numpy (one ``argpartition`` over every reference);
    batches in torch, where the search is blocked: the ``k`` nearest lie
    within the ``k`` reference blocks whose closest member is closest (a
    block outside them would have ``k`` points nearer than its best), so a
    ``topk`` runs over ``k × 64`` candidates instead of every reference.
    """

    def __init__(self, X: np.ndarray):
        self.refs = np.ascontiguousarray(X, dtype=np.float32)
        self.sq = np.einsum("ij,ij->i", self.refs, self.refs)
        self._padded = None

    def query(self, X: np.ndarray, k: int) -> np.ndarray:
        """Indices ``(N, k)`` of the ``k`` nearest references to each row of ``X`` (any order)."""
        return self(X, k)

    def _numpy(self, X: np.ndarray, k: int) -> np.ndarray:
        out = np.empty((len(X), k), dtype=np.int64)
        for start in range(0, len(X), HEAD_BLOCK):
            d = X[start:start + HEAD_BLOCK] @ self.refs.T
            d *= np.float32(-2.0)
            d += self.sq[None, :]  # squared distance minus |q|^2 (the same for every reference)
            out[start:start + HEAD_BLOCK] = np.argpartition(d, k - 1, axis=1)[:, :k]
        return out

    def _pad(self):
        n, dim = self.refs.shape
        blocks = -(-n // KNN_CANDIDATE_BLOCK)
        padded = np.zeros((blocks * KNN_CANDIDATE_BLOCK, dim), dtype=np.float32)
        padded[:n] = self.refs
        sq = np.full(len(padded), np.inf, dtype=np.float32)  # padding: never a neighbour
        sq[:n] = self.sq
        self._padded = (blocks, tensor(padded.T), tensor(sq))
        return self._padded

    def _torch(self, X: np.ndarray, k: int) -> np.ndarray:
        torch = torch_module()
        blocks, refs_t, sq = self._padded or self._pad()
        kb = min(k, blocks)
        out = np.empty((len(X), k), dtype=np.int64)
        with inference(len(X)):
            Xt, Ot = tensor(X), torch.from_numpy(out)
            offsets = torch.arange(KNN_CANDIDATE_BLOCK)
            for start in range(0, len(X), HEAD_BLOCK):
                q = Xt[start:start + HEAD_BLOCK]
                rows = len(q)
                d = torch.addmm(sq, q, refs_t, alpha=-2.0).view(rows, blocks, KNN_CANDIDATE_BLOCK)
                best = d.amin(dim=2).topk(kb, dim=1, largest=False, sorted=False).indices
                cand = torch.gather(d, 1, best[:, :, None].expand(rows, kb, KNN_CANDIDATE_BLOCK))
                pick = cand.reshape(rows, -1).topk(k, dim=1, largest=False, sorted=False).indices
                index = (best[:, :, None] * KNN_CANDIDATE_BLOCK + offsets).reshape(rows, -1)
                Ot[start:start + rows] = index.gather(1, pick)
        return out


class RBFExpansion(_SizeDispatch):
    """``intercept + exp(-gamma |x - c|^2) @ coef`` per row — an RBF SVM's decision values.

    ``centres`` ``(n, d)``, ``coef`` ``(n, outputs)``; evaluated in float32
    (the exponentials dominate the cost), in numpy for small calls and in
    torch (threaded ``exp``) for batches.
    """

    def __init__(self, centres: np.ndarray, gamma: float, coef: np.ndarray, intercept: np.ndarray):
        self.centres = np.ascontiguousarray(centres, dtype=np.float32)
        self.sq = np.einsum("ij,ij->i", self.centres, self.centres)
        self.gamma = float(gamma)
        self.coef = np.ascontiguousarray(coef, dtype=np.float32)
        self.intercept = np.asarray(intercept, dtype=np.float64)
        self._torch_arrays = None

    def _numpy(self, X: np.ndarray) -> np.ndarray:
        out = np.tile(self.intercept, (len(X), 1))
        for start in range(0, len(X), HEAD_BLOCK):
            q = X[start:start + HEAD_BLOCK]
            K = q @ self.centres.T
            K *= np.float32(-2.0)
            K += np.einsum("ij,ij->i", q, q)[:, None]
            K += self.sq[None, :]
            np.maximum(K, 0.0, out=K)
            K *= np.float32(-self.gamma)
            np.exp(K, out=K)
            out[start:start + HEAD_BLOCK] += K @ self.coef
        return out

    def _torch(self, X: np.ndarray) -> np.ndarray:
        torch = torch_module()
        if self._torch_arrays is None:
            self._torch_arrays = (tensor(self.centres.T), tensor(self.sq), tensor(self.coef), tensor(self.intercept))
        centres_t, sq, coef, intercept = self._torch_arrays
        out = np.empty((len(X), self.coef.shape[1]), dtype=np.float32)
        with inference(len(X)):
            Xt, Ot = tensor(X), torch.from_numpy(out)
            for start in range(0, len(X), HEAD_BLOCK):
                q = Xt[start:start + HEAD_BLOCK]
                K = torch.addmm(sq, q, centres_t, alpha=-2.0)
                K.add_(q.square().sum(dim=1, keepdim=True)).clamp_(min=0.0).mul_(-self.gamma).exp_()
                Ot[start:start + len(q)] = torch.addmm(intercept, K, coef)
        return out.astype(np.float64)
