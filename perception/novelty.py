"""Open-set evidence from distances: is a window of frames anyone the model knows?

A classifier's confidence says which known person a window looks *most*
like, not whether it looks like any of them. Distances do better, measured
where identity lives and nothing was learned away: in log-ADR space (an
embedding trained to tell the known people apart may map a stranger onto
one of them). :class:`WindowNovelty` summarises a window by the mean of
its frames' log-ADRs, and scores it by its Mahalanobis distance (root mean
square per dimension) to the nearest known person's centroid, under the
pooled within-person covariance of such windows (Ledoit–Wolf shrinkage,
:class:`sklearn.covariance.LedoitWolf`). The mean, not the median the window
heads use: the pose filter has already removed the implausible poses, and on
the realistic preset the mean rejected 65 % of the unknown swimmers' windows
where the median rejected 34 %, at the same share of known divers kept (the
distance rule alone, medians over seeds 0–4; with two camera directions
ignored, below, 89 % against 47 %, and the 10 %-trimmed mean 60 %).

The distance is expressed in *calibration radii*. A known person filmed on
another day, by another camera, at another distance sits farther from their
centroid than their own training windows do, so the radius is calibrated
**across sessions**: with training data from two or more sessions, each
session is held out in turn, the centroids and covariance are fitted on the
others, and the radius is the ``quantile`` of the held-out windows' distances
(leave one session out). A new dive is usually a new camera set-up as well
as a new day, and footage filmed on several days with the same set-ups
hides that: a held-out day whose twin (the day filmed alike) stays in the fit
measures only the day's posture. So with four or more sessions each held-out
session leaves its twin out of the fit too — the other session whose shift
(its people's mean offset from their centroids) is nearest its own — as long
as :data:`MIN_FIT_SESSIONS` remain (``twin_out``). On ``diverid synth``'s
six days (three set-ups, each twice) the shipped models' radius grew by
12 %: in the simulator's water, whose camera no training session shares, the
plain leave-one-out radius put known divers at up to 1.02 radii after 50
poses and the offline ``calm`` trials found 11 targets of 16 instead of 13
(README, "Six training days by default"). With one session only there is nothing to measure
the shift on; the radius is then the in-session quantile times
:data:`SINGLE_SESSION_MARGIN`, a documented conservative rule, and
:attr:`WindowNovelty.cross_session_` says so. A novelty above
:attr:`perception.params.IdentifyParams.reject_novelty` means "none of the
known people".

The camera moves everyone alike. Another distance, height or lens changes
the perspective of every person of a session by nearly the same shift of
their log-ADRs, and holding out the training session filmed nearest or
lowest makes that shift, not the person's own, set the radius: strangers
then fit inside it (on the realistic preset the plain reference rejected half
of the unknown swimmers at an AUC of 0.99). With ``camera_dims`` k > 0 the
distance ignores the k directions in which the training sessions' common
shifts lie (each session's mean offset of its people from their centroids;
k at most one fewer than the sessions): what is left is how a person differs
from the known ones, which the camera does not change alike for everyone.
But a camera set-up unlike every training session shifts the log-ADRs
outside those directions too: in the simulator's water the known divers
then lay farther, and strangers nearer than them, so the default
(:attr:`perception.params.IdentifyParams.novelty_camera_dims`) is 0;
``benchmarks/bench_open_set.py`` measures both on other camera set-ups.

A window can lie near a known diver and near most other people too: a
body of common proportions is weak evidence of any one person. With
``population`` (:attr:`perception.params.IdentifyParams.novelty_population`,
on by default) the squared distance to the nearest known centroid loses the
window's squared distance to the mean of a background population
(:mod:`perception.population`: ANSUR II people rendered as ``diverid
synth`` renders, one Gaussian of their window means): a likelihood ratio,
as speaker verification scores a voice against a background model. The
radius is calibrated on the ratio exactly as on the distance. On the
synthetic test sessions it rejected 73.8 % of the `realistic` swimmers'
windows instead of 65.3 % (43.9 against 35.7 % on `harsh`), no known
diver's window more, and in the simulator's water it brought the known
divers nearer (at most 0.54 radii instead of 0.72) while the nearest
stranger stayed beyond 0.8 (``benchmarks/bench_open_set.py``). The
on-line radius keeps the ratio; its in-water floor
(:meth:`WindowNovelty.in_water_radius`) stays a plain distance, the
looser of the two.

The calibration holds for windows of ``frames`` frames, and for the longer
windows a sequential decision gathers when F frames leave it undecided
(:attr:`perception.params.IdentifyParams.max_frames`): the radius is
calibrated at F, 2F, 4F... up to that many frames (:func:`window_lengths`)
under the F-frame covariance, and a window of n frames is scored against the
radius at n (interpolated in log–log). A longer window's mean is less
noisy, so a known person's distance shrinks while a stranger's — a body
unlike any known one — stays. A window shorter than F is scored against the
F-frame radius (its mean is noisier, so it scores higher).
"""

