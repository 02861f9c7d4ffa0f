"""The paper's metric-learning embedding: 45-d ADRs → 16-d, trained with a triplet loss.

Network (paper Table I, sizes from :class:`~perception.params.EmbeddingParams`)::

    Linear(45, 1024) – LeakyReLU – BN
    Linear(1024, 512) – LeakyReLU – BN
    Linear(512, 256) – LeakyReLU – BN
    Linear(256, 16)

Loss ``max(0, D(A,P) − D(A,N) + m)`` with cosine distance ``D = 1 − cos`` and
``m = 0.3``. How triplets are chosen, the optimiser and when to stop come from
a :class:`~perception.params.TrainingSchedule` (``"fast"`` default or the
paper's ``"paper"``).

A trained model is plain arrays: the input standardisation and every
eval-mode BatchNorm are folded into the next linear layer, so inference is
four matrix products (:class:`perception.kernels.FoldedMLP`) and a model loads without any code
execution. torch is imported on first use, not with this module.
:meth:`EmbeddingModel.transform` returns unit-length vectors, so Euclidean
distances between them are monotone in the cosine distance the network was
trained on.
"""

from __future__ import annotations

import numpy as np

from .kernels import FoldedMLP, torch_threads
from .params import EmbeddingParams, TrainingSchedule

_BN_EPS = 1e-5
_CENTROID_SAMPLE = 4000  # training rows used for the held-out check's centroids


def check_features(X, n_features: int, what: str = "features") -> np.ndarray:
    """``X`` as a float ``(N, n_features)`` array of finite values, else ValueError.

    The last line of defence that keeps NaN and infinities away from every
    model: the pose filter should already have removed such poses.
    """
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[None]
    if X.ndim != 2 or X.shape[1] != n_features:
        raise ValueError(f"{what} must have shape (N, {n_features}), got {X.shape}")
    if not np.isfinite(X).all():
        raise ValueError(f"{what} contain NaN or infinite values "
                         "(filter poses with PoseFilter before computing ADRs)")
    return X


def encode_labels(y) -> tuple[np.ndarray, np.ndarray]:
    """Sorted class labels (str) and the integer index of each sample."""
    y = np.asarray(y).astype(str)
    classes, idx = np.unique(y, return_inverse=True)
    return classes, idx


