"""Open set across camera set-ups: the distance rule on dives filmed unlike the training.

The robot meets its divers with its own camera, at its own distance and
height. A camera set-up changes every person's perspective by nearly the same
shift, which the open-set distance (:mod:`perception.novelty`) ignores along
the directions the training sessions' common shifts span
(``identify.novelty_camera_dims``). This benchmark measures, on the test
sessions below — the shipped one and four that no training session looks
like —, the share of known divers' F = 50 windows the distance rule rejects
and of unknown swimmers' windows it rejects, for:

- the rule as shipped (``camera_dims`` 0) and ignoring 2 camera directions,
  fitted on the divers of the training set (the Diver models' calibration);
- a candidate not in the product: the rule as shipped fitted on training
  rows with their session's shift removed (the shift the other people of the
  session show, ``bench_session_shift.training_session_shifts``), scoring
  windows corrected by the shift the *other* people of the test session show
  (everyone else's windows that the rule as shipped takes for a known diver,
  swimmers' included, each against the diver a plain LDA predicts it to be:
  ``bench_session_shift.shift_from_others``);
- the rule as shipped without its background population
  (``identify.novelty_population``: the distance made a likelihood ratio
  against the 120 ANSUR II people of :mod:`perception.population`, rendered
  as ``diverid synth`` renders; a seed's own people may be among them, one
  in 120 of the population's weight);
- a diagnostic, not a rule: the distance as shipped, thresholded where the
  test session's own known divers' windows would put it (their 95th
  percentile: 5 % of them rejected), which no robot can know before its
  dive; it shows how far the score itself separates the strangers, apart
  from where the calibration puts the radius;
- the plain reference in the same run: the squared Mahalanobis distance of the
  window's mean to the nearest diver under scikit-learn's Ledoit–Wolf
  covariance of frames, thresholded at the 95th percentile of held-out
  sessions' windows (``bench_perception.open_set_reference``).

Then the same rules in the simulator's water (``drivers.sim``: its own
camera, range and pose-estimator noise, which no training session shares),
fitted on the divers of the shipped models' training set (``diverid synth``
defaults): the novelty of 50-frame windows of the four known divers and of
twelve ANSUR people the models never saw. This is why the shipped default
ignores no camera direction.

The distance rule alone: the Diver models also reject by confidence, which
``bench_perception.py`` section 6 includes. Medians over the seeds, range in
brackets. No training: each seed takes a few seconds.

Usage::

    python benchmarks/bench_open_set.py [--presets realistic,harsh] [--seeds 0,1,2,3,4] [--train-sessions 6]
                                        [--skip-simulator]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_perception import open_set_reference, reference_lda  # noqa: E402
from bench_session_shift import estimate_shifts, training_session_shifts  # noqa: E402
from perception.evaluation import window_indices  # noqa: E402
from perception.novelty import WindowNovelty  # noqa: E402
from perception.params import IdentifyParams  # noqa: E402
from perception.synth import TEST_SESSION, TRAIN_DAYS, generate, preset_config, training_sessions  # noqa: E402
from perception.training import extract_features  # noqa: E402

TEST_SESSIONS = {
    "shipped (1080p, 3-6 m)": TEST_SESSION,
    "near and low (1-2.5 m, 0.4-1 m high)": dataclasses.replace(TEST_SESSION, distance=(1.0, 2.5),
                                                                 camera_height=(0.4, 1.0)),
    "far (5-8 m)": dataclasses.replace(TEST_SESSION, distance=(5.0, 8.0)),
    "high (1.5-2 m up, 2-4 m)": dataclasses.replace(TEST_SESSION, distance=(2.0, 4.0), camera_height=(1.5, 2.0)),
    "720p like training": dataclasses.replace(TEST_SESSION, camera="720p", distance=(1.5, 3.5),
                                              camera_height=(0.6, 1.6)),
}


def rules(seed: int = 0) -> dict[str, WindowNovelty]:
    """The distance rule as shipped and its alternatives, unfitted, by label."""
    identify = IdentifyParams()
    shipped = dict(quantile=identify.novelty_quantile, camera_dims=identify.novelty_camera_dims,
                   population=identify.novelty_population)
    variants = {"as shipped": shipped}
    for quantile in (0.99, 0.95):
        if quantile != identify.novelty_quantile:
            variants[f"radius at quantile {quantile}"] = {**shipped, "quantile": quantile}
    if identify.novelty_camera_dims != 2:
        variants["2 camera directions ignored"] = {**shipped, "camera_dims": 2}
    variants["plain leave-one-session-out"] = {**shipped, "twin_out": False}
    variants["without the background population" if identify.novelty_population
             else "likelihood ratio against a background population"] = {
        **shipped, "population": not identify.novelty_population}
    return {f"distance rule, {label} (quantile {v['quantile']}, camera_dims {v['camera_dims']}"
            + (", twin kept)" if not v.get("twin_out", True) else ")"):
            WindowNovelty(frames=identify.frames, windows_per_group=identify.window_samples, seed=seed,
                          max_frames=identify.max_frames, **v) for label, v in variants.items()}


SHIFT_REMOVED = "session shift from the other people removed (candidate)"
ORACLE_KEPT = 0.95
"""Share of the known divers' test windows the oracle threshold keeps (at most 5 % rejected)."""
ORACLE = "oracle: as shipped, threshold at the known divers' 95th percentile on the test windows"


