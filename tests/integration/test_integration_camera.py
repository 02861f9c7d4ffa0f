"""Missions on real images: ``perception.backend: mediapipe`` over a recorded video.

The video is built here from a real photo (the black-coated man of
``tests/data/.cache/bus.jpg``, cropped and repeated; the cream-coated man's
folded arms make his forearms fail the pose filter's similarity rule) and replayed on a
simulated clock by its frame timestamps, through the real BlazePose backend,
DRP estimator, pose filter and ADRs; the vehicle is the scripted one.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import photos  # tests/data (pytest pythonpath)
import pose_fakes  # tests/perception

from drivers.clock import SimClock
from mission.cli import main
from mission.log import read_log
from mission.spec import load_mission_text

REPO = Path(__file__).resolve().parents[2]
SCRIPTED = REPO / "mission" / "missions" / "offline_scripted.yaml"
VIDEO_FPS = 30.0
VIDEO_FRAMES = 60


def _mission_text(camera: str) -> str:
    """The scripted offline mission with the mediapipe backend on ``camera``."""
    text = SCRIPTED.read_text()
    for old, new in (("backend: scripted", "backend: mediapipe"), ("camera: sim", f"camera: {camera}"),
                     ("models_dir: ../../models", f"models_dir: {REPO / 'models'}"),
                     ("target: diver_B", "target: diver_1")):
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    """2 s of one standing person at 30 fps (MJPG .avi)."""
    pytest.importorskip("mediapipe")
    path = photos.cached_photo("bus.jpg")
    if path is None:
        pytest.skip("tests/data/.cache/bus.jpg missing: run tests/data/fetch_photos.sh")
    image = cv2.imread(str(path))
    x0, y0, x1, y1 = (int(v) for v in photos.BUS_PEOPLE["black_coat"])
    pad = 40
    crop = np.ascontiguousarray(image[max(0, y0 - pad):y1 + pad, max(0, x0 - pad):x1 + pad])
    crop = crop[:crop.shape[0] // 2 * 2, :crop.shape[1] // 2 * 2]
    out = tmp_path_factory.mktemp("camera") / "diver.avi"
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"MJPG"), VIDEO_FPS,
                             (crop.shape[1], crop.shape[0]))
    assert writer.isOpened()
    for _ in range(VIDEO_FRAMES):
        writer.write(crop)
    writer.release()
    return out


def test_video_replayed_on_simulated_clock_gives_drp_adrs_and_goes_stale(video):
    from mission.integration.camera import build_mediapipe_perception

    spec = load_mission_text(_mission_text(str(video)), base_dir=SCRIPTED.parent)
    clock = SimClock(100.0)
    port = build_mediapipe_perception(spec, clock, {})
    try:
        assert port.drp(clock.now()) is None
        seen = []
        for k in range(1, 61):  # 3 s of 20 Hz ticks over a 2 s video
            clock.sleep_until(100.0 + 0.05 * k)
            port.update(clock.now())
            seen.append(port.drp(clock.now()))
        during = [d for d in seen[:35] if d is not None]
        assert len(during) >= 30, "the DRP is available while the video plays"
        assert all(d.source == "pose" and np.isfinite(d.distance) and d.distance > 0 for d in during)
        assert all(abs(d.bearing) < 0.5 for d in during)
        # 2 s at camera_rate 15 Hz: every other frame of the 30 fps video.
        assert port.frames == pytest.approx(2.0 * spec.perception.camera_rate, abs=1)
        features = port.take_features()
        assert features.ndim == 2 and features.shape[1] == 45 and len(features) >= 5
        assert np.isfinite(features).all()
        assert port.take_features().shape == (0, 45)
        # The source ended: no exception, the DRP went stale.
        assert port.ended and port.last_error is None
        assert seen[-1] is None
        port.update(clock.now() + 1.0)
        assert port.drp(clock.now() + 1.0) is None
    finally:
        port.close()


def _copy_submission(folder: Path) -> None:
    """The scripted mission's shared sub-mission, next to a copy of it."""
    (folder / "find_diver.yaml").write_text((SCRIPTED.parent / "find_diver.yaml").read_text())


def test_bad_camera_path_is_input_error_exit_2(tmp_path, capsys):
    pytest.importorskip("mediapipe")
    mission = tmp_path / "mission.yaml"
    mission.write_text(_mission_text(str(tmp_path / "no_such_video.mp4")))
    _copy_submission(tmp_path)
    code = main(["run", str(mission), "--log", str(tmp_path / "log.jsonl"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "perception.camera" in err and "no_such_video.mp4" in err
    assert "Traceback" not in err


def test_annotate_with_sim_backend_is_input_error_exit_2(tmp_path, capsys):
    code = main(["run", str(SCRIPTED), "--log", str(tmp_path / "log.jsonl"), "--quiet",
                 "--annotate", str(tmp_path / "out.mp4")])
    err = capsys.readouterr().err
    assert code == 2
    assert "--annotate" in err and "perception.backend" in err
    assert not (tmp_path / "out.mp4").exists()


def test_run_with_annotate_writes_video_with_mission_state(video, tmp_path, capsys):
    mission = tmp_path / "mission.yaml"
    mission.write_text(_mission_text(str(video)))
    _copy_submission(tmp_path)
    out = tmp_path / "annotated.mp4"
    log = tmp_path / "log.jsonl"
    # The diver is seen, approached and lost when the video ends; SEARCH then times out.
    code = main(["run", str(mission), "--log", str(log), "--quiet", "--annotate", str(out)])
    capsys.readouterr()
    assert code == 1
    transitions = [(r["from"], r["to"]) for r in read_log(log) if r["event"] == "transition"]
    assert ("SEARCH", "APPROACH") in transitions and ("APPROACH", "SEARCH") in transitions
    source = cv2.VideoCapture(str(video))
    capture = cv2.VideoCapture(str(out))
    try:
        assert capture.get(cv2.CAP_PROP_FRAME_COUNT) >= 25
        ok, annotated = capture.read()
        ok_source, original = source.read()
        assert ok and ok_source and annotated.shape == original.shape
        # The overlay (state, identity) is drawn top-left, the DRP line at the bottom.
        top = np.abs(annotated[:40].astype(int) - original[:40]).mean()
        bottom = np.abs(annotated[-20:].astype(int) - original[-20:]).mean()
        assert top > 10 and bottom > 10
    finally:
        capture.release()
        source.release()


class _BreakingSource:
    """Three good frames, then the reader raises (a yanked drive)."""

    underwater = True
    fps = 10.0

    def __init__(self):
        from drivers.camera import SourceStats
        self.stats = SourceStats()
        self.closed = False

    def __iter__(self):
        from perception.pose.base import Frame
        for index in range(3):
            self.stats.read += 1
            yield Frame(index / self.fps, 64, 48, np.zeros((48, 64, 3), np.uint8), index=index)
        raise OSError("device vanished")

    def close(self):
        self.closed = True


class _FlakyBackend:
    """Fails on frame 1, finds nobody otherwise."""

    def detect(self, frame):
        if frame.index == 1:
            raise RuntimeError("decoder hiccup")
        return []

    def close(self):
        pass


def test_broken_frames_and_source_are_counted_not_fatal():
    from mission.integration.camera import CameraPerception
    from perception.filtering import PoseFilter

    clock = SimClock(0.0)
    source = _BreakingSource()
    port = CameraPerception(source, _FlakyBackend(), PoseFilter(), clock, rate_hz=10.0,
                            stale_after_s=1.0, horizontal_fov_deg=75.0, live=False)
    for k in range(1, 11):
        clock.sleep_until(0.1 * k)
        port.update(clock.now())
        assert port.drp(clock.now()) is None
    assert port.frames == 2 and port.frames_skipped == 1
    assert port.ended and "device vanished" in port.last_error
    assert port.take_features().shape == (0, 45)
    port.close()
    assert source.closed


class _CentredPersonBackend:
    """Finds one upright person whose torso centre sits at the image centre."""

    def detect(self, frame):
        from perception.pose.base import PersonDetection

        if not hasattr(self, "_kps"):
            kps = pose_fakes.pose(scale=2.0)  # ~600 px tall: ~3 m away at 1080p
            kps[:, :2] += np.array([frame.width / 2, frame.height / 2]) - kps[[5, 6, 11, 12], :2].mean(axis=0)
            self._kps = kps
        xy = self._kps[:, :2]
        box = (*np.nanmin(xy, axis=0), *np.nanmax(xy, axis=0))
        return [PersonDetection(box, 0.9, self._kps, frame.timestamp, (frame.width, frame.height))]

    def close(self):
        pass


class _StillSource:
    underwater = True
    fps = 10.0

    def __init__(self):
        from drivers.camera import SourceStats
        self.stats = SourceStats()

    def __iter__(self):
        from perception.pose.base import Frame
        for index in range(5):
            self.stats.read += 1
            yield Frame(index / self.fps, 1920, 1080, np.zeros((4, 4, 3), np.uint8), index=index)

    def close(self):
        pass


@pytest.mark.parametrize("pitch_deg", [0.0, 20.0, -15.0])
def test_camera_pitch_turns_the_drp_elevation(pitch_deg):
    """A diver at the image centre is on the camera's axis: the DRP's elevation is
    the camera's tilt on the vehicle (perception.camera_pitch_deg)."""
    from mission.integration.camera import CameraPerception
    from perception.filtering import PoseFilter

    clock = SimClock(0.0)
    port = CameraPerception(_StillSource(), _CentredPersonBackend(), PoseFilter(), clock, rate_hz=10.0,
                            stale_after_s=1.0, horizontal_fov_deg=75.0, live=False,
                            mount_pitch_deg=pitch_deg)
    clock.sleep_until(0.3)
    port.update(clock.now())
    drp = port.drp(clock.now())
    assert drp is not None
    assert np.degrees(drp.elevation) == pytest.approx(pitch_deg, abs=1.0)
    assert abs(drp.bearing) < 0.01


def test_camera_pitch_is_a_validated_mission_parameter():
    from perception.errors import InputErrors

    text = _mission_text("dive.mp4")
    spec = load_mission_text(text.replace("camera_rate:", "camera_pitch_deg: 25\n  camera_rate:"),
                             source="pitch.yaml", base_dir=SCRIPTED.parent, model_check=None)
    assert spec.perception.camera_pitch_deg == 25.0
    with pytest.raises(InputErrors, match="perception.camera_pitch_deg"):
        load_mission_text(text.replace("camera_rate:", "camera_pitch_deg: 120\n  camera_rate:"),
                          source="pitch.yaml", base_dir=SCRIPTED.parent, model_check=None)
