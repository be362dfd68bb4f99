"""``chase detector refine``: train the second stage on the first stage's own candidates.

1. The first stage (the shipped CenterNet by default) runs over every training image, once as it is
   and once through the training augmentation (JPEG, noise, scale), and keeps its best peaks down to
   a low score: the clutter it confuses with an intruder is what the second stage must learn to
   turn down.
2. Each small intruder also gets jittered boxes around it (centre and size off by what the first
   stage gets wrong), so the second stage learns to re-box a candidate that is a few pixels off.
3. A crop counts as the intruder when a true box's centre lies in the crop's middle half and its
   size fits the crop; the regression target is that box.
4. The net trains on the crops (flips and photometric jitter per batch); the validation split's
   frames then run through both stages, and the score threshold with the best F1 is written to
   ``refiner.json`` beside ``refiner.onnx``, with a copy of the first stage naming it in
   ``detector.json``, so ``--weights RUN`` scores the pair.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agent.vision.augment import AugmentConfig, augment
from agent.vision.cnn_detector import INPUT_MULTIPLE
from agent.vision.export import OPSET
from agent.vision.metrics import Report, frame_distance, match
from agent.vision.refiner import CropConfig, RefinerInfo, box_to_crop, build_net, crop_patch
from agent.vision.yolo_data import Sample, load_split

log = logging.getLogger(__name__)


@dataclass
class RefineConfig:
    data: tuple[Path, ...]
    out: Path = Path("/tmp/chase-refiner")
    weights: Path | None = None  # the first stage (None: the shipped detector)
    epochs: int = 12
    batch: int = 256
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2  # the crops' dense convolutions scale to 2 threads (1.6x, measured), unlike the CenterNet
    mine_threshold: float = 0.05  # first-stage peaks kept as training crops
    mine_candidates: int = 5
    augmented_copies: int = 1  # passes of each training image through the augmentation
    jitter_per_box: int = 3
    jitter_center: float = 0.35  # of the box's longer side
    jitter_scale: tuple[float, float] = (0.6, 1.6)
    center_weight: float = 10.0  # L1 on the centre (crop units) against the log size
    width: float = 1.0  # the network's channel multiplier (build_net)
    crop: CropConfig = field(default_factory=CropConfig)
    candidate_threshold: float = RefinerInfo.candidate_threshold  # written to refiner.json
    candidates: int = RefinerInfo.candidates
    max_train_images: int | None = None
    threshold: float | None = None  # written to refiner.json (None: the validation F1's best)
    # written to refiner.json: the first-stage score a candidate too long to refine needs (None: the
    # first stage's own threshold, as the shipped pair; 0.3 tried, MODEL_CARD "Near intruders")
    large_box_threshold: float | None = None


def label_crop(cx: float, cy: float, side: float, truth: np.ndarray) -> np.ndarray | None:
    """The true box this crop shows (its centre in the crop's middle half, its size fitting the crop), or None."""
    best, best_d = None, math.inf
    for b in truth:
        bx, by = (b[0] + b[2]) / 2, (b[1] + b[3]) / 2
        longest = max(b[2] - b[0], b[3] - b[1])
        d = max(abs(bx - cx), abs(by - cy))
        if d <= side / 4 and side / 16 <= longest <= 0.75 * side and d < best_d:
            best, best_d = b, d
    return best


class CropSet:
    """Crops (N, patch, patch, 3) uint8 with labels and box targets, grown by ``add``."""

    def __init__(self):
        self.crops: list[np.ndarray] = []
        self.labels: list[float] = []
        self.targets: list[np.ndarray] = []
        self.kinds: list[int] = []  # 0 first-stage candidate, 1 jittered truth

    def add(self, image: np.ndarray, box: np.ndarray, truth: np.ndarray, crop: CropConfig, kind: int) -> None:
        cx, cy, side = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2, crop.side(box)
        hit = label_crop(cx, cy, side, truth)
        self.crops.append(crop_patch(image, cx, cy, side, crop.patch))
        self.labels.append(0.0 if hit is None else 1.0)
        self.targets.append(np.zeros(4, np.float32) if hit is None else box_to_crop(hit, cx, cy, side))
        self.kinds.append(kind)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.stack(self.crops), np.asarray(self.labels, np.float32), np.stack(self.targets)


class AtFrameSize:
    """One detector per frame size, built on first use by ``make(size)``: each set is mined and
    validated at its own frames' size, as the vision chase runs the first stage on its camera's
    (a 640x480 set at 640x480, where the candidates, their clutter and the crops' detail are the
    chase's, not a 320x240 letterbox's)."""

    def __init__(self, make):  # noqa: ANN001 - (w, h) | None -> CnnDetector
        self.make = make
        self.by_size: dict = {}

    def __call__(self, image: np.ndarray):  # noqa: ANN204
        h, w = image.shape[:2]
        fits = w % INPUT_MULTIPLE == 0 and h % INPUT_MULTIPLE == 0
        size = (w, h) if fits else None  # None: the model's own size, letterboxed
        if size not in self.by_size:
            self.by_size[size] = self.make(size)
        return self.by_size[size]


def mine_crops(stage1_at: AtFrameSize, samples: list[Sample], cfg: RefineConfig) -> CropSet:
    """Step 1 and 2 of the module docstring over ``samples``, each mined by ``stage1_at``'s first
    stage for its frame size."""
    out = CropSet()
    aug = AugmentConfig()
    for k, s in enumerate(tqdm(samples, desc="mining crops", mininterval=5)):
        rng = np.random.default_rng([cfg.seed, k, 31])
        base = s.load_rgb()
        stage1 = stage1_at(base)
        views = [(base, s.boxes_px)] + [augment(base, s.boxes_px, rng, aug) for _ in range(cfg.augmented_copies)]
        for img, truth in views:
            boxes, _, fitted, lb = stage1.candidates(img, cfg.mine_threshold, cfg.mine_candidates)
            truth = lb.to_input(truth)  # crops are cut from the network input (the same pixels at its own size)
            for b in boxes:
                if max(b[2] - b[0], b[3] - b[1]) <= cfg.crop.max_box_px:
                    out.add(fitted, b, truth, cfg.crop, 0)
            for t in truth:
                longest = max(t[2] - t[0], t[3] - t[1])
                if longest > cfg.crop.max_box_px or longest < 2:
                    continue
                for _ in range(cfg.jitter_per_box):
                    sc = math.exp(rng.uniform(math.log(cfg.jitter_scale[0]), math.log(cfg.jitter_scale[1])))
                    w, h = (t[2] - t[0]) * sc, (t[3] - t[1]) * sc
                    cx = (t[0] + t[2]) / 2 + rng.uniform(-1, 1) * cfg.jitter_center * longest
                    cy = (t[1] + t[3]) / 2 + rng.uniform(-1, 1) * cfg.jitter_center * longest
                    out.add(fitted, np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]), truth, cfg.crop, 1)
    return out


