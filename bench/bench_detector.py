"""Detector frames/s at 320x240 on ONE CPU core: ONNX Runtime vs OpenCV DNN vs torch, full detect() and parts.

    python bench/bench_detector.py [--weights agent/weights/detector.onnx] [--seconds 3] [--input 640x480 ...]

Every figure is measured in this run; ratios are to the pre-processing alone (the floor any backend
pays) and to the unfused eager torch model (the naive way to run it). Two rates per row: frames per
wall-clock second, and frames per second of this thread's CPU time, which is what one core delivers
when the machine is shared (other jobs stretch the wall clock, not the thread's own CPU time).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.vision import centernet_decode  # noqa: E402
from agent.vision.cnn_detector import DEFAULT_WEIGHTS, CnnDetector, _load_torch, parse_input_size  # noqa: E402
from agent.vision.evaluate import frame_rates  # noqa: E402
from agent.vision.model import NetConfig, TinyCenterNet  # noqa: E402


def rate(fn, frames: list[np.ndarray], seconds: float) -> tuple[float, float]:
    """(frames per wall second, frames per second of this thread's CPU time)."""
    return frame_rates(fn, frames, seconds)[:2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--input", action="append", default=None, metavar="WxH",
                    help="also time detect() at this input size on frames that size (repeatable; "
                         "default 640x480; 'none' for none)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (240, 320, 3), dtype=np.uint8) for _ in range(16)]

    # the first stage alone in these rows; the refiner (when detector.json names one) has its own
    cv_det = CnnDetector(args.weights, backend="opencv", refiner=False)
    th_det = CnnDetector(args.weights, backend="torch", refiner=False)
    ort_det = CnnDetector(args.weights, backend="onnxruntime", threads=1, refiner=False)
    pair = CnnDetector(args.weights, backend="onnxruntime", threads=1)
    ckpt = torch.load(args.weights.with_suffix(".pt"), map_location="cpu", weights_only=True)
    eager = TinyCenterNet(NetConfig(**ckpt["net"]))
    eager.load_state_dict(ckpt["state_dict"])
    eager.eval()
    fused = _load_torch(args.weights.with_suffix(".pt"))
    blob = cv_det.preprocess(frames[0])[0]
    out = cv_det.raw(frames[0])

    def torch_net(model):
        def f(_img):
            with torch.inference_mode():
                model(torch.from_numpy(blob))
        return f

    def cv_net(_img):
        cv_det._net.setInput(blob)
        cv_det._net.forward()

    rows = {
        "preprocess only (letterbox + image_blob)": rate(cv_det.preprocess, frames, args.seconds),
        "decode only (peaks + NMS)": rate(lambda _i: centernet_decode.decode(out, 4, cv_det.score_threshold), frames, args.seconds),
        "network: torch eager (BN unfused)": rate(torch_net(eager), frames, args.seconds),
        "network: torch, BN folded": rate(torch_net(fused), frames, args.seconds),
        "network: OpenCV DNN": rate(cv_net, frames, args.seconds),
        "network: ONNX Runtime": rate(lambda _i: ort_det._forward_ort(blob), frames, args.seconds),
        "detect(): torch backend": rate(th_det.detect, frames, args.seconds),
        "detect(): OpenCV DNN backend": rate(cv_det.detect, frames, args.seconds),
        "detect(): ONNX Runtime backend (the default)": rate(ort_det.detect, frames, args.seconds),
    }
    if pair.refiner is not None:
        boxes = np.array([[150.0, 110.0, 156.0, 114.0], [40.0, 60.0, 52.0, 68.0], [250.0, 200.0, 253.0, 202.0]])
        for n in (1, 3):
            rows[f"refiner alone, {n} candidate(s)"] = rate(lambda img, n=n: pair.refiner.refine(img, boxes[:n]),
                                                             frames, args.seconds)
        # random frames give the first stage few peaks: every frame here pays for `candidates` crops
        forced = CnnDetector(args.weights, backend="onnxruntime", threads=1)
        forced.refiner.info = dataclasses.replace(forced.refiner.info, candidate_threshold=1e-4)
        rows["detect(): both stages, every candidate refined"] = rate(forced.detect, frames, args.seconds)
    for spec in args.input or ["640x480"]:
        size = parse_input_size(None if spec == "none" else spec)
        if size is None:
            continue
        big = [rng.integers(0, 256, (size[1], size[0], 3), dtype=np.uint8) for _ in range(8)]
        for backend, label in (("opencv", "OpenCV DNN"), ("onnxruntime", "ONNX Runtime")):
            det = CnnDetector(args.weights, backend=backend, input_size=size)
            rows[f"detect(): {label}, {size[0]}x{size[1]} input and frame"] = rate(det.detect, big, args.seconds)
    base_pre = rows["preprocess only (letterbox + image_blob)"][0]
    base_eager = rows["network: torch eager (BN unfused)"][0]
    import os

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared machines: figures drop under load)")
    import onnxruntime

    print(f"detector {args.weights.name}, 320x240 unless the row says, one core (torch, cv2 and onnxruntime threads 1), "
          f"cv2 {cv2.__version__}, torch {torch.__version__}, onnxruntime {onnxruntime.__version__}")
    print(f"{'what':<46} {'frames/s':>9} {'ms':>7} {'x eager torch':>14} {'share of preprocess rate':>25} {'per CPU s':>10}")
    for name, (fps, cpu_fps) in rows.items():
        print(f"{name:<46} {fps:>9.0f} {1e3 / fps:>7.2f} {fps / base_eager:>14.2f} {fps / base_pre:>25.3f} {cpu_fps:>10.0f}")
    if args.json:
        args.json.write_text(json.dumps({k: {"wall": round(v[0], 1), "cpu": round(v[1], 1)} for k, v in rows.items()},
                                        indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
