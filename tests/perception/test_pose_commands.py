"""``diverid extract`` and ``diverid annotate`` end to end.

Most tests use a scripted backend registered under a test name, so they run
without any optional package; the last ones run the real mediapipe and onnx
backends when those are installed.
"""

import csv
import importlib.util
import sys

import cv2
import numpy as np
import pytest

from mission.cli import main
from perception.datasets import HEADER, read_keypoint_csv
from perception.keypoints import KP
from perception.pose import registry
from perception.pose.base import PersonDetection
from perception.pose.registry import register_backend

from pose_fakes import pose


class ScriptedBackend:
    """Reads the frame's brightness: bright → the subject (passes the filter)
    plus a small bystander; mid → a pose missing a knee; dark → nobody."""

    name = "scripted"

    def __init__(self, color_correction=None):
        self.color_correction = color_correction

    def detect(self, frame):
        level = float(frame.image[:8, :8].mean())
        size = (frame.width, frame.height)
        if level > 150:  # the bystander comes first: the subject is picked by size, not order
            return [PersonDetection((200, 10, 230, 80), 0.6, pose(shift=(150, 0), scale=0.2), frame.timestamp, size),
                    PersonDetection((60, 40, 140, 330), 0.9, pose(), frame.timestamp, size)]
        if level > 60:
            return [PersonDetection((60, 40, 140, 330), 0.8, pose(drop=("left_knee",)), frame.timestamp, size)]
        return []

    def close(self):
        pass


@pytest.fixture(autouse=True)
def scripted_backend():
    saved = dict(registry._BACKENDS)
    register_backend("scripted", ScriptedBackend)
    yield
    registry._BACKENDS.clear()
    registry._BACKENDS.update(saved)


LEVELS = [200, 200, 100, 10, 200, 100]  # 3 kept, 2 rejected, 1 nobody


def image(level):
    return np.full((360, 320, 3), level, np.uint8)


@pytest.fixture
def folder(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i, level in enumerate(LEVELS):
        cv2.imwrite(str(d / f"f{i:02d}.png"), image(level))
    (d / "f99.png").write_text("broken")
    return d


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 360))
    for level in LEVELS:
        writer.write(image(level))
    writer.release()
    return path


def extract(*args):
    return main(["extract", "--backend", "scripted", "--subject", "ana", "--role", "diver",
                 "--session", "pool-1", "--no-progress", *map(str, args)])


def test_extract_folder_writes_kept_poses_and_a_summary(folder, tmp_path, capsys):
    out = tmp_path / "data.csv"
    assert extract("--input", folder, "--out", out) == 0
    printed = capsys.readouterr().out
    assert "frames read:      6 (1 broken/unreadable skipped (f99.png))" in printed
    assert "persons found:    8 in 5 frames" in printed
    assert "poses kept:       3 of 5 by the pose filter" in printed
    assert "missing_keypoint 2" in printed
    assert "wrote 3 rows" in printed
    data = read_keypoint_csv(out)
    assert len(data) == 3
    assert data.frame.tolist() == [0, 1, 4]
    assert set(data.subject) == {"ana"} and set(data.role) == {"diver"} and set(data.session) == {"pool-1"}
    assert data.width.tolist() == [320] * 3 and data.height.tolist() == [360] * 3
    # The subject (largest person), not the bystander.
    np.testing.assert_allclose(data.keypoints[0], pose(), atol=1e-3)


def test_extract_appends_to_the_same_file(folder, video, tmp_path):
    out = tmp_path / "data.csv"
    assert extract("--input", folder, "--out", out) == 0
    assert main(["extract", "--backend", "scripted", "--input", str(video), "--subject", "ben",
                 "--role", "swimmer", "--session", "pool-2", "--out", str(out), "--no-progress"]) == 0
    data = read_keypoint_csv(out)
    assert len(data) == 6 and data.subjects == ["ana", "ben"]
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert sum(r[:len(HEADER)] == list(HEADER) for r in rows) == 1