def shift_removed_scores(divers, windows: np.ndarray, owner: np.ndarray, shipped: WindowNovelty,
                         seed: int = 0) -> np.ndarray:
    """Novelty ``(W,)`` of ADR windows ``(W, F, 45)`` under the shipped rule fitted on the
    divers' training rows with their session's shift removed, each window corrected by
    the shift the other owners' windows show (those ``shipped``, the rule as shipped
    fitted on the divers, accepts; each against the diver LDA predicts)."""
    names = np.unique(divers.subject)
    L = np.log(divers.adrs)
    rule = next(iter(rules(seed).values()))  # as shipped
    rule.fit(np.exp(L - training_session_shifts(L, divers.subject, divers.session)),
             np.searchsorted(names, divers.subject), len(names), divers.session)
    lda = reference_lda(L, divers.subject)
    means = np.stack([L[divers.subject == c].mean(axis=0) for c in lda.classes_])
    W = np.log(windows)
    # only windows the plain rule takes for a known diver tell the session's shift
    shift, _ = estimate_shifts(lda, means, W, owner, shipped.score(windows) <= IdentifyParams().reject_novelty)
    return rule.score(np.exp(W - shift[:, None]))


def rejection_rates(preset: str, seed: int, test_session, train_sessions: int) -> dict[str, tuple[float, float]]:
    """``{rule: (known divers' windows rejected, swimmers' windows rejected)}`` for one seed."""
    identify = IdentifyParams()
    frames = identify.frames
    config = preset_config(preset, seed=seed, train=training_sessions(train_sessions), test=(test_session,))
    train, test = generate(config)
    tr, te = extract_features(train), extract_features(test)
    divers = tr.select(tr.role == "diver")
    names = np.unique(divers.subject)
    idx, owner = window_indices(te, np.arange(len(te)), frames)
    known = np.isin(owner, names)
    out = {}
    fitted = rules(seed)
    for label, rule in fitted.items():
        rule.fit(divers.adrs, np.searchsorted(names, divers.subject), len(names), divers.session)
        rejected = rule.score(te.adrs[idx]) > identify.reject_novelty
        out[label] = (float(rejected[known].mean()), float(rejected[~known].mean()))
    shipped = next(iter(fitted.values()))
    # not a rule: the threshold the test windows themselves would choose (5 % of the known divers out)
    scores = shipped.score(te.adrs[idx])
    threshold = float(np.quantile(scores[known], ORACLE_KEPT))
    out[ORACLE] = (float(np.mean(scores[known] > threshold)), float(np.mean(scores[~known] > threshold)))
    rejected = shift_removed_scores(divers, te.adrs[idx], owner, shipped, seed) > identify.reject_novelty
    out[SHIFT_REMOVED] = (float(rejected[known].mean()), float(rejected[~known].mean()))
    ref = open_set_reference(tr, te, frames)
    out["plain reference (Ledoit-Wolf Mahalanobis, 95th pct)"] = (ref["ref_open_known_rejected"],
                                                                 ref["ref_open_unknown_rejected"])
    return out