def check_labels(y, n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`encode_labels` of the ``n`` labels a classifier is fitted on, else ValueError
    (another count than ``n``, or fewer than 2 classes)."""
    classes, yi = encode_labels(y)
    if len(yi) != n:
        raise ValueError(f"got {n} samples but {len(yi)} labels")
    if len(classes) < 2:
        raise ValueError(f"need at least 2 classes to train a classifier, got {list(classes)}")
    return classes, yi


def stratified_split(labels: np.ndarray, fraction: float, rng: np.random.Generator):
    """Indices ``(train, held_out)`` with ``fraction`` of every class held out (≥ 1 each)."""
    train, held = [], []
    for c in np.unique(labels):
        members = rng.permutation(np.flatnonzero(labels == c))
        k = int(round(fraction * len(members)))
        k = min(max(k, 1), len(members) - 1) if len(members) > 1 else 0
        held.append(members[:k])
        train.append(members[k:])
    return np.sort(np.concatenate(train)), np.sort(np.concatenate(held))


def _fold_layers(state: dict[str, np.ndarray], mean: np.ndarray, scale: np.ndarray,
                 n_hidden: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Eval-mode network as ``[(W^T, b), ...]`` with standardisation and BNs folded in."""
    layers = []
    shift_in = None  # affine BN output of the previous block: a * s + t
    for i in range(n_hidden + 1):
        W = state[f"linear{i}.weight"].astype(np.float64)
        b = state[f"linear{i}.bias"].astype(np.float64)
        if i == 0:
            W, b = W / scale[None, :], b - W @ (mean / scale)
        else:
            s, t = shift_in
            W, b = W * s[None, :], b + W @ t
        if i < n_hidden:
            g, beta = state[f"bn{i}.weight"], state[f"bn{i}.bias"]
            rm, rv = state[f"bn{i}.running_mean"], state[f"bn{i}.running_var"]
            s = g / np.sqrt(rv + _BN_EPS)
            shift_in = (s, beta - rm * s)
        layers.append((np.ascontiguousarray(W.T, dtype=np.float32), b.astype(np.float32)))
    return layers


def state_shapes(params: EmbeddingParams) -> dict[str, tuple[int, ...]]:
    """Expected array shapes of a trained network's state for ``params``."""
    dims = (params.input_dim, *params.hidden_dims, params.output_dim)
    shapes = {}
    for i in range(len(dims) - 1):
        shapes[f"linear{i}.weight"] = (dims[i + 1], dims[i])
        shapes[f"linear{i}.bias"] = (dims[i + 1],)
        if i < len(params.hidden_dims):
            for name in ("weight", "bias", "running_mean", "running_var"):
                shapes[f"bn{i}.{name}"] = (dims[i + 1],)
    return shapes


def _build_network(params: EmbeddingParams):
    import torch
    from torch import nn

    class EmbeddingNet(nn.Module):
        """Linear–LeakyReLU–BN blocks then a final Linear (paper Table I)."""

        def __init__(self):
            super().__init__()
            dims = (params.input_dim, *params.hidden_dims)
            for i in range(len(params.hidden_dims)):
                setattr(self, f"linear{i}", nn.Linear(dims[i], dims[i + 1]))
                setattr(self, f"bn{i}", nn.BatchNorm1d(dims[i + 1], eps=_BN_EPS))
            setattr(self, f"linear{len(params.hidden_dims)}", nn.Linear(dims[-1], params.output_dim))
            self.n_hidden = len(params.hidden_dims)
            self.slope = params.leaky_relu_slope

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            for i in range(self.n_hidden):
                x = getattr(self, f"bn{i}")(nn.functional.leaky_relu(getattr(self, f"linear{i}")(x), self.slope))
            return getattr(self, f"linear{self.n_hidden}")(x)

    return EmbeddingNet()


def _triplet_loss(emb, labels, margin: float, mining: str, generator):
    """Mean triplet loss of a batch and the fraction of triplets still violating the margin."""
    import torch

    z = torch.nn.functional.normalize(emb, dim=1)
    dist = 1.0 - z @ z.T  # cosine distance, (B, B)
    same = labels[:, None] == labels[None, :]
    eye = torch.eye(len(labels), dtype=torch.bool)
    pos_mask, neg_mask = same & ~eye, ~same
    valid = pos_mask.any(1) & neg_mask.any(1)
    if mining == "batch_hard":
        d_ap = dist.masked_fill(~pos_mask, -1.0).max(1).values
        d_an = dist.masked_fill(~neg_mask, 3.0).min(1).values
    else:
        # one random positive per anchor (Gumbel-free: argmax of masked uniform noise)
        noise = torch.rand(dist.shape, generator=generator)
        p_idx = noise.masked_fill(~pos_mask, -1.0).argmax(1)
        d_ap = dist.gather(1, p_idx[:, None]).squeeze(1)
        if mining == "random":
            noise = torch.rand(dist.shape, generator=generator)
            n_idx = noise.masked_fill(~neg_mask, -1.0).argmax(1)
            d_an = dist.gather(1, n_idx[:, None]).squeeze(1)
        elif mining == "semi_hard":
            # closest negative farther than the positive; else the farthest negative
            farther = neg_mask & (dist > d_ap[:, None].detach())
            semi = dist.masked_fill(~farther, 3.0).min(1).values
            hardest_fallback = dist.masked_fill(~neg_mask, -1.0).max(1).values
            d_an = torch.where(farther.any(1), semi, hardest_fallback)
        else:
            raise ValueError(f"unknown triplet mining {mining!r}")
    losses = torch.relu(d_ap - d_an + margin)[valid]
    if len(losses) == 0:
        return emb.sum() * 0.0, 0.0
    return losses.mean(), float((losses > 0).float().mean())


class EmbeddingModel:
    """sklearn-style estimator around the paper's embedding network.

    Args:
        params: network sizes and loss margin.
        schedule: a :class:`TrainingSchedule` or its name (``"fast"``, ``"paper"``).
        seed: makes initialisation, splits and batches reproducible.
        epochs: overrides the schedule's epoch count when given.
        progress: show a tqdm progress bar over epochs (on stderr).
        callback: called as ``callback(epoch, record)`` after every epoch
            with that epoch's :attr:`history_` record (for benchmarks).

    Attributes (after :meth:`fit`):
        classes_: sorted subject labels.
        mean_, scale_: input standardisation (zeros/ones when disabled).
        state_: the trained network's arrays (torch state_dict as numpy).
        centroids_: ``(C, 16)`` unit mean embedding of each class (training set).
        history_: per-epoch dicts: ``epoch``, ``loss``, ``active`` (share of
            triplets violating the margin) and, when a held-out set is used,
            ``val_accuracy``.
        n_epochs_: epochs run; best_epoch_: the epoch whose weights were kept.
    """

    def __init__(self, params: EmbeddingParams = EmbeddingParams(),
                 schedule: TrainingSchedule | str = "fast", seed: int = 0,
                 epochs: int | None = None, progress: bool = False, callback=None):
        self.params = params
        self.schedule = schedule
        self.seed = seed
        self.epochs = epochs
        self.progress = progress
        self.callback = callback

    # -- training -------------------------------------------------------------------------
    def _schedule(self) -> TrainingSchedule:
        if isinstance(self.schedule, TrainingSchedule):
            return self.schedule
        return TrainingSchedule.named(self.schedule, self.params)

    def fit(self, X, y, validation: tuple | None = None) -> "EmbeddingModel":
        """Train on ADRs ``X`` ``(N, 45)`` with subject labels ``y``.

        Args:
            validation: optional ``(X_val, y_val)`` to monitor (and, when the
                schedule has patience, early-stop on) instead of holding out
                ``schedule.validation_fraction`` of ``X``.
        """
        import torch
        from tqdm.auto import tqdm

        sched = self._schedule()
        p = self.params
        X = check_features(X, p.input_dim, "ADRs")
        classes, yi = encode_labels(y)
        if len(classes) < 2:
            raise ValueError(f"need at least 2 subjects to learn an embedding, got {list(classes)}")
        rng = np.random.default_rng(self.seed)
        if validation is not None:
            Xv = check_features(validation[0], p.input_dim, "validation ADRs")
            yv_labels = np.asarray(validation[1]).astype(str)
            unknown = set(yv_labels) - set(classes)
            if unknown:
                raise ValueError(f"validation subjects {sorted(unknown)} are not in the training set")
            yv = np.searchsorted(classes, yv_labels)
            Xt, yt = X, yi
        elif sched.validation_fraction > 0 and np.bincount(yi).min() > 1:
            tr, va = stratified_split(yi, sched.validation_fraction, rng)
            Xt, yt, Xv, yv = X[tr], yi[tr], X[va], yi[va]
        else:  # nothing to hold out (or a class with a single sample): keep the last epoch
            Xt, yt, Xv, yv = X, yi, None, None
        if sched.standardize:
            mean, scale = Xt.mean(0), Xt.std(0)
            scale = np.where(scale > 1e-12, scale, 1.0)
        else:
            mean, scale = np.zeros(p.input_dim), np.ones(p.input_dim)
        n_epochs = int(self.epochs if self.epochs is not None else sched.epochs)

        with torch.random.fork_rng(devices=[]), torch_threads(sched.threads):
            torch.manual_seed(self.seed)
            gen = torch.Generator().manual_seed(self.seed)
            net = _build_network(p)
            if sched.optimizer == "sgd":
                opt = torch.optim.SGD(net.parameters(), lr=sched.learning_rate, momentum=sched.momentum)
            elif sched.optimizer == "adam":
                opt = torch.optim.Adam(net.parameters(), lr=sched.learning_rate)
            else:
                raise ValueError(f"unknown optimizer {sched.optimizer!r}; expected 'sgd' or 'adam'")
            Xt_std = torch.from_numpy(((Xt - mean) / scale).astype(np.float32))
            yt_t = torch.from_numpy(yt.astype(np.int64))
            by_class = [np.flatnonzero(yt == c) for c in range(len(classes))]
            steps = max(1, int(np.ceil(len(Xt) / sched.batch_size)))
            history, best_acc, best_state, best_epoch, stale = [], -1.0, None, 0, 0
            bar = tqdm(range(1, n_epochs + 1), desc="embedding", unit="epoch",
                       disable=not self.progress, leave=False)
            for epoch in bar:
                net.train()
                batches = self._epoch_batches(sched, len(Xt), by_class, steps, rng)
                losses, active = [], []
                for idx in batches:
                    if len(idx) < 2:
                        continue
                    loss, act = _triplet_loss(net(Xt_std[idx]), yt_t[idx], p.margin, sched.mining, gen)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    losses.append(float(loss.detach()))
                    active.append(act)
                record = {"epoch": epoch, "loss": float(np.mean(losses)) if losses else 0.0,
                          "active": float(np.mean(active)) if active else 0.0}
                if Xv is not None:
                    self._set_trained(net, mean, scale, classes, Xt, yt)
                    record["val_accuracy"] = float(np.mean(self._nearest_centroid(Xv) == yv))
                    if record["val_accuracy"] > best_acc + sched.min_delta or best_state is None:
                        best_acc, best_epoch, stale = record["val_accuracy"], epoch, 0
                        best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
                    else:
                        stale += 1
                history.append(record)
                bar.set_postfix({k: round(v, 4) for k, v in record.items() if k != "epoch"})
                if self.callback is not None:
                    self.callback(epoch, record)
                if sched.patience and stale >= sched.patience:
                    break
            bar.close()
            if best_state is not None and sched.patience:
                net.load_state_dict(best_state)
            else:
                best_epoch = history[-1]["epoch"] if history else 0
            self._set_trained(net, mean, scale, classes, X, yi)
        self.history_ = history
        self.n_epochs_ = len(history)
        self.best_epoch_ = best_epoch
        return self

    def _epoch_batches(self, sched: TrainingSchedule, n: int, by_class, steps: int,
                       rng: np.random.Generator) -> list[np.ndarray]:
        if sched.mining == "random":
            order = rng.permutation(n)
            return [order[i:i + sched.batch_size] for i in range(0, n, sched.batch_size)]
        # class-balanced batches so every anchor has positives and negatives
        per_class = max(2, sched.batch_size // len(by_class))
        cursors = [rng.permutation(m) for m in by_class]
        pos = [0] * len(by_class)
        batches = []
        for _ in range(steps):
            parts = []
            for c, members in enumerate(cursors):
                if pos[c] + per_class > len(members):
                    cursors[c] = members = rng.permutation(by_class[c])
                    pos[c] = 0
                take = members[pos[c]:pos[c] + per_class]
                pos[c] += per_class
                parts.append(take)
            batches.append(np.concatenate(parts))
        return batches

    def _set_trained(self, net, mean, scale, classes, X_ref, y_ref) -> None:
        """Freeze the current network into numpy inference arrays and class centroids."""
        net.eval()
        import torch
        with torch.no_grad():
            self.state_ = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in net.state_dict().items()
                           if not k.endswith("num_batches_tracked")}
        self.mean_, self.scale_, self.classes_ = mean.astype(np.float64), scale.astype(np.float64), classes
        self._forward = FoldedMLP(_fold_layers(self.state_, self.mean_, self.scale_, len(self.params.hidden_dims)),
                                  self.params.leaky_relu_slope)
        if len(X_ref) > _CENTROID_SAMPLE:
            pick = np.random.default_rng(self.seed).choice(len(X_ref), _CENTROID_SAMPLE, replace=False)
            X_ref, y_ref = X_ref[pick], y_ref[pick]
        self.centroids_ = self._centroids(self.transform(X_ref), y_ref, len(classes))

    @staticmethod
    def _centroids(Z: np.ndarray, yi: np.ndarray, n_classes: int) -> np.ndarray:
        sums = np.zeros((n_classes, Z.shape[1]))
        np.add.at(sums, yi, Z)
        norms = np.linalg.norm(sums, axis=1, keepdims=True)
        return (sums / np.where(norms > 0, norms, 1.0)).astype(np.float32)

    # -- inference ------------------------------------------------------------------------
    def transform(self, X) -> np.ndarray:
        """Unit-length ``(N, 16)`` float32 embeddings of ADRs ``X`` ``(N, 45)``."""
        X = check_features(X, self.params.input_dim, "ADRs").astype(np.float32)
        return self._forward(X)

    def _nearest_centroid(self, X) -> np.ndarray:
        return np.argmax(self.transform(X) @ self.centroids_.T, axis=1)

    def predict(self, X) -> np.ndarray:
        """Label of the nearest class centroid (cosine) — the embedding's own classifier."""
        return self.classes_[self._nearest_centroid(X)]

    def score(self, X, y) -> float:
        """Nearest-centroid accuracy: the "embedding network accuracy" of Table III."""
        return float(np.mean(self.predict(X) == np.asarray(y).astype(str)))

    # -- persistence ----------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything needed to rebuild the trained model, as plain arrays."""
        arrays = {f"state/{k}": v for k, v in self.state_.items()}
        arrays.update(mean=self.mean_, scale=self.scale_, centroids=self.centroids_,
                      classes=np.asarray(self.classes_).astype(str))
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], params: EmbeddingParams) -> "EmbeddingModel":
        """Rebuild from :meth:`to_arrays` output; ValueError names a missing or misshapen array."""
        model = cls(params)
        expected = {f"state/{k}": s for k, s in state_shapes(params).items()}
        classes = np.asarray(arrays.get("classes", np.array([]))).astype(str)
        expected.update(mean=(params.input_dim,), scale=(params.input_dim,),
                        centroids=(len(classes), params.output_dim), classes=(len(classes),))
        for key, shape in expected.items():
            if key not in arrays:
                raise ValueError(f"missing array {key!r}")
            if tuple(arrays[key].shape) != tuple(shape):
                raise ValueError(f"array {key!r} has shape {tuple(arrays[key].shape)} (expected {tuple(shape)})")
            if key != "classes" and not np.isfinite(arrays[key]).all():
                raise ValueError(f"array {key!r} contains NaN or infinite values")
        if len(classes) < 2:
            raise ValueError("an embedding needs at least 2 classes")
        if (arrays["scale"] <= 0).any():
            raise ValueError("array 'scale' must be positive")
        model.state_ = {k[len("state/"):]: np.asarray(arrays[k], dtype=np.float32)
                        for k in expected if k.startswith("state/")}
        model.mean_ = np.asarray(arrays["mean"], dtype=np.float64)
        model.scale_ = np.asarray(arrays["scale"], dtype=np.float64)
        model.centroids_ = np.asarray(arrays["centroids"], dtype=np.float32)
        model.classes_ = classes
        model._forward = FoldedMLP(_fold_layers(model.state_, model.mean_, model.scale_, len(params.hidden_dims)),
                                   params.leaky_relu_slope)
        model.history_, model.n_epochs_, model.best_epoch_ = [], 0, 0
        return model
