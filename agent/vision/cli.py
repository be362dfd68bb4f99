"""``chase detector train|eval``: train the tiny CenterNet on ``chase dataset`` output, or score a detector."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from agent.vision_args import detector_input_arg, score_threshold_arg

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="detector_command", metavar="{train,refine,eval,mine}")
    sub.required = True
    t = sub.add_parser("train", help="train the detector on a YOLO-layout dataset and export ONNX")
    t.add_argument("--data", type=Path, required=True, action="append",
                   help="dataset folder (images/, labels/, data.yaml); repeat to train on several together")
    t.add_argument("--out", type=Path, default=Path("/tmp/chase-detector"), help="run folder: checkpoints, metrics, export")
    t.add_argument("--export", type=Path, default=None, help="also write detector.{onnx,json,pt} here (e.g. agent/weights)")
    t.add_argument("--epochs", type=int, default=30)
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--lr", type=float, default=2e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--threads", type=int, default=1, help="torch threads (1: on a busy 2-core machine 2 threads ran ~9x slower)")
    t.add_argument("--max-train-images", type=int, default=None)
    t.add_argument("--init", type=Path, default=None, help="start from a .pt checkpoint (fine-tune) instead of scratch")
    t.add_argument("--crop", default="160x128", help="train on WxH crops (plus some full frames); 'none': full frames")
    t.add_argument("--net", default="", help="network widths, e.g. 'c4=32,head=32' (NetConfig fields; default: the "
                   "shipped widths); with --init from a narrower net its weights seed the wider one")
    t.add_argument("--full-frame-p", type=float, default=0.08, help="share of images trained on the full frame")
    t.add_argument("--threshold", type=score_threshold_arg, default=None, metavar="T",
                   help="score threshold written to detector.json (default: the one tuned on val for the best F1)")
    t.add_argument("--near-input", type=detector_input_arg, default=None, metavar="WxH",
                   help="input the agent runs the weights at for near intruders, written to detector.json "
                        "(default: the training size; e.g. 320x240 for weights trained on 640x480 frames)")

    r = sub.add_parser("refine", help="train the second stage (re-scores and re-boxes small candidates) "
                       "on a detector's own candidates; writes a run folder holding both stages")
    r.add_argument("--data", type=Path, required=True, action="append",
                   help="dataset folder (images/, labels/); repeat to train on several together. The first "
                        "stage runs on each at its frames' own size (a 640x480 set at 640x480, as the "
                        "vision chase runs it on a 640x480 camera)")
    r.add_argument("--out", type=Path, default=Path("/tmp/chase-refiner"),
                   help="run folder: detector.{onnx,json,pt} (the first stage, naming the refiner) and refiner.*")
    r.add_argument("--weights", type=Path, default=None, help="the first stage: detector.onnx or a folder (default: shipped)")
    r.add_argument("--epochs", type=int, default=12)
    r.add_argument("--lr", type=float, default=2e-3)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--threads", type=int, default=2, help="torch threads for the crops (default 2)")
    r.add_argument("--max-train-images", type=int, default=None)
    r.add_argument("--threshold", type=score_threshold_arg, default=None, metavar="T",
                   help="the refined score a small candidate needs, written to refiner.json (default: the "
                        "validation F1's best)")
    r.add_argument("--large-box-threshold", type=score_threshold_arg, default=None, metavar="T",
                   help="the first-stage score a candidate too long to refine needs, written to refiner.json "
                        "(default: none, the first stage's own threshold, as the shipped pair)")
    r.add_argument("--patch", type=int, default=32, help="crop side the second stage sees, px (multiple of 8; default 32)")
    r.add_argument("--context", type=float, default=4.0, help="crop side / the candidate's longer side (default 4)")
    r.add_argument("--width", type=float, default=1.0,
                   help="channel multiplier of the second stage's network (default 1: ~200k parameters; "
                        "the cost per crop grows with about its square)")
    r.add_argument("--export", type=Path, default=None,
                   help="also copy the pair here (e.g. agent/weights: detector.json then names refiner.onnx)")

    e = sub.add_parser("eval", help="precision / recall / mean IoU by distance band, and frames/s")
    e.add_argument("--data", type=Path, required=True)
    e.add_argument("--split", default="all", help="train, val, test or all (default: all; use a held-out set)")
    e.add_argument("--weights", type=Path, default=None, help="detector.onnx, or a folder holding one (default: the shipped one)")
    e.add_argument("--yolo", type=Path, default=None, help="score a YOLOv5/v8 ONNX export instead")
    e.add_argument("--backend", choices=("auto", "onnxruntime", "opencv", "torch"), default="auto",
                   help="inference backend (default auto: onnxruntime when installed, else opencv)")
    e.add_argument("--score-threshold", type=float, default=None,
                   help="one threshold for every candidate (default: the model's tuned ones; with --input "
                        "above the model's size the first stage needs 0.5, as in the vision chase)")
    e.add_argument("--no-refiner", action="store_true",
                   help="the first stage alone, even where detector.json names a refiner")
    e.add_argument("--large-box-threshold", type=score_threshold_arg, default=None, metavar="T",
                   help="the first-stage score a candidate too long to refine needs (default: refiner.json's "
                        "large_box_threshold, else the first stage's own threshold)")
    e.add_argument("--input", default=None, metavar="WxH",
                   help="run the detector at this input size (multiples of 16; default: the model's, 320x240), "
                        "e.g. 640x480 on a set rendered with `chase dataset --width 640 --height 480`")
    e.add_argument("--max-images", type=int, default=None)
    e.add_argument("--iou", type=float, default=0.5, help="IoU a detection needs to count as found (default 0.5)")
    e.add_argument("--max-detections", type=int, default=None, help="boxes kept per frame (default: the detector's)")
    e.add_argument("--fps-seconds", type=float, default=3.0, help="time spent measuring frames/s (0: skip)")
    e.add_argument("--json", type=Path, default=None, help="write the figures here")

    m = sub.add_parser("mine", help="copy the frames a detector gets wrong into a dataset of their own "
                       "(hard examples for another --data of train; mine training sets only)")
    m.add_argument("--data", type=Path, required=True, action="append", help="dataset folder; repeatable")
    m.add_argument("--split", default="train", help="which split of --data to mine (default: train)")
    m.add_argument("--out", type=Path, required=True, help="the mined dataset (images/train, labels/train)")
    m.add_argument("--weights", type=Path, default=None, help="detector.onnx, or a folder holding one (default: the shipped one)")
    m.add_argument("--kind", choices=("miss", "false", "both"), default="both",
                   help="missed intruders, false alarms, or both (default)")
    m.add_argument("--repeat", type=int, default=3, help="copies of each mined frame (its weight in training)")
    m.add_argument("--iou", type=float, default=0.5, help="IoU a detection needs to count as found")
    m.add_argument("--max-miss-distance", type=float, default=15.0,
                   help="misses of intruders farther than this (m) are not mined; false alarms always are")
    m.add_argument("--max-images", type=int, default=None, help="mine at most this many frames per dataset")


def run(args: argparse.Namespace) -> int:
    if args.detector_command == "train":
        return _train(args)
    if args.detector_command == "mine":
        return _mine(args)
    if args.detector_command == "refine":
        return _refine(args)
    return _eval(args)


def _mine(args: argparse.Namespace) -> int:
    import torch

    from agent.vision.cnn_detector import CnnDetector
    from agent.vision.evaluate import load_samples
    from agent.vision.mine import MineConfig, mine

    torch.set_num_threads(1)
    try:
        config = MineConfig(kind=args.kind, repeat=args.repeat, iou=args.iou,
                            max_miss_distance_m=args.max_miss_distance)
    except ValueError as exc:
        raise SystemExit(f"chase detector mine: {exc}") from exc
    if (args.out / "images").exists() and any((args.out / "images").iterdir()):
        raise SystemExit(f"chase detector mine: {args.out} already holds images; choose an empty --out")
    det = CnnDetector(args.weights)
    totals: dict[str, int] = {}
    for root in args.data:
        samples = load_samples(root, args.split)[: args.max_images]
        for key, value in mine(det, samples, args.out, config=config).items():
            totals[key] = totals.get(key, 0) + value
    print(json.dumps(totals, indent=2))
    return 0


def _refine(args: argparse.Namespace) -> int:
    from agent.vision.refiner import CropConfig
    from agent.vision.refiner_train import RefineConfig, export_pair, train_refiner

    if args.epochs < 1:
        raise SystemExit("chase detector refine: --epochs must be >= 1")
    if args.patch < 8 or args.patch % 8:
        raise SystemExit(f"chase detector refine: --patch must be a multiple of 8, got {args.patch}")
    if not args.context > 1.0:
        raise SystemExit(f"chase detector refine: --context must be > 1, got {args.context}")
    if not 0.25 <= args.width <= 4.0:
        raise SystemExit(f"chase detector refine: --width must be in 0.25..4, got {args.width}")
    cfg = RefineConfig(data=tuple(args.data), out=args.out, weights=args.weights, epochs=args.epochs, lr=args.lr,
                       seed=args.seed, threads=args.threads, max_train_images=args.max_train_images,
                       crop=CropConfig(context=args.context, patch=args.patch), threshold=args.threshold,
                       width=args.width, large_box_threshold=args.large_box_threshold)
    summary = train_refiner(cfg)
    if args.export:
        export_pair(args.out, args.export)
    print(json.dumps({k: summary[k] for k in ("crops", "train_wall_s", "threshold")}, indent=2))
    return 0


def _train(args: argparse.Namespace) -> int:
    from agent.vision.train import TrainConfig, train

    crop = None if args.crop.lower() == "none" else tuple(int(v) for v in args.crop.lower().split("x"))
    if crop is not None and (len(crop) != 2 or crop[0] % 16 or crop[1] % 16):
        raise SystemExit(f"--crop must be WxH with multiples of 16, got {args.crop}")
    cfg = TrainConfig(data=tuple(args.data), out=args.out, export=args.export, epochs=args.epochs, batch=args.batch,
                      lr=args.lr, seed=args.seed, threads=args.threads, max_train_images=args.max_train_images,
                      crop=crop, full_frame_p=args.full_frame_p, init=args.init, net=_net_config(args.net),
                      threshold=args.threshold, near_input=args.near_input)
    summary = train(cfg)
    print(json.dumps({k: summary[k] for k in ("best_epoch", "train_wall_s", "tuned_threshold")}, indent=2))
    return 0


def _net_config(spec: str):  # noqa: ANN202 - NetConfig, imported lazily with torch
    from dataclasses import fields

    from agent.vision.model import NetConfig

    kinds = {f.name: f.type for f in fields(NetConfig)}
    kw: dict = {}
    for part in filter(None, (p.strip() for p in spec.split(","))):
        key, _, value = part.partition("=")
        if key not in kinds or not value:
            raise SystemExit(f"--net: expected NAME=VALUE with NAME in {sorted(kinds)}, got {part!r}")
        kind = kinds[key] if isinstance(kinds[key], str) else kinds[key].__name__
        kw[key] = value.lower() in ("1", "true", "yes") if kind == "bool" else (float(value) if kind == "float" else int(value))
    return NetConfig(**kw)


def _eval(args: argparse.Namespace) -> int:
    import torch

    from agent.vision.evaluate import evaluate, format_report, load_samples, measure_fps

    torch.set_num_threads(1)
    if args.yolo is not None:
        from agent.vision.yolo_onnx import YoloOnnxDetector

        if args.large_box_threshold is not None:
            raise SystemExit("chase detector eval: --large-box-threshold is the two-stage detector's rule; a YOLO "
                             "model takes --score-threshold")

        kw = {} if args.score_threshold is None else {"score_threshold": args.score_threshold}
        det = YoloOnnxDetector(args.yolo, **kw)
    else:
        from agent.vision.cnn_detector import CnnDetector, parse_input_size, use_large_input_threshold

        kw = {} if args.max_detections is None else {"max_detections": args.max_detections}
        try:
            kw["input_size"] = parse_input_size(args.input)
        except ValueError as exc:
            raise SystemExit(f"chase detector eval: --input: {exc}") from None
        if args.large_box_threshold is not None:
            kw["large_box_threshold"] = args.large_box_threshold
        try:
            det = CnnDetector(args.weights, backend=args.backend, score_threshold=args.score_threshold,
                              refiner=not args.no_refiner, **kw)
        except ValueError as exc:
            raise SystemExit(f"chase detector eval: {exc}") from None
        if args.score_threshold is None:
            use_large_input_threshold(det)  # as the vision chase runs it at that input
        trained_on = _trained_on(det.path)
        if trained_on and args.data.resolve() in {Path(p).resolve() for p in trained_on.split(",")}:
            log.warning("%s is a dataset these weights were trained on: use a held-out set", args.data)
    samples = load_samples(args.data, args.split)
    if args.max_images:
        samples = samples[: args.max_images]
    report = evaluate(det, samples, iou_threshold=args.iou).to_dict()
    report["iou_threshold"] = args.iou
    info = getattr(det, "info", None)
    report["input_size"] = None if info is None else [info.width, info.height]
    refiner = getattr(det, "refiner", None)
    report["refiner"] = None if refiner is None else str(refiner.path)
    report["score_threshold"] = getattr(det, "score_threshold", None)  # the first stage's (a YOLO model's own)
    report["refiner_threshold"] = getattr(det, "refiner_threshold", None)
    report["large_box_threshold"] = getattr(det, "large_box_threshold", None)
    if args.fps_seconds > 0:
        report["fps"], report["fps_cpu"] = measure_fps(det, [s.load_rgb() for s in samples[:50]], args.fps_seconds)
    else:
        report["fps"] = report["fps_cpu"] = None
    report["data"] = str(args.data)
    report["split"] = args.split
    print(format_report(report))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


def _trained_on(onnx_path: Path) -> str | None:
    side = onnx_path.with_suffix(".json")
    if side.exists():
        return json.loads(side.read_text()).get("trained_on")
    return None
