"""A background population for the open set: how the windows of people at large spread.

The open-set distance (:mod:`perception.novelty`) asks how far a window lies
from the nearest known person. A window can lie near a known diver and near
most other people too: a body of common proportions is weak evidence of any
one person. Speaker verification meets the same problem with a background
model, and so does this module. :func:`background_population` renders
:data:`POPULATION_PEOPLE` ANSUR II people (half of them in diving gear) as
``diverid synth`` renders its training days, at its default noise, and fits
one Gaussian to their F-frame window means: the population's mean log-ADRs
and precision. With ``identify.novelty_population`` the distance becomes a
likelihood ratio: the squared distance to the nearest known person minus the
squared distance to the population's mean.

The people are real (ANSUR II's measurements); their keypoints come from
this project's body and camera model, so on footage of another pose
estimator the population's mean may sit off. The cross-session radius is
calibrated on the training data with the same ratio, which absorbs a shift
common to everyone but not a tilt.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

POPULATION_PEOPLE = 120
"""People of the background population, half of them divers (in gear)."""
POPULATION_FRAMES = 300
"""Frames per person of the background population, over ``diverid synth``'s training days."""
POPULATION_WINDOWS = 20
"""Random windows drawn per person and day for the population's Gaussian."""
POPULATION_SEED = 9000
"""Seed of the population: the same people and renderings on every machine."""


@functools.lru_cache(maxsize=4)
def background_population(frames: int) -> tuple[np.ndarray, np.ndarray]:
    """``(mean (45,), precision (45, 45))`` of the population's ``frames``-frame window
    means of log-ADRs (Ledoit-Wolf), read-only; the same on every call."""
    from sklearn.covariance import LedoitWolf

    from .features import adr, log_adrs
    from .filtering import PoseFilter
    from .synth import SynthConfig, generate
    from .windows import group_keys, random_windows

    divers = POPULATION_PEOPLE // 2
    config = dataclasses.replace(SynthConfig(), n_divers=divers, n_swimmers=POPULATION_PEOPLE - divers,
                                 train_frames=POPULATION_FRAMES, test_frames=1, seed=POPULATION_SEED)
    train, _ = generate(config)
    keep = PoseFilter().mask(train.keypoints)
    L = log_adrs(adr(train.keypoints[keep]))
    idx, _ = random_windows(group_keys(train.subject[keep], train.session[keep]), int(frames), POPULATION_WINDOWS,
                            np.random.default_rng(POPULATION_SEED))
    fit = LedoitWolf().fit(L[idx].mean(axis=1))
    mean, precision = fit.location_.copy(), fit.precision_.copy()
    mean.setflags(write=False)
    precision.setflags(write=False)
    return mean, precision
