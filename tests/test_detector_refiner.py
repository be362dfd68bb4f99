"""The second stage (``agent.vision.refiner``): crop geometry, labels, and a real training run whose
run folder ``CnnDetector`` loads with the refiner in its path."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agent.vision.cnn_detector import CnnDetector, describe
from agent.vision.refiner import PATCH, BoxRefiner, CropConfig, box_to_crop, crop_patch, crop_to_box, patches_blob
from agent.vision.refiner_train import RefineConfig, export_pair, label_crop, train_refiner
from agent.vision.synthetic import write_dataset


def test_a_crop_is_centred_on_its_point_at_every_scale() -> None:
    img = np.zeros((240, 320, 3), np.uint8)
    img[100:110, 200:210] = 255  # a 10 px square centred on (205, 105)
    for side in (24.0, 32.0, 64.0, 128.0):
        patch = crop_patch(img, 205.0, 105.0, side)
        assert patch.shape == (PATCH, PATCH, 3) and patch.dtype == np.uint8
        ys, xs = np.nonzero(patch[..., 0] > 127)
        # symmetric about the crop's centre, and as wide as the square scaled by PATCH / side
        assert xs.min() + xs.max() == PATCH - 1 and ys.min() + ys.max() == PATCH - 1
        assert abs((xs.max() - xs.min() + 1) - 10 * PATCH / side) <= 1.5


def test_a_crop_past_the_image_edge_replicates_the_border() -> None:
    img = np.full((240, 320, 3), 80, np.uint8)
    img[:, :4] = 200
    patch = crop_patch(img, 1.0, 120.0, 64.0)  # half the square lies left of the image
    assert patch.shape == (PATCH, PATCH, 3)
    assert patch[:, :8].min() >= 190  # the replicated left column, not black


def test_box_to_crop_and_back_is_the_identity() -> None:
    box = np.array([101.5, 52.0, 108.0, 57.5])
    for cx, cy, side in ((105.0, 55.0, 24.0), (100.0, 60.0, 40.0)):
        assert np.allclose(crop_to_box(box_to_crop(box, cx, cy, side), cx, cy, side), box, atol=1e-4)


def test_a_crop_is_labelled_by_the_truth_in_its_middle_half() -> None:
    truth = np.array([[100.0, 100.0, 106.0, 104.0]])  # centre (103, 102), 6 px
    assert label_crop(103.0, 102.0, 24.0, truth) is not None
    assert label_crop(103.0 + 5.0, 102.0, 24.0, truth) is not None  # 5 px off: within side / 4
    assert label_crop(103.0 + 7.0, 102.0, 24.0, truth) is None  # 7 px off: outside the middle half
    assert label_crop(103.0, 102.0, 128.0, truth) is None  # 6 px in a 128 px crop: too small for it
    assert label_crop(103.0, 102.0, 24.0, np.zeros((0, 4))) is None


def test_crop_side_follows_the_box_within_its_limits() -> None:
    crop = CropConfig()
    assert crop.side(np.array([0, 0, 3, 2])) == crop.min_side
    assert crop.side(np.array([0, 0, 10, 8])) == pytest.approx(4 * 10)
    assert crop.side(np.array([0, 0, 60, 20])) == crop.max_side


@pytest.fixture(scope="module")
def refined_run(tmp_path_factory):
    """A real first stage trained on the synthetic set, then a real refiner on its candidates."""
    from agent.vision.train import TrainConfig, train

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("refine")
    data = write_dataset(root / "synth", 48, seed=7)
    train(TrainConfig(data=data, out=root / "stage1", epochs=1, batch=8, seed=1, crop=(96, 64), full_frame_p=0.2))
    summary = train_refiner(RefineConfig(data=(data,), out=root / "pair", weights=root / "stage1", epochs=1,
                                         batch=32, threads=1, seed=2))
    torch.set_num_threads(before)
    return root, data, summary


@pytest.mark.slow
def test_refine_writes_a_pair_that_loads_and_runs(refined_run, tmp_path) -> None:
    root, _, summary = refined_run
    pair = root / "pair"
    side = json.loads((pair / "detector.json").read_text())
    assert side["refiner"] == "refiner.onnx"
    info = json.loads((pair / "refiner.json").read_text())
    assert info["score_threshold"] == summary["threshold"] and summary["crops"] > 0
    det = CnnDetector(pair)
    assert det.refiner is not None and det.refiner_threshold == info["score_threshold"]
    assert info["large_box_threshold"] == RefineConfig.large_box_threshold == det.large_box_threshold
    assert CnnDetector(pair, refiner=False).refiner is None
    assert describe(pair) == {"detector": str(pair / "detector.onnx"), "refiner": str(pair / "refiner.onnx")}
    rgb = np.zeros((240, 320, 3), np.uint8)
    for d in det.detect(rgb) + det.detect(rgb, score_threshold=0.01, max_detections=3):
        assert 0.0 <= d.score <= 1.0 and len(d.box_px) == 4
    # the box filter's one-pass split: its strong boxes are what detect() returns, the weak ones are
    # below every own threshold and above the weak one
    from agent.vision.evaluate import load_samples

    for sample in load_samples(refined_run[1], "val")[:12]:
        img = sample.load_rgb()
        strong, weak = det.detect_split(img, 0.05, 4)
        assert [d.box_px for d in strong] == [d.box_px for d in det.detect(img)]
        assert len(weak) <= 4 and all(d.score >= 0.05 for d in weak)
    export_pair(pair, tmp_path / "weights")
    assert CnnDetector(tmp_path / "weights").refiner is not None


@pytest.mark.slow
def test_refiner_onnx_matches_its_torch_weights(refined_run) -> None:
    from agent.vision.refiner import build_net

    root, _, _ = refined_run
    checkpoint = torch.load(root / "pair" / "refiner.pt", weights_only=True)
    net = build_net(checkpoint["patch"], checkpoint.get("width", 1.0))
    net.load_state_dict(checkpoint["state_dict"])
    net.eval()
    rng = np.random.default_rng(0)
    crops = [rng.integers(0, 256, (PATCH, PATCH, 3), dtype=np.uint8) for _ in range(4)]
    blob = patches_blob(crops)
    with torch.inference_mode():
        ref = net(torch.from_numpy(blob)).numpy()
    refiner = BoxRefiner(root / "pair" / "refiner.onnx")
    out = refiner._forward(blob)
    assert np.abs(out - ref).max() < 1e-4


def test_the_width_multiplier_scales_every_layer_and_keeps_the_output() -> None:
    from agent.vision.refiner import build_net

    base, wide = build_net(PATCH), build_net(PATCH, 1.5)
    convs = [m.out_channels for m in base if isinstance(m, torch.nn.Conv2d)]
    assert convs == [24, 32, 48, 48, 64]  # the shipped r4's layout at width 1
    assert [m.out_channels for m in wide if isinstance(m, torch.nn.Conv2d)] == [36, 48, 72, 72, 96]
    x = torch.zeros(2, 3, PATCH, PATCH)
    assert base.eval()(x).shape == wide.eval()(x).shape == (2, 5)


def test_a_missing_refiner_file_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="refiner weights not found"):
        BoxRefiner(tmp_path / "refiner.onnx")


def test_a_detector_json_naming_a_missing_refiner_is_a_clear_error(tmp_path) -> None:
    import shutil

    from agent.vision.cnn_detector import DEFAULT_WEIGHTS

    shutil.copy(DEFAULT_WEIGHTS, tmp_path / "detector.onnx")
    info = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    (tmp_path / "detector.json").write_text(json.dumps({**info, "refiner": "gone.onnx"}))
    with pytest.raises(FileNotFoundError, match="gone.onnx"):
        CnnDetector(tmp_path)
    assert CnnDetector(tmp_path, refiner=False).refiner is None  # the first stage alone still loads


def test_letterbox_to_input_inverts_to_image() -> None:
    from agent.vision.boxes import letterbox

    _, lb = letterbox(np.zeros((250, 330, 3), np.uint8), 320, 240)
    boxes = np.array([[10.0, 20.0, 30.0, 45.0], [300.0, 200.0, 329.0, 249.0]])
    assert np.allclose(lb.to_image(lb.to_input(boxes)), boxes)
    assert lb.to_input(np.zeros((0, 4))).shape == (0, 4)


@pytest.mark.parametrize("size", [(640, 480), (330, 250)])
def test_crops_are_mined_at_the_frame_size_and_cut_on_the_truth(size, tmp_path) -> None:
    """A 640x480 set is mined by the first stage at 640x480 (as the chase runs it); a size the
    network cannot take is letterboxed and the truth mapped with it: either way the crop around a
    true box shows that box (a bright square on black: the crop's middle is bright, its corners dark)."""
    import cv2

    from agent.vision.cnn_detector import DEFAULT_WEIGHTS
    from agent.vision.refiner_train import AtFrameSize, mine_crops
    from agent.vision.yolo_data import Sample

    w, h = size
    img = np.zeros((h, w, 3), np.uint8)
    truth = np.array([[200.0, 150.0, 216.0, 162.0]])
    img[150:162, 200:216] = 255
    cv2.imwrite(str(tmp_path / "f.png"), img)
    sample = Sample(tmp_path / "f.png", truth, np.array([8.0]), w, h)
    built = []
    stage1 = AtFrameSize(lambda s: built.append(s) or CnnDetector(DEFAULT_WEIGHTS, refiner=False, input_size=s))
    cfg = RefineConfig(data=(), augmented_copies=0, jitter_per_box=1, jitter_center=0.0, jitter_scale=(1.0, 1.0),
                       mine_threshold=0.99)
    crops = mine_crops(stage1, [sample], cfg)
    assert built == [size if size[0] % 16 == 0 and size[1] % 16 == 0 else None]
    jittered = [c for c, kind in zip(crops.crops, crops.kinds) if kind == 1]
    assert len(jittered) == 1 and crops.labels[crops.kinds.index(1)] == 1.0
    patch = jittered[0].astype(float).mean(axis=2)
    mid = PATCH // 2
    assert patch[mid - 1 : mid + 1, mid - 1 : mid + 1].mean() > 200
    assert max(patch[0, 0], patch[0, -1], patch[-1, 0], patch[-1, -1]) < 30
