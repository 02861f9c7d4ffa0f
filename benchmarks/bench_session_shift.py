"""What limits identification across sessions: the plain reference under controlled shifts.

The robot meets its divers on another day than the training footage: people
stand differently (posture habits, :class:`perception.body.PostureParams`
``habit_*``), and the camera is another one, farther and lower. This
benchmark asks how far any decision over F = 50 frames can go on the
project's own presets, by running the plain scikit-learn reference — LDA on
log-ADRs, per-frame log-likelihoods summed over the window, the best plain
method in ``bench_perception.py`` section 6 — on data where one cause of
shift is removed at a time:

1. posture habits scaled by 0, 0.5 and 1 (1: the presets as shipped);
2. the test session made like a training one (the same 720p camera, 1.5–3.5 m,
   camera height 0.6–1.6 m) instead of the robot's 1080p camera at 3–6 m;
3. the 45 ADRs without the ratios of one pair of distances (the forearms —
   foreshortened by elbow flexion, the habit with the largest effect on a
   frontal view —, the thighs, the upper arms), to see which distances carry
   the session shift;
4. the same training frames spread over 3 and 12 days instead of the
   shipped six (``diverid synth --train-sessions``): fewer or more days of
   posture habits.

5. the test session's common shift removed at test time, a candidate not in
   the product: each person's windows are corrected by the shift the *other*
   people of the same session show (the mean over their windows of the
   window mean minus the mean of the person each is predicted to be; three
   rounds of predicting and correcting), so nobody's own windows confirm
   themselves; and the true common shift removed (the known people's mean
   offset from their training means: a ceiling, not something a robot knows).

6. two other window decisions on the same frames, candidates not in the
   product: every frame's log-likelihood weighted by the pose estimator's
   confidence in it (the geometric mean of its ten identity keypoints'
   scores, to the power :data:`SCORE_POWER`: the scores fall with a
   keypoint's error); and the window's mean log-ADRs scored under a
   two-covariance model — the within-day frame covariance over F plus the
   covariance of the training days' person offsets (each person's mean on a
   day minus their mean over all days), the day-to-day habits made explicit.

It prints, per preset, the F = 50 window accuracy of the reference on the
known people's test windows per seed and the median over seeds.

Usage::

    python benchmarks/bench_session_shift.py [--presets realistic,harsh] [--seeds 0,1,2,3,4] [--shift-only]

(``--shift-only``: items 5 and 6 and the reference as shipped, a few seconds a seed.)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sklearn.covariance import LedoitWolf  # noqa: E402
from bench_perception import reference_lda  # noqa: E402

from perception.evaluation import window_indices  # noqa: E402
from perception.features import AD_INDEX, ADR_PAIRS  # noqa: E402
from perception.keypoints import ID_INDICES  # noqa: E402
from perception.synth import TEST_SESSION, generate, preset_config, training_sessions  # noqa: E402
from perception.training import extract_features  # noqa: E402

FRAMES = 50
SCORE_POWER = 4
"""Frame weight = (geometric mean of the identity keypoints' scores) ** this (item 6; in a
one-off comparison on seeds 0-14 the powers 1, 2, 4 and 8 gave medians within 0.7 points of
each other on ``realistic`` and within 1.3 on ``harsh``)."""
HABITS = ("habit_arm_abduction_sd", "habit_elbow_flexion_sd", "habit_stance_sd", "habit_torso_lean_sd")
TRAINING_LIKE_TEST = dataclasses.replace(TEST_SESSION, camera="720p", distance=(1.5, 3.5), camera_height=(0.6, 1.6))
DROPPED = {"forearms": ("left_forearm", "right_forearm"), "thighs": ("left_thigh", "right_thigh"),
           "upper arms": ("left_upper_arm", "right_upper_arm")}


def reference_accuracy(config, drop: tuple[str, ...] = ()) -> float:
    """F-frame window accuracy of LDA with summed log-likelihoods on the known people's test windows."""
    train, test = generate(config)
    tr, te = extract_features(train), extract_features(test)
    te = te.select(np.isin(te.subject, np.unique(tr.subject)))
    dropped = {AD_INDEX[name] for name in drop}
    cols = [c for c, (i, j) in enumerate(ADR_PAIRS) if i not in dropped and j not in dropped]
    lda = reference_lda(np.log(tr.adrs[:, cols]), tr.subject)
    idx, owner = window_indices(te, np.arange(len(te)), FRAMES)
    return float(np.mean(lda.classes_[summed_decision(lda, np.log(te.adrs[:, cols])[idx])] == owner))