def _batch_augment(x: np.ndarray, reg: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per-crop horizontal flip and brightness/contrast jitter, on float crops in 0..1."""
    flip = rng.random(len(x)) < 0.5
    x = x.copy()
    reg = reg.copy()
    x[flip] = x[flip][..., ::-1]
    reg[flip, 0] = 1.0 - reg[flip, 0]
    gain = rng.uniform(0.8, 1.2, (len(x), 1, 1, 1)).astype(np.float32)
    bias = rng.uniform(-0.08, 0.08, (len(x), 1, 1, 1)).astype(np.float32)
    mean = x.mean(axis=(1, 2, 3), keepdims=True)
    return np.clip((x - mean) * gain + mean + bias, 0, 1), reg


def refine_loss(out, label, reg, center_weight: float):  # noqa: ANN001, ANN201 - torch tensors
    from torch.nn import functional as F

    cls = F.binary_cross_entropy_with_logits(out[:, 0], label)
    pos = label > 0.5
    if not bool(pos.any()):
        return cls, cls * 0.0
    d = (out[pos, 1:] - reg[pos]).abs()
    box = (center_weight * d[:, :2].sum(1) + d[:, 2:].sum(1)).mean()
    return cls, box


def fit(crops: np.ndarray, labels: np.ndarray, regs: np.ndarray, cfg: RefineConfig):  # noqa: ANN201
    import torch

    torch.manual_seed(cfg.seed)
    net = build_net(cfg.crop.patch, cfg.width).to(memory_format=torch.channels_last)  # ~1.2x faster on CPU, measured
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    n = len(crops)
    steps = cfg.epochs * (n // cfg.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=max(steps, 1), pct_start=0.1)
    rng = np.random.default_rng(cfg.seed)
    history = []
    for epoch in range(cfg.epochs):
        net.train()
        order = rng.permutation(n)
        bar = tqdm(range(n // cfg.batch), desc=f"refiner epoch {epoch + 1}/{cfg.epochs}", mininterval=5)
        run_cls = run_box = 0.0
        for b in bar:
            idx = order[b * cfg.batch : (b + 1) * cfg.batch]
            x, r = _batch_augment(crops[idx].astype(np.float32) / 255.0, regs[idx], rng)
            xt = torch.from_numpy(x).permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)
            cls, box = refine_loss(net(xt), torch.from_numpy(labels[idx]), torch.from_numpy(r), cfg.center_weight)
            loss = cls + box
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            run_cls = 0.98 * run_cls + 0.02 * cls.item() if b else cls.item()
            run_box = 0.98 * run_box + 0.02 * box.item() if b else box.item()
            bar.set_postfix(cls=f"{run_cls:.4f}", box=f"{run_box:.3f}")
        history.append({"epoch": epoch + 1, "loss_cls": run_cls, "loss_box": run_box})
        log.info("refiner epoch %d: classification %.4f, box %.3f", epoch + 1, run_cls, run_box)
    return net.eval(), history


def score_pipeline(pair_at: AtFrameSize, samples: list[Sample], thresholds: tuple[float, ...]) -> dict[float, Report]:
    """Both stages over ``samples`` at each refiner threshold: one full pass per threshold (about
    a minute for a few thousand validation frames, at training time only). A candidate's refined
    score does not depend on the threshold, but which box is kept does (a large candidate keeps the
    first stage's threshold). ``pair_at``: both stages, for each frame size."""
    reports = {t: Report() for t in thresholds}
    for s in tqdm(samples, desc="validating", mininterval=5):
        img = s.load_rgb()
        detector = pair_at(img)
        dets_by_t = {}
        for t in thresholds:
            detector.refiner_threshold = t
            dets_by_t[t] = detector.detect(img)
        for t, dets in dets_by_t.items():
            boxes = np.array([d.box_px for d in dets]).reshape(-1, 4)
            scores = np.array([d.score for d in dets])
            reports[t].add_frame(match(boxes, scores, s.boxes_px, 0.5, s.distances_m),
                                 frame_distance(s.distances_m, len(s.boxes_px)))
    return reports


def export(net, path: Path, patch: int) -> None:  # noqa: ANN001
    import warnings

    import torch

    dummy = torch.zeros(1, 3, patch, patch)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(net, (dummy,), str(path), dynamo=False, opset_version=OPSET, input_names=["crops"],
                          output_names=["refined"], dynamic_axes={"crops": {0: "n"}, "refined": {0: "n"}},
                          do_constant_folding=True)


def train_refiner(cfg: RefineConfig) -> dict:
    import torch

    from agent.vision.cnn_detector import DEFAULT_WEIGHTS, CnnDetector, use_large_input_threshold

    torch.set_num_threads(cfg.threads)
    cfg.out.mkdir(parents=True, exist_ok=True)
    stage1 = CnnDetector(cfg.weights, refiner=False)
    own_size = (stage1.info.width, stage1.info.height)
    stage1_at = AtFrameSize(lambda size: stage1 if size in (None, own_size) else
                            CnnDetector(cfg.weights, refiner=False, input_size=size))
    train_s = [s for root in cfg.data for s in load_split(root, "train") if not s.ambiguous]
    val_s = [s for root in cfg.data if (root / "images" / "val").is_dir() for s in load_split(root, "val")
             if not s.ambiguous]
    if not val_s:
        raise FileNotFoundError("none of the --data folders has an images/val split to validate on")
    if cfg.max_train_images:
        train_s = [train_s[k] for k in np.random.default_rng(cfg.seed).permutation(len(train_s))[: cfg.max_train_images]]
    t0 = time.perf_counter()
    crops = mine_crops(stage1_at, train_s, cfg)
    x, y, r = crops.arrays()
    kinds = np.asarray(crops.kinds)
    log.info("%d crops from %d images (%d intruder; first-stage candidates %d, of them intruder %d) in %.0fs",
             len(x), len(train_s), int(y.sum()), int((kinds == 0).sum()), int(y[kinds == 0].sum()),
             time.perf_counter() - t0)
    t1 = time.perf_counter()
    net, history = fit(x, y, r, cfg)
    train_s_wall = time.perf_counter() - t1
    # the pair, as a run folder CnnDetector loads: the first stage copied, naming the refiner
    src = stage1.path
    for suffix in (".onnx", ".pt"):
        if src.with_suffix(suffix).exists():
            shutil.copyfile(src.with_suffix(suffix), cfg.out / f"detector{suffix}")
    export(net, cfg.out / "refiner.onnx", cfg.crop.patch)
    torch.save({"state_dict": net.state_dict(), "patch": cfg.crop.patch, "width": cfg.width}, cfg.out / "refiner.pt")
    info = RefinerInfo(crop=cfg.crop, candidate_threshold=cfg.candidate_threshold, candidates=cfg.candidates,
                       large_box_threshold=cfg.large_box_threshold)
    (cfg.out / "refiner.json").write_text(json.dumps(info.to_dict(), indent=2) + "\n")
    side = json.loads(src.with_suffix(".json").read_text()) if src.with_suffix(".json").exists() else {}
    side["refiner"] = "refiner.onnx"
    (cfg.out / "detector.json").write_text(json.dumps(side, indent=2) + "\n")
    def pair_for(size: tuple[int, int] | None) -> CnnDetector:
        """Both stages at a set's frame size, with the first stage's threshold there as the chase sets it."""
        pair = CnnDetector(cfg.out, input_size=size)
        use_large_input_threshold(pair)
        return pair

    pair_at = AtFrameSize(pair_for)
    thresholds = (0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6)
    reports = score_pipeline(pair_at, val_s, thresholds)
    table = {t: {"precision": rep.overall.precision, "recall": rep.overall.recall, "core_precision": rep.core.precision,
                 "core_recall": rep.core.recall} for t, rep in reports.items()}
    best = max(thresholds, key=lambda t: 2 * table[t]["precision"] * table[t]["recall"]
               / max(table[t]["precision"] + table[t]["recall"], 1e-9))
    written = best if cfg.threshold is None else float(cfg.threshold)
    info = RefinerInfo(crop=cfg.crop, score_threshold=written, candidate_threshold=cfg.candidate_threshold,
                       candidates=cfg.candidates, large_box_threshold=cfg.large_box_threshold)
    (cfg.out / "refiner.json").write_text(json.dumps({**info.to_dict(), "trained_on": ",".join(map(str, cfg.data)),
                                                      "val_best_f1_threshold": best,
                                                      "first_stage": str(src), "seed": cfg.seed, "epochs": cfg.epochs, "width": cfg.width,
                                                      "crops": len(x), "train_wall_s": round(train_s_wall, 1),
                                                      "val": {str(k): v for k, v in table.items()}}, indent=2) + "\n")
    summary = {"crops": len(x), "intruder_crops": int(y.sum()), "train_wall_s": train_s_wall, "history": history,
               "val_by_threshold": {str(k): v for k, v in table.items()}, "threshold": written,
               "val_best_f1_threshold": best,
               "config": json.loads(json.dumps(asdict(cfg), default=str)),
               "first_stage_is_shipped": src.resolve() == DEFAULT_WEIGHTS.resolve()}
    (cfg.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    log.info("refiner done: threshold %.2f, val %s", best, table[best])
    return summary


PAIR_FILES = ("detector.onnx", "detector.json", "detector.pt", "refiner.onnx", "refiner.json", "refiner.pt")


def export_pair(run: Path, dest: Path) -> None:
    """Copy both stages of a ``chase detector refine`` run into ``dest`` (e.g. agent/weights)."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in PAIR_FILES:
        if (run / name).exists():
            shutil.copyfile(run / name, dest / name)
    log.info("copied the detector pair from %s to %s", run, dest)
