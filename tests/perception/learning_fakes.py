"""Small synthetic keypoint sets for the learning-core tests.

A deliberately simple model of a person standing upright and facing the
camera: per-subject segment lengths (mm), per-frame arm/leg angles, a scale
(pixels per mm, i.e. distance) and translation, and keypoint noise
proportional to the person's size. Enough to make classes separable but not
trivially so, and fast to generate. ``import learning_fakes`` works from any
test: pyproject.toml puts the test helper folders on pytest's ``pythonpath``.
"""

from __future__ import annotations

import numpy as np

from perception.datasets import KeypointDataset
from perception.keypoints import KP, empty_keypoints
from perception.params import EmbeddingParams, PaperParams
from perception.training import extract_features, train_all

# Joint-centre segment means and SDs in mm (roughly ANSUR II derived).
SEGMENT_MEANS = {"shoulder": 330.0, "hip": 175.0, "upper_arm": 320.0, "forearm": 255.0,
                 "thigh": 440.0, "torso": 500.0}
SEGMENT_SDS = {"shoulder": 20.0, "hip": 12.0, "upper_arm": 18.0, "forearm": 15.0,
               "thigh": 25.0, "torso": 25.0}


def subject_bodies(n_subjects: int, rng: np.random.Generator) -> list[dict[str, float]]:
    """Random segment lengths for ``n_subjects`` people."""
    return [{k: SEGMENT_MEANS[k] + SEGMENT_SDS[k] * rng.standard_normal() for k in SEGMENT_MEANS}
            for _ in range(n_subjects)]


def poses(body: dict[str, float], n: int, rng: np.random.Generator, *,
          scale_range=(0.15, 0.5), noise: float = 0.01, image=(1280, 720)) -> np.ndarray:
    """``(n, 17, 3)`` frontal standing poses of one body, all ID keypoints seen.

    Args:
        scale_range: pixels per mm (the camera distance), uniform per frame.
        noise: keypoint noise SD as a fraction of the person's pixel height.
    """
    kps = empty_keypoints(n)
    s = rng.uniform(*scale_range, size=n)
    sw, hw = body["shoulder"] / 2, body["hip"] / 2
    torso_h = np.sqrt(body["torso"] ** 2 - (sw - hw) ** 2)
    arm_a = np.radians(rng.normal(10, 4, size=(n, 2)))           # upper arm from vertical
    fore_a = arm_a + np.radians(rng.normal(0, 6, size=(n, 2)))  # forearm
    leg_a = np.radians(rng.normal(4, 2, size=(n, 2)))
    pts = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):  # subject's left = image right
        k = 0 if side == "left" else 1
        sh = np.stack([np.full(n, sign * sw), np.zeros(n)], axis=1)
        hip = np.stack([np.full(n, sign * hw), np.full(n, torso_h)], axis=1)
        el = sh + body["upper_arm"] * np.stack([sign * np.sin(arm_a[:, k]), np.cos(arm_a[:, k])], axis=1)
        wr = el + body["forearm"] * np.stack([sign * np.sin(fore_a[:, k]), np.cos(fore_a[:, k])], axis=1)
        kn = hip + body["thigh"] * np.stack([sign * np.sin(leg_a[:, k]), np.cos(leg_a[:, k])], axis=1)
        pts.update({f"{side}_shoulder": sh, f"{side}_hip": hip, f"{side}_elbow": el,
                    f"{side}_wrist": wr, f"{side}_knee": kn})
    height_px = 1700.0 * s
    centre = np.stack([rng.uniform(0.3, 0.7, n) * image[0], rng.uniform(0.2, 0.4, n) * image[1]], axis=1)
    for name, p in pts.items():
        xy = centre + p * s[:, None] + rng.normal(0, 1, size=(n, 2)) * (noise * height_px)[:, None]
        kps[:, KP[name], :2] = xy
        kps[:, KP[name], 2] = rng.uniform(0.6, 1.0, size=n)
    return kps


def dataset(n_divers: int = 3, n_swimmers: int = 2, n_per: int = 60, seed: int = 0,
            **pose_kwargs) -> KeypointDataset:
    """A small labelled :class:`KeypointDataset` (divers ``D0..``, swimmers ``S0..``)."""
    rng = np.random.default_rng(seed)
    bodies = subject_bodies(n_divers + n_swimmers, rng)
    names = [f"D{i}" for i in range(n_divers)] + [f"S{i}" for i in range(n_swimmers)]
    roles = ["diver"] * n_divers + ["swimmer"] * n_swimmers
    parts = [poses(b, n_per, rng, **pose_kwargs) for b in bodies]
    kps = np.concatenate(parts)
    n = len(kps)
    return KeypointDataset(kps, np.repeat(names, n_per), np.repeat(roles, n_per),
                           np.array(["s1"] * n), np.tile(np.arange(n_per), len(names)),
                           np.full(n, 1280.0), np.full(n, 720.0), source="<fake>")


def same_split(seed: int = 0, n_per_train: int = 60, n_per_test: int = 60, **kw):
    """Train and test sets of the same subjects (disjoint frames)."""
    full = dataset(n_per=n_per_train + n_per_test, seed=seed, **kw)
    first = full.frame < n_per_train
    return full.select(first), full.select(~first)


TINY_PARAMS = PaperParams(embedding=EmbeddingParams(hidden_dims=(32, 16)))
"""The paper's parameters with a small embedding network (fast to train in tests)."""


def trained_set(directory, seed: int, n_per: int):
    """All 10 models trained on a fake split (3 embedding epochs), saved to ``directory``.

    Returns ``(models, saved directory, test-split features)``.
    """
    train, test = same_split(seed=seed, n_per_train=n_per, n_per_test=n_per, noise=0.004)
    models = train_all(train, TINY_PARAMS, epochs=3, progress=False)
    return models, models.save(directory), extract_features(test, TINY_PARAMS)