def simulator_water(seeds: tuple[int, ...] = (3, 5, 7)) -> None:
    """Novelty of known divers and strangers seen by the simulator's camera from 2.2 m."""
    import math

    from drivers.sim.camera import SimCamera, SimPoseBackend
    from drivers.sim.world import Diver, World
    from mission.integration.models import load_subjects
    from mission.integration.world import body_of, draw_people
    from perception.features import adr
    from perception.filtering import PoseFilter
    from perception.synth import SynthConfig

    identify = IdentifyParams()
    frames = identify.frames
    pose_filter = PoseFilter()

    def window(subject: int, seed: int) -> np.ndarray:
        world = World([Diver("x", body_of(subject, "test"), (0.0, 0.0, 2.5), math.pi)], seed=seed)
        camera, backend = SimCamera(world, rate_hz=10), SimPoseBackend(seed=seed)
        poses, t = [], 0.0
        while len(poses) < frames:
            poses += [d.keypoints for d in backend.detect(camera.capture(t, (-2.2, 0.0, 2.5, 0.0)))
                      if d.keypoints is not None and pose_filter.mask(d.keypoints[None])[0]]
            t += 0.1
        return adr(np.stack(poses[:frames]))

    subjects = load_subjects(Path(__file__).resolve().parents[1] / "models")
    divers = [subjects[f"diver_{i}"]["ansur_subject_id"] for i in range(1, 5)]
    strangers = draw_people(12, np.random.default_rng(5), {s["ansur_subject_id"] for s in subjects.values()})
    known = np.stack([window(p, seed) for p in divers for seed in seeds])
    unknown = np.stack([window(p, seeds[0]) for p in strangers])
    train, _ = generate(SynthConfig())
    tr = extract_features(train)
    tr = tr.select(tr.role == "diver")
    names = np.unique(tr.subject)
    print(f"\nsimulator's water (2.2 m, its own camera and estimator), models' training set: known divers' "
          f"{len(known)} windows / {len(unknown)} strangers' windows, novelty in radii")
    fitted = rules()
    for label, rule in fitted.items():
        rule.fit(tr.adrs, np.searchsorted(names, tr.subject), len(names), tr.session)
        k, u = rule.score(known), rule.score(unknown)
        print(f"   {label:<52}: "
              f"known {k.min():.2f}-{k.max():.2f} ({np.mean(k > identify.reject_novelty):.0%} rejected), "
              f"strangers {u.min():.2f}-{u.max():.2f} ({np.mean(u > identify.reject_novelty):.0%} rejected, "
              f"{np.sum(u < k.max())} nearer than the farthest known)", flush=True)
    # one session: the known divers' windows (per diver) and the strangers' (per stranger)
    owner = np.array([f"diver_{i}" for i in range(1, 5) for _ in seeds] + [f"stranger_{j}" for j in range(len(unknown))])
    scores = shift_removed_scores(tr, np.concatenate([known, unknown]), owner, next(iter(fitted.values())))
    k, u = scores[:len(known)], scores[len(known):]
    print(f"   {SHIFT_REMOVED:<52}: known {k.min():.2f}-{k.max():.2f} ({np.mean(k > identify.reject_novelty):.0%} "
          f"rejected), strangers {u.min():.2f}-{u.max():.2f} ({np.mean(u > identify.reject_novelty):.0%} rejected, "
          f"{np.sum(u < k.max())} nearer than the farthest known)", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="realistic,harsh")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--train-sessions", type=int, default=TRAIN_DAYS, metavar="N")
    parser.add_argument("--skip-simulator", action="store_true", help="skip the simulator's water")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s]
    if not args.skip_simulator:
        simulator_water()

    def cell(values):
        v = 100 * np.asarray(values)
        return f"{np.median(v):5.1f} % ({v.min():.0f}-{v.max():.0f})"

    print(f"Open set across camera set-ups: F = {IdentifyParams().frames}, {args.train_sessions} training sessions, "
          f"seeds {seeds}; known divers' windows rejected / unknown swimmers' windows rejected")
    for preset in [p for p in args.presets.split(",") if p]:
        for name, session in TEST_SESSIONS.items():
            runs = [rejection_rates(preset, seed, session, args.train_sessions) for seed in seeds]
            print(f"\n{preset}, test session {name}")
            for rule in runs[0]:
                known = [r[rule][0] for r in runs]
                strangers = [r[rule][1] for r in runs]
                print(f"   {rule:<52} known {cell(known)}   swimmers {cell(strangers)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
