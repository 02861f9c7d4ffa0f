"""Every number the paper fixes, named once, with the paper's value as default.

These dataclasses are the single source of the defaults: the library's
estimators take them, the CLI exposes them as options and a mission YAML's
``parameters`` section overrides them by field name. Change a default here
and it changes everywhere.

Reference: Hong, Enan & Sattar, "Diver Identification Using Anthropometric
Data Ratios for Underwater Multi-Human-Robot Collaboration" (the paper).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


@dataclass(frozen=True)
class FilterParams:
    """Anthropometric pose-filter thresholds (paper §III-A-1).

    Pixel thresholds are the paper's (``hw_min = k_th = sw_min = 10``). The
    paper leaves "similar" and "slightly" unquantified; the tolerances below
    make them explicit. They were chosen from ANSUR II: the 1st–99th
    percentile of each ratio over 6,068 people, widened for keypoint noise.
    """

    hw_min: float = 10.0
    """Minimum hip width in pixels."""
    k_th: float = 10.0
    """Minimum distance between the knees in pixels."""
    sw_min: float = 10.0
    """Minimum shoulder width in pixels."""
    similar_tolerance: float = 0.25
    """Left and right limb segments are "similar" when
    ``|a - b| <= similar_tolerance * max(a, b)``."""
    upper_to_lower_arm_min: float = 0.95
    upper_to_lower_arm_max: float = 1.6
    """"Upper arm slightly longer than the lower arm": the ratio upper/lower
    must lie in [min, max] (ANSUR: acromion–radiale / radiale–stylion ≈ 1.25)."""
    torso_to_shoulder_min: float = 1.0
    torso_to_shoulder_max: float = 2.5
    """"Shoulder-to-hip slightly longer than shoulder width": ratio of the
    mean torso side to shoulder width in [min, max]."""
    torso_to_thigh_max: float = 2.0
    """"Shoulder-to-hip cannot be twice the hip-to-knee distance": the ratio
    must stay below this."""


@dataclass(frozen=True)
class EmbeddingParams:
    """Embedding network and its triplet-loss training (paper Table I, §IV-B)."""

    input_dim: int = 45
    hidden_dims: tuple[int, ...] = (1024, 512, 256)
    """Linear → LeakyReLU → BatchNorm blocks, in order."""
    output_dim: int = 16
    margin: float = 0.3
    """Triplet margin m in max(0, D(A,P) − D(A,N) + m), D = cosine distance."""
    learning_rate: float = 5e-4
    batch_size: int = 512
    epochs: int = 1000
    """The paper's schedule. The fast default schedule stops earlier (see
    :class:`TrainingSchedule`)."""
    leaky_relu_slope: float = 0.01


@dataclass(frozen=True)
class ClassifierParams:
    """Classifiers on ADRs or embeddings (paper §IV-B)."""

    knn_k: int = 5
    """Neighbours of the KNN models."""
    classifier_hidden: int = 64
    """Hidden width of the two-layer *_NN classification net."""


@dataclass(frozen=True)
class IdentifyParams:
    """Deciding a diver's identity from a batch of frames (paper §III-B)."""

    frames: int = 50
    """F: filtered poses collected per diver before deciding."""
    reject_threshold: float = 0.5
    """Open-set rejection: below this confidence the answer is "none of the
    known divers"."""


@dataclass(frozen=True)
class PaperParams:
    """All of the above, as one object a mission or CLI can override."""

    filter: FilterParams = field(default_factory=FilterParams)
    embedding: EmbeddingParams = field(default_factory=EmbeddingParams)
    classifier: ClassifierParams = field(default_factory=ClassifierParams)
    identify: IdentifyParams = field(default_factory=IdentifyParams)


def replace(params, **changes):
    """``dataclasses.replace`` that names the offending field on a typo."""
    names = {f.name for f in dataclasses.fields(params)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise KeyError(f"{type(params).__name__} has no field {unknown[0]!r}; "
                       f"expected one of {sorted(names)}")
    return dataclasses.replace(params, **changes)
