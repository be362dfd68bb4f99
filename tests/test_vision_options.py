"""The vision options reach what they configure: a SITL started for a vision run gets the camera
size, the detector runs at it with the near detector and the larger input's threshold, --connect
leaves the detector at the model's own size, and bad values are refused by the parser."""

from __future__ import annotations

import argparse

import pytest

from agent.config import add_env_arguments, env_config_from_args, vision_detector_input
from agent.sitl_process import SitlOptions, SitlProcess
from agent.vision.cnn_detector import LARGE_INPUT_SCORE_THRESHOLD, detector_pair
from agent.vision_args import VISION_CAMERA_SIZE


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_env_arguments(parser)
    return parser.parse_args(list(argv))


def test_a_started_sitl_gets_the_camera_size_and_the_detector_runs_at_it() -> None:
    args = _args("--source", "vision")
    assert args.camera_size == VISION_CAMERA_SIZE and vision_detector_input(args) == VISION_CAMERA_SIZE
    cfg = env_config_from_args(args, "udpin:127.0.0.1:14550")
    assert cfg.detector_input == VISION_CAMERA_SIZE and cfg.detector_threshold is None
    wide = env_config_from_args(_args("--source", "vision", "--camera-size", "640x352"), "udpin:127.0.0.1:14550")
    assert wide.camera_aspect == 640 / 352  # the ground truth's frustum follows the camera
    cmd = SitlProcess(SitlOptions(camera="frames", camera_size=args.camera_size)).command()
    w, h = cmd.index("--camera-width"), cmd.index("--camera-height")
    assert (cmd[w + 1], cmd[h + 1]) == ("640", "480")
    assert "--camera-width" not in SitlProcess(SitlOptions(camera="frames")).command()
    fps = SitlProcess(SitlOptions(camera="frames", camera_fps=10.0)).command()
    assert fps[fps.index("--camera-fps") + 1] == "10"
    assert "--camera-fps" not in cmd


def test_connect_leaves_the_detector_at_the_models_size_unless_told() -> None:
    assert vision_detector_input(_args("--source", "vision", "--connect", "udpin:127.0.0.1:14550")) is None
    told = _args("--source", "vision", "--connect", "udpin:127.0.0.1:14550", "--detector-input", "480x352")
    assert vision_detector_input(told) == (480, 352)
    assert vision_detector_input(_args("--camera-size", "320x240")) == (320, 240)


def test_the_weak_threshold_reaches_the_vision_source() -> None:
    from agent.boxsource import WEAK_THRESHOLD
    from agent.env import make_source

    url = "udpin:127.0.0.1:14550"
    assert env_config_from_args(_args("--source", "vision"), url).weak_threshold == WEAK_THRESHOLD
    assert env_config_from_args(_args("--source", "vision", "--weak-threshold", "0"), url).weak_threshold is None
    cfg = env_config_from_args(_args("--source", "vision", "--weak-threshold", "0.3"), url)
    assert cfg.weak_threshold == 0.3 and make_source(cfg).weak_threshold == 0.3


def test_box_filter_settings_reach_the_vision_source() -> None:
    from agent.env import make_source
    from agent.vision.box_filter import BoxFilterConfig

    url = "udpin:127.0.0.1:14550"
    assert make_source(env_config_from_args(_args("--source", "vision"), url)).filter.config == BoxFilterConfig()
    cfg = env_config_from_args(_args("--source", "vision", "--box-filter", "takeover_hits=0", "--box-filter",
                                     "gate-size-ratio=2.5", "--box-filter", "hold_size_when_coasting=off"), url)
    got = make_source(cfg).filter.config
    assert (got.takeover_hits, got.gate_size_ratio, got.hold_size_when_coasting) == (0, 2.5, False)
    assert got.long_coast == BoxFilterConfig().long_coast  # the rest as the defaults


def test_the_camera_pitch_reaches_the_sitl_and_the_ground_truth() -> None:
    args = _args("--camera-pitch", "15")
    assert env_config_from_args(args, "udpin:127.0.0.1:14550").camera_mount_pitch_deg == 15.0
    cmd = SitlProcess(SitlOptions(camera_pitch_deg=args.camera_pitch)).command()
    assert cmd[cmd.index("--camera-pitch") + 1] == "15"
    assert "--camera-pitch" not in SitlProcess(SitlOptions()).command()  # level: the SITL's own default
    assert env_config_from_args(_args(), "udpin:127.0.0.1:14550").camera_mount_pitch_deg == 0.0


