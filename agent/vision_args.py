"""Command-line options for the vision path (frames and detector), shared by train, eval and fly."""

from __future__ import annotations

import argparse

from agent.boxsource import WEAK_THRESHOLD
from agent.frames import DEFAULT_JPEG_QUALITY
from agent.settings_arg import apply_settings, bounded_float, parse_setting

# The camera a vision run asks of a SITL it starts, and the detector's input for it. Against 320x240
# (the camera's own default and the size the detector was trained at), episodes 1-30 of
# `chase eval --source vision --seed 2026` went from 6 to 16 tracked by the truth (docs/results-log.md).
VISION_CAMERA_SIZE = (640, 480)
# The low threshold of the box filter's second association (0: off).
DEFAULT_WEAK_THRESHOLD = WEAK_THRESHOLD or 0.0


def add_vision_arguments(group: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """The frame and detector options ``chase train``, ``eval`` and ``fly`` share."""
    group.add_argument("--jpeg-quality", type=jpeg_quality_arg, default=DEFAULT_JPEG_QUALITY, metavar="Q",
                       help=f"vision: JPEG quality asked of the camera, 1-100 (default {DEFAULT_JPEG_QUALITY}: "
                            "the quality the detector's training frames were written at)")
    group.add_argument("--detector-input", type=detector_input_arg, default=None, metavar="WxH",
                       help="vision: run the detector at this input size, multiples of 16 (default: the "
                            "model's, 320x240); a larger one finds small intruders more often at a higher cost, "
                            "e.g. 640x480 for a 640x480 camera (with a SITL started for you: --camera-size)")
    group.add_argument("--detector-threshold", type=score_threshold_arg, default=None, metavar="T",
                       help="vision: the detector's score threshold (default: the model's tuned one at its own "
                            "input size, 0.5 at a larger input; see agent/vision/MODEL_CARD.md)")
    group.add_argument("--no-refiner", action="store_true",
                       help="vision: the detector's first stage alone, even where its detector.json names a "
                            "second stage (agent/vision/refiner.py)")
    group.add_argument("--weak-threshold", type=weak_threshold_arg, default=DEFAULT_WEAK_THRESHOLD, metavar="T",
                       help="vision: boxes scoring between T and the detector's threshold steer the box filter's "
                            "track while it coasts, never renew or start one (after ByteTrack's second association; "
                            f"default {DEFAULT_WEAK_THRESHOLD}, 0: off; see agent/vision/box_filter.py)")
    add_box_filter_argument(group)


def add_box_filter_argument(group: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    group.add_argument("--box-filter", type=box_filter_setting_arg, action="append", default=[], metavar="KEY=VALUE",
                       help="vision: override a box filter setting (agent.vision.box_filter.BoxFilterConfig), "
                            "e.g. --box-filter takeover_hits=0; repeat for several")


def box_filter_setting_arg(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` for one ``BoxFilterConfig`` field, the value converted to the field's type."""
    from agent.vision.box_filter import BoxFilterConfig

    return parse_setting(BoxFilterConfig, text, "box filter")


def box_filter_config(settings: list[tuple[str, object]] | tuple[tuple[str, object], ...]) -> "BoxFilterConfig":
    """The default ``BoxFilterConfig`` with ``--box-filter`` settings applied (later ones win)."""
    from agent.vision.box_filter import BoxFilterConfig

    return apply_settings(BoxFilterConfig, settings)


def add_camera_size_argument(group: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--camera-size`` for commands that start the SITL themselves (eval, train, replay)."""
    default = f"{VISION_CAMERA_SIZE[0]}x{VISION_CAMERA_SIZE[1]}"
    group.add_argument("--camera-size", type=detector_input_arg, default=VISION_CAMERA_SIZE, metavar="WxH",
                       help=f"vision, with the SITL started for you: the camera's resolution (default {default}); "
                            "the detector runs at it unless --detector-input says otherwise")


def jpeg_quality_arg(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 100:
        raise argparse.ArgumentTypeError(f"JPEG quality must be 1..100, got {value}")
    return value


score_threshold_arg = bounded_float("score threshold", 0.0, 1.0, low_open=True, high_open=True)


weak_threshold_arg = bounded_float("weak threshold", 0.0, 1.0, high_open=True)  # 0: off


def weak_threshold_or_none(value: float) -> float | None:
    return value if value > 0 else None


def detector_input_arg(text: str) -> tuple[int, int]:
    from agent.vision.cnn_detector import parse_input_size

    try:
        size = parse_input_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if size is None:
        raise argparse.ArgumentTypeError("expected WxH, e.g. 640x480")
    return size
