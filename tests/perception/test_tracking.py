"""The person tracker: stable track numbers, re-identification from ADRs, and
the DRP estimator following one track number while reporting every track."""

import numpy as np
import pytest

from perception.drp import DRPEstimator
from perception.keypoints import KP
from perception.pose.base import PersonDetection
from perception.tracking import PersonTracker, log_adrs

SIZE = (1280, 720)


def skeleton(x, y, height, *, shoulders=0.26, hips=0.2, legs=0.5, arms=0.42):
    """A standing person's COCO-17 keypoints: feet at ``y``, centred on ``x``;
    proportions are fractions of ``height`` (they make the person's ADRs)."""
    kps = np.zeros((17, 3))
    kps[:, 2] = 1.0
    top = y - height
    sw, hw = shoulders * height / 2, hips * height / 2
    shoulder_y, hip_y = top + 0.18 * height, y - legs * height
    knee_y = hip_y + 0.5 * legs * height
    points = {"nose": (x, top + 0.06 * height), "left_eye": (x + 0.02 * height, top + 0.04 * height),
              "right_eye": (x - 0.02 * height, top + 0.04 * height), "left_ear": (x + 0.04 * height, top + 0.05 * height),
              "right_ear": (x - 0.04 * height, top + 0.05 * height),
              "left_shoulder": (x + sw, shoulder_y), "right_shoulder": (x - sw, shoulder_y),
              "left_elbow": (x + sw + 0.02 * height, shoulder_y + 0.5 * arms * height),
              "right_elbow": (x - sw - 0.02 * height, shoulder_y + 0.5 * arms * height),
              "left_wrist": (x + sw + 0.03 * height, shoulder_y + arms * height),
              "right_wrist": (x - sw - 0.03 * height, shoulder_y + arms * height),
              "left_hip": (x + hw, hip_y), "right_hip": (x - hw, hip_y),
              "left_knee": (x + hw, knee_y), "right_knee": (x - hw, knee_y),
              "left_ankle": (x + hw, y), "right_ankle": (x - hw, y)}
    for name, (px, py) in points.items():
        kps[KP[name], :2] = (px, py)
    return kps


def detection(kps, t):
    x0, y0 = np.nanmin(kps[:, :2], axis=0)
    x1, y1 = np.nanmax(kps[:, :2], axis=0)
    return PersonDetection(box=(x0 - 10, y0 - 10, x1 + 10, y1 + 10), score=0.9, keypoints=kps.copy(),
                           timestamp=t, image_size=SIZE)


ANA = dict(shoulders=0.26, hips=0.2, legs=0.5, arms=0.42)
BEN = dict(shoulders=0.34, hips=0.26, legs=0.44, arms=0.36)


def test_two_people_keep_their_numbers_while_they_move_in_any_order():
    tracker = PersonTracker()
    ana_numbers, ben_numbers = set(), set()
    for i in range(60):
        t = i / 30
        ana = detection(skeleton(300 + 4 * i, 650, 400, **ANA), t)
        ben = detection(skeleton(900 - 3 * i, 600, 300, **BEN), t)
        people = [ben, ana] if i % 2 else [ana, ben]  # the backend's order means nothing
        if i == 30:
            people = [ana]  # ben missed in a frame
        tracker.update(people, t)
        ana_numbers.add(ana.track)
        if ben in people:
            ben_numbers.add(ben.track)
    assert len(ana_numbers) == len(ben_numbers) == 1 and ana_numbers != ben_numbers
    assert len(tracker.tracks) == 2 and tracker.reidentified == 0


def test_a_person_who_leaves_and_comes_back_gets_the_same_number_and_a_newcomer_a_new_one():
    tracker = PersonTracker(lost_after_s=0.5)
    for i in range(10):  # ana seen for a third of a second, on the left
        [d] = tracker.update([detection(skeleton(300, 650, 400, **ANA), i / 30)], i / 30)
    assert d.track == 1
    # 3 s later, ana comes back on the right, nearer: no box overlap, same ADRs.
    [back] = tracker.update([detection(skeleton(1000, 700, 500, **ANA), 3.5)], 3.5)
    assert back.track == 1 and tracker.reidentified == 1
    # Ben, whose body proportions differ, is a new person.
    [ben] = tracker.update([detection(skeleton(300, 650, 400, **BEN), 7.0)], 7.0)
    assert ben.track == 2
    # A track unseen for longer than forget_after_s is forgotten.
    short = PersonTracker(lost_after_s=0.5, forget_after_s=1.0)
    short.update([detection(skeleton(300, 650, 400, **ANA), 0.0)], 0.0)
    short.update([detection(skeleton(300, 650, 400, **ANA), 0.03)], 0.03)
    short.update([detection(skeleton(300, 650, 400, **ANA), 0.06)], 0.06)
    [again] = short.update([detection(skeleton(1000, 700, 500, **ANA), 5.0)], 5.0)
    assert again.track == 2


def test_log_adrs_are_nan_for_incomplete_poses():
    full = detection(skeleton(300, 650, 400, **ANA), 0.0)
    cut = detection(skeleton(300, 650, 400, **ANA), 0.0)
    cut.keypoints[KP["left_knee"]] = (np.nan, np.nan, 0.0)
    logs = log_adrs([full, cut])
    assert np.isfinite(logs[0]).all() and np.isnan(logs[1]).all()
    # Distance invariance: the same person at another size has the same ADRs.
    small = log_adrs([detection(skeleton(600, 400, 150, **ANA), 0.0)])
    assert np.abs(small[0] - logs[0]).mean() < 1e-9


