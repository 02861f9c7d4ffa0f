"""The paper's 10 identification models (Table II) and their building blocks.

The models' names and what each is made of are :mod:`perception.model_names`
(re-exported here)::

    <All|Diver>_<KNN|SVM>       on raw 45-d ADRs
    <All|Diver>_NN_<KNN|SVM>    on the 16-d embedding of the same training set
    <All|Diver>_NN              a two-layer softmax net on that embedding

"All" models are trained on divers and swimmers, "Diver" models on divers
only. Every model follows scikit-learn's estimator contract: the heads and
:class:`ADRClassifier` derive from ``BaseEstimator`` and ``ClassifierMixin``,
``__init__`` only stores parameters (``get_params``/``set_params``,
``sklearn.base.clone``, ``Pipeline`` and ``GridSearchCV`` work), ``fit``
returns self and sets the learned ``*_`` attributes; models take ADRs ``(N, 45)``.

Training uses scikit-learn (SVMs, libsvm with Platt scaling) and torch (the
softmax net). A fitted model is plain arrays extracted from those libraries,
so a model set loads without executing code; inference runs on those arrays
— the KNN search and the SVM kernel expansion in :mod:`perception.kernels`
(numpy for a few frames, torch on all cores for batches), the rest in numpy.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin

from .embedding import EmbeddingModel, check_features, check_labels, encode_labels
from .features import NUM_ADRS
from .kernels import SMALL_BATCH, NeighbourIndex, RBFExpansion, single_blas_thread, torch_threads
from .gaussian import LinearGaussian
from .novelty import WindowNovelty
from .windows import group_keys, random_windows, window_statistics
from .params import ClassifierParams
from .model_names import (HEAD_KINDS, MODEL_NAMES, MODEL_SPECS, ONLINE_MODEL_NAMES,  # noqa: F401
                          TRAINING_SETS, ModelSpec)


def _require(arrays: dict, shapes: dict[str, tuple]) -> None:
    """ValueError naming the first missing, misshapen or non-finite array."""
    for key, shape in shapes.items():
        if key not in arrays:
            raise ValueError(f"missing array {key!r}")
        got = tuple(arrays[key].shape)
        if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got)):
            want = tuple("*" if s is None else s for s in shape)
            raise ValueError(f"array {key!r} has shape {got} (expected {want})")
        if key != "classes" and arrays[key].dtype.kind == "f" and not np.isfinite(arrays[key]).all():
            raise ValueError(f"array {key!r} contains NaN or infinite values")


class _Head(ClassifierMixin, BaseEstimator):
    """Shared scikit-learn surface of the numpy inference heads."""

    classes_: np.ndarray
    n_features_in_: int

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]

    def score(self, X, y) -> float:
        return float(np.mean(self.predict(X) == np.asarray(y).astype(str)))


class KNNClassifier(_Head):
    """k-nearest neighbours (Euclidean, uniform votes), as scikit-learn's.

    ``predict_proba`` is the share of the k neighbours in each class; ties
    in ``predict`` go to the first class in sorted order.
    """

    kind = "knn"

    def __init__(self, k: int = 5):
        self.k = k

    def fit(self, X, y) -> "KNNClassifier":
        X = check_features(X, np.asarray(X).shape[-1])
        self.classes_, self.labels_ = check_labels(y, len(X))
        self.X_ = X.astype(np.float32)
        self.n_features_in_ = X.shape[1]
        self._prepare()
        return self

    def _prepare(self) -> None:
        self._index = NeighbourIndex(self.X_)
        self._k = int(min(self.k, len(self.X_)))

    def predict_proba(self, X) -> np.ndarray:
        X = check_features(X, self.n_features_in_).astype(np.float32)
        votes = self.labels_[self._index.query(X, self._k)]  # (N, k)
        c = len(self.classes_)
        cells = (np.arange(len(X))[:, None] * c + votes).ravel()
        return np.bincount(cells, minlength=len(X) * c).reshape(len(X), c) / self._k

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"X": self.X_, "labels": self.labels_.astype(np.int64), "k": np.array(self.k),
                "classes": self.classes_.astype(str)}

    @classmethod
    def from_arrays(cls, arrays: dict) -> "KNNClassifier":
        _require(arrays, {"X": (None, None), "labels": (None,), "k": (), "classes": (None,)})
        n, c = len(arrays["X"]), len(arrays["classes"])
        if len(arrays["labels"]) != n:
            raise ValueError(f"array 'labels' has {len(arrays['labels'])} entries (expected {n}, one per row of 'X')")
        labels = np.asarray(arrays["labels"]).astype(np.int64)
        if n == 0 or labels.min() < 0 or labels.max() >= c:
            raise ValueError(f"array 'labels' must index the {c} classes")
        model = cls(int(arrays["k"]))
        if model.k < 1:
            raise ValueError("k must be at least 1")
        model.X_, model.labels_ = np.asarray(arrays["X"], dtype=np.float32), labels
        model.classes_ = np.asarray(arrays["classes"]).astype(str)
        model.n_features_in_ = model.X_.shape[1]
        model._prepare()
        return model


_CALIBRATION_FOLDS = 5


def fit_platt(dec: np.ndarray, positive: np.ndarray) -> tuple[float, float]:
    """Platt's sigmoid ``P(positive | f) = 1 / (1 + exp(A f + B))``.

    Lin, Lin & Weng (2007), "A note on Platt's probabilistic outputs for
    support vector machines": regularised targets and a Newton method with
    backtracking (the algorithm inside libsvm).
    """
    dec = np.asarray(dec, dtype=float)
    n_pos = float(np.sum(positive))
    n_neg = float(len(dec) - n_pos)
    t = np.where(positive, (n_pos + 1.0) / (n_pos + 2.0), 1.0 / (n_neg + 2.0))
    A, B = 0.0, float(np.log((n_neg + 1.0) / (n_pos + 1.0)))

    def objective(a: float, b: float) -> float:
        f = dec * a + b
        return float(np.sum(np.where(f >= 0, t * f + np.log1p(np.exp(-np.abs(f))),
                                     (t - 1.0) * f + np.log1p(np.exp(-np.abs(f))))))

    fval = objective(A, B)
    for _ in range(100):
        f = dec * A + B
        p = 1.0 / (1.0 + np.exp(np.clip(f, -500, 500)))  # P(positive)
        d2 = p * (1.0 - p)
        h11, h22, h21 = 1e-12 + np.sum(dec * dec * d2), 1e-12 + np.sum(d2), np.sum(dec * d2)
        d1 = t - p
        g1, g2 = np.sum(dec * d1), np.sum(d1)
        if abs(g1) < 1e-5 and abs(g2) < 1e-5:
            break
        det = h11 * h22 - h21 * h21
        dA, dB = -(h22 * g1 - h21 * g2) / det, -(-h21 * g1 + h11 * g2) / det
        gd = g1 * dA + g2 * dB
        step = 1.0
        while step >= 1e-10:
            new_a, new_b = A + step * dA, B + step * dB
            new_f = objective(new_a, new_b)
            if new_f < fval + 1e-4 * step * gd:
                A, B, fval = new_a, new_b, new_f
                break
            step /= 2.0
        else:
            break
    return A, B


class SVMClassifier(_Head):
    """RBF support vector machine with Platt-scaled probabilities.

    Trained by scikit-learn's ``SVC`` (libsvm); inference
    re-implements libsvm's one-vs-one decision values, pairwise Platt
    sigmoids and Wu–Lin–Weng pairwise coupling in numpy, batched. The
    sigmoids are fitted as libsvm does: on 5-fold cross-validated decision
    values, with Platt's targets and Lin–Lin–Weng's Newton method. ``predict``
    is the argmax of ``predict_proba`` (so labels and confidences agree).
    """

    kind = "svm"

    def __init__(self, C: float = 1.0, gamma: str | float = "scale", seed: int = 0):
        self.C = C
        self.gamma = gamma
        self.seed = seed

    def fit(self, X, y) -> "SVMClassifier":
        X = check_features(X, np.asarray(X).shape[-1])
        self.classes_, yi = check_labels(y, len(X))
        if np.bincount(yi).min() < 2:
            raise ValueError("every class needs at least 2 samples for the SVM's probability calibration")
        svc = self._svc(self.gamma).fit(X, yi)
        sign = -1.0 if len(self.classes_) == 2 else 1.0  # sklearn flips libsvm's signs for two classes
        self.support_vectors_ = svc.support_vectors_.astype(np.float64)
        self.dual_coef_ = sign * svc.dual_coef_.astype(np.float64)
        self.intercept_ = sign * svc.intercept_.astype(np.float64)
        self.n_support_ = svc.n_support_.astype(np.int64)
        self.gamma_ = float(svc._gamma)
        self.n_features_in_ = X.shape[1]
        self._prepare()
        self.prob_a_, self.prob_b_ = self._calibrate(X, yi)
        return self

    def _svc(self, gamma):
        from sklearn.svm import SVC

        return SVC(C=self.C, kernel="rbf", gamma=gamma, decision_function_shape="ovo", random_state=self.seed)

    def _calibrate(self, X: np.ndarray, yi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Platt sigmoids per class pair, fitted on cross-validated decision values
        (what libsvm's ``probability=True`` does, without its deprecation)."""
        from sklearn.model_selection import StratifiedKFold

        n_folds = int(min(_CALIBRATION_FOLDS, np.bincount(yi).min()))
        dec = np.zeros((len(X), len(self._pair_i)))
        folds = StratifiedKFold(n_folds, shuffle=True, random_state=self.seed)
        sign = -1.0 if len(self.classes_) == 2 else 1.0
        for train, held in folds.split(X, yi):
            if len(np.unique(yi[train])) < len(self.classes_):
                continue
            fold = self._svc(self.gamma_).fit(X[train], yi[train])  # the full fit's gamma
            dec[held] = sign * fold.decision_function(X[held]).reshape(len(held), -1)
        a, b = np.zeros(len(self._pair_i)), np.zeros(len(self._pair_i))
        for p, (i, j) in enumerate(zip(self._pair_i, self._pair_j)):
            rows = (yi == i) | (yi == j)
            a[p], b[p] = fit_platt(dec[rows, p], yi[rows] == i)
        return a, b

    def _prepare(self) -> None:
        c = len(self.classes_)
        start = np.concatenate([[0], np.cumsum(self.n_support_)])
        pairs = [(i, j) for i in range(c) for j in range(i + 1, c)]
        pair_index = {pair: p for p, pair in enumerate(pairs)}
        self._pair_i = np.array([i for i, _ in pairs])
        self._pair_j = np.array([j for _, j in pairs])
        # libsvm's layout: the SVs of class i carry, in row r of dual_coef, their
        # coefficient for the pair with class j = r (r < i) or j = r + 1 (r >= i).
        # Spread into one dense (n_SV, pairs) matrix, the decision is a single product.
        coef = np.zeros((len(self.support_vectors_), len(pairs)), dtype=np.float32)
        for i in range(c):
            for r, j in enumerate(j for j in range(c) if j != i):
                pair = pair_index[(min(i, j), max(i, j))]
                coef[start[i]:start[i + 1], pair] = self.dual_coef_[r, start[i]:start[i + 1]]
        self._expansion = RBFExpansion(self.support_vectors_, self.gamma_, coef, self.intercept_)

    def decision_function(self, X) -> np.ndarray:
        """libsvm's one-vs-one decision values ``(N, C(C-1)/2)``, pairs (0,1), (0,2), …

        Evaluated in float32 (the kernel's exponentials dominate the cost);
        decision values agree with scikit-learn's to ~1e-4.
        """
        X = check_features(X, self.n_features_in_).astype(np.float32)
        return self._expansion(X)

    def predict_proba(self, X) -> np.ndarray:
        dec = self.decision_function(X)
        c = len(self.classes_)
        f = dec * self.prob_a_ + self.prob_b_
        r = np.clip(1.0 / (1.0 + np.exp(np.clip(f, -500, 500))), 1e-7, 1 - 1e-7)  # P(i | i or j)
        if c == 2:
            return np.stack([r[:, 0], 1.0 - r[:, 0]], axis=1)
        R = np.zeros((len(dec), c, c))  # R[n, i, j] = P(i | i or j)
        R[:, self._pair_i, self._pair_j] = r
        R[:, self._pair_j, self._pair_i] = 1.0 - r
        # Wu, Lin & Weng (2004) method 2: min p'Qp s.t. sum p = 1
        Q = -R.transpose(0, 2, 1) * R
        idx = np.arange(c)
        Q[:, idx, idx] = (R.transpose(0, 2, 1) ** 2).sum(axis=2) - R[:, idx, idx] ** 2
        p = np.linalg.solve(Q, np.ones((len(dec), c, 1)))[..., 0]
        p = np.clip(p / p.sum(axis=1, keepdims=True), 0.0, None)
        return p / p.sum(axis=1, keepdims=True)

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"support_vectors": self.support_vectors_, "dual_coef": self.dual_coef_,
                "intercept": self.intercept_, "n_support": self.n_support_, "prob_a": self.prob_a_,
                "prob_b": self.prob_b_, "gamma": np.array(self.gamma_), "C": np.array(float(self.C)),
                "classes": self.classes_.astype(str)}

    @classmethod
    def from_arrays(cls, arrays: dict) -> "SVMClassifier":
        _require(arrays, {"classes": (None,), "support_vectors": (None, None), "gamma": (), "C": ()})
        c = len(arrays["classes"])
        n_sv = len(arrays["support_vectors"])
        n_pairs = c * (c - 1) // 2
        if c < 2:
            raise ValueError("an SVM needs at least 2 classes")
        _require(arrays, {"dual_coef": (c - 1, n_sv), "intercept": (n_pairs,), "n_support": (c,),
                          "prob_a": (n_pairs,), "prob_b": (n_pairs,)})
        if int(np.sum(arrays["n_support"])) != n_sv or (np.asarray(arrays["n_support"]) < 0).any():
            raise ValueError(f"array 'n_support' must be non-negative and sum to {n_sv} support vectors")
        model = cls(C=float(arrays["C"]), gamma=float(arrays["gamma"]))
        model.classes_ = np.asarray(arrays["classes"]).astype(str)
        model.support_vectors_ = np.asarray(arrays["support_vectors"], dtype=np.float64)
        model.dual_coef_ = np.asarray(arrays["dual_coef"], dtype=np.float64)
        model.intercept_ = np.asarray(arrays["intercept"], dtype=np.float64)
        model.n_support_ = np.asarray(arrays["n_support"]).astype(np.int64)
        model.prob_a_ = np.asarray(arrays["prob_a"], dtype=np.float64)
        model.prob_b_ = np.asarray(arrays["prob_b"], dtype=np.float64)
        model.gamma_ = float(arrays["gamma"])
        model.n_features_in_ = model.support_vectors_.shape[1]
        model._prepare()
        return model


