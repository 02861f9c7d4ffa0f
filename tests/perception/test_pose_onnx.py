"""The onnx backend: heatmap and SimCC decoding, the top-down warp, and a
real onnxruntime session on tiny models built here whose outputs are known
functions of the input image."""

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.errors import InputError
from perception.pose.base import Frame
from perception.pose.onnx_backend import box_to_affine, decode_heatmaps, decode_simcc

# ---------------------------------------------------------------- pure numpy


def gaussian_maps(centres, h, w, sigma):
    """(1, K, h, w) Gaussian heatmaps peaking at sub-pixel ``centres`` (K, 2) in cells."""
    ys, xs = np.mgrid[0:h, 0:w]
    maps = [np.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2 * sigma ** 2)) for cx, cy in centres]
    return np.stack(maps)[None].astype(np.float32)


def test_heatmap_decoding_is_exact_for_gaussian_peaks():
    rng = np.random.default_rng(0)
    centres = np.column_stack([rng.uniform(2, 45, 17), rng.uniform(2, 61, 17)])
    maps = gaussian_maps(centres, 64, 48, sigma=2.0) * 0.9
    kps = decode_heatmaps(maps)
    assert kps.shape == (1, 17, 3)
    np.testing.assert_allclose(kps[0, :, :2], centres, atol=1e-3)
    # The plain argmax is off by up to half a cell: refinement matters.
    argmax_error = np.abs(np.round(centres) - centres).max()
    assert argmax_error > 0.3
    assert np.all(kps[0, :, 2] > 0.8) and np.all(kps[0, :, 2] <= 0.9 + 1e-6)


def test_heatmap_decoding_at_borders_and_flat_maps_stays_finite():
    maps = np.zeros((2, 17, 8, 8), np.float32)
    maps[0, :, 0, 7] = 1.0          # peak in a corner: no neighbour on one side
    maps[1] = -0.01                 # negative everywhere (HRNet outputs can be)
    kps = decode_heatmaps(maps)
    assert np.all(np.isfinite(kps))
    np.testing.assert_allclose(kps[0, :, :2], np.tile([7.0, 0.0], (17, 1)))
    assert np.all(kps[1, :, 2] < 0)


def test_simcc_decoding():
    sx = np.zeros((1, 17, 96), np.float32)
    sy = np.zeros((1, 17, 128), np.float32)
    sx[0, np.arange(17), 10 + 3 * np.arange(17)] = 0.8
    sy[0, np.arange(17), 20 + 5 * np.arange(17)] = 0.6
    kps = decode_simcc(sx, sy, split_ratio=2.0)
    np.testing.assert_allclose(kps[0, :, 0], (10 + 3 * np.arange(17)) / 2)
    np.testing.assert_allclose(kps[0, :, 1], (20 + 5 * np.arange(17)) / 2)
    np.testing.assert_allclose(kps[0, :, 2], 0.6)


def test_box_to_affine_keeps_aspect_and_padding():
    warp = box_to_affine((100, 40, 160, 120), (48, 64), padding=1.25)
    # Box 60 x 80 already has the input's 3:4 aspect; padded to 75 x 100.
    corners = np.array([[130 - 37.5, 80 - 50, 1], [130 + 37.5, 80 + 50, 1]]) @ warp.T
    np.testing.assert_allclose(corners, [[0, 0], [48, 64]], atol=1e-9)
    wide = box_to_affine((0, 0, 200, 10), (48, 64), padding=1.0)
    centre = np.array([100, 5, 1]) @ wide.T
    np.testing.assert_allclose(centre, [24, 32])
    assert wide[0, 0] == pytest.approx(48 / 200)


# ------------------------------------------------------------ onnx runtime

onnx = pytest.importorskip("onnx", reason="building test models needs the onnx package")
ort = pytest.importorskip("onnxruntime", reason="the onnx backend needs onnxruntime")
from onnx import TensorProto, helper  # noqa: E402

from perception.pose.onnx_backend import OnnxPoseBackend  # noqa: E402

IN_W, IN_H, STRIDE = 48, 64, 4
#: Keypoint k reads input channel k % 3 (R, G, B when the backend feeds RGB).
CHANNEL_OF = [k % 3 for k in range(17)]


def _const(name, values, dtype=TensorProto.INT64):
    return helper.make_tensor(name, dtype, [len(values)], values)


def save_model(path, nodes, outputs, initializers, *, dynamic=False):
    h, w = ("h", "w") if dynamic else (IN_H, IN_W)
    graph = helper.make_graph(nodes, "tiny_pose",
                              [helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, h, w])],
                              outputs, initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


