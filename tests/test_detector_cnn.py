"""The tiny CenterNet: targets and decoding agree, torch and ONNX agree, bad images get clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agent.vision import centernet_decode, targets
from agent.vision.cnn_detector import CnnDetector, parse_input_size
from agent.vision.export import onnx_torch_max_diff, save_detector
from agent.vision.model import STRIDE, TinyCenterNet, fuse_for_inference
from agent.vision.types import Detection, Detector


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    # two OpenMP threads on the busy 2-core machines ran ~100x slower than one (spin-waits)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _randomised_model(seed: int = 0) -> TinyCenterNet:
    """Random weights and BatchNorm statistics, so the fused/exported graphs have something to get wrong."""
    torch.manual_seed(seed)
    model = TinyCenterNet()
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    return model.eval()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("det")
    model = _randomised_model()
    path = save_detector(model, out, width=320, height=240, score_threshold=0.3)
    return model, path


def test_torch_and_onnx_outputs_agree(exported) -> None:
    model, path = exported
    assert onnx_torch_max_diff(model, path, 320, 240, seed=3) < 1e-4
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["width"] == 320 and info["stride"] == STRIDE


def test_fused_model_matches(exported) -> None:
    model, _ = exported
    x = torch.rand(2, 3, 240, 320)
    with torch.inference_mode():
        np.testing.assert_allclose(fuse_for_inference(model)(x).numpy(), model(x).numpy(), atol=1e-4)


@pytest.mark.parametrize("backend", ["opencv", "onnxruntime"])
def test_onnx_backends_and_torch_agree(exported, backend) -> None:
    _, path = exported
    image = np.random.default_rng(1).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    onnx_det = CnnDetector(path, backend=backend, score_threshold=0.0)
    th_det = CnnDetector(path, backend="torch", score_threshold=0.0)
    assert isinstance(onnx_det, Detector) and onnx_det.backend == backend
    np.testing.assert_allclose(onnx_det.raw(image), th_det.raw(image), atol=1e-4)
    a, b = onnx_det.detect(image), th_det.detect(image)
    assert len(a) == len(b)
    for da, db in zip(a, b):
        np.testing.assert_allclose(da.box_px, db.box_px, atol=1e-2)


def test_auto_backend_is_onnxruntime_when_installed(exported) -> None:
    pytest.importorskip("onnxruntime")
    _, path = exported
    assert CnnDetector(path).backend == "onnxruntime"
    with pytest.raises(ValueError, match="threads"):
        CnnDetector(path, backend="onnxruntime", threads=0)


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.zeros((0, 320, 3), np.uint8), "empty"),
        (np.zeros((240, 320), np.uint8), "HxWx3"),
        (np.zeros((240, 320, 4), np.uint8), "HxWx3"),
        (np.zeros((240, 320, 3), np.float32), "uint8"),
        ([[1, 2, 3]], "numpy array"),
    ],
)
def test_bad_images_get_clear_errors(exported, bad, match) -> None:
    _, path = exported
    with pytest.raises(ValueError, match=match):
        CnnDetector(path).detect(bad)


def test_other_image_sizes_are_letterboxed(exported) -> None:
    _, path = exported
    det = CnnDetector(path, score_threshold=0.0, max_detections=3)
    out = det.detect(np.zeros((480, 640, 3), np.uint8))
    for d in out:
        assert 0 <= d.box_px[0] <= d.box_px[2] <= 640 and 0 <= d.box_px[1] <= d.box_px[3] <= 480


def test_unknown_backend_and_missing_weights(exported, tmp_path) -> None:
    _, path = exported
    with pytest.raises(ValueError, match="backend"):
        CnnDetector(path, backend="tensorrt")
    with pytest.raises(FileNotFoundError):
        CnnDetector(tmp_path / "none.onnx")


def test_input_size_runs_the_net_at_that_size(exported) -> None:
    _, path = exported
    image = np.random.default_rng(3).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    native = CnnDetector(path, input_size=(640, 480), score_threshold=0.0, max_detections=5)
    assert (native.info.width, native.info.height) == (640, 480)
    assert native.raw(image).shape == (5, 480 // STRIDE, 640 // STRIDE)  # no letterbox down to 320x240
    torch_out = CnnDetector(path, backend="torch", input_size=(640, 480)).raw(image)
    np.testing.assert_allclose(native.raw(image), torch_out, atol=2e-4)
    for backend in ("opencv", "onnxruntime"):  # one ONNX file, any input size, on every backend
        other = CnnDetector(path, backend=backend, input_size=(640, 480)).raw(image)
        np.testing.assert_allclose(other, torch_out, atol=2e-4)
    assert CnnDetector(path).raw(image).shape == (5, 240 // STRIDE, 320 // STRIDE)
    for d in native.detect(image):
        assert 0 <= d.box_px[0] <= d.box_px[2] <= 640 and 0 <= d.box_px[1] <= d.box_px[3] <= 480


@pytest.mark.parametrize("size", [(330, 240), (320, 250), (8, 8), (0, 240)])
def test_input_sizes_off_the_stride_are_refused(exported, size) -> None:
    _, path = exported
    with pytest.raises(ValueError, match="multiple of 16"):
        CnnDetector(path, input_size=size)


@pytest.mark.parametrize("shape", [(240, 320, 3), (480, 640, 3), (7, 5, 3)])
def test_image_blob_equals_opencvs_blob(shape) -> None:
    """The networks' input: the same values, layout and dtype as cv2.dnn.blobFromImage(rgb, 1/255)."""
    import cv2

    from agent.vision.boxes import image_blob

    rgb = np.random.default_rng(1).integers(0, 256, shape, dtype=np.uint8)
    ours = image_blob(rgb)
    ref = cv2.dnn.blobFromImage(rgb, 1.0 / 255.0, swapRB=False, crop=False)
    assert ours.dtype == np.float32 and ours.shape == ref.shape == (1, 3, shape[0], shape[1])
    assert ours.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(ours, ref)