class SoftmaxNetClassifier(_Head):
    """Two-layer classification net: Linear–ReLU–Linear–softmax (the *_NN models).

    Trained with cross-entropy and Adam (torch, CPU); inference in numpy.
    """

    kind = "net"

    def __init__(self, hidden: int = 64, epochs: int = 30, learning_rate: float = 1e-2,
                 batch_size: int = 256, seed: int = 0):
        self.hidden = hidden
        self.epochs = epochs
        self.learning_rate = learning_rate
        self.batch_size = batch_size
        self.seed = seed

    def fit(self, X, y) -> "SoftmaxNetClassifier":
        import torch
        from torch import nn

        X = check_features(X, np.asarray(X).shape[-1])
        self.classes_, yi = check_labels(y, len(X))
        self.n_features_in_ = X.shape[1]
        rng = np.random.default_rng(self.seed)
        with torch.random.fork_rng(devices=[]), torch_threads(1):
            torch.manual_seed(self.seed)
            net = nn.Sequential(nn.Linear(X.shape[1], self.hidden), nn.ReLU(),
                                nn.Linear(self.hidden, len(self.classes_)))
            opt = torch.optim.Adam(net.parameters(), lr=self.learning_rate)
            Xt = torch.from_numpy(X.astype(np.float32))
            yt = torch.from_numpy(yi.astype(np.int64))
            for _ in range(self.epochs):
                order = torch.from_numpy(rng.permutation(len(X)))
                for start in range(0, len(X), self.batch_size):
                    idx = order[start:start + self.batch_size]
                    loss = nn.functional.cross_entropy(net(Xt[idx]), yt[idx])
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
        self.W1_ = net[0].weight.detach().numpy().T.astype(np.float64).copy()
        self.b1_ = net[0].bias.detach().numpy().astype(np.float64).copy()
        self.W2_ = net[2].weight.detach().numpy().T.astype(np.float64).copy()
        self.b2_ = net[2].bias.detach().numpy().astype(np.float64).copy()
        return self

    def predict_proba(self, X) -> np.ndarray:
        X = check_features(X, self.n_features_in_)
        logits = np.maximum(X @ self.W1_ + self.b1_, 0.0) @ self.W2_ + self.b2_
        logits -= logits.max(axis=1, keepdims=True)
        e = np.exp(logits)
        return e / e.sum(axis=1, keepdims=True)

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"W1": self.W1_, "b1": self.b1_, "W2": self.W2_, "b2": self.b2_,
                "classes": self.classes_.astype(str)}

    @classmethod
    def from_arrays(cls, arrays: dict) -> "SoftmaxNetClassifier":
        _require(arrays, {"classes": (None,), "W1": (None, None)})
        c = len(arrays["classes"])
        d, h = arrays["W1"].shape
        _require(arrays, {"b1": (h,), "W2": (h, c), "b2": (c,)})
        if c < 2:
            raise ValueError("a classifier needs at least 2 classes")
        model = cls(hidden=h)
        model.classes_ = np.asarray(arrays["classes"]).astype(str)
        for name in ("W1", "b1", "W2", "b2"):
            setattr(model, name + "_", np.asarray(arrays[name], dtype=np.float64))
        model.n_features_in_ = d
        return model


