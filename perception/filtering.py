"""The paper's anthropometric pose filter (§III-A-1), vectorised over poses.

A pose is kept only if all 10 identification keypoints were seen and all 11
rules of the paper hold. Image ``y`` grows downward, so "lower" means a
larger ``y``. Rule names (:data:`RULES`, in this order)::

    missing_keypoint                 every ID keypoint has finite x, y and score > 0
    hips_below_shoulders             each hip is lower than the shoulder on its side
    knees_below_hips                 each knee is lower than the hip on its side
    hip_width_min                    hip width > hw_min
    thighs_similar                   both hip-to-knee distances similar
    forearms_similar                 both elbow-to-wrist distances similar
    upper_arm_longer_than_forearm    on each side upper/lower arm in [min, max]
    knee_distance_min                distance between the knees > k_th
    torso_longer_than_shoulder_width mean shoulder-to-hip / shoulder width in [min, max]
    torso_under_twice_thigh          mean shoulder-to-hip / mean hip-to-knee < max
    shoulder_width_min               shoulder width > sw_min
    torso_longer_than_arm            on each side shoulder-to-hip > upper arm and > forearm

Thresholds and the tolerances that make "similar" and "slightly" precise
live in :class:`perception.params.FilterParams`. Together the rules imply
every anthropometric distance of a kept pose is finite and positive, so no
NaN or infinite ratio reaches a classifier.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .features import AD_INDEX, anthropometric_distances
from .keypoints import ID_INDICES, KP, as_keypoints
from .params import FilterParams

RULES: tuple[str, ...] = (
    "missing_keypoint",
    "hips_below_shoulders",
    "knees_below_hips",
    "hip_width_min",
    "thighs_similar",
    "forearms_similar",
    "upper_arm_longer_than_forearm",
    "knee_distance_min",
    "torso_longer_than_shoulder_width",
    "torso_under_twice_thigh",
    "shoulder_width_min",
    "torso_longer_than_arm",
)
"""Filter rules in evaluation order; the first is the completeness check."""


@dataclass
class FilterReport:
    """Which poses passed which rule.

    Attributes:
        rules: rule names, the columns of ``passed``.
        passed: ``(N, R)`` bool. For a pose with a missing keypoint every
            geometric rule is recorded as failed (it cannot be checked).
    """

    rules: tuple[str, ...]
    passed: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """``(N,)`` bool: the pose passed every rule."""
        return self.passed.all(axis=1)

    @property
    def n_total(self) -> int:
        return int(self.passed.shape[0])

    @property
    def n_kept(self) -> int:
        return int(self.mask.sum())

    @property
    def rejections(self) -> dict[str, int]:
        """Poses rejected by each rule.

        ``missing_keypoint`` counts incomplete poses; every geometric rule
        counts the complete poses that fail it (a pose failing several rules
        is counted under each).
        """
        complete = self.passed[:, 0]
        counts = {self.rules[0]: int((~complete).sum())}
        for r, name in enumerate(self.rules[1:], start=1):
            counts[name] = int((complete & ~self.passed[:, r]).sum())
        return counts

    @property
    def sole_rejections(self) -> dict[str, int]:
        """Poses for which this rule is the only failing one (an incomplete
        pose counts under ``missing_keypoint`` alone)."""
        complete = self.passed[:, 0]
        failed = ~self.passed[:, 1:]
        sole = complete & (failed.sum(axis=1) == 1)
        counts = {self.rules[0]: int((~complete).sum())}
        counts.update({name: int((sole & failed[:, r]).sum()) for r, name in enumerate(self.rules[1:])})
        return counts

    def summary(self) -> str:
        """A small table: kept count and per-rule rejections."""
        rej, sole = self.rejections, self.sole_rejections
        width = max(len(r) for r in self.rules)
        lines = [f"pose filter: kept {self.n_kept} of {self.n_total} poses",
                 f"  {'rule'.ljust(width)}  rejected  only-this-rule"]
        lines += [f"  {name.ljust(width)}  {rej[name]:8d}  {sole[name]:14d}" for name in self.rules]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"total": self.n_total, "kept": self.n_kept,
                "rejected_by_rule": self.rejections, "rejected_only_by_rule": self.sole_rejections}


def _similar(a: np.ndarray, b: np.ndarray, tolerance: float) -> np.ndarray:
    return np.abs(a - b) <= tolerance * np.maximum(a, b)


class PoseFilter:
    """Keeps the poses that satisfy the paper's anthropometric rules.

    Args:
        params: thresholds and tolerances of the rules.
    """

    def __init__(self, params: FilterParams = FilterParams()):
        self.params = params

    def evaluate(self, kps) -> FilterReport:
        """Check every rule on every pose.

        Args:
            kps: ``(N, 17, 3)`` keypoints (missing = NaN x/y, score 0).

        Returns:
            The per-pose, per-rule :class:`FilterReport`.
        """
        kps = as_keypoints(kps)
        p = self.params
        idk = kps[:, ID_INDICES]
        complete = (np.isfinite(idk[..., 0]) & np.isfinite(idk[..., 1]) & (idk[..., 2] > 0)).all(axis=1)
        ad = anthropometric_distances(kps)
        y = kps[..., 1]
        col = AD_INDEX
        shoulder_w, hip_w = ad[:, col["shoulder_width"]], ad[:, col["hip_width"]]
        up_l, up_r = ad[:, col["left_upper_arm"]], ad[:, col["right_upper_arm"]]
        fo_l, fo_r = ad[:, col["left_forearm"]], ad[:, col["right_forearm"]]
        th_l, th_r = ad[:, col["left_thigh"]], ad[:, col["right_thigh"]]
        to_l, to_r = ad[:, col["left_shoulder_to_hip"]], ad[:, col["right_shoulder_to_hip"]]
        torso, thigh = (to_l + to_r) / 2, (th_l + th_r) / 2
        knee_gap = np.hypot(*(kps[:, KP["left_knee"], :2] - kps[:, KP["right_knee"], :2]).T)

        with np.errstate(divide="ignore", invalid="ignore"):
            arm_l, arm_r = up_l / fo_l, up_r / fo_r
            torso_to_shoulder = torso / shoulder_w
            torso_to_thigh = torso / thigh
            checks = {
                "hips_below_shoulders": (y[:, KP["left_hip"]] > y[:, KP["left_shoulder"]])
                & (y[:, KP["right_hip"]] > y[:, KP["right_shoulder"]]),
                "knees_below_hips": (y[:, KP["left_knee"]] > y[:, KP["left_hip"]])
                & (y[:, KP["right_knee"]] > y[:, KP["right_hip"]]),
                "hip_width_min": hip_w > p.hw_min,
                "thighs_similar": _similar(th_l, th_r, p.similar_tolerance),
                "forearms_similar": _similar(fo_l, fo_r, p.similar_tolerance),
                "upper_arm_longer_than_forearm": (arm_l >= p.upper_to_lower_arm_min)
                & (arm_l <= p.upper_to_lower_arm_max) & (arm_r >= p.upper_to_lower_arm_min)
                & (arm_r <= p.upper_to_lower_arm_max),
                "knee_distance_min": knee_gap > p.k_th,
                "torso_longer_than_shoulder_width": (torso_to_shoulder >= p.torso_to_shoulder_min)
                & (torso_to_shoulder <= p.torso_to_shoulder_max),
                "torso_under_twice_thigh": torso_to_thigh < p.torso_to_thigh_max,
                "shoulder_width_min": shoulder_w > p.sw_min,
                "torso_longer_than_arm": (to_l > up_l) & (to_l > fo_l) & (to_r > up_r) & (to_r > fo_r),
            }
        passed = np.empty((len(kps), len(RULES)), dtype=bool)
        passed[:, 0] = complete
        for r, name in enumerate(RULES[1:], start=1):
            passed[:, r] = checks[name] & complete
        return FilterReport(RULES, passed)

    def mask(self, kps) -> np.ndarray:
        """``(N,)`` bool: which poses pass every rule."""
        return self.evaluate(kps).mask
