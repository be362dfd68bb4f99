"""``chase dataset``: a YOLO-format labelled dataset of the chaser's view, rendered from seeds.

Layout (what Ultralytics / YOLOv5 train on)::

    OUT/images/{train,val}/NNNNNN.jpg   OUT/labels/{train,val}/NNNNNN.txt   OUT/data.yaml
    OUT/metadata.csv (per image: split, scene seed, true distance, visible/occluded fraction, box, poses)

One label line per image with the intruder in view: ``0 cx cy w h`` normalised to 0..1; an empty
file for an image without it. The label box is the bounding box of the intruder's pixels that the image
shows: its segmentation mask minus what terrain, trees or cars hide, cut to the frame, warped with the
image when augmented (pixel i spans [i, i+1)). Not the projected mesh: at range thin arms and rotor
rims fall between pixel centres and are never drawn, so a mesh box is wider than anything to see.
Unlabelled although in view (``labelled`` 0, ``visible_fraction`` > 0): fewer than ``MIN_BOX_PX``
drawn pixels across or down, or more than ``MAX_OCCLUDED`` of the drawn pixels hidden. Images come in batches that share a scene (terrain, forest, light);
the train/val split is by batch, so validation scenes are never seen in training.

Deterministic for a seed: image ``i`` depends only on (seed, i) and its batch's scene seed, never on
the worker that drew it, so any ``--workers`` gives the same bytes.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import multiprocessing as mp
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

CLASS_NAME = "drone"
MIN_BOX_PX = 2.0  # pixel boxes narrower or lower than this are unlabelled: nothing a detector could learn from
MAX_OCCLUDED = 0.6  # views where trees/terrain hide more of the intruder than this are redrawn
REDRAWS = 8

METADATA_FIELDS = [
    "index", "split", "file", "labelled", "scene_seed", "time_s", "distance_m", "visible_fraction",
    "occluded_fraction", "visible_px", "x0", "y0", "x1", "y1", "aug_angle_deg", "aug_scale",
    "chaser_n", "chaser_e", "chaser_d", "chaser_roll", "chaser_pitch", "chaser_yaw",
    "intruder_n", "intruder_e", "intruder_d", "intruder_roll", "intruder_pitch", "intruder_yaw",
]


@dataclass(frozen=True)
class DatasetConfig:
    out: str
    images: int
    seed: int = 0
    width: int = 320
    height: int = 240
    hfov_deg: float = 90.0
    val_fraction: float = 0.1
    images_per_scene: int = 50
    image_format: str = "jpg"
    jpeg_quality: int = 90
    empty_fraction: float = 0.1
    level_fraction: float = 0.0  # share of in-view images with the intruder near the chaser's height
    agl_m: tuple[float, float] = (1.5, 60.0)  # the chaser's height above the ground, log-uniform
    augment_probability: float = 0.5
    workers: int = 1
    n_trees: int = 1500

    def __post_init__(self) -> None:
        if self.images < 1:
            raise ValueError(f"--images must be at least 1, got {self.images}")
        if self.width < 16 or self.height < 16:
            raise ValueError(f"image size must be at least 16x16, got {self.width}x{self.height}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")
        if not 0.0 <= self.empty_fraction <= 1.0:
            raise ValueError(f"--empty-fraction must be in [0, 1], got {self.empty_fraction}")
        if not 0.0 <= self.level_fraction <= 1.0:
            raise ValueError(f"--level-fraction must be in [0, 1], got {self.level_fraction}")
        lo, hi = self.agl_m
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.5 <= lo < hi <= 500.0):
            raise ValueError(f"--agl must be LOW-HIGH metres with 0.5 <= LOW < HIGH <= 500, got {lo}-{hi}")
        if self.image_format not in ("jpg", "png"):
            raise ValueError(f"--format must be jpg or png, got {self.image_format}")
        if self.images_per_scene < 1 or self.workers < 1:
            raise ValueError("--images-per-scene and --workers must be at least 1")


@dataclass(frozen=True)
class Batch:
    """Images [start, stop) rendered in one scene."""

    number: int
    start: int
    stop: int
    scene_seed: int
    split: str


@dataclass
class Plan:
    batches: list[Batch] = field(default_factory=list)


def plan(cfg: DatasetConfig) -> Plan:
    """Cut the images into scene batches and choose the validation batches, all from the seed."""
    # Small datasets still get several scenes, so both splits exist.
    per_scene = max(1, min(cfg.images_per_scene, math.ceil(cfg.images / 20)))
    n_batches = math.ceil(cfg.images / per_scene)
    rng = np.random.default_rng([cfg.seed, 0xDA7A])
    scene_seeds = rng.integers(0, 2**31 - 1, n_batches)
    n_val = round(cfg.val_fraction * n_batches)
    if cfg.val_fraction > 0 and n_batches > 1:
        n_val = min(max(n_val, 1), n_batches - 1)
    val = set(rng.permutation(n_batches)[:n_val].tolist())
    return Plan([
        Batch(b, b * per_scene, min(cfg.images, (b + 1) * per_scene), int(scene_seeds[b]), "val" if b in val else "train")
        for b in range(n_batches)
    ])


# -- worker side ------------------------------------------------------------------------------------

_WORKER: dict = {}


def _worker_init(cfg_dict: dict) -> None:
    # Several rendering processes on few cores: one llvmpipe thread each (set before Mesa loads).
    os.environ.setdefault("LP_NUM_THREADS", "1")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    _WORKER["cfg"] = DatasetConfig(**cfg_dict)


def _renderer(cfg: DatasetConfig):  # noqa: ANN202 - lazily imported GL types
    key = (cfg.width, cfg.height, cfg.hfov_deg, cfg.augment_probability, cfg.n_trees)
    if _WORKER.get("key") != key:
        from flightsim.render.augment import AugmentConfig, canvas_size
        from flightsim.render.camera import CameraConfig
        from flightsim.render.renderer import ChaseRenderer
        from flightsim.render.scene import SceneConfig

        aug = AugmentConfig(probability=cfg.augment_probability)
        out_cam = CameraConfig(width=cfg.width, height=cfg.height, hfov_deg=cfg.hfov_deg)
        cw, ch = canvas_size(cfg.width, cfg.height, aug)
        canvas = out_cam.scaled_canvas(cw, ch)
        _WORKER["renderer"] = ChaseRenderer(SceneConfig(seed=0, n_trees=cfg.n_trees), canvas)
        _WORKER["aug"] = aug
        _WORKER["key"] = key
    return _WORKER["renderer"]


def _encode(rgb: np.ndarray, cfg: DatasetConfig) -> bytes:
    import cv2

    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if cfg.image_format == "jpg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality])
    else:
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise RuntimeError("image encoding failed")
    return buf.tobytes()


def render_example(renderer, aug, cfg: DatasetConfig, index: int) -> tuple[np.ndarray, dict]:  # noqa: ANN001
    """Image ``index`` of the current scene: (H, W, 3) uint8 and its metadata row (label included)."""
    from flightsim.render.augment import affine, apply_points, warp
    from flightsim.render.camera import camera_pose
    from flightsim.render.renderer import occluded_share
    from flightsim.render.truth import box_from_points
    from flightsim.render.views import (ViewConfig, intruder_at_pixel, intruder_attitude, ray_elevation, sample_chaser,
                                        sample_distance, sample_hidden_intruder, sample_target_pixel)
    from flightsim.state import Pose

    rng = np.random.default_rng([cfg.seed, index])
    views = ViewConfig(level_fraction=cfg.level_fraction, agl_m=tuple(cfg.agl_m))
    canvas = renderer.camera
    out = (cfg.width, cfg.height)
    empty = bool(rng.uniform() < cfg.empty_fraction)
    augmented = bool(rng.uniform() < aug.probability)
    angle = float(rng.uniform(-aug.max_angle_deg, aug.max_angle_deg)) if augmented else 0.0
    scale = float(rng.uniform(aug.min_scale, aug.max_scale)) if augmented else 1.0
    M = affine((canvas.width, canvas.height), out, angle, scale)  # canvas -> output pixels
    M_inv = np.linalg.inv(np.vstack([M, [0.0, 0.0, 1.0]]))[:2]
    time_s = float(rng.uniform(0.0, 600.0))
    # drawn only when asked for, so that --level-fraction 0 gives the same bytes as before it existed
    level = views.level_fraction > 0 and not empty and bool(rng.uniform() < views.level_fraction)
    for attempt in range(REDRAWS):
        chaser = sample_chaser(rng, renderer.scene, views)
        distance = sample_distance(rng, views)
        euler = intruder_attitude(rng)
        if empty:
            intruder = sample_hidden_intruder(rng, canvas, chaser, distance, euler)
        else:
            # Chosen in output pixels, then mapped back onto the canvas the camera renders; a level
            # view redraws the pixel until its ray is near horizontal (kept as is if the horizon is
            # not in the frame).
            for _ in range(views.level_tries if level else 1):
                u, v = apply_points(M_inv, np.array([sample_target_pixel(rng, out, views)]))[0]
                if not level or abs(math.degrees(ray_elevation(canvas, chaser, u, v))) <= views.level_max_deg:
                    break
            intruder = intruder_at_pixel(canvas, chaser, u, v, distance, euler)
        n, e, d = intruder.position_ned
        ground = float(renderer.scene.terrain_height(n, e))
        if d > ground - 0.5:  # under or on the ground: lift it clear
            intruder = Pose((n, e, ground - 0.5 - float(rng.uniform(0.0, 3.0))), intruder.euler)
        cam = camera_pose(canvas, chaser)
        uv = apply_points(M, renderer.projector.silhouette_points(canvas, cam, intruder))
        distance = float(np.linalg.norm(np.asarray(intruder.position_ned) - cam.position_ned))
        truth = box_from_points(uv, cfg.width, cfg.height, distance)
        if empty and truth.in_view:
            continue
        if truth.in_view:
            rgb_canvas, scene_z = renderer.render_depth(chaser, intruder, time_s, raw=True)
            drawn, visible = renderer.intruder_pixels(chaser, intruder, time_s, scene_z)
            occluded = occluded_share(drawn, visible)
        else:
            rgb_canvas, occluded = renderer.render(chaser, intruder, time_s).rgb, 0.0
            visible = None
        if occluded <= MAX_OCCLUDED or attempt == REDRAWS - 1:
            break
    rgb = warp(rgb_canvas, M, out, identity_crop=not augmented)
    shown = None if visible is None else warp_mask(visible, M, out, identity_crop=not augmented)
    box = label_box(shown)
    n_px = 0 if shown is None else int(shown.sum())
    labelled = bool(truth.in_view and box is not None and occluded <= MAX_OCCLUDED)
    row = {
        "index": index, "labelled": int(labelled), "time_s": round(time_s, 4), "distance_m": round(distance, 4),
        "visible_fraction": round(truth.visible_fraction, 4), "occluded_fraction": round(occluded, 4),
        "visible_px": n_px,
        "x0": "", "y0": "", "x1": "", "y1": "", "aug_angle_deg": round(angle, 3), "aug_scale": round(scale, 4),
    }
    if labelled:
        row.update(x0=round(box[0], 3), y0=round(box[1], 3), x1=round(box[2], 3), y1=round(box[3], 3))
    for who, pose in (("chaser", chaser), ("intruder", intruder)):
        for k, v in zip(("n", "e", "d"), pose.position_ned):
            row[f"{who}_{k}"] = round(float(v), 4)
        for k, v in zip(("roll", "pitch", "yaw"), pose.euler):
            row[f"{who}_{k}"] = round(float(v), 5)
    return rgb, row


def warp_mask(mask: np.ndarray, M: np.ndarray, out: tuple[int, int], *, identity_crop: bool) -> np.ndarray:
    """A canvas mask taken to the output image the same way the colour image is (bilinear, then > 50 %)."""
    from flightsim.render.augment import warp

    return warp(mask.astype(np.uint8) * 255, M, out, identity_crop=identity_crop) > 127


def pixel_box(mask: np.ndarray | None) -> tuple[float, float, float, float] | None:
    """Bounds (x0, y0, x1, y1) of a mask's set pixels in continuous coordinates; None if none set."""
    if mask is None:
        return None
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def label_box(mask: np.ndarray | None) -> tuple[float, float, float, float] | None:
    """The label a mask of the intruder's shown pixels gets: their box, or None when none are shown
    or the box is narrower or lower than ``MIN_BOX_PX`` (the rule benches and tests score by too)."""
    box = pixel_box(mask)
    if box is None or box[2] - box[0] < MIN_BOX_PX or box[3] - box[1] < MIN_BOX_PX:
        return None
    return box