def heatmap_model(path, *, keypoints=17, dynamic=False):
    """Heatmaps = every STRIDE-th input pixel of channel k % 3: a bright blob
    in the image becomes a Gaussian peak in that keypoint's heatmap."""
    channels = [k % 3 for k in range(keypoints)]
    nodes = [helper.make_node("Slice", ["image", "starts", "ends", "axes", "steps"], ["sub"]),
             helper.make_node("Gather", ["sub", "channels"], ["heatmaps"], axis=1)]
    inits = [_const("starts", [0, 0]), _const("ends", [100000, 100000]), _const("axes", [2, 3]),
             _const("steps", [STRIDE, STRIDE]), _const("channels", channels)]
    out = [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, ["N", keypoints, None, None])]
    return save_model(path, nodes, out, inits, dynamic=dynamic)


def simcc_model(path, *, y_first=False):
    """SimCC x (y) = the column (row) maxima of channel k % 3, upsampled 2x."""
    nodes, outputs = [], []
    for axis_name, reduce_axis in (("x", 2), ("y", 3)):
        nodes += [helper.make_node("ReduceMax", ["image"], [f"max_{axis_name}"], axes=[reduce_axis], keepdims=0),
                  helper.make_node("Resize", [f"max_{axis_name}", "", "scales"], [f"up_{axis_name}"], mode="nearest"),
                  helper.make_node("Gather", [f"up_{axis_name}", "channels"], [f"simcc_{axis_name}"], axis=1)]
        outputs.append(helper.make_tensor_value_info(f"simcc_{axis_name}", TensorProto.FLOAT, ["N", 17, None]))
    if y_first:
        outputs.reverse()
    inits = [helper.make_tensor("scales", TensorProto.FLOAT, [3], [1.0, 1.0, 2.0]), _const("channels", CHANNEL_OF)]
    return save_model(path, nodes, outputs, inits)


def blob_image(blobs, size=(300, 200), sigma=8.0):
    """BGR image with one Gaussian blob per channel: ``blobs`` = {"r": (x, y), ...}."""
    w, h = size
    ys, xs = np.mgrid[0:h, 0:w]
    img = np.zeros((h, w, 3), np.uint8)
    for name, (x, y) in blobs.items():
        c = {"b": 0, "g": 1, "r": 2}[name]
        img[..., c] = np.round(255 * np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / (2 * sigma ** 2)))
    return img


BLOBS = {"r": (120.3, 70.6), "g": (140.8, 95.2), "b": (110.0, 60.0)}
BOX = (100.0, 40.0, 160.0, 120.0)


def expected_keypoints(rgb=True):
    order = ["r", "g", "b"] if rgb else ["b", "g", "r"]
    return np.array([BLOBS[order[c]] for c in CHANNEL_OF])


def make_backend(model, **options):
    options = {"mean": (0, 0, 0), "std": (1, 1, 1), "color_correction": False, "box": BOX, **options}
    return OnnxPoseBackend(model, **options)


def frame_of(image, index=0):
    return Frame(timestamp=index / 30, width=image.shape[1], height=image.shape[0], image=image, index=index)


@pytest.mark.parametrize("rgb", [True, False])
def test_heatmap_model_finds_blobs_through_the_warp(tmp_path, rgb):
    backend = make_backend(heatmap_model(tmp_path / "hm.onnx"), rgb=rgb)
    assert backend.output_type == "heatmap" and backend.input_size == (IN_W, IN_H)
    [det] = backend.detect(frame_of(blob_image(BLOBS)))
    assert det.keypoints.shape == (17, 3)
    np.testing.assert_allclose(det.keypoints[:, :2], expected_keypoints(rgb), atol=0.5)
    assert np.all(det.keypoints[:, 2] == 1.0)  # peak 255 clipped to the score range
    assert det.box == BOX and det.image_size == (300, 200)
    backend.close()


def test_colour_correction_does_not_move_keypoints(tmp_path):
    backend = make_backend(heatmap_model(tmp_path / "hm.onnx"), color_correction=True)
    image = blob_image(BLOBS)
    image[..., 2] //= 3  # a red loss for the white balance to undo
    [det] = backend.detect(frame_of(image))
    np.testing.assert_allclose(det.keypoints[:, :2], expected_keypoints(), atol=0.6)


def test_weak_peaks_are_missing(tmp_path):
    backend = make_backend(heatmap_model(tmp_path / "hm.onnx"), min_score=0.5)
    image = blob_image({"r": BLOBS["r"]})  # G and B heatmaps stay 0
    [det] = backend.detect(frame_of(image))
    red = np.array(CHANNEL_OF) == 0
    assert np.all(np.isfinite(det.keypoints[red, 0]))
    assert np.all(np.isnan(det.keypoints[~red, :2])) and np.all(det.keypoints[~red, 2] == 0)