def shift_from_others(window_means: np.ndarray, owner: np.ndarray, predicted_means: np.ndarray,
                      usable: np.ndarray | None = None) -> dict:
    """``{person: (d,) shift}``: the mean, over the ``usable`` windows (default all) of
    everyone else in the session, of a window's mean log-ADRs minus the mean of the
    person it is predicted to be (zero when nobody else has a usable window). The
    mean, not a per-ratio median: log-ADRs span 9 dimensions of 45 (differences of
    10 log-distances), and a per-ratio median leaves that span, where the open
    set's window covariance is nearly zero."""
    residual = window_means - predicted_means
    usable = np.ones(len(owner), dtype=bool) if usable is None else usable
    return {person: residual[usable & (owner != person)].mean(axis=0)
            if np.any(usable & (owner != person)) else np.zeros(window_means.shape[1])
            for person in np.unique(owner)}


def training_session_shifts(log_adrs: np.ndarray, subject: np.ndarray, session: np.ndarray) -> np.ndarray:
    """``(N, d)``: each training row's session shift from the *other* people of its session
    (their mean over the session minus their mean over all sessions, averaged)."""
    overall = {p: log_adrs[subject == p].mean(axis=0) for p in np.unique(subject)}
    out = np.zeros_like(log_adrs)
    for day in np.unique(session):
        people = np.unique(subject[session == day])
        offsets = {p: log_adrs[(session == day) & (subject == p)].mean(axis=0) - overall[p] for p in people}
        for p in people:
            others = [offsets[q] for q in people if q != p]
            if others:
                out[(session == day) & (subject == p)] = np.mean(others, axis=0)
    return out