def yolo_line(row: dict, cfg: DatasetConfig) -> str:
    if not row["labelled"]:
        return ""
    x0, y0, x1, y1 = (float(row[k]) for k in ("x0", "y0", "x1", "y1"))
    cx, cy = (x0 + x1) / 2 / cfg.width, (y0 + y1) / 2 / cfg.height
    w, h = (x1 - x0) / cfg.width, (y1 - y0) / cfg.height
    return f"0 {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}\n"


def run_batch(batch: Batch) -> list[dict]:
    """Render and write every image of one batch (in a worker or in-process)."""
    cfg: DatasetConfig = _WORKER["cfg"]
    renderer = _renderer(cfg)
    renderer.set_scene(batch.scene_seed)
    out = Path(cfg.out)
    rows = []
    for i in range(batch.start, batch.stop):
        rgb, row = render_example(renderer, _WORKER["aug"], cfg, i)
        name = f"{i:06d}.{cfg.image_format}"
        (out / "images" / batch.split / name).write_bytes(_encode(rgb, cfg))
        (out / "labels" / batch.split / f"{i:06d}.txt").write_text(yolo_line(row, cfg))
        row.update(split=batch.split, file=f"images/{batch.split}/{name}", scene_seed=batch.scene_seed)
        rows.append(row)
    return rows


