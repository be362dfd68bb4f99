"""``chase detector eval``: precision / recall / mean IoU at IoU 0.5 by distance band, and frames/s."""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
from tqdm import tqdm

from agent.vision.metrics import Counts, Report, frame_distance, match
from agent.vision.types import Detector
from agent.vision.yolo_data import Sample, load_split

log = logging.getLogger(__name__)


def load_samples(data: Path, split: str) -> list[Sample]:
    if split == "all":
        out: list[Sample] = []
        for s in ("train", "val", "test"):
            if (Path(data) / "images" / s).is_dir():
                out += load_split(data, s)
        if not out:
            raise FileNotFoundError(f"no images/train, images/val or images/test in {data}")
        return out
    return load_split(data, split)


def frame_counts(detector: Detector, sample: Sample, iou_threshold: float = 0.5) -> Counts:
    """One labelled frame through the detector, matched against its boxes."""
    dets = detector.detect(sample.load_rgb())
    boxes = np.array([d.box_px for d in dets]).reshape(-1, 4)
    scores = np.array([d.score for d in dets])
    return match(boxes, scores, sample.boxes_px, iou_threshold, sample.distances_m)


def evaluate(detector: Detector, samples: list[Sample], iou_threshold: float = 0.5) -> Report:
    rep = Report()
    for s in tqdm(samples, desc="eval", mininterval=5):
        if s.ambiguous:
            rep.ambiguous_frames += 1
            continue
        rep.add_frame(frame_counts(detector, s, iou_threshold), frame_distance(s.distances_m, len(s.boxes_px)))
    return rep


def frame_rates(fn: Callable[[np.ndarray], object], images: list[np.ndarray],
                seconds: float) -> tuple[float, float, float]:
    """``fn`` over ``images`` for ``seconds`` after a 5-image warm-up: (frames per wall-clock second,
    frames per second of this thread's CPU time, fastest frame in seconds). On a shared machine
    other jobs stretch the wall clock, not the thread's CPU time, so the second rate is what one core
    of its own would deliver."""
    for im in images[:5]:
        fn(im)
    n, t0, c0 = 0, time.perf_counter(), time.thread_time()
    best = math.inf
    while time.perf_counter() - t0 < seconds:
        for im in images:
            t = time.perf_counter()
            fn(im)
            best = min(best, time.perf_counter() - t)
            n += 1
    return n / (time.perf_counter() - t0), n / max(time.thread_time() - c0, 1e-9), best


def measure_fps(detector: Detector, images: list[np.ndarray], seconds: float = 3.0) -> tuple[float, float]:
    """Frames/s of ``detect`` (pre-processing, network and decoding) on one core: (per wall-clock
    second, per second of this thread's CPU time; see ``frame_rates``)."""
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    fps, cpu_fps, best = frame_rates(detector.detect, images, seconds)
    log.info("%.0f frames/s wall, %.0f per CPU second (fastest frame %.2f ms)", fps, cpu_fps, best * 1e3)
    return fps, cpu_fps


def format_report(d: dict) -> str:
    lines = [
        f"2-15 m: precision {d['precision']:.4f}  recall {d['recall']:.4f}  mean IoU {d['mean_iou']:.3f}  "
        f"({d['tp']} found, {d['fn']} missed, {d['fp']} false) in {d['frames']} frames",
        f"{'band m':>8} {'frames':>7} {'precision':>10} {'recall':>8} {'mean IoU':>9} {'smallest px':>12}",
    ]
    for name, b in d["by_distance"].items():
        sm = "-" if b["smallest_found_px"] is None else f"{b['smallest_found_px']:.1f}"
        lines.append(f"{name:>8} {b['frames']:>7} {b['precision']:>10.4f} {b['recall']:>8.4f} {b['mean_iou']:>9.3f} {sm:>12}")
    neg = d["negatives"]
    lines.append(f"frames without an intruder: {neg['frames']}, false alarms {neg['false_alarms']}")
    if d.get("ambiguous_frames"):
        lines.append(f"skipped {d['ambiguous_frames']} unlabelled frames with the intruder in view (< 2 px or hidden)")
    if d.get("smallest_found_px") is not None:
        dist = d.get("smallest_found_distance_m")
        lines.append(f"smallest box found: {d['smallest_found_px']:.1f} px" + (f" at {dist:.1f} m" if dist else ""))
    if d.get("refiner"):
        lines.append(f"second stage: {d['refiner']} (small candidates re-scored and re-boxed)")
    if d.get("fps"):
        cpu = f", {d['fps_cpu']:.0f} per CPU second" if d.get("fps_cpu") else ""
        lines.append(f"frames/s (one core, incl. pre/post-processing): {d['fps']:.0f} wall{cpu}")
    return "\n".join(lines)