def test_parse_input_size() -> None:
    assert parse_input_size("640x480") == (640, 480)
    assert parse_input_size("480X352") == (480, 352)
    assert parse_input_size(None) is None and parse_input_size("") is None
    for bad in ("640", "640x", "axb", "640x480x3"):
        with pytest.raises(ValueError, match="WxH"):
            parse_input_size(bad)
    with pytest.raises(ValueError, match="multiple of 16"):
        parse_input_size("650x480")


def _perfect_map(boxes: np.ndarray, h: int = 60, w: int = 80) -> np.ndarray:
    """The output map a perfect network would give for these boxes, built from the training targets."""
    heat, box_t, wgt = targets.encode(boxes, h, w, STRIDE)
    out = np.zeros((5, h, w), np.float32)
    out[0] = np.where(heat[0] >= 1.0, 8.0, np.where(heat[0] > 0, -3.0, -9.0))
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    x0, y0, x1, y1 = box_t
    valid = wgt[0] > 0
    out[1] = np.where(valid, (x0 + x1) / 2 / STRIDE - jj, 0.5)
    out[2] = np.where(valid, (y0 + y1) / 2 / STRIDE - ii, 0.5)
    out[3] = np.where(valid, np.log(np.maximum(x1 - x0, 1e-3) / STRIDE), 0)
    out[4] = np.where(valid, np.log(np.maximum(y1 - y0, 1e-3) / STRIDE), 0)
    return out


def test_targets_round_trip_through_the_decoder() -> None:
    boxes = np.array([[10.3, 20.7, 15.1, 24.9], [200.0, 100.0, 290.0, 170.0]])  # a 5 px and a 90 px intruder
    got, scores = centernet_decode.decode(_perfect_map(boxes), STRIDE, score_threshold=0.5)
    assert len(got) == 2
    order = np.argsort(got[:, 0])
    np.testing.assert_allclose(got[order], boxes, atol=1e-3)
    assert (scores > 0.99).all()


def test_decode_keeps_only_local_peaks() -> None:
    out = np.zeros((5, 60, 80), np.float32)
    out[0] = -10
    out[0, 30, 40] = 3.0
    out[0, 30, 41] = 2.0  # a shoulder of the same peak: suppressed
    out[0, 31, 40] = 3.0  # a tie: only one of the two survives
    out[0, 5, 5] = 1.0  # a separate peak
    boxes, scores = centernet_decode.decode(out, STRIDE, score_threshold=0.5)
    assert len(boxes) == 2
    assert scores[0] == pytest.approx(1 / (1 + np.exp(-3.0)))


def test_loss_falls_on_one_batch() -> None:
    torch.manual_seed(0)
    model = TinyCenterNet()
    boxes = np.array([[30.0, 20.0, 36.0, 25.0]])
    heat, box_t, wgt = (torch.from_numpy(a[None]) for a in targets.encode(boxes, 16, 16, STRIDE))
    x = torch.rand(1, 3, 64, 64)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(30):
        out = model(x)
        loss = targets.focal_loss(out[:, :1], heat) + targets.giou_loss(targets.decode_boxes(out, STRIDE), box_t, wgt)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]


def test_detection_helpers() -> None:
    d = Detection((10.0, 20.0, 14.0, 30.0), 0.5)
    assert d.center == (12.0, 25.0) and d.size == (4.0, 10.0)