# -- orchestration ----------------------------------------------------------------------------------


def generate(cfg: DatasetConfig, progress: bool = True) -> dict:
    """Write the whole dataset; returns a summary (counts, images/s)."""
    from tqdm import tqdm

    out = Path(cfg.out)
    for split in ("train", "val"):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    batches = plan(cfg).batches
    started = time.perf_counter()
    rows: list[dict] = []
    bar = tqdm(total=cfg.images, unit="img", desc="dataset", disable=not progress)
    cfg_dict = asdict(cfg)
    if cfg.workers == 1:
        _worker_init(cfg_dict)
        for batch in batches:
            rows.extend(run_batch(batch))
            bar.update(batch.stop - batch.start)
    else:
        # 'spawn': a forked child of a process holding a GL context hangs; each worker owns a renderer.
        ctx = mp.get_context("spawn")
        with ctx.Pool(cfg.workers, initializer=_worker_init, initargs=(cfg_dict,)) as pool:
            for batch_rows in pool.imap(run_batch, batches, chunksize=1):
                rows.extend(batch_rows)
                bar.update(len(batch_rows))
    bar.close()
    elapsed = time.perf_counter() - started
    with open(out / "metadata.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=METADATA_FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    write_data_yaml(out)
    counts = {s: sum(1 for r in rows if r["split"] == s) for s in ("train", "val")}
    labelled = sum(r["labelled"] for r in rows)
    summary = {
        "images": len(rows), "train": counts["train"], "val": counts["val"], "labelled": labelled,
        "empty": len(rows) - labelled, "scenes": len(batches), "seconds": round(elapsed, 2),
        "images_per_s": round(len(rows) / max(elapsed, 1e-9), 2), "config": cfg_dict,
    }
    # What the data depends on (not where it went, how fast or with how many workers): same seed, same file.
    recipe = {k: v for k, v in summary.items() if k not in ("seconds", "images_per_s")}
    recipe["config"] = {k: v for k, v in cfg_dict.items() if k not in ("out", "workers")}
    (out / "dataset.json").write_text(json.dumps(recipe, indent=2, sort_keys=True) + "\n")
    return summary


def write_data_yaml(out: Path) -> None:
    # Relative split folders under an absolute ``path``: both Ultralytics and YOLOv5 resolve it so.
    text = (
        f"# chase-sitl rendered dataset (flightsim.dataset)\n"
        f"path: {out.resolve()}\n"
        f"train: images/train\n"
        f"val: images/val\n"
        f"nc: 1\n"
        f"names:\n  0: {CLASS_NAME}\n"
    )
    (out / "data.yaml").write_text(text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output folder (created)")
    parser.add_argument("--images", type=int, default=1000, help="number of images (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="dataset seed: same seed, same bytes")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--hfov", type=float, default=90.0, help="horizontal field of view, degrees")
    parser.add_argument("--val-fraction", type=float, default=0.1, help="share of scenes held out for validation")
    parser.add_argument("--images-per-scene", type=int, default=50, help="images rendered in one scene before the next")
    parser.add_argument("--empty-fraction", type=float, default=0.1, help="share of images with no intruder in view")
    parser.add_argument("--level-fraction", type=float, default=0.0,
                        help="share of in-view images with the intruder within 10 deg of the chaser's height "
                             "(seen against treeline and hills, as in a chase); 0: anywhere in the frame")
    parser.add_argument("--agl", type=_agl_range, default=(1.5, 60.0), metavar="LOW-HIGH",
                        help="the chaser's height above the ground in metres, log-uniform (default 1.5-60; "
                             "a chase over the paper's mission flies at 6-17)")
    parser.add_argument("--augment", type=float, default=0.5, help="share of images rotated/scaled (0 = none)")
    parser.add_argument("--format", choices=("jpg", "png"), default="jpg")
    parser.add_argument("--jpeg-quality", type=int, default=90)
    parser.add_argument("--workers", type=int, default=max(1, min(4, (os.cpu_count() or 1))),
                        help="render processes (spawned, one renderer each)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _agl_range(text: str) -> tuple[float, float]:
    lo, sep, hi = text.partition("-")
    try:
        if not sep:
            raise ValueError
        return float(lo), float(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW-HIGH in metres, e.g. 6-17, got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    cfg = DatasetConfig(
        out=args.out, images=args.images, seed=args.seed, width=args.width, height=args.height, hfov_deg=args.hfov,
        val_fraction=args.val_fraction, images_per_scene=args.images_per_scene, image_format=args.format,
        jpeg_quality=args.jpeg_quality, empty_fraction=args.empty_fraction, level_fraction=args.level_fraction,
        agl_m=args.agl, augment_probability=args.augment, workers=args.workers,
    )
    summary = generate(cfg, progress=not args.no_progress)
    log.info("%d images (%d train, %d val, %d without intruder) in %d scenes: %.1f s, %.1f images/s -> %s",
             summary["images"], summary["train"], summary["val"], summary["empty"], summary["scenes"],
             summary["seconds"], summary["images_per_s"], Path(cfg.out) / "data.yaml")
    return 0
