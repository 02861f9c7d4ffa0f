"""Annotation: skeletons, filter verdicts, DRP and mission overlays, video/PNG output."""

import cv2
import numpy as np
import pytest

from perception.annotate import (KEPT_COLOR, LEFT_COLOR, REJECTED_COLOR, RIGHT_COLOR, AnnotatedWriter,
                                 FrameAnnotator, PoseVerdict,
                                 draw_drp, draw_mission_overlay, draw_person, draw_skeleton, filter_verdicts)
from perception.drp import DRP, DRPEstimator
from perception.errors import InputError
from perception.filtering import PoseFilter
from perception.pose.base import Frame, PersonDetection

from pose_fakes import pose


def detection(kps, t=0.0, size=(320, 360)):
    seen = np.isfinite(kps[:, 0])
    if seen.any():
        box = (*kps[seen, :2].min(axis=0) - 10, *kps[seen, :2].max(axis=0) + 10)
    else:
        box = (10.0, 10.0, 60.0, 150.0)
    return PersonDetection(tuple(float(v) for v in box), 0.9, kps, t, size)


def blank(size=(320, 360)):
    return np.full((size[1], size[0], 3), 40, np.uint8)


def count_color(image, color):
    return int(np.all(image == np.array(color, np.uint8), axis=2).sum())


def test_filter_verdicts_name_the_first_failed_rule():
    upside_down = pose()
    upside_down[:, 1] = 400 - upside_down[:, 1]
    dets = [detection(pose()), detection(pose(drop=("left_knee",))), detection(upside_down),
            PersonDetection((0, 0, 5, 9), 0.4, None, 0.0, (320, 360))]
    verdicts = filter_verdicts(dets, PoseFilter())
    assert verdicts[0] == PoseVerdict(True, None)
    assert verdicts[1] == PoseVerdict(False, "missing_keypoint", ("left_knee",))
    assert verdicts[2] == PoseVerdict(False, "hips_below_shoulders")
    assert verdicts[3] is None
    assert verdicts[1].label == "rejected: missing_keypoint (left_knee)" and verdicts[0].label == "kept"
    assert filter_verdicts([], PoseFilter()) == []


def test_draw_skeleton_skips_missing_keypoints():
    img = blank()
    draw_skeleton(img, pose(drop=("left_knee", "left_ankle")), color=(0, 255, 0), thickness=2)
    assert count_color(img, (0, 255, 0)) > 200
    # Nothing is drawn where the missing left leg would be (x ≈ 110, y 200–320).
    assert count_color(img[262:330, 104:117], (0, 255, 0)) == 0
    assert count_color(img[262:330, 84:97], (0, 255, 0)) > 0  # the right leg is there


def test_draw_person_colours_by_verdict():
    kept, rejected = blank(), blank()
    draw_person(kept, detection(pose()), PoseVerdict(True))
    draw_person(rejected, detection(pose()), PoseVerdict(False, "thighs_similar"))
    assert count_color(kept, KEPT_COLOR) > 100 and count_color(kept, REJECTED_COLOR) == 0
    assert count_color(rejected, REJECTED_COLOR) > 100 and count_color(rejected, KEPT_COLOR) == 0
    box_only = blank()
    draw_person(box_only, PersonDetection((20, 20, 80, 200), 0.5, None, 0.0, (320, 360)))
    assert (box_only != 40).any()


def test_draw_drp_and_mission_overlay_write_text():
    img = blank((640, 360))
    det = detection(pose())
    draw_drp(img, DRP(3.2, 0.1, -0.05, "pose", 1.0, 0.0, 1, 0.1, det))
    assert (img[-40:] != 40).any()
    img2 = blank((640, 360))
    draw_drp(img2, None)
    assert (img2[-40:] != 40).any()
    img3 = blank((640, 360))
    out = draw_mission_overlay(img3, "APPROACH", "alice", 0.87)
    assert out is img3 and (img3[:60, :300] != 40).any() and (img3[200:, :] == 40).all()
    draw_mission_overlay(blank(), None, None, None)


def test_frame_annotator_runs_filter_and_drp():
    estimator = DRPEstimator.from_camera(type("Cam", (), dict(fx=300.0, fy=300.0, cx=160.0, cy=180.0,
                                                              width=320, height=360))())
    annotator = FrameAnnotator(drp_estimator=estimator)
    image = blank()
    frame = Frame(0.5, 320, 360, image, index=7)
    out = annotator.annotate(frame, [detection(pose(), t=0.5)], mission=("SEARCH", None, None))
    assert out is not image and (image == 40).all()      # the frame is untouched
    assert annotator.last_verdicts == [PoseVerdict(True)]
    assert annotator.last_drp is not None and annotator.last_drp.source == "pose"
    assert count_color(out, KEPT_COLOR) > 100
    buffer = np.empty_like(image)
    assert annotator.annotate(frame, [], out=buffer) is buffer
    with pytest.raises(ValueError):
        annotator.annotate(Frame(0.0, 4, 4), [])


