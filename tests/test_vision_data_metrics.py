"""YOLO-layout loading (labels + metadata.csv / jsonl), augmentation and the IoU-0.5 metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.vision.augment import AugmentConfig, augment
from agent.vision.metrics import Report, frame_distance, match
from agent.vision.synthetic import write_dataset
from agent.vision.yolo_data import load_split, parse_label_file


def _write_csv_dataset(root) -> None:
    for split in ("train", "val"):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels" / split).mkdir(parents=True)
    import cv2

    img = np.zeros((240, 320, 3), np.uint8)
    rows = ["index,split,file,labelled,distance_m,visible_fraction,x0,y0,x1,y1"]
    for i, (split, label, dist, vis) in enumerate(
        [("train", "0 0.5 0.5 0.1 0.05\n", 7.5, 1.0), ("train", "", 30.0, 0.0), ("val", "", 45.0, 1.0)]
    ):
        cv2.imwrite(str(root / "images" / split / f"{i:06d}.jpg"), img)
        (root / "labels" / split / f"{i:06d}.txt").write_text(label)
        rows.append(f"{i},{split},images/{split}/{i:06d}.jpg,{int(bool(label))},{dist},{vis},,,,")
    (root / "metadata.csv").write_text("\n".join(rows) + "\n")


def test_loads_chase_dataset_metadata_csv(tmp_path) -> None:
    _write_csv_dataset(tmp_path)
    train = load_split(tmp_path, "train")
    assert len(train) == 2
    np.testing.assert_allclose(train[0].boxes_px, [[144, 114, 176, 126]])
    assert train[0].distances_m.tolist() == [7.5]
    assert not train[0].ambiguous and not train[1].ambiguous  # a labelled frame, a clean negative
    (val,) = load_split(tmp_path, "val")
    assert val.ambiguous  # in view (45 m, too small) yet unlabelled


def test_loads_jsonl_metadata_of_the_synthetic_writer(tmp_path) -> None:
    write_dataset(tmp_path, 20, seed=3)
    val = load_split(tmp_path, "val")
    assert len(val) == 4
    with_box = [s for s in val if len(s.boxes_px)]
    assert with_box and all(np.isfinite(s.distances_m).all() for s in with_box)


def test_label_errors_name_the_line(tmp_path) -> None:
    p = tmp_path / "x.txt"
    p.write_text("0 0.5 0.5 0.1\n")
    with pytest.raises(ValueError, match="x.txt:1"):
        parse_label_file(p, 320, 240)
    assert parse_label_file(tmp_path / "missing.txt", 320, 240).shape == (0, 4)


def test_augment_keeps_boxes_on_the_target() -> None:
    rng = np.random.default_rng(0)
    img = np.full((240, 320, 3), 200, np.uint8)
    img[100:110, 150:170] = 0  # the "intruder"
    box = np.array([[150.0, 100.0, 170.0, 110.0]])
    cfg = AugmentConfig(jpeg_p=0.0, noise_std=0.0, blur_p=0.0, brightness=0.0, contrast=(1, 1), color_gain=0.0)
    for _ in range(30):
        out, b = augment(img, box, rng, cfg)
        assert out.shape == img.shape and out.dtype == np.uint8
        if len(b):
            x0, y0, x1, y1 = np.round(b[0]).astype(int)
            patch = out[y0:y1, x0:x1]
            assert patch.size and patch.mean() < 60, b  # the box still covers the dark pixels


def test_match_and_report() -> None:
    gt = np.array([[10, 10, 20, 20]], float)
    c = match(np.array([[10, 10, 20, 20], [11, 10, 21, 20], [100, 100, 110, 110]]), np.array([0.9, 0.8, 0.7]), gt)
    assert (c.tp, c.fp, c.fn) == (1, 2, 0)
    assert c.mean_iou == pytest.approx(1.0)
    c = match(np.array([[15, 15, 25, 25]]), np.array([0.9]), gt)  # IoU 1/7: a miss and a false alarm
    assert (c.tp, c.fp, c.fn) == (0, 1, 1)
    rep = Report()
    rep.add_frame(match(np.array([[10, 10, 20, 20]]), np.array([0.9]), gt, gt_distances=np.array([7.0])), 7.0)
    rep.add_frame(match(np.zeros((0, 4)), np.zeros(0), gt), 25.0)
    rep.add_frame(match(np.array([[0, 0, 5, 5]]), np.array([0.5]), np.zeros((0, 4))), None)
    d = rep.to_dict()
    assert d["recall"] == 1.0 and d["precision"] == 1.0 and d["frames"] == 1
    assert d["by_distance"]["5-10"]["recall"] == 1.0
    assert d["by_distance"]["20-30"]["recall"] == 0.0
    assert d["negatives"] == {"frames": 1, "false_alarms": 1}
    assert d["smallest_found_px"] == 10.0
    assert frame_distance(np.array([]), 0) is None
    assert math.isnan(frame_distance(np.array([math.nan]), 1))
