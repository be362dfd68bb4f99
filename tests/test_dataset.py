"""``chase dataset``: layout, reproducibility, labels that agree with the ground truth."""

import csv
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from flightsim.dataset import DatasetConfig, generate, plan  # noqa: E402

pytest.importorskip("flightsim.render.renderer")

W, H = 160, 120


def _cfg(out: Path, **kw) -> DatasetConfig:
    base = dict(out=str(out), images=16, seed=11, width=W, height=H, workers=1, n_trees=300, augment_probability=0.5)
    return DatasetConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "a"
    generate(_cfg(out), progress=False)
    return out


def _rows(out: Path) -> list[dict]:
    with open(out / "metadata.csv") as f:
        return list(csv.DictReader(f))


def _files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name not in ("data.yaml",)}


def test_layout_is_yolo(dataset: Path) -> None:
    data = yaml.safe_load((dataset / "data.yaml").read_text())
    assert data["train"] == "images/train" and data["val"] == "images/val"
    assert data["nc"] == 1 and data["names"] == {0: "drone"}
    assert Path(data["path"]) == dataset.resolve()
    rows = _rows(dataset)
    assert len(rows) == 16 and {r["split"] for r in rows} == {"train", "val"}
    for r in rows:
        image = dataset / r["file"]
        label = dataset / "labels" / r["split"] / (image.stem + ".txt")
        assert image.is_file() and label.is_file()
        lines = label.read_text().splitlines()
        assert len(lines) == int(r["labelled"])
        for line in lines:
            cls, *vals = line.split()
            assert cls == "0" and len(vals) == 4 and all(0.0 <= float(v) <= 1.0 for v in vals)


def test_reproducible_for_a_seed(dataset: Path, tmp_path: Path) -> None:
    generate(_cfg(tmp_path / "b"), progress=False)
    assert _files(dataset) == _files(tmp_path / "b")
    generate(_cfg(tmp_path / "c", seed=12), progress=False)
    assert _files(dataset) != _files(tmp_path / "c")


def test_labels_agree_with_the_ground_truth(dataset: Path) -> None:
    from flightsim.render.augment import AugmentConfig, affine, canvas_size, warp
    from flightsim.render.camera import CameraConfig
    from flightsim.render.renderer import ChaseRenderer
    from flightsim.render.scene import SceneConfig
    from flightsim.state import Pose

    out_cam = CameraConfig(width=W, height=H)
    aug = AugmentConfig(probability=0.5)
    canvas = out_cam.scaled_canvas(*canvas_size(W, H, aug))
    renderer = ChaseRenderer(SceneConfig(seed=0, n_trees=300), canvas)
    checked = 0
    for r in _rows(dataset):
        pose = lambda who: Pose(tuple(float(r[f"{who}_{k}"]) for k in "ned"),  # noqa: E731
                                tuple(float(r[f"{who}_{k}"]) for k in ("roll", "pitch", "yaw")))
        chaser, intruder = pose("chaser"), pose("intruder")
        label = (dataset / "labels" / r["split"] / (Path(r["file"]).stem + ".txt")).read_text().split()
        angle, scale = float(r["aug_angle_deg"]), float(r["aug_scale"])
        if angle == 0.0 and scale == 1.0:
            # Un-augmented: the label is the output camera's truth for the recorded poses.
            truth = renderer.projector.truth(out_cam, chaser, intruder)
            if not label:
                assert not truth.in_view or r["labelled"] == "0"
                continue
            cx, cy, w, h = truth.normalised(W, H)
            assert [float(v) for v in label[1:]] == pytest.approx([cx, cy, w, h], abs=2e-5)
            assert float(r["distance_m"]) == pytest.approx(truth.distance_m, abs=1e-3)
        elif label:
            # Augmented: the intruder's pixels, warped the same way, lie inside the label.
            mask = renderer.segmentation(chaser, intruder).astype(np.uint8) * 255
            warped = warp(mask, affine((canvas.width, canvas.height), (W, H), angle, scale), (W, H), identity_crop=False) > 127
            ys, xs = np.nonzero(warped)
            _, cx, cy, w, h = (float(v) for v in label)
            if len(xs):
                assert xs.min() + 0.5 >= (cx - w / 2) * W - 1.0 and xs.max() + 0.5 <= (cx + w / 2) * W + 1.0
                assert ys.min() + 0.5 >= (cy - h / 2) * H - 1.0 and ys.max() + 0.5 <= (cy + h / 2) * H + 1.0
        checked += 1
    assert checked >= 8


def test_distances_and_empties_are_spread(tmp_path: Path) -> None:
    # Sampling only (no rendering): the distance mixture and the empty share.
    from flightsim.render.views import ViewConfig, sample_distance

    rng = np.random.default_rng(0)
    d = np.array([sample_distance(rng, ViewConfig()) for _ in range(4000)])
    assert d.min() >= 1.0 and d.max() <= 45.0 and (d > 30).mean() > 0.05
    assert 0.5 < ((d >= 2) & (d <= 15)).mean() < 0.75


def test_plan_splits_by_scene() -> None:
    p = plan(DatasetConfig(out="x", images=20000, seed=3))
    assert sum(b.stop - b.start for b in p.batches) == 20000
    val = [b for b in p.batches if b.split == "val"]
    assert len(val) == round(0.1 * len(p.batches))
    assert len({b.scene_seed for b in p.batches}) == len(p.batches)
    assert plan(DatasetConfig(out="x", images=20000, seed=3)) == p


@pytest.mark.parametrize("kw", [dict(images=0), dict(width=0), dict(height=8), dict(val_fraction=1.0),
                                dict(image_format="bmp"), dict(workers=0)])
def test_bad_settings_are_rejected(kw: dict) -> None:
    with pytest.raises(ValueError):
        DatasetConfig(**{**dict(out="x", images=10), **kw})


@pytest.mark.slow
def test_same_bytes_with_two_spawned_workers(dataset: Path, tmp_path: Path) -> None:
    generate(_cfg(tmp_path / "w2", workers=2), progress=False)
    assert _files(dataset) == _files(tmp_path / "w2")
