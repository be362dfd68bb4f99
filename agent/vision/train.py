"""``chase detector train``: fit the tiny CenterNet on a YOLO-layout dataset, keep the best, export ONNX."""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from agent.vision import centernet_decode, targets
from agent.vision.augment import AugmentConfig, augment, clip_boxes
from agent.vision.export import save_detector
from agent.vision.metrics import Counts, Report, frame_distance, match
from agent.vision.model import STRIDE, NetConfig, TinyCenterNet, count_parameters, load_widened
from agent.vision.yolo_data import Sample, load_split

log = logging.getLogger(__name__)


@dataclass
class TrainConfig:
    data: Path | tuple[Path, ...]  # one dataset folder, or several trained on together
    out: Path = Path("/tmp/chase-detector")
    export: Path | None = None  # also write detector.{onnx,json,pt} here (e.g. agent/weights)
    epochs: int = 30
    batch: int = 16
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup_epochs: float = 1.0
    seed: int = 0
    threads: int = 1  # measured: 2 threads on 2 shared cores run ~9x slower (OpenMP spin-waits)
    box_weight: float = 2.0  # GIoU
    l1_weight: float = 1.0  # L1 on offset + log size
    val_images: int = 500  # per-epoch metrics on this many val images (all of them for the final tuning)
    max_train_images: int | None = None
    init: Path | None = None  # start from these weights (a .pt from an earlier run) instead of scratch
    score_threshold: float = 0.3  # used for per-epoch metrics; the exported one is tuned on val
    max_detections: int = 1  # boxes per frame at inference (one intruder), for metrics and tuning
    # Most of a frame is background: training on crops cuts the cost ~4x. Close (big) intruders and a
    # share of all frames still train on the full frame, for the context and the real image borders.
    crop: tuple[int, int] | None = (160, 128)  # (w, h), multiples of 16; None: full frames only
    full_frame_p: float = 0.08
    big_box_px: float = 56.0  # an image with a box wider or taller than this...
    big_full_p: float = 0.35  # ...trains on the full frame this often (a crop cutting it is like the image edge)
    crop_on_target_p: float = 0.75
    small_box_px: float = 8.0  # far intruders are rare in the renders: images with a box this small...
    small_repeat: int = 2  # ...appear this many times per epoch
    net: NetConfig = field(default_factory=NetConfig)
    # Written to detector.json: the score threshold the agent uses (None: the one tuned on val for the
    # best F1; the vision chase wants fewer false alarms than that), and the input for near intruders
    # (``ModelInfo.near_input``; None: the training size)
    threshold: float | None = None
    near_input: tuple[int, int] | None = None
    augment: AugmentConfig = field(default_factory=AugmentConfig)


class ImageCache:
    """All images of a split decoded once into one uint8 array (320x240x3 = 230 kB each)."""

    def __init__(self, samples: list[Sample]):
        first = samples[0].load_rgb()
        self.images = np.empty((len(samples), *first.shape), np.uint8)
        self.images[0] = first
        for k, s in enumerate(tqdm(samples[1:], desc="loading images", leave=False, mininterval=2), 1):
            self.images[k] = s.load_rgb()


