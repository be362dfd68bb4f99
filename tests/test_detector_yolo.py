"""YoloOnnxDetector decodes standard YOLOv5 / YOLOv8 ONNX layouts (models built and exported here)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from agent.vision.yolo_onnx import YoloOnnxDetector, decode_yolo, detect_layout

NET = 320  # network input (square, like Ultralytics exports)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    # two OpenMP threads on the busy 2-core machines ran ~100x slower than one (spin-waits)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


class ConstantHead(torch.nn.Module):
    """Outputs a fixed tensor whatever the image (the input still feeds the graph so OpenCV keeps it)."""

    def __init__(self, out: np.ndarray):
        super().__init__()
        self.register_buffer("out", torch.from_numpy(out.astype(np.float32)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out + 0.0 * x.mean()


def _export(module: torch.nn.Module, path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, (torch.zeros(1, 3, NET, NET),), str(path), dynamo=False, opset_version=13,
                          input_names=["images"], output_names=["output0"])


# boxes in network pixels (cx, cy, w, h), the score each should end with, and its class (nc = 2)
KNOWN = [
    ((100.0, 120.0, 20.0, 10.0), 0.9, 0),
    ((250.0, 200.0, 8.0, 6.0), 0.6, 1),
]


def _v5_tensor(n_rows: int = 300) -> np.ndarray:
    rows = np.zeros((n_rows, 7), np.float32)
    rows[:, :4] = [10, 10, 4, 4]
    rows[:, 4] = 0.01  # background rows: objectness too low
    for k, (box, score, cls) in enumerate(KNOWN):
        rows[k, :4] = box
        rows[k, 4] = 1.0
        rows[k, 5 + cls] = score
        # a near-duplicate of each box with a lower score: NMS must drop it
        rows[10 + k, :4] = (box[0] + 0.5, box[1], box[2], box[3])
        rows[10 + k, 4] = 0.9
        rows[10 + k, 5 + cls] = score * 0.9
    rows[20] = [60, 60, 10, 10, 0.3, 0.5, 0.0]  # objectness x class = 0.15 < 0.25: dropped
    return rows[None]


def _v8_tensor(n_cols: int = 400) -> np.ndarray:
    v5 = _v5_tensor(n_cols)[0]
    cls = v5[:, 5:] * v5[:, 4:5]  # v8 has no objectness: fold it into the class scores
    return np.concatenate([v5[:, :4], cls], axis=1).T[None]


def _expected_image_boxes(image_w: int, image_h: int) -> list[tuple[float, ...]]:
    scale = min(NET / image_w, NET / image_h)
    pad_x, pad_y = (NET - round(image_w * scale)) // 2, (NET - round(image_h * scale)) // 2
    out = []
    for (cx, cy, w, h), _, _ in KNOWN:
        out.append(((cx - w / 2 - pad_x) / scale, (cy - h / 2 - pad_y) / scale,
                    (cx + w / 2 - pad_x) / scale, (cy + h / 2 - pad_y) / scale))
    return out


def test_layout_detection() -> None:
    assert detect_layout((1, 25200, 85)) == "v5"
    assert detect_layout((1, 84, 8400)) == "v8"
    with pytest.raises(ValueError, match="3-D"):
        detect_layout((25200, 85, 1, 1))


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv"])
@pytest.mark.parametrize("layout,tensor", [("v5", _v5_tensor()), ("v8", _v8_tensor())])
def test_exported_yolo_model_decodes_to_known_boxes(tmp_path, layout, tensor, backend) -> None:
    path = tmp_path / f"yolo_{layout}.onnx"
    _export(ConstantHead(tensor), path)
    det = YoloOnnxDetector(path, backend=backend)  # layout and input size read from the file
    assert det.backend == backend
    assert det.input_size == (NET, NET)
    image = np.zeros((480, 640, 3), np.uint8)  # letterboxed: scale 0.5, 40 px bars top and bottom
    dets = det.detect(image)
    assert det.layout == layout
    assert len(dets) == len(KNOWN)
    expected = _expected_image_boxes(640, 480)
    for d, box, (_, score, cls), got_cls in zip(dets, expected, KNOWN, det.last_class_ids):
        np.testing.assert_allclose(d.box_px, box, atol=1e-3)
        assert d.score == pytest.approx(score, abs=1e-5)
        assert got_cls == cls
    # one call may ask for weaker or fewer boxes (the box filter's weak association) without
    # changing the detector's own settings
    assert [round(d.score, 2) for d in det.detect(image, score_threshold=0.1)] == [0.9, 0.6, 0.15]
    assert len(det.detect(image, max_detections=1)) == 1 and len(det.detect(image)) == len(KNOWN)


def test_decode_yolo_class_filter_and_threshold() -> None:
    boxes, scores, cls = decode_yolo(_v5_tensor(), "v5", score_threshold=0.25, class_ids=(1,))
    assert set(cls.tolist()) == {1}
    assert scores.max() == pytest.approx(0.6)
    boxes, scores, cls = decode_yolo(_v5_tensor(), "v5", score_threshold=0.95)
    assert len(boxes) == 0


def test_yolo_detector_rejects_bad_images(tmp_path) -> None:
    path = tmp_path / "y.onnx"
    _export(ConstantHead(_v5_tensor()), path)
    det = YoloOnnxDetector(path)
    with pytest.raises(ValueError, match="empty"):
        det.detect(np.zeros((0, 0, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        det.detect(np.zeros((240, 320, 3), np.float32))
    with pytest.raises(ValueError, match="backend"):
        YoloOnnxDetector(path, backend="tensorrt")


def test_missing_model_file(tmp_path) -> None:
    with pytest.raises(FileNotFoundError):
        YoloOnnxDetector(tmp_path / "nope.onnx")
