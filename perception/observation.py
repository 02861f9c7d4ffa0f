"""What a pose estimator reports when it looks at a person: noise and failures.

:class:`ObservationModel` turns the true pixel positions of the 17 COCO
keypoints into what an estimator such as HRNet would output, ``(N, 17, 3)``
keypoints ``x, y, score`` (missing = NaN, score 0; see
:mod:`perception.keypoints`). It is the one model of estimator error in the
project: the synthetic dataset generator and the simulator's camera both use
it.

Noise follows COCO's object keypoint similarity (OKS): a keypoint's error is
Gaussian with a per-coordinate SD of ``noise_scale · 2σ_k · s`` (combined
with a small resolution floor ``pixel_noise``), where
``σ_k`` is the keypoint's COCO OKS sigma (annotators' spread) and ``s`` the
person's scale — the square root of their silhouette area in pixels (see
:func:`person_scale_px`). ``noise_scale = 1`` would make the estimator as
noisy as COCO's human annotators are with each other on in-the-wild images.

Failures, each at its own rate:

- *fast arm motion*: per arm, the wrist is thrown far off (blur) and the
  elbow part of the way;
- *left/right swap*: the whole body labelled mirror-wise (as if seen from
  behind), or a single left/right pair of joints exchanged;
- *missed points*: a keypoint not reported (NaN, score 0);
- *garbage poses*: every keypoint scattered over the person's box.

Scores come from the error each keypoint actually has (its OKS term, plus a
little noise), so bad points tend to get low scores; swapped points keep the
high scores estimators typically give them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .keypoints import COCO_OKS_SIGMAS, FLIP_INDEX, KP, NUM_KEYPOINTS

#: Frontal silhouette area of a standing person / stature² (≈ 0.55 m² for a
#: 1.75 m adult); its square root turns a stature into the OKS scale ``s``.
FRONTAL_AREA_PER_STATURE_SQ = 0.18

#: Left/right joint pairs a single-pair swap may exchange (left index, right index).
SWAP_PAIRS = np.array([(KP[f"left_{j}"], KP[f"right_{j}"])
                       for j in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")])

# Wrist and elbow of the (left, right) arm.
_WRISTS = np.array([KP["left_wrist"], KP["right_wrist"]])
_ELBOWS = np.array([KP["left_elbow"], KP["right_elbow"]])


def person_scale_px(stature_m, depth_m, focal_px) -> np.ndarray:
    """OKS scale ``s`` (pixels): square root of the person's silhouette area
    in the image, from their stature, their depth and the focal length."""
    stature_px = np.asarray(focal_px, float) * np.asarray(stature_m, float) / np.asarray(depth_m, float)
    return np.sqrt(FRONTAL_AREA_PER_STATURE_SQ) * stature_px


@dataclass(frozen=True)
class ObservationModel:
    """A pose estimator's error model. Rates are probabilities per frame
    unless stated otherwise.

    Attributes:
        noise_scale: keypoint noise SD per coordinate, in units of
            ``2σ_k · s`` (COCO OKS); 1 = COCO annotator spread.
        pixel_noise: SD in pixels of an error independent of the person's
            size (pixel quantisation, blur, the estimator's heatmap stride),
            added in quadrature; it makes far-away people relatively noisier.
        fast_arm_rate: per arm and frame, chance the arm moved fast.
        fast_arm_displacement: ``(min, max)`` wrist displacement, in units of
            ``s``, uniformly drawn, in a random direction.
        fast_arm_elbow_fraction: the elbow moves this fraction of the
            wrist's displacement.
        swap_rate: chance the whole pose is labelled left-for-right.
        pair_swap_rate: chance one left/right pair (see ``SWAP_PAIRS``) is
            exchanged.
        miss_rate: per keypoint, chance it is not reported.
        garbage_rate: chance the whole pose is garbage.
        score_max: score of a perfectly placed keypoint (before noise).
        score_tolerance: error (in units of the keypoint's OKS scale
            ``2σ_k · s``) at which the score has fallen to ``exp(-1/2)`` of
            ``score_max``.
        score_sd: SD of the noise added to every score.
        score_min: smallest score of a reported keypoint.
    """

    noise_scale: float = 0.1
    pixel_noise: float = 1.5
    fast_arm_rate: float = 0.03
    fast_arm_displacement: tuple[float, float] = (0.15, 0.5)
    fast_arm_elbow_fraction: float = 0.4
    swap_rate: float = 0.03
    pair_swap_rate: float = 0.03
    miss_rate: float = 0.005
    garbage_rate: float = 0.01
    score_max: float = 0.95
    score_tolerance: float = 2.0
    score_sd: float = 0.04
    score_min: float = 0.05

    def __post_init__(self):
        for name in ("fast_arm_rate", "swap_rate", "pair_swap_rate", "miss_rate", "garbage_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} is {value} (expected a probability in [0, 1])")
        for name in ("noise_scale", "pixel_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} is {getattr(self, name)} (expected >= 0)")

    def observe(self, pixels, person_scale_px, rng: np.random.Generator, *,
                return_events: bool = False):
        """Estimated keypoints of people whose true keypoints are ``pixels``.

        Args:
            pixels: ``(N, 17, 2)`` true pixel positions; NaN where a keypoint
                is not visible (out of the image, behind the camera) — it
                stays missing.
            person_scale_px: ``(N,)`` OKS scale ``s`` of each person (see
                :func:`person_scale_px`).
            rng: random generator.
            return_events: also return what went wrong in each frame.

        Returns:
            ``(N, 17, 3)`` keypoints, or ``(keypoints, events)`` where events
            holds boolean arrays ``fast_arm (N, 2)`` (left, right arm),
            ``swap (N,)``, ``garbage (N,)``, ``missed (N, 17)`` and the int
            array ``swapped_pair (N,)`` (row of ``SWAP_PAIRS``, -1 if none).
        """
        true = np.asarray(pixels, dtype=float)
        if true.ndim != 3 or true.shape[1:] != (NUM_KEYPOINTS, 2):
            raise ValueError(f"pixels must have shape (N, 17, 2), got {true.shape}")
        n = len(true)
        s = np.asarray(person_scale_px, dtype=float)
        if s.shape != (n,):
            s = np.broadcast_to(s, (n,))
        kappa = 2.0 * COCO_OKS_SIGMAS * s[:, None]  # (N, 17) OKS scale per keypoint
        seen = np.isfinite(true).all(-1)

        sd = np.hypot(self.noise_scale * kappa, self.pixel_noise)
        xy = true + rng.normal(size=true.shape) * sd[..., None]

        # The uniform draws of the fast-arm and garbage events, in one call
        # (the camera simulator observes one person per frame, where numpy's
        # per-call cost dominates): the same stream as drawing, in turn,
        # ``random((n, 2))`` (fast arm), ``uniform(0, 2π, (n, 2))`` (its
        # direction), ``uniform(lo, hi, (n, 2))`` (its size), ``random(n)``
        # (garbage) — ``uniform(a, b)`` is ``a + (b - a) · random()``.
        draws = rng.random(7 * n)
        fast_arm = draws[:2 * n].reshape(n, 2) < self.fast_arm_rate
        garbage = draws[6 * n:] < self.garbage_rate

        # Fast arm motion: wrist thrown off, elbow partly.
        if fast_arm.any():
            lo, hi = self.fast_arm_displacement
            angle = 0.0 + (2 * np.pi - 0.0) * draws[2 * n:4 * n].reshape(n, 2)
            size = lo + (hi - lo) * draws[4 * n:6 * n].reshape(n, 2)
            throw = (size * s[:, None])[..., None] * np.stack(
                [np.cos(angle), np.sin(angle)], -1) * fast_arm[..., None]
            xy[:, _WRISTS] += throw
            xy[:, _ELBOWS] += self.fast_arm_elbow_fraction * throw

        # Garbage: keypoints scattered uniformly over the person's box.
        if garbage.any():
            box = person_box(true[garbage])
            u = rng.random((int(garbage.sum()), NUM_KEYPOINTS, 2))
            xy[garbage] = box[:, None, :2] + u * (box[:, None, 2:] - box[:, None, :2])

        diff = xy - true
        error = np.sqrt(np.einsum("nkc,nkc->nk", diff, diff))
        score = self.score_max * np.exp(-0.5 * (error / (self.score_tolerance * kappa)) ** 2)
        # (np.minimum/np.maximum: np.clip's Python wrapper costs more than the work here.)
        score = np.minimum(np.maximum(score + rng.normal(0.0, self.score_sd, score.shape),
                                      self.score_min), 1.0)
        out = np.empty((n, NUM_KEYPOINTS, 3))
        out[..., :2] = xy
        out[..., 2] = score

        # Swaps exchange whole (x, y, score) entries: estimators stay confident.
        pair_swapped = rng.random(n) < self.pair_swap_rate
        pair = np.where(pair_swapped, rng.integers(0, len(SWAP_PAIRS), n), -1)
        rows = pair_swapped.nonzero()[0]
        seen_out = seen.copy()
        if len(rows):
            left, right = SWAP_PAIRS[pair[rows], 0], SWAP_PAIRS[pair[rows], 1]
            a, b = out[rows, left].copy(), out[rows, right].copy()
            out[rows, left], out[rows, right] = b, a
            sa, sb = seen_out[rows, left].copy(), seen_out[rows, right].copy()
            seen_out[rows, left], seen_out[rows, right] = sb, sa
        # The whole-body swap and the missed points, one draw (the stream of
        # ``random(n)`` then ``random((n, 17))``).
        draws = rng.random(n * (1 + NUM_KEYPOINTS))
        swap = draws[:n] < self.swap_rate
        if swap.any():
            out[swap] = out[swap][:, FLIP_INDEX]
            seen_out[swap] = seen_out[swap][:, FLIP_INDEX]

        missed = draws[n:].reshape(n, NUM_KEYPOINTS) < self.miss_rate
        gone = missed | ~seen_out
        out[gone] = (np.nan, np.nan, 0.0)
        if not return_events:
            return out
        return out, {"fast_arm": fast_arm, "swap": swap, "swapped_pair": pair,
                     "garbage": garbage, "missed": missed & seen_out}


def person_box(points, margin: float = 0.0) -> np.ndarray:
    """Bounding boxes ``(N, 4)`` = ``x_min, y_min, x_max, y_max`` (pixels).

    Args:
        points: ``(N, 17, 2)`` pixels or ``(N, 17, 3)`` keypoints (a keypoint
            with score 0 or NaN coordinates is left out).
        margin: grow each side by this fraction of the box's width/height.

    Rows with no usable point are NaN.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim == 2:
        p = p[None]
    ok = np.isfinite(p[..., 0]) & np.isfinite(p[..., 1])
    if p.shape[-1] == 3:
        ok &= p[..., 2] > 0
    x = np.where(ok, p[..., 0], np.nan)
    y = np.where(ok, p[..., 1], np.nan)
    box = np.full((len(p), 4), np.nan)
    any_ok = ok.any(1)
    if any_ok.any():
        box[any_ok] = np.stack([np.nanmin(x[any_ok], 1), np.nanmin(y[any_ok], 1),
                                np.nanmax(x[any_ok], 1), np.nanmax(y[any_ok], 1)], -1)
    if margin:
        size = np.concatenate([box[:, 2:] - box[:, :2]] * 2, -1)
        box = box + margin * size * np.array([-1.0, -1.0, 1.0, 1.0])
    return box


__all__ = ["FRONTAL_AREA_PER_STATURE_SQ", "ObservationModel", "SWAP_PAIRS", "person_box",
           "person_scale_px"]