def _crop(img: np.ndarray, boxes: np.ndarray, size: tuple[int, int], rng: np.random.Generator,
          on_target_p: float, min_box_px: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    h, w = img.shape[:2]
    cw, ch = size
    if len(boxes) and rng.random() < on_target_p:
        b = boxes[int(rng.integers(len(boxes)))]
        cx, cy = (b[0] + b[2]) / 2, (b[1] + b[3]) / 2
        x0 = int(np.clip(rng.uniform(cx - cw + 8, cx - 8), 0, w - cw))
        y0 = int(np.clip(rng.uniform(cy - ch + 8, cy - 8), 0, h - ch))
    else:
        x0, y0 = int(rng.integers(0, w - cw + 1)), int(rng.integers(0, h - ch + 1))
    # the in-crop part of a cut box stays a positive, as the frame edge does in the dataset's labels
    out = clip_boxes(boxes - np.array([x0, y0, x0, y0], dtype=np.float64), cw, ch, min_box_px)
    return img[y0 : y0 + ch, x0 : x0 + cw], out


def plan_batches(samples: list[Sample], cfg: TrainConfig, epoch: int, size: tuple[int, int]) -> list[tuple[np.ndarray, bool]]:
    """This epoch's batches: (image indices, is_crop), crops and full frames never mixed in one batch."""
    rng = np.random.default_rng([cfg.seed, epoch, 7])
    sizes = np.array([float(np.max(np.maximum(s.boxes_px[:, 2] - s.boxes_px[:, 0], s.boxes_px[:, 3] - s.boxes_px[:, 1])))
                      if len(s.boxes_px) else 0.0 for s in samples])
    reps = np.where((sizes > 0) & (sizes < cfg.small_box_px), max(1, cfg.small_repeat), 1)
    order = rng.permutation(np.repeat(np.arange(len(samples)), reps))
    if cfg.crop is None or tuple(cfg.crop) == size:
        return [(order[b : b + cfg.batch], False) for b in range(0, len(order) - cfg.batch + 1, cfg.batch)]
    big = sizes > cfg.big_box_px
    u = rng.random(len(order))
    full = (u < cfg.full_frame_p) | (big[order] & (u < cfg.full_frame_p + cfg.big_full_p))
    batches = [(order[full][b : b + cfg.batch], False) for b in range(0, int(full.sum()), cfg.batch)]
    batches += [(order[~full][b : b + cfg.batch], True) for b in range(0, int((~full).sum()), cfg.batch)]
    batches = [b for b in batches if len(b[0]) >= max(2, cfg.batch // 4)]
    return [batches[k] for k in rng.permutation(len(batches))]


def make_batch(cache: ImageCache, samples: list[Sample], idx: np.ndarray, cfg: TrainConfig, epoch: int,
               train: bool, crop: bool = False, batch_no: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    h, w = cache.images.shape[1:3]
    if crop:
        w, h = cfg.crop
    oh, ow = h // STRIDE, w // STRIDE
    imgs = np.empty((len(idx), h, w, 3), np.uint8)
    heat = np.empty((len(idx), 1, oh, ow), np.float32)
    box_t = np.empty((len(idx), 4, oh, ow), np.float32)
    wgt = np.empty((len(idx), 1, oh, ow), np.float32)
    for k, i in enumerate(idx):
        img, boxes = cache.images[i], samples[i].boxes_px
        if train:
            # one generator per (seed, epoch, batch, slot): reproducible, and a repeated image differs
            rng = np.random.default_rng([cfg.seed, epoch, batch_no, k, int(i)])
            img, boxes = augment(img, boxes, rng, cfg.augment)
            if crop:
                img, boxes = _crop(img, boxes, cfg.crop, rng, cfg.crop_on_target_p, cfg.augment.min_box_px)
        imgs[k] = img
        heat[k], box_t[k], wgt[k] = targets.encode(boxes, oh, ow, STRIDE)
    # NHWC memory as channels_last: ~1.6x faster convolutions on CPU than NCHW here
    x = torch.from_numpy(imgs).permute(0, 3, 1, 2).float().div_(255.0).contiguous(memory_format=torch.channels_last)
    return x, torch.from_numpy(heat), torch.from_numpy(box_t), torch.from_numpy(wgt)


def predict_maps(model: TinyCenterNet, cache: ImageCache, batch: int = 64, limit: int | None = None) -> np.ndarray:
    model.eval()
    outs = []
    n = len(cache.images) if limit is None else min(limit, len(cache.images))
    with torch.inference_mode():
        for s in range(0, n, batch):
            x = torch.from_numpy(cache.images[s : min(s + batch, n)]).permute(0, 3, 1, 2).float().div_(255.0)
            x = x.contiguous(memory_format=torch.channels_last)
            outs.append(model(x).numpy())
    return np.concatenate(outs)


def score_maps(maps: np.ndarray, samples: list[Sample], threshold: float, max_detections: int = 1) -> Report:
    rep = Report()
    for m, s in zip(maps, samples):
        boxes, scores = centernet_decode.decode(m, STRIDE, threshold, max_detections=max_detections)
        rep.add_frame(match(boxes, scores, s.boxes_px, 0.5, s.distances_m), frame_distance(s.distances_m, len(s.boxes_px)))
    return rep


def tune_threshold(maps: np.ndarray, samples: list[Sample], max_detections: int = 1) -> tuple[float, dict]:
    """Pick the score threshold with the best F1 over all val frames (negatives included)."""
    best = (-1.0, 0.3, {})
    for t in (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.7):
        c = score_maps(maps, samples, t, max_detections).overall
        f1 = 2 * c.precision * c.recall / max(c.precision + c.recall, 1e-9)
        if f1 > best[0] + 1e-9:
            best = (f1, t, {"threshold": t, "f1": f1, "precision": c.precision, "recall": c.recall})
    return best[1], best[2]


def _lr_at(cfg: TrainConfig, step: int, steps_per_epoch: int) -> float:
    total = cfg.epochs * steps_per_epoch
    warm = max(1, int(cfg.warmup_epochs * steps_per_epoch))
    if step < warm:
        return cfg.lr * (step + 1) / warm
    return cfg.lr * 0.5 * (1 + math.cos(math.pi * (step - warm) / max(1, total - warm)))


def data_roots(data: Path | str | tuple | list) -> list[Path]:
    """The dataset folders of ``TrainConfig.data`` (a single folder or several)."""
    if isinstance(data, (str, Path)):
        return [Path(data)]
    roots = [Path(d) for d in data]
    if not roots:
        raise ValueError("no dataset folder given")
    return roots


def train(cfg: TrainConfig) -> dict:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    cfg.out.mkdir(parents=True, exist_ok=True)
    # frames with the intruder in view but unlabelled (< 2 px, mostly hidden) are neither positives
    # nor clean negatives: left out of training and scoring
    roots = data_roots(cfg.data)
    train_s = [s for root in roots for s in load_split(root, "train") if not s.ambiguous]
    # a root without a val split (e.g. ``chase detector mine`` output) only adds training images
    val_s = [s for root in roots if (root / "images" / "val").is_dir()
             for s in load_split(root, "val") if not s.ambiguous]
    if not val_s:
        raise FileNotFoundError(f"none of {[str(r) for r in roots]} has an images/val split to validate on")
    # a fixed shuffle, so the per-epoch subset spans every validation scene
    val_s = [val_s[k] for k in np.random.default_rng(12345).permutation(len(val_s))]
    if cfg.max_train_images:
        train_s = train_s[: cfg.max_train_images]
    t_load = time.perf_counter()
    train_c, val_c = ImageCache(train_s), ImageCache(val_s)
    h, w = train_c.images.shape[1:3]
    if h % 16 or w % 16:
        raise ValueError(f"image size {w}x{h} must be a multiple of 16 for the stride-16 path")
    log.info("cached %d train + %d val images %dx%d in %.1fs", len(train_s), len(val_s), w, h, time.perf_counter() - t_load)
    model = TinyCenterNet(cfg.net).to(memory_format=torch.channels_last)
    if cfg.init is not None:
        ckpt = torch.load(cfg.init, map_location="cpu", weights_only=True)
        if NetConfig(**ckpt["net"]) == cfg.net:
            model.load_state_dict(ckpt["state_dict"])
        else:  # a wider net grown from a trained narrower one: starts where that one stopped
            load_widened(model, ckpt["state_dict"])
        log.info("initialised from %s (%s)", cfg.init, ckpt["net"])
    log.info("TinyCenterNet %s: %d parameters", cfg.net, count_parameters(model))
    decay = [p for n, p in model.named_parameters() if p.ndim > 1]
    no_decay = [p for n, p in model.named_parameters() if p.ndim <= 1]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}], lr=cfg.lr)
    steps = len(plan_batches(train_s, cfg, 0, (w, h)))
    best_key, best_epoch, history = -1.0, -1, []
    metrics_path = cfg.out / "metrics.jsonl"
    metrics_path.write_text("")
    t0 = time.perf_counter()
    step = 0
    for epoch in range(cfg.epochs):
        model.train()
        plan = plan_batches(train_s, cfg, epoch, (w, h))
        bar = tqdm(plan, desc=f"epoch {epoch + 1}/{cfg.epochs}", mininterval=5)
        run_heat = run_box = 0.0
        for b, (idx, is_crop) in enumerate(bar):
            x, heat, box_t, wgt = make_batch(train_c, train_s, idx, cfg, epoch, train=True, crop=is_crop, batch_no=b)
            for g in opt.param_groups:
                g["lr"] = _lr_at(cfg, step, steps)
            out = model(x)
            l_heat = targets.focal_loss(out[:, :1], heat)
            l_box = targets.giou_loss(targets.decode_boxes(out, STRIDE), box_t, wgt)
            l_l1 = targets.l1_loss(out, box_t, wgt, STRIDE)
            loss = l_heat + cfg.box_weight * l_box + cfg.l1_weight * l_l1
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            step += 1
            heat_v, box_v = l_heat.item(), l_box.item()  # .item(): no float() of a graph tensor
            run_heat = 0.9 * run_heat + 0.1 * heat_v if b else heat_v
            run_box = 0.9 * run_box + 0.1 * box_v if b else box_v
            bar.set_postfix(heat=f"{run_heat:.3f}", box=f"{run_box:.3f}")
        maps = predict_maps(model, val_c, limit=cfg.val_images)
        rep = score_maps(maps, val_s[: len(maps)], cfg.score_threshold, cfg.max_detections)
        c: Counts = rep.overall
        f1 = 2 * c.precision * c.recall / max(c.precision + c.recall, 1e-9)
        key = f1 + 0.1 * c.mean_iou  # ties on F1 go to tighter boxes
        rec = {"epoch": epoch + 1, "loss_heat": run_heat, "loss_box": run_box, "val_precision": c.precision,
               "val_recall": c.recall, "val_mean_iou": c.mean_iou, "val_f1": f1,
               "val_core_recall": rep.core.recall, "val_core_precision": rep.core.precision,
               "elapsed_s": time.perf_counter() - t0}
        history.append(rec)
        with metrics_path.open("a") as f:
            f.write(json.dumps(rec) + "\n")
        log.info("epoch %d: val P %.4f R %.4f mIoU %.3f (2-15 m: P %.4f R %.4f) loss heat %.3f box %.3f [%.0fs]",
                 epoch + 1, c.precision, c.recall, c.mean_iou, rep.core.precision, rep.core.recall, run_heat, run_box,
                 rec["elapsed_s"])
        if key > best_key:
            best_key, best_epoch = key, epoch + 1
            torch.save({"net": cfg.net.to_dict(), "state_dict": model.state_dict(), "epoch": epoch + 1}, cfg.out / "best.pt")
    wall = time.perf_counter() - t0
    ckpt = torch.load(cfg.out / "best.pt", weights_only=True)
    model.load_state_dict(ckpt["state_dict"])
    maps = predict_maps(model, val_c)
    thr, tuned = tune_threshold(maps, val_s, cfg.max_detections)
    summary = {"best_epoch": best_epoch, "train_wall_s": wall, "train_images": len(train_s), "val_images": len(val_s),
               "tuned_threshold": tuned, "val_at_threshold": score_maps(maps, val_s, thr, cfg.max_detections).to_dict(),
               "config": _jsonable(asdict(cfg))}
    (cfg.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    extra = {"max_detections": cfg.max_detections, "trained_on": ",".join(map(str, roots)), "train_images": len(train_s), "seed": cfg.seed, "epochs": cfg.epochs,
             "best_epoch": best_epoch, "train_wall_s": round(wall, 1), "val_tuned_threshold": thr}
    if cfg.near_input is not None:
        extra["near_input"] = [int(v) for v in cfg.near_input]
    written = thr if cfg.threshold is None else float(cfg.threshold)
    save_detector(model, cfg.out, width=w, height=h, score_threshold=written, extra=extra)
    if cfg.export:
        save_detector(model, cfg.export, width=w, height=h, score_threshold=written, extra=extra)
    log.info("done in %.0fs: best epoch %d, threshold %.2f, val %s", wall, best_epoch, thr, tuned)
    return summary


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj
