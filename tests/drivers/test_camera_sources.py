"""Frame sources: image folders, video files, camera devices; broken frames skipped and counted."""

import cv2
import numpy as np
import pytest

from drivers.camera import (CameraDeviceSource, ImageFolderSource, VideoFileSource, as_bgr, open_source,
                            parse_device)
from drivers.clock import SimClock
from perception.errors import InputError


def numbered(i, size=(64, 48)):
    """A frame whose mean brightness encodes ``i``."""
    return np.full((size[1], size[0], 3), 10 + 20 * i, np.uint8)


def frame_number(image):
    return int(round((image.mean() - 10) / 20))


# ------------------------------------------------------------ image folders


def test_image_folder_natural_order_timestamps_and_broken_files(tmp_path):
    for i in (1, 2, 10):
        cv2.imwrite(str(tmp_path / f"img{i}.png"), numbered(i))
    (tmp_path / "img3.jpg").write_bytes(b"")                 # empty file
    (tmp_path / "img4.png").write_text("not an image")       # junk
    (tmp_path / "notes.txt").write_text("ignored")
    source = ImageFolderSource(tmp_path, fps=10)
    assert len(source) == 5
    frames = list(source)
    assert [frame_number(f.image) for f in frames] == [1, 2, 10]
    assert [f.index for f in frames] == [0, 1, 4]            # position in the listing
    assert [f.timestamp for f in frames] == pytest.approx([0.0, 0.1, 0.4])
    assert all((f.width, f.height) == (64, 48) and f.image.dtype == np.uint8 for f in frames)
    assert source.stats.read == 3 and source.stats.skipped == 2
    assert source.stats.skipped_items == ["img3.jpg", "img4.png"]


def test_image_folder_converts_gray_alpha_and_16_bit(tmp_path):
    cv2.imwrite(str(tmp_path / "a_gray.png"), np.full((8, 8), 100, np.uint8))
    cv2.imwrite(str(tmp_path / "b_alpha.png"), np.full((8, 8, 4), 50, np.uint8))
    cv2.imwrite(str(tmp_path / "c_deep.png"), np.full((8, 8, 3), 256 * 200, np.uint16))
    frames = list(ImageFolderSource(tmp_path))
    assert all(f.image.shape == (8, 8, 3) and f.image.dtype == np.uint8 for f in frames)
    assert [int(f.image[0, 0, 0]) for f in frames] == [100, 50, 200]


def test_image_folder_max_frames_and_recursive(tmp_path):
    (tmp_path / "sub").mkdir()
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), numbered(i))
    cv2.imwrite(str(tmp_path / "sub" / "g.png"), numbered(5))
    assert len(list(ImageFolderSource(tmp_path, max_frames=2))) == 2
    assert len(ImageFolderSource(tmp_path)) == 3
    assert len(ImageFolderSource(tmp_path, recursive=True)) == 4


def test_image_folder_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such folder"):
        ImageFolderSource(tmp_path / "missing")
    (tmp_path / "file.png").write_bytes(b"x")
    with pytest.raises(InputError, match="not a folder"):
        ImageFolderSource(tmp_path / "file.png")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "readme.txt").write_text("no images here")
    with pytest.raises(InputError, match="holds no images"):
        ImageFolderSource(empty)
    with pytest.raises(InputError, match="fps"):
        ImageFolderSource(tmp_path, fps=0)


# --------------------------------------------------------------- video files


def write_video(path, n=10, fourcc="MJPG", fps=10.0):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (64, 48))
    assert writer.isOpened()
    for i in range(n):
        writer.write(numbered(i))
    writer.release()
    return path


def corrupt_mjpeg_frame(path, k):
    """Wipe the JPEG data of frame ``k`` of an MJPG AVI (keeping the container intact)."""
    data = bytearray(path.read_bytes())
    starts = [i for i in range(len(data) - 2) if data[i] == 0xFF and data[i + 1] == 0xD8 and data[i + 2] == 0xFF]
    s = starts[k]
    data[s + 2:s + 200] = bytes(198)
    path.write_bytes(bytes(data))


def test_video_frames_and_timestamps(tmp_path):
    source = VideoFileSource(write_video(tmp_path / "v.avi"))
    assert source.fps == pytest.approx(10.0) and len(source) == 10
    frames = list(source)
    assert [f.index for f in frames] == list(range(10))
    assert [frame_number(f.image) for f in frames] == list(range(10))
    assert [f.timestamp for f in frames] == pytest.approx([i / 10 for i in range(10)])
    assert source.stats.read == 10 and source.stats.skipped == 0
    # A second pass starts over.
    assert len(list(source)) == 10 and source.stats.read == 10
    source.close()


def test_mp4_video(tmp_path):
    frames = list(VideoFileSource(write_video(tmp_path / "v.mp4", n=6, fourcc="mp4v", fps=30.0)))
    assert len(frames) == 6
    assert frames[-1].timestamp == pytest.approx(5 / 30)


def test_broken_video_frame_is_skipped_and_counted(tmp_path):
    path = write_video(tmp_path / "broken.avi")
    corrupt_mjpeg_frame(path, 5)
    source = VideoFileSource(path)
    frames = list(source)
    assert [f.index for f in frames] == [0, 1, 2, 3, 4, 6, 7, 8, 9]
    assert [frame_number(f.image) for f in frames] == [0, 1, 2, 3, 4, 6, 7, 8, 9]
    assert frames[5].timestamp == pytest.approx(0.6)
    assert source.stats.read == 9 and source.stats.skipped == 1
    assert source.stats.skipped_items == ["frame 5"]


def test_broken_last_frame_counts_when_the_container_announces_it(tmp_path):
    path = write_video(tmp_path / "tail.avi")
    corrupt_mjpeg_frame(path, 9)
    source = VideoFileSource(path, max_consecutive_failures=3)
    assert len(list(source)) == 9
    assert source.stats.skipped == 1


def test_video_max_frames(tmp_path):
    source = VideoFileSource(write_video(tmp_path / "v.avi"), max_frames=4)
    assert [f.index for f in source] == [0, 1, 2, 3]


def test_video_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        VideoFileSource(tmp_path / "missing.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_text("definitely not a video")
    with pytest.raises(InputError, match="cannot open it as a video"):
        VideoFileSource(junk)
    with pytest.raises(InputError, match="is a folder"):
        VideoFileSource(tmp_path)


# ------------------------------------------------------------ camera devices


class FakeCapture:
    """A camera whose reads follow a script: an int is a frame number, None a failed read."""

    def __init__(self, script, opened=True):
        self.script = list(script)
        self.opened = opened
        self.props = {}
        self.released = False

    def isOpened(self):
        return self.opened

    def read(self):
        if not self.script:
            return False, None
        item = self.script.pop(0)
        if item is None:
            return False, None
        if item == "bad":
            return True, np.zeros((0, 0, 3), np.uint8)
        return True, numbered(item)

    def set(self, prop, value):
        self.props[prop] = value
        return True

    def get(self, prop):
        return self.props.get(prop, 0.0)

    def release(self):
        self.released = True


class TickingClock(SimClock):
    """Advances 0.05 s every time it is read (a camera delivering 20 fps)."""

    def now(self):
        t = super().now()
        self.advance(0.05)
        return t


def test_camera_skips_failed_reads_and_stamps_with_the_clock():
    capture = FakeCapture([0, None, 1, "bad", None, 2])
    clock = TickingClock(100.0)
    source = CameraDeviceSource(0, clock=clock, width=1280, height=720, fps=30,
                                capture_factory=lambda device: capture)
    assert capture.props[cv2.CAP_PROP_FRAME_WIDTH] == 1280
    assert capture.props[cv2.CAP_PROP_FRAME_HEIGHT] == 720
    assert source.fps == 30
    frames = list(source)
    assert [frame_number(f.image) for f in frames] == [0, 1, 2]
    assert [f.index for f in frames] == [0, 2, 5]
    assert [f.timestamp for f in frames] == pytest.approx([100.0, 100.05, 100.10])
    assert source.stats.read == 3 and source.stats.skipped == 3
    source.close()
    assert capture.released


def test_camera_stream_ends_after_a_run_of_failures():
    capture = FakeCapture([0] + [None] * 5 + [1])
    source = CameraDeviceSource(0, clock=SimClock(), max_consecutive_failures=5,
                                capture_factory=lambda device: capture)
    assert len(list(source)) == 1
    assert source.stats.skipped == 0  # unknown length: an ending run is the end, not damage


def test_camera_that_cannot_open_is_an_input_error():
    with pytest.raises(InputError, match="cannot open the camera"):
        CameraDeviceSource(3, capture_factory=lambda device: FakeCapture([], opened=False))


# -------------------------------------------------------------- open_source


def test_open_source_by_path_and_config(tmp_path):
    video = write_video(tmp_path / "v.avi", n=3)
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), numbered(1))
    assert isinstance(open_source(video), VideoFileSource)
    assert isinstance(open_source(str(folder)), ImageFolderSource)
    src = open_source({"type": "folder", "path": str(folder), "fps": 5, "underwater": False})
    assert isinstance(src, ImageFolderSource) and src.fps == 5 and not src.underwater
    src = open_source({"path": str(video), "max_frames": 2})
    assert isinstance(src, VideoFileSource) and src.underwater and len(list(src)) == 2


def test_open_source_errors(tmp_path):
    with pytest.raises(InputError, match="type"):
        open_source({"type": "webcam", "device": 0})
    with pytest.raises(InputError, match="unknown option 'fsp'"):
        open_source({"type": "folder", "path": str(tmp_path), "fsp": 3})
    with pytest.raises(InputError, match="needs a path"):
        open_source({"type": "video"})
    with pytest.raises(InputError, match="no such file or folder"):
        open_source(tmp_path / "nothing.mp4")
    with pytest.raises(InputError):
        open_source(True)


def test_parse_device_and_as_bgr():
    assert parse_device("camera:0") == 0
    assert parse_device("cam:2") == 2
    assert parse_device("/dev/video1") == "/dev/video1"
    assert parse_device("clip.mp4") is None
    assert as_bgr(None) is None
    assert as_bgr(np.zeros((0, 4, 3), np.uint8)) is None
    assert as_bgr(np.zeros((4, 4, 3), np.float32)) is None
    assert as_bgr(np.zeros((4, 4, 2), np.uint8)) is None
    assert as_bgr(np.zeros((4, 4, 1), np.uint8)).shape == (4, 4, 3)