def test_writer_png_folder(tmp_path):
    with AnnotatedWriter(tmp_path / "frames") as writer:
        writer.write(blank(), index=3)
        writer.write(blank())
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == ["frame_000001.png", "frame_000003.png"]
    assert writer.written == 2 and not writer.is_video


@pytest.mark.parametrize("name", ["out.mp4", "out.avi"])
def test_writer_video(tmp_path, name):
    writer = AnnotatedWriter(tmp_path / "sub" / name, fps=15)
    for i in range(5):
        writer.write(np.full((120, 160, 3), 40 * i, np.uint8))
    writer.write(np.zeros((60, 80, 3), np.uint8))  # another size: resized
    writer.close()
    cap = cv2.VideoCapture(str(tmp_path / "sub" / name))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(15)
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    assert len(frames) == 6 and frames[0].shape == (120, 160, 3)
    assert abs(frames[3].mean() - 120) < 10


def test_writer_input_errors(tmp_path):
    existing = tmp_path / "notes.txt"
    existing.write_text("x")
    with pytest.raises(InputError, match="not a video name"):
        AnnotatedWriter(existing)
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        AnnotatedWriter(tmp_path / "dir.mp4")


def test_frame_annotator_builds_a_drp_estimator_per_frame_size():
    annotator = FrameAnnotator(horizontal_fov_deg=75.0)
    annotator.annotate(Frame(0.0, 320, 360, blank(), index=0), [detection(pose())])
    first = annotator.drp_estimator
    assert first is not None and first.width == 320 and first.fx == pytest.approx(160 / np.tan(np.radians(37.5)))
    assert annotator.last_drp is not None
    annotator.annotate(Frame(0.1, 320, 360, blank(), index=1), [])
    assert annotator.drp_estimator is first
    annotator.annotate(Frame(0.2, 640, 360, blank((640, 360)), index=2), [])
    assert annotator.drp_estimator is not first and annotator.drp_estimator.width == 640


def test_writer_refuses_unknown_extensions_and_places_that_cannot_exist(tmp_path):
    with pytest.raises(InputError, match=r"unknown extension '\.mpg'"):
        AnnotatedWriter(tmp_path / "out.mpg")  # a typo'd video is not silently a folder of PNGs
    assert not (tmp_path / "out.mpg").exists()
    (tmp_path / "frames.v2").mkdir()  # an existing folder with a dot in its name is still a folder
    assert not AnnotatedWriter(tmp_path / "frames.v2").is_video
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out in (blocker / "frames", blocker / "video.mp4"):  # under a file: no folder can be made
        with pytest.raises(InputError, match="cannot be created") as err:
            AnnotatedWriter(out)
        assert str(out) in str(err.value)


@pytest.mark.parametrize("command", ["annotate", "extract"])
@pytest.mark.parametrize("option,value", [("--fps", "0"), ("--fps", "nan"), ("--fps", "-5"), ("--fps", "inf")])
def test_pose_commands_refuse_impossible_rates_and_counts(tmp_path, capsys, command, option, value):
    from mission.cli import main

    extra = ["--out", str(tmp_path / "o.mp4")] if command == "annotate" else \
        ["--subject", "a", "--role", "diver", "--session", "s", "--out", str(tmp_path / "o.csv")]
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--input", str(tmp_path), option, value, *extra])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and f"argument {option}: found {value!r}" in err
    assert "Traceback" not in err


def test_left_and_right_limbs_have_their_own_colours():
    img = blank()
    draw_skeleton(img, pose(), color=KEPT_COLOR, thickness=2)
    kps = pose()
    from perception.keypoints import KP
    # Mid-points of the left and right shins.
    for side, color in (("left", LEFT_COLOR), ("right", RIGHT_COLOR)):
        x, y = ((kps[KP[f"{side}_knee"], :2] + kps[KP[f"{side}_ankle"], :2]) / 2).round().astype(int)
        assert count_color(img[y - 2:y + 3, x - 2:x + 3], color) > 0, side


