"""Command-line options for the vision path (frames and detector), shared by train, eval and fly."""

from __future__ import annotations

import argparse

from agent.frames import DEFAULT_JPEG_QUALITY


def add_vision_arguments(group: argparse._ArgumentGroup) -> None:
    """The frame and detector options ``chase train``, ``eval`` and ``fly`` share."""
    group.add_argument("--jpeg-quality", type=jpeg_quality_arg, default=DEFAULT_JPEG_QUALITY, metavar="Q",
                       help=f"vision: JPEG quality asked of the camera, 1-100 (default {DEFAULT_JPEG_QUALITY}: "
                            "the quality the detector's training frames were written at)")
    group.add_argument("--detector-input", type=detector_input_arg, default=None, metavar="WxH",
                       help="vision: run the detector at this input size, multiples of 16 (default: the "
                            "model's, 320x240); a larger one finds small intruders more often at a higher cost, "
                            "e.g. 640x480 with --sitl-arg=--camera-width=640 --sitl-arg=--camera-height=480")


def jpeg_quality_arg(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 100:
        raise argparse.ArgumentTypeError(f"JPEG quality must be 1..100, got {value}")
    return value


def detector_input_arg(text: str) -> tuple[int, int]:
    from agent.vision.cnn_detector import parse_input_size

    try:
        size = parse_input_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if size is None:
        raise argparse.ArgumentTypeError("expected WxH, e.g. 640x480")
    return size