@pytest.mark.parametrize("kwargs", [dict(max_cost=0.0), dict(keypoint_weight=2.0),
                                    dict(lost_after_s=5.0, forget_after_s=1.0)])
def test_bad_parameters_are_rejected(kwargs):
    with pytest.raises(ValueError):
        PersonTracker(**kwargs)


def test_drp_follows_the_tracked_number_and_reports_every_track():
    estimator = DRPEstimator(900.0, 900.0, 640.0, 360.0, *SIZE)
    tracker = PersonTracker()
    followed = []
    for i in range(40):
        t = i / 30
        # Ana farther (smaller), Ben nearer at first; at frame 20 they swap sizes.
        a, b = (300, 250) if i < 20 else (250, 300)
        people = tracker.update([detection(skeleton(400, 500, a, **ANA), t),
                                 detection(skeleton(850, 500, b, **BEN), t)], t)
        drp = estimator.update(people, t)
        followed.append(drp.track)
        assert {d.track for d in estimator.tracks(t)} == {1, 2}
    # The nearest was chosen once, then followed by its number, even when
    # the other person becomes the nearer one.
    assert len(set(followed)) == 1
    estimator.exclude()
    t = 40 / 30
    people = tracker.update([detection(skeleton(400, 500, 250, **ANA), t),
                             detection(skeleton(850, 500, 300, **BEN), t)], t)
    drp = estimator.update(people, t)
    assert drp is not None and drp.track != followed[0]


@pytest.mark.slow
def test_track_numbers_stay_stable_over_a_60_frame_video_of_a_real_photo():
    """zidane.jpg panned across a 720p frame (both men move 3 px a frame),
    through the mediapipe backend in video mode and the tracker."""
    import cv2
    import photos

    path = photos.photo_for_mediapipe("zidane.jpg")
    from perception.pose.base import Frame
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    image = cv2.imread(str(path))
    wide = cv2.copyMakeBorder(image, 0, 0, 100, 100, cv2.BORDER_REPLICATE)
    backend = MediaPipePoseBackend(pipelined=False)
    tracker = PersonTracker()
    by_side = {"left": set(), "right": set()}
    try:
        for i in range(60):
            x = 3 * i if i < 30 else 3 * (60 - i)  # pan right, then back
            frame = np.ascontiguousarray(wide[:, x:x + 1280])
            people = tracker.update(backend.detect(Frame(i / 30, 1280, 720, frame, index=i)), i / 30)
            assert len(people) == photos.PEOPLE_COUNT["zidane.jpg"], f"frame {i}"
            for det in people:
                by_side["left" if det.box[0] + det.box[2] < 1280 else "right"].add(det.track)
    finally:
        backend.close()
    assert len(by_side["left"]) == len(by_side["right"]) == 1 and by_side["left"] != by_side["right"]
    # The detector ran on the first frame, once a second, and when a track was lost.
    assert len(tracker.tracks) == 2 and backend.detector_runs <= 8


@pytest.mark.slow
@pytest.mark.parametrize("cast", [False, True], ids=["original", "water cast"])
@pytest.mark.parametrize("step", [-1, 1], ids=["pan left", "pan right"])
def test_the_four_people_of_bus_jpg_keep_their_track_numbers_over_a_60_frame_pan(cast, step):
    """bus.jpg scaled to 720 rows and panned 1 px a frame one way for 30
    frames, then back (photos.panned_video): the woman at the left edge and
    the man at the right edge are cut by the frame's edges, one more, one less
    as it pans, beside the two men in front. Each keeps one track number of
    their own, and is reported in nearly every frame (with the joints in view)."""
    import cv2
    import photos

    path = photos.photo_for_mediapipe("bus.jpg")
    from perception.pose.base import Frame
    from perception.pose.color import underwater_cast
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    image = cv2.imread(str(path))
    if cast:
        image = underwater_cast(image)
    backend = MediaPipePoseBackend(pipelined=False)
    tracker = PersonTracker()
    numbers = {person: set() for person in photos.PEOPLE_SPANS["bus.jpg"]}
    frames_seen = dict.fromkeys(numbers, 0)
    found = []
    try:
        for i, (scale, shift, frame) in enumerate(photos.panned_video(image, 60, step=step)):
            people = tracker.update(backend.detect(Frame(i / 30, frame.shape[1], frame.shape[0], frame, index=i)),
                                    i / 30)
            found.append(len(people))
            for det in people:
                person = photos.person_at("bus.jpg", det.box, scale, shift)
                numbers[person].add(det.track)
                frames_seen[person] += 1
    finally:
        backend.close()
    assert found[0] == photos.PEOPLE_COUNT["bus.jpg"]
    assert all(len(n) == 1 for n in numbers.values()), numbers
    assert len(set.union(*numbers.values())) == 4 and len(tracker.tracks) == 4, numbers
    # The two men in front in every frame, and everyone in at least 55 of the
    # 60 frames on average: the two cut to a sliver by the edges may be missed
    # a few frames, and are looked for again where they were. Which frames
    # depends on the network's input to the pixel (with OpenCV 5.1's resize
    # both slivers were missed in one frame at the far end of the pan).
    assert frames_seen["black_coat"] == frames_seen["cream_coat"] == 60, frames_seen
    assert sum(found) >= 4 * 55, (found, frames_seen)
    # The detector ran on the first frame, about once a second, and when someone was lost.
    assert backend.detector_runs <= 10