def test_lines_and_text_scale_with_the_frame_size():
    widths = {}
    for height in (360, 1080):
        scale = height / 360
        img = np.full((height, int(640 * scale), 3), 40, np.uint8)  # 640 x 360 and 1920 x 1080
        kps = pose()
        kps[:, :2] *= scale
        draw_skeleton(img, kps, color=KEPT_COLOR)
        widths[height] = count_color(img, LEFT_COLOR) / scale  # painted length is scale x longer
    # Per unit of length, the 1080p lines are twice as wide (2 px at 360p, 4 px at 1080p).
    assert widths[1080] > 1.8 * widths[360]


def test_the_label_names_the_track_and_the_identity():
    annotator = FrameAnnotator()
    det = detection(pose())
    det.track = 3
    image = annotator.annotate(Frame(0.0, 320, 360, blank()), [det], identities={3: "diver_a"})
    plain = annotator.annotate(Frame(0.0, 320, 360, blank()), [detection(pose())])
    assert (image != plain).any()


def test_mp4_is_h264_that_browsers_play(tmp_path):
    av = pytest.importorskip("av")
    out = tmp_path / "browser.mp4"
    with AnnotatedWriter(out, fps=30) as writer:
        for i in range(10):
            writer.write(np.full((121, 161, 3), 20 * i, np.uint8))  # odd sides: cut to even
    with av.open(str(out)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264"
        assert stream.codec_context.format.name == "yuv420p"
        assert (stream.width, stream.height) == (160, 120)
        assert sum(1 for _ in container.decode(stream)) == 10
    data = out.read_bytes()
    # "faststart": the index (moov) before the media (mdat), so playback starts while loading.
    assert data.index(b"moov") < data.index(b"mdat")


def test_a_rendered_clip_labels_each_track_with_its_id_identity_and_verdict(tmp_path):
    """A short H.264 clip of two tracked people: the one the mission
    identified carries its name, the other "?" until decided, then
    "unknown" once identified as nobody known; each beside the verdict
    naming the failed rule and the missing joint."""
    av = pytest.importorskip("av")
    from mission.context import IdentityDecision
    from perception.annotate import UNDECIDED, person_label, track_identities
    from perception.tracking import PersonTracker

    tracker, annotator = PersonTracker(), FrameAnnotator()
    decisions = []
    labels = []
    out = tmp_path / "mission.mp4"
    with AnnotatedWriter(out, fps=10) as writer:
        for i in range(12):
            shift = 2.0 * i
            left, right = pose(), pose(drop=("left_knee",))
            left[:, 0] += shift - 60
            right[:, 0] += 100 - shift
            people = tracker.update([detection(left, i / 10, (480, 360)), detection(right, i / 10, (480, 360))],
                                    i / 10)
            if i == 4:  # the mission identified the left person's track as diver_a
                decisions.append(IdentityDecision(0.4, "#1", "diver_a", 0.9, "diver_a", True,
                                                  track=str(min(people, key=lambda d: d.box[0]).track)))
            if i == 8:  # ...and the right one's as nobody known
                decisions.append(IdentityDecision(0.8, "#2", None, 0.3, "diver_a", False,
                                                  track=str(max(people, key=lambda d: d.box[0]).track)))
            frame = Frame(i / 10, 480, 360, blank((480, 360)), index=i)
            writer.write(annotator.annotate(frame, people, identities=track_identities(decisions)), i)
            labels.append(sorted(annotator.last_labels))
    left_track, right_track = 1, 2
    assert labels[0] == [f"#{left_track} {UNDECIDED}: kept",
                         f"#{right_track} {UNDECIDED}: rejected: missing_keypoint (left_knee)"]
    assert labels[5] == [f"#{left_track} diver_a: kept",
                         f"#{right_track} {UNDECIDED}: rejected: missing_keypoint (left_knee)"]
    assert labels[-1] == [f"#{left_track} diver_a: kept",
                          f"#{right_track} unknown: rejected: missing_keypoint (left_knee)"]
    # Without identities (not a mission): the track number and the verdict only.
    plain = detection(pose())
    plain.track = 7
    assert person_label(plain, PoseVerdict(True)) == "#7: kept"
    with av.open(str(out)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.codec_context.format.name == "yuv420p"
        assert sum(1 for _ in container.decode(stream)) == 12


def test_track_identities_takes_each_tracks_latest_decision():
    from mission.context import IdentityDecision
    from perception.annotate import track_identities

    decisions = [IdentityDecision(1.0, "#1", "diver_b", 0.6, "diver_a", False, track="3"),
                 IdentityDecision(2.0, "#2", None, 0.2, "diver_a", False, track="5"),
                 IdentityDecision(3.0, "#3", "diver_a", 0.9, "diver_a", True, track="3"),
                 IdentityDecision(4.0, "#4", "diver_c", 0.9, "diver_a", False, track=None)]
    assert track_identities(decisions) == {3: "diver_a", 5: "unknown"}