def test_a_policy_flown_with_another_camera_tilt_than_it_was_trained_with_is_warned_of(caplog) -> None:
    from agent.config import warn_on_camera_pitch
    from agent.policy import load_policy

    shipped = load_policy("shipped")  # trained level: its checkpoint predates camera_pitch_deg
    with caplog.at_level("WARNING", logger="agent.config"):
        warn_on_camera_pitch(shipped, 0.0)
        warn_on_camera_pitch(load_policy("pid"), 15.0)  # the PID has no training camera
        assert not caplog.records
        warn_on_camera_pitch(shipped, 15.0)
        assert "trained with the camera tilted 0 deg and flies with 15 deg" in caplog.text
        caplog.clear()
        shipped.agent.metadata["camera_pitch_deg"] = 15.0  # as chase train --camera-pitch 15 writes it
        warn_on_camera_pitch(shipped, 15.0)
        assert not caplog.records


def test_the_larger_input_gets_its_own_threshold_and_a_near_detector() -> None:
    main, near = detector_pair(None, (640, 480))
    assert main.score_threshold == near.score_threshold == LARGE_INPUT_SCORE_THRESHOLD
    main, near = detector_pair(None, (640, 480), 0.45)
    assert main.score_threshold == near.score_threshold == 0.45
    own, none = detector_pair(None, None)
    assert none is None and own.score_threshold == own.info.score_threshold  # the tuned 0.40


@pytest.mark.parametrize("argv", [
    ("--camera-size", "650x480"), ("--camera-size", "640"), ("--detector-input", "0x0"),
    ("--detector-threshold", "1.5"), ("--detector-threshold", "0"), ("--jpeg-quality", "101"),
    ("--weak-threshold", "-0.1"), ("--weak-threshold", "1"),
    ("--box-filter", "no_such_setting=1"), ("--box-filter", "takeover_hits"), ("--box-filter", "takeover_hits=x"),
    ("--box-filter", "hold_size_when_coasting=maybe"), ("--box-filter", "gate_chi2=-1"),
    ("--box-filter", "coast_velocity_decay=1.5"), ("--box-filter", "gate_size_ratio=0.5"),
    ("--box-filter", "max_coast=nan"), ("--camera-pitch", "nan"), ("--camera-pitch", "91"), ("--camera-pitch", "up"),
])
def test_bad_vision_options_are_refused(argv, capsys) -> None:
    with pytest.raises(SystemExit):
        _args(*argv)
    assert "error: argument" in capsys.readouterr().err


def _weights_with(tmp_path, **fields):  # noqa: ANN001, ANN202
    import json
    import shutil

    from agent.vision.cnn_detector import DEFAULT_WEIGHTS

    shutil.copy(DEFAULT_WEIGHTS, tmp_path / "detector.onnx")
    for name in ("refiner.onnx", "refiner.json"):  # the second stage detector.json names
        shutil.copy(DEFAULT_WEIGHTS.parent / name, tmp_path / name)
    info = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    (tmp_path / "detector.json").write_text(json.dumps({**info, **fields}))
    return tmp_path


def test_weights_trained_on_larger_frames_keep_their_threshold_and_name_their_near_input(tmp_path) -> None:
    # a run folder is accepted for its detector.onnx
    weights = _weights_with(tmp_path, width=640, height=480, score_threshold=0.42, near_input=[320, 240])
    main, near = detector_pair(weights, (640, 480))
    assert (main.info.width, main.info.height, main.score_threshold) == (640, 480, 0.42)  # its own size: its own
    assert (near.info.width, near.info.height, near.score_threshold) == (320, 240, 0.42)
    main, near = detector_pair(weights, (320, 240))
    assert near is None and main.score_threshold == 0.42  # at the near input itself: one detector
    big, near = detector_pair(weights, (960, 720))
    assert big.score_threshold == LARGE_INPUT_SCORE_THRESHOLD == near.score_threshold


@pytest.mark.parametrize("near", [[320], [320.0, 240.0], [330, 240], "320x240"])
def test_a_malformed_near_input_is_refused_with_the_file_named(tmp_path, near) -> None:  # noqa: ANN001
    weights = _weights_with(tmp_path, near_input=near)
    with pytest.raises(ValueError, match="detector.json|multiple of 16"):
        detector_pair(weights, (640, 480))