def test_batch_of_boxes_and_whole_frame(tmp_path):
    model = heatmap_model(tmp_path / "hm.onnx")
    backend = make_backend(model)
    second = {k: (x + 120, y + 60) for k, (x, y) in BLOBS.items()}
    image = np.maximum(blob_image(BLOBS, size=(400, 260)), blob_image(second, size=(400, 260)))
    dets = backend.detect_in_boxes(frame_of(image), [BOX, (220, 100, 280, 180)])
    assert len(dets) == 2
    np.testing.assert_allclose(dets[0].keypoints[:, :2], expected_keypoints(), atol=0.5)
    np.testing.assert_allclose(dets[1].keypoints[:, :2], expected_keypoints() + [120, 60], atol=0.5)
    whole = OnnxPoseBackend(model, mean=(0, 0, 0), std=(1, 1, 1), color_correction=False, detector="none")
    # The whole 300 x 200 frame shrinks 8x into the input: blobs must be wide
    # enough to stay Gaussian peaks in the 4x coarser heatmap.
    [det] = whole.detect(frame_of(blob_image(BLOBS, sigma=30.0)))
    assert det.box == (0.0, 0.0, 300.0, 200.0)
    np.testing.assert_allclose(det.keypoints[:, :2], expected_keypoints(), atol=1.5)


@pytest.mark.parametrize("y_first", [False, True])
def test_simcc_model(tmp_path, y_first):
    backend = make_backend(simcc_model(tmp_path / "simcc.onnx", y_first=y_first))
    assert backend.output_type == "simcc"
    [det] = backend.detect(frame_of(blob_image(BLOBS)))
    np.testing.assert_allclose(det.keypoints[:, :2], expected_keypoints(), atol=1.0)


def test_dynamic_input_needs_input_size(tmp_path):
    model = heatmap_model(tmp_path / "dyn.onnx", dynamic=True)
    with pytest.raises(InputError, match="input_size"):
        make_backend(model)
    backend = make_backend(model, input_size=(IN_W, IN_H))
    [det] = backend.detect(frame_of(blob_image(BLOBS)))
    np.testing.assert_allclose(det.keypoints[:, :2], expected_keypoints(), atol=0.5)


def test_bad_models_and_options(tmp_path):
    with pytest.raises(InputError, match="no such model file"):
        make_backend(tmp_path / "missing.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_text("not a model")
    with pytest.raises(InputError, match="cannot load the model"):
        make_backend(junk)
    with pytest.raises(InputError, match="5 keypoints"):
        make_backend(heatmap_model(tmp_path / "k5.onnx", keypoints=5))
    model = heatmap_model(tmp_path / "hm.onnx")
    with pytest.raises(InputError, match="disagrees"):
        make_backend(model, input_size=(64, 64))
    with pytest.raises(InputError, match="output_type"):
        make_backend(model, output_type="vectors")
    with pytest.raises(InputError, match="do not fit"):
        make_backend(model, output_type="simcc")
    with pytest.raises(InputError, match="box"):
        make_backend(model, box=(10, 10, 5, 20))
    with pytest.raises(InputError, match="detector"):
        OnnxPoseBackend(model, detector="yolo")
    with pytest.raises(InputError, match="std"):
        make_backend(model, std=(1, 0, 1))


def test_frame_without_pixels_is_an_input_error(tmp_path):
    backend = make_backend(heatmap_model(tmp_path / "hm.onnx"))
    with pytest.raises(InputError, match="no pixels"):
        backend.detect(Frame(0.0, 10, 10, image=None))


def test_person_boxes_from_the_ssdlite_detector(tmp_path):
    from perception.pose.build_models import PERSON_DETECTOR, built_model

    if built_model(PERSON_DETECTOR) is None:
        pytest.skip("the person detector is not built: python -m perception.pose.build_models")
    backend = OnnxPoseBackend(heatmap_model(tmp_path / "hm.onnx"), detector="ssdlite", color_correction=False)
    assert backend.detect(frame_of(np.full((240, 320, 3), 90, np.uint8))) == []
    photo = Path(__file__).resolve().parents[1] / "data" / ".cache" / "bus.jpg"
    if photo.exists():
        dets = backend.detect(frame_of(cv2.imread(str(photo))))
        assert len(dets) >= 2
        for det in dets:
            x0, y0, x1, y1 = det.box
            assert 0 <= x0 < x1 <= 810 and 0 <= y0 < y1 <= 1080 and det.score >= 0.5
            assert det.keypoints.shape == (17, 3)
    backend.close()