HEAD_TYPES = {cls.kind: cls for cls in (KNNClassifier, SVMClassifier, SoftmaxNetClassifier)}


def make_head(kind: str, params: ClassifierParams = ClassifierParams(), seed: int = 0) -> _Head:
    """An untrained head of ``kind`` ("knn", "svm", "net") configured from ``params``."""
    if kind == "knn":
        return KNNClassifier(params.knn_k)
    if kind == "svm":
        return SVMClassifier(params.svm_c, params.svm_gamma, seed)
    if kind == "net":
        return SoftmaxNetClassifier(params.classifier_hidden, params.classifier_epochs,
                                    params.classifier_learning_rate, params.classifier_batch_size, seed)
    raise ValueError(f"unknown classifier kind {kind!r}; expected one of {sorted(HEAD_TYPES)}")


class ADRClassifier(ClassifierMixin, BaseEstimator):
    """One named model: optional embedding, then a classification head, on ADRs.

    Args:
        head: the per-frame classifier (KNN, SVM or softmax net).
        embedding: a fitted :class:`EmbeddingModel`, or None for raw ADRs.
        name: the model's name (e.g. ``"All_NN_SVM"``).
        novelty: an unfitted :class:`~perception.novelty.WindowNovelty`,
            calibrated by :meth:`fit` on the training ADRs (open-set rejection
            by distance); None leaves only rejection by confidence.
        window_head: an unfitted head of the same kind, trained by :meth:`fit`
            on window statistics (:func:`perception.windows.window_statistics`)
            of ``window_frames``-frame windows of the head's features, drawn
            ``window_samples`` times per person and session; None: no
            ``"window"`` decision method.
        gaussian: an unfitted :class:`~perception.gaussian.LinearGaussian`,
            fitted by :meth:`fit` on the same training ADRs (the
            ``"gaussian"`` decision method: a likelihood of the log-ADRs
            that does not use the head); None: no such method.
        seed: of the window draw.

    After :func:`perception.training.calibrate_decisions`, ``temperatures``
    (``{method: T}``, at F frames) and ``length_temperatures``
    (``{method: (T per length)}`` at the window lengths
    ``temperature_lengths``) calibrate each decision method's confidence and
    ``method`` names the one chosen by cross-session accuracy (both are
    learned state, not parameters: :meth:`fit` resets them, ``clone`` does
    not copy them).
    """

    #: Until calibrated: no temperatures (read-only, so no model shares a mutable default).
    temperatures: Mapping[str, float] = MappingProxyType({})
    temperature_lengths: tuple[int, ...] = ()
    length_temperatures: Mapping[str, tuple[float, ...]] = MappingProxyType({})
    method: str | None = None

    def __init__(self, head: _Head, embedding: EmbeddingModel | None = None, name: str = "",
                 novelty: WindowNovelty | None = None, window_head: _Head | None = None,
                 window_frames: int = 50, window_samples: int = 100, seed: int = 0,
                 gaussian: LinearGaussian | None = None):
        self.head = head
        self.embedding = embedding
        self.name = name
        self.novelty = novelty
        self.window_head = window_head
        self.window_frames = window_frames
        self.window_samples = window_samples
        self.seed = seed
        self.gaussian = gaussian

    @property
    def classes_(self) -> np.ndarray:
        return self.head.classes_

    def features(self, X) -> np.ndarray:
        """What the head sees: the embedding of ``X`` or ``X`` itself (checked)."""
        X = check_features(X, NUM_ADRS, "ADRs")
        return X if self.embedding is None else self.embedding.transform(X)

    def fit(self, X, y, sessions=None) -> "ADRClassifier":
        """Fit the head (and the window head and novelty calibration, when given).

        Args:
            sessions: ``(N,)`` recording session of every row: windows never
                mix sessions, and two or more sessions calibrate the open-set
                radius across sessions. None: one session.
        """
        X = check_features(X, NUM_ADRS, "ADRs")
        y = np.asarray(y).astype(str)
        sessions = np.zeros(len(X), dtype=int) if sessions is None else np.asarray(sessions).astype(str)
        if sessions.shape != (len(X),):
            raise ValueError(f"sessions must have shape ({len(X)},), got {sessions.shape}")
        # a refit model is uncalibrated again
        self.temperatures, self.temperature_lengths, self.length_temperatures, self.method = {}, (), {}, None
        Z = self.features(X)
        self.head.fit(Z, y)
        if self.window_head is not None:
            rng = np.random.default_rng(self.seed)
            idx, _ = random_windows(group_keys(y, sessions), self.window_frames, self.window_samples, rng)
            self.window_head.fit(window_statistics(Z[idx]), y[idx[:, 0]])
        if self.gaussian is not None:
            self.gaussian.fit(X, y)
        if self.novelty is not None:
            _, yi = encode_labels(y)
            self.novelty.fit(X, yi, len(self.classes_), sessions)
        return self

    def predict_proba_and_features(self, X) -> tuple[np.ndarray, np.ndarray]:
        """``(N, C)`` class probabilities and the ``(N, d)`` features they came from."""
        with single_blas_thread(np.shape(X)[0] <= SMALL_BATCH if np.ndim(X) == 2 else True):
            Z = self.features(X)
            return self.head.predict_proba(Z), Z

    def predict_proba(self, X) -> np.ndarray:
        """``(N, C)`` class probabilities, columns in :attr:`classes_` order."""
        return self.predict_proba_and_features(X)[0]

    def predict_window_proba(self, features) -> np.ndarray:
        """``(W, C)`` probabilities of the window head for windows of head features ``(W, F, d)``."""
        if self.window_head is None:
            raise ValueError(f"model {self.name!r} has no window head")
        stats = window_statistics(features)
        with single_blas_thread(len(stats) <= SMALL_BATCH):
            return self.window_head.predict_proba(stats)

    def gaussian_window_logits(self, windows) -> np.ndarray:
        """``(W, C)`` summed linear-Gaussian log-likelihoods of windows of ADRs ``(W, F, 45)``."""
        if self.gaussian is None:
            raise ValueError(f"model {self.name!r} has no linear-Gaussian likelihood")
        return self.gaussian.window_log_likelihood(windows)

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]

    def score(self, X, y) -> float:
        """Per-frame accuracy."""
        return float(np.mean(self.predict(X) == np.asarray(y).astype(str)))