from __future__ import annotations

import numpy as np

from .features import log_adrs
from .windows import group_keys, random_windows

ARRAY_KINDS = {"novelty_centroids": "f", "novelty_precision": "f", "novelty_radius": "f", "novelty_frames": "i",
               "novelty_cross_session": "b", "novelty_lengths": "i", "novelty_radii": "f",
               "novelty_camera_basis": "f", "novelty_population_mean": "f", "novelty_population_precision": "f"}
"""The arrays :meth:`WindowNovelty.to_arrays` writes (stored beside a model's head), with
their numpy dtype kinds."""
ARRAY_KEYS = tuple(ARRAY_KINDS)

MIN_SPLIT_FRAMES = 10
"""Fewest frames of a person for :meth:`WindowNovelty.in_water_radius` to split them."""

MIN_FIT_SESSIONS = 2
"""Fewest sessions a leave-out fit keeps when it also leaves out the held-out session's twin."""

SINGLE_SESSION_MARGIN = 1.5
"""Radius multiplier when the training data has one session: on the synthetic
presets the leave-one-session-out radius is 1.15–1.3 times the in-session one
(``diverid train`` prints both); 1.5 keeps a known person from a new dive
inside with room to spare, at the price of letting closer strangers in."""


def window_lengths(frames: int, max_frames: int) -> tuple[int, ...]:
    """Window lengths the radius is calibrated at: F, 2F, 4F... and ``max_frames`` (at least F)."""
    lengths = [int(frames)]
    while lengths[-1] * 2 < max_frames:
        lengths.append(lengths[-1] * 2)
    if max_frames > lengths[-1]:
        lengths.append(int(max_frames))
    return tuple(lengths)


def calibration_of(model) -> "WindowNovelty | None":
    """``model``'s fitted open-set calibration (its ``novelty`` attribute), or None."""
    novelty = getattr(model, "novelty", None)
    return novelty if novelty is not None and hasattr(novelty, "radius_") else None


def window_mean(log_adrs: np.ndarray) -> np.ndarray:
    """A window's location for the open set: the mean of its frames' log-ADRs ``(..., n, d) -> (..., d)``."""
    return np.asarray(log_adrs, dtype=np.float64).mean(axis=-2)


