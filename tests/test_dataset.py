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


def test_labels_are_the_drawn_pixels_inside_the_projected_box(dataset: Path) -> None:
    """A label is the bounding box of the intruder's pixels the image shows (segmentation mask minus what
    is hidden, warped with the image), and lies inside the projected-mesh box; unlabelled views draw
    too little or hide too much."""
    from flightsim.dataset import MAX_OCCLUDED, MIN_BOX_PX, pixel_box, warp_mask
    from flightsim.render.augment import AugmentConfig, affine, apply_points, canvas_size
    from flightsim.render.camera import CameraConfig, camera_pose
    from flightsim.render.renderer import ChaseRenderer, occluded_share
    from flightsim.render.scene import SceneConfig
    from flightsim.render.truth import box_from_points
    from flightsim.state import Pose

    out_cam = CameraConfig(width=W, height=H)
    aug = AugmentConfig(probability=0.5)
    canvas = out_cam.scaled_canvas(*canvas_size(W, H, aug))
    renderer = ChaseRenderer(SceneConfig(seed=0, n_trees=300), canvas)
    labelled = 0
    for r in _rows(dataset):
        renderer.set_scene(int(r["scene_seed"]))  # the occluders are the scene's
        pose = lambda who: Pose(tuple(float(r[f"{who}_{k}"]) for k in "ned"),  # noqa: E731
                                tuple(float(r[f"{who}_{k}"]) for k in ("roll", "pitch", "yaw")))
        chaser, intruder = pose("chaser"), pose("intruder")
        label = (dataset / "labels" / r["split"] / (Path(r["file"]).stem + ".txt")).read_text().split()
        angle, scale = float(r["aug_angle_deg"]), float(r["aug_scale"])
        plain = angle == 0.0 and scale == 1.0
        M = affine((canvas.width, canvas.height), (W, H), angle, scale)
        cam = camera_pose(canvas, chaser)
        mesh = box_from_points(apply_points(M, renderer.projector.silhouette_points(canvas, cam, intruder)), W, H, 0.0)
        if plain:
            assert float(r["distance_m"]) == pytest.approx(renderer.projector.truth(out_cam, chaser, intruder).distance_m, abs=1e-3)
        if not mesh.in_view:
            assert not label and r["labelled"] == "0"
            continue
        drawn, visible = renderer.intruder_pixels(chaser, intruder, float(r["time_s"]))
        shown = warp_mask(visible, M, (W, H), identity_crop=plain)
        box = pixel_box(shown)
        # the metadata rounds the poses (0.1 mm, 1e-5 rad): re-rendered edges may move a pixel
        assert int(r["visible_px"]) == pytest.approx(int(shown.sum()), abs=max(2, 0.05 * int(shown.sum())))
        if not label:
            assert r["labelled"] == "0"
            assert (box is None or min(box[2] - box[0], box[3] - box[1]) < MIN_BOX_PX
                    or occluded_share(drawn, visible) > MAX_OCCLUDED)
            continue
        _, cx, cy, w, h = (float(v) for v in label)
        x0, y0, x1, y1 = (cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H
        assert [x0, y0, x1, y1] == pytest.approx(box, abs=1.0)
        assert all(abs(v - round(v)) < 1e-3 for v in (x0, y0, x1, y1))  # whole pixels: a pixel box
        assert w * W >= MIN_BOX_PX and h * H >= MIN_BOX_PX
        # Drawn pixels never lie outside the projected mesh (give a pixel for rasterisation/warping).
        mx0, my0, mx1, my1 = mesh.box_px
        assert box[0] >= mx0 - 1 and box[1] >= my0 - 1 and box[2] <= mx1 + 1 and box[3] <= my1 + 1
        labelled += 1
    assert labelled >= 8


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


def _elevation_deg(row: dict) -> float:
    """Elevation of the intruder seen from the chaser (degrees, positive up), from the metadata."""
    return float(np.degrees(np.arcsin(np.clip((float(row["chaser_d"]) - float(row["intruder_d"]))
                                              / float(row["distance_m"]), -1, 1))))


def test_level_views_put_the_intruder_near_the_chasers_height(dataset: Path, tmp_path: Path) -> None:
    # The uniform sampling leaves most intruders well above or below the horizon; --level-fraction 1
    # puts every labelled one within 10 degrees of level (the camera sits 8 cm off the body origin).
    out = tmp_path / "level"
    generate(_cfg(out, level_fraction=1.0, empty_fraction=0.0, augment_probability=0.0), progress=False)
    level = [abs(_elevation_deg(r)) for r in _rows(out) if r["labelled"] == "1"]
    uniform = [abs(_elevation_deg(r)) for r in _rows(dataset) if r["labelled"] == "1"]
    assert len(level) >= 10 and max(level) < 11.0
    assert max(uniform) > 15.0


def test_agl_range_puts_the_chaser_at_that_height_above_the_ground(tmp_path: Path) -> None:
    # --agl 6-17: the chaser at the treetops, where a chase over the paper's mission flies
    from flightsim.render.scene import SceneConfig, scene_terrain

    out = tmp_path / "agl"
    generate(_cfg(out, agl_m=(6.0, 17.0), empty_fraction=0.0, augment_probability=0.0), progress=False)
    rows = _rows(out)
    agl = [scene_terrain(SceneConfig(seed=int(r["scene_seed"]))).height_down(float(r["chaser_n"]), float(r["chaser_e"]))
           - float(r["chaser_d"]) for r in rows]
    assert len(agl) >= 10 and 6.0 - 1e-6 <= min(agl) and max(agl) <= 17.0 + 1e-6, (min(agl), max(agl))


def test_ray_elevation_of_the_image_centre_is_the_camera_pitch() -> None:
    from flightsim.render.camera import CameraConfig
    from flightsim.render.views import ray_elevation
    from flightsim.state import Pose

    cam = CameraConfig(width=W, height=H)
    for pitch in (-0.3, 0.0, 0.2):
        chaser = Pose((0.0, 0.0, -10.0), (0.0, pitch, 1.0))
        centre = ray_elevation(cam, chaser, cam.cx, cam.cy)
        assert centre == pytest.approx(pitch + np.radians(cam.mount_pitch_deg), abs=1e-6)
        assert ray_elevation(cam, chaser, cam.cx, 0.0) > centre > ray_elevation(cam, chaser, cam.cx, H)


@pytest.mark.parametrize("kw", [dict(images=0), dict(width=0), dict(height=8), dict(val_fraction=1.0),
                                dict(image_format="bmp"), dict(workers=0), dict(level_fraction=1.5),
                                dict(agl_m=(10.0, 5.0)), dict(agl_m=(0.0, 5.0))])
def test_bad_settings_are_rejected(kw: dict) -> None:
    with pytest.raises(ValueError):
        DatasetConfig(**{**dict(out="x", images=10), **kw})


@pytest.mark.slow
def test_same_bytes_with_two_spawned_workers(dataset: Path, tmp_path: Path) -> None:
    generate(_cfg(tmp_path / "w2", workers=2), progress=False)
    assert _files(dataset) == _files(tmp_path / "w2")