def test_extract_maps_track_numbers_to_subjects_one_row_per_person(video, tmp_path, capsys):
    """Both people of the scripted video are tracked (numbers 1 and 2):
    ``--subject 1=ana,2=bo`` writes both, each with its name and track."""
    out = tmp_path / "two.csv"
    assert main(["extract", "--backend", "scripted", "--input", str(video), "--subject", "1=ana,2=bo",
                 "--role", "diver", "--session", "s", "--out", str(out), "--no-progress", "--keep-rejected"]) == 0
    data = read_keypoint_csv(out)
    tracks = data.extra["track"].astype(int)
    names = dict(zip(tracks.tolist(), data.subject.tolist()))
    assert names == {1: "ana", 2: "bo"}
    # The subject is in 5 frames (3 bright, 2 with a knee missing), the
    # bystander only in the 3 bright ones; each keeps one number throughout.
    rows = {t: data.frame[tracks == t].tolist() for t in (1, 2)}
    assert sorted(map(len, rows.values())) == [3, 5]
    bystander = min(rows, key=lambda t: len(rows[t]))
    assert rows[bystander] == [0, 1, 4]
    assert "track 1 = ana, track 2 = bo" in capsys.readouterr().out


@pytest.mark.parametrize("subject", ["1=ana,1=bo", "0=ana", "x=ana", "1=", " "])
def test_extract_refuses_bad_track_mappings(folder, tmp_path, capsys, subject):
    assert main(["extract", "--backend", "scripted", "--input", str(folder), "--subject", subject,
                 "--role", "diver", "--session", "s", "--out", str(tmp_path / "o.csv"), "--no-progress"]) == 2
    assert "--subject" in capsys.readouterr().err


def test_extract_refuses_to_append_to_another_csv_before_processing(folder, tmp_path, capsys):
    other = tmp_path / "other.csv"
    other.write_text("a,b,c\n1,2,3\n")
    assert extract("--input", folder, "--out", other) == 2
    err = capsys.readouterr().err
    assert "cannot append" in err and "Traceback" not in err
    assert other.read_text() == "a,b,c\n1,2,3\n"


def test_extract_keep_rejected(folder, tmp_path):
    out = tmp_path / "all.csv"
    assert extract("--input", folder, "--out", out, "--keep-rejected") == 0
    data = read_keypoint_csv(out)
    assert data.frame.tolist() == [0, 1, 2, 4, 5]
    assert np.isnan(data.keypoints[2, KP["left_knee"], 0])


@pytest.mark.parametrize("target", ["annotated.mp4", "annotated_pngs"])
def test_extract_with_annotation(video, tmp_path, target, capsys):
    out = tmp_path / "data.csv"
    annotated = tmp_path / target
    assert extract("--input", video, "--out", out, "--annotate", annotated) == 0
    assert "annotated frames: 6" in capsys.readouterr().out
    if annotated.suffix == ".mp4":
        cap = cv2.VideoCapture(str(annotated))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    else:
        assert len(list(annotated.glob("frame_*.png"))) == 6