class WindowNovelty:
    """Distance of a window's mean log-ADRs to the nearest known person, in calibration radii.

    Args:
        frames: frames per window (F of the decision).
        quantile: the radius is this quantile of the calibration windows' distances.
        windows_per_group: random windows drawn per person and session.
        seed: of the window draw.
        max_frames: longest window a decision may gather; the radius is also
            calibrated at the lengths :func:`window_lengths` gives up to it.
        camera_dims: most directions of the training sessions' common shift
            the distance ignores (see the module's docstring); 0 keeps them all.
        twin_out: leave each held-out session's twin out of its fit too
            (four or more sessions; see the module's docstring); False: plain
            leave one session out.
        population: make the distance a likelihood ratio against the
            background population of :mod:`perception.population` (the
            squared distance to the nearest known centroid minus the squared
            distance to the population's mean, under their own precisions;
            see the module's docstring); False: the nearest distance alone.
    """

    def __init__(self, frames: int = 50, quantile: float = 0.99, windows_per_group: int = 100, seed: int = 0,
                 max_frames: int | None = None, camera_dims: int = 0, twin_out: bool = True,
                 population: bool = False):
        self.frames = int(frames)
        self.quantile = float(quantile)
        self.windows_per_group = int(windows_per_group)
        self.seed = seed
        self.max_frames = max_frames
        self.camera_dims = int(camera_dims)
        self.twin_out = bool(twin_out)
        self.population = bool(population)

    # -- fitting ------------------------------------------------------------------------------
    def _windows(self, log_adrs, labels, sessions, rng, frames: int | None = None):
        idx, _ = random_windows(group_keys(labels, sessions), frames or self.frames, self.windows_per_group, rng)
        return self._project(window_mean(log_adrs[idx])), labels[idx[:, 0]]

    def _project(self, means: np.ndarray) -> np.ndarray:
        """``means`` without their components along the camera's shift directions."""
        basis = getattr(self, "camera_basis_", None)
        if basis is None or not len(basis):
            return means
        return means - (means @ basis.T) @ basis

    def _camera_basis(self, log_adrs, labels, sessions, rng) -> np.ndarray:
        """Orthonormal rows ``(k, d)`` spanning the training sessions' common shifts.

        A session's shift is the mean, over its people, of their windows'
        offset from their centroid over all sessions; the directions are the
        principal ones of the shifts about their mean (k ≤ sessions − 1,
        ≤ ``camera_dims``; directions with no spread are dropped)."""
        names = np.unique(sessions)
        dims = min(self.camera_dims, len(names) - 1)
        if dims < 1:
            return np.zeros((0, log_adrs.shape[1]))
        shifts = self._session_shifts(log_adrs, labels, sessions, rng)
        shifts = shifts - np.mean(shifts, axis=0)
        _, singular, rows = np.linalg.svd(shifts, full_matrices=False)
        keep = singular[:dims] > 1e-9 * max(singular[0], 1e-300)
        return rows[:dims][keep]

    def _session_shifts(self, log_adrs, labels, sessions, rng) -> np.ndarray:
        """Each session's shift ``(S, d)``, sessions in sorted order: the mean, over its
        people, of their windows' offset from their centroid over all sessions."""
        idx, _ = random_windows(group_keys(labels, sessions), self.frames, self.windows_per_group, rng)
        means, owners, where = window_mean(log_adrs[idx]), labels[idx[:, 0]], sessions[idx[:, 0]]
        people = np.unique(owners)
        centroids = {p: means[owners == p].mean(axis=0) for p in people}
        shifts = []
        for name in np.unique(sessions):
            offsets = [means[(owners == p) & (where == name)].mean(axis=0) - centroids[p]
                       for p in people if np.any((owners == p) & (where == name))]
            shifts.append(np.mean(offsets, axis=0))
        return np.array(shifts)

    def _twins(self, log_adrs, labels, sessions, rng) -> dict:
        """``{session: the other session most like it}`` (nearest shift), where leaving
        both out of a fit keeps :data:`MIN_FIT_SESSIONS` in it; else ``{}``."""
        names = np.unique(sessions)
        if not self.twin_out or len(names) - 2 < MIN_FIT_SESSIONS:
            return {}
        shifts = self._session_shifts(log_adrs, labels, sessions, rng)
        gaps = np.linalg.norm(shifts[:, None, :] - shifts[None, :, :], axis=2)
        np.fill_diagonal(gaps, np.inf)
        return {name: names[int(np.argmin(row))] for name, row in zip(names, gaps)}

    def _lengths(self) -> tuple[int, ...]:
        return window_lengths(self.frames, self.max_frames or self.frames)

    @staticmethod
    def _centroids(means, owners, n_classes) -> tuple[np.ndarray, np.ndarray]:
        """Each person's mean window mean ``(C, d)`` and whether they have any window ``(C,)``."""
        counts = np.bincount(owners, minlength=n_classes)
        sums = np.zeros((n_classes, means.shape[1]))
        np.add.at(sums, owners, means)
        return sums / np.maximum(counts, 1)[:, None], counts > 0

    @classmethod
    def _centroids_and_precision(cls, means, owners, n_classes):
        from sklearn.covariance import LedoitWolf

        centroids, known = cls._centroids(means, owners, n_classes)
        residuals = means - centroids[owners]
        return centroids, known, LedoitWolf().fit(residuals).precision_

    def fit(self, adrs, labels, n_classes: int, sessions=None) -> "WindowNovelty":
        """Calibrate on training ``adrs`` ``(N, 45)`` with class indices ``labels`` ``(N,)``.

        Args:
            sessions: ``(N,)`` session of every row; two or more sessions make
                the radius cross-session (leave one session out).
        """
        L = log_adrs(adrs)
        labels = np.asarray(labels, dtype=np.int64)
        sessions = np.zeros(len(L), dtype=int) if sessions is None else np.asarray(sessions).astype(str)
        self.camera_basis_ = self._camera_basis(L, labels, sessions, np.random.default_rng([self.seed, 1]))
        if self.population:
            from .population import background_population

            self.population_mean_, self.population_precision_ = background_population(self.frames)
        else:
            self.population_mean_ = self.population_precision_ = None
        rng = np.random.default_rng(self.seed)
        lengths = self._lengths()
        means, owners = self._windows(L, labels, sessions, rng)
        self.centroids_, self.known_, self.precision_ = self._centroids_and_precision(means, owners, n_classes)
        in_session = [self._distance(means, self.centroids_, self.known_, self.precision_)]
        in_session += [self._distance(self._windows(L, labels, sessions, rng, n)[0], self.centroids_, self.known_,
                                      self.precision_) for n in lengths[1:]]
        in_session_radii = np.array([self._quantile(d) for d in in_session])
        self.in_session_radius_ = float(in_session_radii[0])
        names = np.unique(sessions)
        held_distances: list[list[np.ndarray]] = [[] for _ in lengths]
        self.twins_ = {}
        if len(names) >= 2:
            twins = self._twins(L, labels, sessions, np.random.default_rng([self.seed, 2]))
            self.twins_ = {str(k): str(v) for k, v in twins.items()}
            for name in names:
                train_rows = (sessions != name) & (sessions != twins.get(name, name))
                m_train, o_train = self._windows(L[train_rows], labels[train_rows], sessions[train_rows], rng)
                centroids, known, precision = self._centroids_and_precision(m_train, o_train, n_classes)
                for k, n in enumerate(lengths):
                    m_held, o_held = self._windows(L[~train_rows], labels[~train_rows], sessions[~train_rows],
                                                   rng, n)
                    seen = known[o_held]  # a person missing from the other sessions cannot be held out
                    if seen.any():
                        held_distances[k].append(self._distance(m_held[seen], centroids, known, precision))
        self.cross_session_ = bool(held_distances[0])
        self.sessions_ = int(len(names))
        if self.cross_session_:
            radii = np.array([self._quantile(np.concatenate(d)) for d in held_distances])
        else:
            radii = in_session_radii * SINGLE_SESSION_MARGIN
        if not radii[0] > 0:
            radii = np.ones(len(lengths))  # one frame per person: no spread to calibrate on, distances stay absolute
        # a longer window never needs a wider radius: the calibration's sampling noise must not say otherwise
        self.radii_ = np.minimum.accumulate(np.maximum(radii, 1e-12))
        self.lengths_ = np.array(lengths)
        self.radius_ = float(self.radii_[0])
        self.frames_ = self.frames
        return self

    def _quantile(self, distances: np.ndarray) -> float:
        return float(np.quantile(distances, self.quantile)) if len(distances) else 0.0

    def with_centroids(self, adrs, labels, n_classes: int) -> "WindowNovelty":
        """A copy knowing other people (their centroids from ``adrs``), keeping this covariance.

        For the on-line models: a few dozen frames per diver in one session
        give their centroids, and the shape of the spread of windows around a
        person — the camera's and the estimator's, not the person's — carries
        over from the pre-trained calibration. Its size may not, for two reasons.

        - A centroid from one visit of a few seconds is itself a window: the
          diver met again (another visit, another heading, another posture)
          lies at the distance of one window from another, not from a
          centroid of many sessions. So the pre-trained radius at n frames is
          combined in quadrature with the pre-trained radius at the frames
          each centroid was made from (the fewest any diver has;
          :attr:`centroid_radius_`): two independent deviations, each within
          its own radius. In the simulated water (``diverid trials
          --framework online``, ``calm``, seed 1) the plain pre-trained radius
          left the first diver met, whose centroid is the oldest, at 1.3–1.6
          radii after 100 frames in 5 trials of 16 (README, "What the trials give").
        - The water is another session, often noisier than the training one:
          :meth:`in_water_radius`, measured on ``adrs``, is the floor.

        Args:
            adrs: ``(M, 45)`` ADRs, each person's rows in the order they were
                collected (the in-water radius splits them in time).
        """
        L = log_adrs(adrs)
        labels = np.asarray(labels, dtype=np.int64)
        means, owners = self._windows(L, labels, np.zeros(len(L), dtype=int), np.random.default_rng(self.seed))
        other = WindowNovelty(self.frames, self.quantile, self.windows_per_group, self.seed, self.max_frames,
                              self.camera_dims, self.twin_out, self.population)
        other.camera_basis_ = self.camera_basis_
        other.population_mean_, other.population_precision_ = self._population_model()
        other.centroids_, other.known_ = self._centroids(means, owners, n_classes)
        other.precision_ = self.precision_
        other.lengths_ = self.lengths_
        other.water_radii_ = np.array([self.in_water_radius(L, labels, n) for n in self.lengths_])
        collected = np.bincount(labels, minlength=n_classes)
        other.centroid_radius_ = self.radius_at(int(collected[collected > 0].min()))
        other.radii_ = np.maximum(np.hypot(self.radii_, other.centroid_radius_), other.water_radii_)
        other.water_radius_ = float(other.water_radii_[0])
        other.radius_ = float(other.radii_[0])
        other.in_session_radius_ = self.in_session_radius_
        other.cross_session_, other.sessions_, other.frames_ = self.cross_session_, self.sessions_, self.frames_
        return other

    def in_water_radius(self, log_adrs: np.ndarray, labels: np.ndarray, frames: int | None = None) -> float:
        """The radius this dive's own noise needs, from each person's collected frames.

        Each person's frames, in collection order, are split into a first and
        a second half (in time, as consecutive frames are alike): the
        distance between the halves' means measures the window noise of
        this camera, estimator and water. Window noise scales as 1 / frames,
        so the halves' mean square, rescaled from two windows of n/2 frames
        to one of ``frames`` (default :attr:`frames`) against a centroid of n, is the expected
        mean square of a known person's window; the radius is its
        :attr:`quantile` for a chi-square law in the 45 dimensions. Zero when
        no person has :data:`MIN_SPLIT_FRAMES` frames.
        """
        from scipy.stats import chi2

        frames = frames or self.frames
        scaled = []
        for label in np.unique(labels):
            rows = log_adrs[labels == label]
            half = len(rows) // 2
            if half < MIN_SPLIT_FRAMES // 2:
                continue
            diff = self._project(rows[:half].mean(axis=0) - rows[half:2 * half].mean(axis=0))
            mean_square = float(diff @ self.precision_ @ diff) / len(diff)
            scaled.append(mean_square * (1 / frames + 1 / len(rows)) / (2 / half))
        if not scaled:
            return 0.0
        dims = log_adrs.shape[1] - len(getattr(self, "camera_basis_", ()))  # the directions the distance sees
        return float(np.sqrt(np.mean(scaled) * chi2.ppf(self.quantile, dims) / dims))

    # -- scoring ------------------------------------------------------------------------------
    def _population_model(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(mean, precision)`` of the background population in use, or ``(None, None)``."""
        return getattr(self, "population_mean_", None), getattr(self, "population_precision_", None)

    def _distance(self, means, centroids, known, precision) -> np.ndarray:
        """Root-mean-square Mahalanobis distance per dimension to the nearest known centroid ``(W,)``;
        with a background population, of the likelihood ratio (0 where the population
        explains a window worse than a known person does)."""
        diff = means[:, None, :] - centroids[known][None]
        d2 = np.einsum("wcd,de,wce->wc", diff, precision, diff, optimize=True).min(axis=1)
        mean, population_precision = self._population_model()
        if mean is not None:
            off = means - self._project(mean[None])[0]  # in the same subspace as the means
            d2 = d2 - np.einsum("wd,de,we->w", off, population_precision, off, optimize=True)
        return np.sqrt(np.maximum(d2, 0.0) / means.shape[1])

    def radius_at(self, frames: int) -> float:
        """The calibration radius for windows of ``frames`` frames (log–log
        interpolation between the calibrated lengths; clamped at both ends)."""
        lengths, radii = self.lengths_, self.radii_
        if len(lengths) == 1 or frames <= lengths[0]:
            return float(radii[0])
        return float(np.exp(np.interp(np.log(frames), np.log(lengths), np.log(radii))))

    def score_means(self, log_adr_means: np.ndarray, frames: int | None = None) -> np.ndarray:
        """Novelty ``(W,)`` of windows of ``frames`` frames (default F) given the
        mean log-ADRs of their frames ``(W, 45)``."""
        means = self._project(np.atleast_2d(np.asarray(log_adr_means, dtype=np.float64)))
        radius = self.radius_at(frames) if frames is not None else self.radius_
        return self._distance(means, self.centroids_, self.known_, self.precision_) / radius

    def score(self, adrs: np.ndarray) -> np.ndarray:
        """Novelty ``(W,)`` of windows of ADRs ``(W, n, 45)``, against the radius at n frames."""
        adrs = np.asarray(adrs)
        return self.score_means(window_mean(log_adrs(adrs)), adrs.shape[-2])

    # -- persistence --------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        centroids = np.where(self.known_[:, None], self.centroids_, np.nan)
        return {"novelty_centroids": centroids, "novelty_precision": self.precision_,
                "novelty_radius": np.array(self.radius_), "novelty_frames": np.array(self.frames_),
                "novelty_cross_session": np.array(self.cross_session_),
                "novelty_lengths": np.asarray(self.lengths_, dtype=np.int64),
                "novelty_radii": np.asarray(self.radii_, dtype=np.float64),
                "novelty_camera_basis": np.asarray(self.camera_basis_, dtype=np.float64),
                **self._population_arrays()}

    def _population_arrays(self) -> dict[str, np.ndarray]:
        mean, precision = self._population_model()
        if mean is None:
            return {}
        return {"novelty_population_mean": np.asarray(mean, dtype=np.float64),
                "novelty_population_precision": np.asarray(precision, dtype=np.float64)}

    @classmethod
    def from_arrays(cls, arrays: dict, n_features: int, n_classes: int) -> "WindowNovelty":
        """Rebuild from :meth:`to_arrays`; ValueError names a missing or misshapen array.

        ``novelty_lengths`` and ``novelty_radii`` are optional (models written
        before sequential decisions): one radius, at F, then.
        ``novelty_camera_basis`` is optional (models written before it): no
        direction ignored, then."""
        shapes = {"novelty_centroids": (n_classes, n_features), "novelty_precision": (n_features, n_features),
                  "novelty_radius": (), "novelty_frames": (), "novelty_cross_session": ()}
        for key, shape in shapes.items():
            if key not in arrays:
                raise ValueError(f"missing array {key!r}")
            if tuple(np.shape(arrays[key])) != shape:
                raise ValueError(f"array {key!r} has shape {tuple(np.shape(arrays[key]))} (expected {shape})")
        centroids = np.asarray(arrays["novelty_centroids"], dtype=np.float64)
        known = np.isfinite(centroids).all(axis=1)
        for key in ("novelty_precision", "novelty_radius"):
            if not np.isfinite(np.asarray(arrays[key], dtype=np.float64)).all():
                raise ValueError(f"array {key!r} contains NaN or infinite values")
        if not known.any():
            raise ValueError("array 'novelty_centroids' has no finite centroid")
        if float(arrays["novelty_radius"]) <= 0 or int(arrays["novelty_frames"]) < 1:
            raise ValueError("arrays 'novelty_radius' and 'novelty_frames' must be positive")
        lengths, radii = cls._lengths_from_arrays(arrays)
        model = cls(frames=int(arrays["novelty_frames"]), max_frames=int(lengths[-1]))
        model.lengths_, model.radii_ = lengths, radii
        model.centroids_ = np.where(known[:, None], centroids, 0.0)
        model.known_ = known
        model.precision_ = np.asarray(arrays["novelty_precision"], dtype=np.float64)
        model.radius_ = float(arrays["novelty_radius"])
        model.in_session_radius_ = float("nan")  # not stored: only the radius in force matters
        model.cross_session_ = bool(arrays["novelty_cross_session"])
        model.sessions_ = 0
        model.frames_ = int(arrays["novelty_frames"])
        model.camera_basis_ = cls._camera_basis_from_arrays(arrays, n_features)
        model.camera_dims = len(model.camera_basis_)
        model.population_mean_, model.population_precision_ = cls._population_from_arrays(arrays, n_features)
        model.population = model.population_mean_ is not None
        return model

    @staticmethod
    def _camera_basis_from_arrays(arrays: dict, n_features: int) -> np.ndarray:
        if "novelty_camera_basis" not in arrays:
            return np.zeros((0, n_features))
        basis = np.asarray(arrays["novelty_camera_basis"], dtype=np.float64)
        if basis.ndim != 2 or basis.shape[1] != n_features or len(basis) >= n_features:
            raise ValueError(f"array 'novelty_camera_basis' has shape {basis.shape} (expected (k, {n_features}) "
                             f"with k < {n_features})")
        if not np.isfinite(basis).all() or not np.allclose(basis @ basis.T, np.eye(len(basis)), atol=1e-6):
            raise ValueError("array 'novelty_camera_basis' must be finite orthonormal rows")
        return basis

    @staticmethod
    def _population_from_arrays(arrays: dict, n_features: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        keys = ("novelty_population_mean", "novelty_population_precision")
        present = [k for k in keys if k in arrays]
        if not present:
            return None, None
        if len(present) == 1:
            raise ValueError(f"missing array {(set(keys) - set(present)).pop()!r} (it comes with the other of the pair)")
        mean = np.asarray(arrays[keys[0]], dtype=np.float64)
        precision = np.asarray(arrays[keys[1]], dtype=np.float64)
        if mean.shape != (n_features,) or precision.shape != (n_features, n_features):
            raise ValueError(f"arrays {keys[0]!r} {mean.shape} and {keys[1]!r} {precision.shape} must have shapes "
                             f"({n_features},) and ({n_features}, {n_features})")
        if not (np.isfinite(mean).all() and np.isfinite(precision).all()):
            raise ValueError(f"arrays {keys[0]!r} and {keys[1]!r} contain NaN or infinite values")
        if not np.allclose(precision, precision.T, rtol=1e-9, atol=1e-9 * np.abs(precision).max()):
            raise ValueError(f"array {keys[1]!r} is not symmetric")
        return mean, precision

    @staticmethod
    def _lengths_from_arrays(arrays: dict) -> tuple[np.ndarray, np.ndarray]:
        frames, radius = int(arrays["novelty_frames"]), float(arrays["novelty_radius"])
        if "novelty_lengths" not in arrays and "novelty_radii" not in arrays:
            return np.array([frames]), np.array([radius])
        for key in ("novelty_lengths", "novelty_radii"):
            if key not in arrays:
                raise ValueError(f"missing array {key!r} (it comes with the other of the pair)")
        lengths = np.asarray(arrays["novelty_lengths"])
        radii = np.asarray(arrays["novelty_radii"], dtype=np.float64)
        if lengths.ndim != 1 or radii.shape != lengths.shape or not len(lengths):
            raise ValueError(f"arrays 'novelty_lengths' {lengths.shape} and 'novelty_radii' {radii.shape} "
                             "must be the same one-dimensional length")
        if not np.isfinite(radii).all() or (radii <= 0).any():
            raise ValueError("array 'novelty_radii' must be finite and positive")
        if not np.issubdtype(lengths.dtype, np.integer) or lengths[0] != frames or (np.diff(lengths) <= 0).any():
            raise ValueError(f"array 'novelty_lengths' must be increasing whole frame counts from "
                             f"novelty_frames ({frames})")
        if radii[0] != radius:
            raise ValueError("array 'novelty_radii' must start with novelty_radius")
        return lengths.astype(np.int64), radii