def summed_decision(lda, log_windows: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """``(W,)`` class indices of ``lda`` for log-ADR windows ``(W, F, d)``: per-frame
    log-probabilities summed over each window (weighted by ``weights`` ``(W, F)`` if given)."""
    W, F, d = log_windows.shape
    per_frame = lda.predict_log_proba(log_windows.reshape(-1, d)).reshape(W, F, -1)
    if weights is not None:
        per_frame = per_frame * weights[..., None]
    return per_frame.sum(axis=1).argmax(axis=1)


def estimate_shifts(lda, class_means: np.ndarray, log_windows: np.ndarray, owner: np.ndarray,
                    usable: np.ndarray | None = None, rounds: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The session shift of every window, from the other owners' (:func:`shift_from_others`),
    predicting and correcting ``rounds`` times: ``(shift (W, d), predicted (W,) class indices
    of the corrected windows)``."""
    window_means = log_windows.mean(axis=1)
    shift = np.zeros_like(window_means)
    predicted = summed_decision(lda, log_windows)
    for _ in range(rounds):
        by_owner = shift_from_others(window_means, owner, class_means[predicted], usable)
        shift = np.stack([by_owner[o] for o in owner])
        predicted = summed_decision(lda, log_windows - shift[:, None])
    return shift, predicted


def frame_scores(data, features) -> np.ndarray:
    """``(M,)`` per kept frame of ``features`` (extracted from ``data``): the geometric mean
    of its identity keypoints' scores."""
    scores = data.keypoints[features.report.mask][:, ID_INDICES, 2]
    return np.exp(np.log(np.clip(scores, 1e-3, 1.0)).mean(axis=1))


def two_covariance_decision(log_adrs: np.ndarray, subject: np.ndarray, session: np.ndarray,
                            classes: np.ndarray, log_windows: np.ndarray) -> np.ndarray:
    """``(W,)`` indices into ``classes``: the nearest person mean to each window's mean
    log-ADRs under the within-day frame covariance over F plus the covariance of the
    training days' person offsets (both Ledoit-Wolf)."""
    day = np.unique(np.char.add(np.char.add(subject.astype(str), "|"), session.astype(str)), return_inverse=True)[1]
    day_means = np.stack([log_adrs[day == k].mean(axis=0) for k in range(day.max() + 1)])
    day_person = np.array([subject[day == k][0] for k in range(day.max() + 1)])
    means = np.stack([log_adrs[subject == c].mean(axis=0) for c in classes])
    within = LedoitWolf().fit(log_adrs - day_means[day]).covariance_
    habits = LedoitWolf(assume_centered=True).fit(day_means - means[np.searchsorted(classes, day_person)]).covariance_
    precision = np.linalg.inv(within / log_windows.shape[1] + habits)
    d = log_windows.mean(axis=1)[:, None, :] - means[None]
    return np.einsum("wkd,de,wke->wk", d, precision, d).argmin(axis=1)


def shift_removed_accuracies(config) -> dict[str, float]:
    """The reference as shipped, with the session's shift estimated from the other people
    removed, with the true shift removed, and the two decisions of item 6."""
    train, test = generate(config)
    tr, te = extract_features(train), extract_features(test)
    known = np.isin(te.subject, np.unique(tr.subject))
    scores = frame_scores(test, te)[known]
    te = te.select(known)
    Xtr, Xte = np.log(tr.adrs), np.log(te.adrs)
    lda = reference_lda(Xtr, tr.subject)
    means = np.stack([Xtr[tr.subject == c].mean(axis=0) for c in lda.classes_])
    idx, owner = window_indices(te, np.arange(len(te)), FRAMES)
    windows = Xte[idx]
    _, predicted = estimate_shifts(lda, means, windows, owner)
    true_shift = (Xte - means[np.searchsorted(lda.classes_, te.subject)]).mean(axis=0)
    decisions = {"as shipped": summed_decision(lda, windows),
                 "shift from the other people removed": predicted,
                 "true session shift removed (ceiling)": summed_decision(lda, windows - true_shift),
                 "frames weighted by keypoint scores": summed_decision(lda, windows, scores[idx] ** SCORE_POWER),
                 "two-covariance window mean": two_covariance_decision(Xtr, tr.subject, tr.session,
                                                                       lda.classes_, windows)}
    return {name: float(np.mean(lda.classes_[p] == owner)) for name, p in decisions.items()}


def with_habits(config, scale: float):
    def scaled(posture):
        return dataclasses.replace(posture, **{k: getattr(posture, k) * scale for k in HABITS})
    return dataclasses.replace(config, diver_posture=scaled(config.diver_posture),
                               swimmer_posture=scaled(config.swimmer_posture))


def variants(preset: str, seed: int, shift_only: bool = False) -> dict[str, float]:
    base = preset_config(preset, seed=seed)
    out = shift_removed_accuracies(base)
    if shift_only:
        return out
    for scale in (0.0, 0.5):
        out[f"habits x{scale:g}"] = reference_accuracy(with_habits(base, scale))
    out["test session like training"] = reference_accuracy(dataclasses.replace(base, test=(TRAINING_LIKE_TEST,)))
    out["both: no habits, like training"] = reference_accuracy(
        dataclasses.replace(with_habits(base, 0.0), test=(TRAINING_LIKE_TEST,)))
    for name, drop in DROPPED.items():
        out[f"without the {name}"] = reference_accuracy(base, drop)
    for days in sorted({3, 6, 12} - {len(base.train)}):
        out[f"{days} training days"] = reference_accuracy(dataclasses.replace(base, train=training_sessions(days)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--presets", default="realistic,harsh")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--shift-only", action="store_true", help="only the reference and items 5 and 6")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"Plain reference (LDA on log-ADRs, summed log-likelihoods), F = {FRAMES} window accuracy on the "
          f"known people's test windows, seeds {seeds}")
    for preset in args.presets.split(","):
        table: dict[str, list[float]] = {}
        for seed in seeds:
            for name, value in variants(preset, seed, args.shift_only).items():
                table.setdefault(name, []).append(value)
        print(f"\n{preset}")
        for name, values in table.items():
            per_seed = " ".join(f"{100 * v:5.1f}" for v in values)
            print(f"  {name:<38} median {100 * np.median(values):5.1f} %   seeds: {per_seed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