def test_annotate_command(video, tmp_path, capsys):
    out = tmp_path / "seen.avi"
    assert main(["annotate", "--backend", "scripted", "--input", str(video), "--out", str(out),
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "persons found:    8 in 5 frames" in printed and "poses kept:       3 of 8" in printed
    cap = cv2.VideoCapture(str(out))
    ok, first = cap.read()
    assert ok and first.shape == (360, 320, 3)
    assert (np.abs(first.astype(int) - 200) > 40).any()  # something was drawn


def test_annotate_png_frames_from_a_folder_with_max_frames(folder, tmp_path):
    out = tmp_path / "pngs"
    assert main(["annotate", "--backend", "scripted", "--input", str(folder), "--out", str(out),
                 "--max-frames", "2", "--no-progress", "--no-drp"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["frame_000000.png", "frame_000001.png"]


@pytest.mark.parametrize("args, message", [
    (["--input", "{tmp}/missing.mp4"], "no such file"),
    (["--input", "{tmp}/empty"], "holds no images"),
    (["--input", "{tmp}/junk.mp4"], "cannot open it as a video"),
    (["--input", "{folder}", "--backend", "openpose"], "unknown pose backend 'openpose'"),
    (["--input", "{folder}", "--backend", "onnx"], "needs --model"),
    (["--input", "{folder}", "--backend", "sim"], "simulated frames"),
    (["--input", "{folder}", "--model", "m.onnx"], "--model is for the onnx backend"),
    (["--input", "{folder}", "--backend", "onnx", "--model", "m.onnx", "--box", "1,2,3"], "X0,Y0,X1,Y1"),
    (["--input", "{folder}", "--subject", " "], "--subject: is empty"),
    (["--input", "{folder}", "--max-frames", "0"], "--max-frames"),
])
def test_extract_input_errors_exit_2_without_traceback(folder, tmp_path, capsys, args, message):
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.mp4").write_text("not a video")
    args = [a.format(tmp=tmp_path, folder=folder) for a in args]
    base = {"--backend": "scripted", "--subject": "ana", "--role": "diver", "--session": "s",
            "--out": str(tmp_path / "o.csv")}
    for i in range(0, len(args), 2):
        if args[i] in base:
            base[args[i]] = args[i + 1]
    rest = [a for i, a in enumerate(args) if not (i % 2 == 0 and a in base) and not (i % 2 == 1 and args[i - 1] in base)]
    argv = ["extract", "--no-progress", *[x for kv in base.items() for x in kv], *rest]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o.csv").exists()


def test_missing_mediapipe_is_reported_with_the_install_step(folder, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    assert main(["extract", "--input", str(folder), "--subject", "a", "--role", "diver", "--session", "s",
                 "--out", str(tmp_path / "o.csv"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "pip install --no-deps mediapipe==0.10.14" in err and "Traceback" not in err


# ------------------------------------------------------- real backends


@pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None, reason="mediapipe is not installed")
def test_extract_with_mediapipe_on_a_video_of_a_real_photo(tmp_path, capsys):
    import photos

    photo = photos.cached_photo("bus.jpg")
    if photo is None:
        pytest.skip("tests/data/.cache/bus.jpg missing: run tests/data/fetch_photos.sh")
    bus = cv2.imread(str(photo))
    x0, y0, x1, y1 = photos.BUS_PEOPLE["black_coat"]
    person = bus[int(y0) - 20:int(y1) + 20, int(x0) + 20:int(x1) + 40]
    clip = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), 30, (640, 560))
    for i in range(5):
        canvas = np.full((560, 640, 3), 90, np.uint8)
        canvas[20:20 + person.shape[0], 200 + 5 * i:200 + 5 * i + person.shape[1]] = person
        writer.write(canvas)
    writer.release()
    out = tmp_path / "real.csv"
    assert main(["extract", "--input", str(clip), "--subject", "man", "--role", "swimmer", "--session", "bus",
                 "--out", str(out), "--no-progress", "--keep-rejected"]) == 0
    data = read_keypoint_csv(out)
    assert len(data) == 5 and set(data.extra["track"]) == {"1"}  # one person, one track
    # The first frame's pose comes from the detector's box, the others from
    # tracking (a centred, upright crop): a joint may be uncertain at first.
    complete = np.isfinite(data.keypoints[:, [KP["left_shoulder"], KP["right_hip"], KP["left_knee"]], 0]).all(axis=1)
    assert complete[1:].all() and complete.sum() >= 4


@pytest.mark.skipif(importlib.util.find_spec("onnx") is None or importlib.util.find_spec("onnxruntime") is None,
                    reason="onnx / onnxruntime not installed")
def test_extract_with_an_onnx_model_and_a_box(folder, tmp_path, capsys):
    from onnx import TensorProto, helper
    import onnx

    # Heatmaps = every 4th pixel of the first input channel: a flat image
    # gives flat heatmaps, so every keypoint decodes to the same place.
    nodes = [helper.make_node("Slice", ["image", "starts", "ends", "axes", "steps"], ["sub"]),
             helper.make_node("Gather", ["sub", "channels"], ["heatmaps"], axis=1)]
    inits = [helper.make_tensor(n, TensorProto.INT64, [len(v)], v) for n, v in
             (("starts", [0, 0]), ("ends", [10**5, 10**5]), ("axes", [2, 3]), ("steps", [4, 4]),
              ("channels", [0] * 17))]
    graph = helper.make_graph(nodes, "flat", [helper.make_tensor_value_info("image", TensorProto.FLOAT,
                                                                            ["N", 3, 64, 48])],
                              [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, ["N", 17, 16, 12])],
                              inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(tmp_path / "flat.onnx"))
    out = tmp_path / "onnx.csv"
    assert main(["extract", "--backend", "onnx", "--model", str(tmp_path / "flat.onnx"), "--box", "10,20,110,220",
                 "--input", str(folder), "--subject", "a", "--role", "diver", "--session", "s",
                 "--out", str(out), "--no-progress", "--keep-rejected"]) == 0
    printed = capsys.readouterr().out
    assert "frames read:      6" in printed
    assert "persons found:    6 in 6 frames" in printed


def test_annotate_rejects_a_bad_field_of_view(video, tmp_path, capsys):
    assert main(["annotate", "--backend", "scripted", "--input", str(video), "--out", str(tmp_path / "a.mp4"),
                 "--hfov", "200"]) == 2
    assert "--hfov" in capsys.readouterr().err
