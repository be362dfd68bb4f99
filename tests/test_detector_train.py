"""``chase detector train`` end to end on a tiny GL-free dataset: runs, exports, is deterministic."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agent.vision.cnn_detector import CnnDetector
from agent.vision.synthetic import write_dataset
from agent.vision.train import TrainConfig, train


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("synth"), 48, seed=5)


def _run(data, out):
    cfg = TrainConfig(data=data, out=out, epochs=2, batch=8, seed=3, crop=(96, 64), full_frame_p=0.2)
    return train(cfg)


@pytest.mark.slow
def test_train_exports_a_loadable_detector_and_is_deterministic(data, tmp_path) -> None:
    s1 = _run(data, tmp_path / "a")
    s2 = _run(data, tmp_path / "b")
    a = torch.load(tmp_path / "a" / "detector.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "b" / "detector.pt", weights_only=True)["state_dict"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert s1["tuned_threshold"] == s2["tuned_threshold"]
    lines = (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 2 and "val_recall" in json.loads(lines[-1])
    det = CnnDetector(tmp_path / "a" / "detector.onnx")
    det.detect(np.zeros((240, 320, 3), np.uint8))


def test_a_widened_net_starts_as_the_narrow_one_and_still_learns() -> None:
    from agent.vision.cli import _net_config
    from agent.vision.model import NetConfig, TinyCenterNet, load_widened

    torch.manual_seed(0)
    narrow = TinyCenterNet(NetConfig()).eval()
    wide_cfg = _net_config("c4=32,head=32")
    assert (wide_cfg.c4, wide_cfg.head, wide_cfg.c8) == (32, 32, NetConfig().c8)
    wide = TinyCenterNet(wide_cfg)
    load_widened(wide, narrow.state_dict())
    x = torch.rand(2, 3, 64, 96)
    with torch.no_grad():
        assert torch.allclose(wide.eval()(x), narrow(x), atol=1e-6)
    wide.train()
    wide(x).square().sum().backward()
    # the zeroed weights from the new channels into the old ones get gradients: the new channels grow in
    assert float(wide.td4[1][0].weight.grad[: NetConfig().head, NetConfig().head :].abs().sum()) > 0
    with pytest.raises(ValueError, match="cannot widen"):
        load_widened(TinyCenterNet(NetConfig()), wide.state_dict())
    with pytest.raises(SystemExit):
        _net_config("c5=3")


def test_a_deepened_net_starts_near_the_shallow_one_and_its_new_blocks_learn() -> None:
    from agent.vision.cli import _net_config
    from agent.vision.model import NetConfig, TinyCenterNet, load_widened

    torch.manual_seed(0)
    shallow = TinyCenterNet(NetConfig()).eval()
    deep = TinyCenterNet(_net_config("s2_blocks=1,s4_blocks=3"))
    load_widened(deep, shallow.state_dict())
    x = torch.rand(2, 3, 64, 96)
    with torch.no_grad():
        a, b = shallow(x), deep.eval()(x)
    assert not torch.equal(a, b) and float((a - b).abs().max()) < 0.05  # near-identity, not dead
    deep.train()
    deep(x).square().sum().backward()
    assert float(deep.s4[3].block[1][0].weight.grad.abs().sum()) > 0  # the new block gets gradients
    assert float(deep.s2[0].block[1][1].weight.grad.abs().sum()) > 0
    with pytest.raises(ValueError, match="shallower"):
        load_widened(TinyCenterNet(NetConfig()), deep.state_dict())


def test_a_box_cut_by_a_crop_or_shift_keeps_its_in_frame_part() -> None:
    # The dataset labels an intruder partly out of frame with the box of its in-frame pixels; training
    # crops and shifts must do the same, not turn the cut intruder into background.
    from agent.vision.augment import AugmentConfig, augment
    from agent.vision.train import _crop

    img = np.zeros((240, 320, 3), np.uint8)
    _, boxes = _crop(img, np.array([[300.0, 100.0, 340.0, 130.0]]), (160, 128), np.random.default_rng(0), 1.0)
    assert len(boxes) == 1 and boxes[0, 2] == 160.0 and boxes[0, 2] - boxes[0, 0] == pytest.approx(20.0)
    _, boxes = _crop(img, np.array([[10.0, 10.0, 11.0, 11.0]]), (160, 128), np.random.default_rng(0), 0.0)
    assert len(boxes) == 0 or (boxes[:, 2:] - boxes[:, :2] >= 2.0).all()  # slivers under 2 px go
    cfg = AugmentConfig(scale_p=1.0, scale_range=(1.0, 1.0), shift_frac=0.15, flip_p=0.0, jpeg_p=0.0)
    kept = [augment(img, np.array([[290.0, 100.0, 319.0, 130.0]]), np.random.default_rng(s), cfg)[1] for s in range(20)]
    widths = [float(b[0, 2] - b[0, 0]) for b in kept if len(b)]
    assert all(2.0 <= v <= 29.0 + 1e-6 for v in widths) and all(b[0, 2] <= 320.0 for b in kept if len(b))
    assert any(v < 0.4 * 29.0 for v in widths)  # a shift that cuts most of the box keeps its visible part


def test_several_datasets_train_together(tmp_path) -> None:
    # `chase detector train --data A --data B`: both folders' images train, both validate, and the
    # exported sidecar names both (so `chase detector eval` warns on either).
    a = write_dataset(tmp_path / "a", 12, seed=7)
    b = write_dataset(tmp_path / "b", 12, seed=8)
    cfg = TrainConfig(data=(a, b), out=tmp_path / "run", epochs=1, batch=8, seed=3, crop=(96, 64), val_images=8)
    s = train(cfg)
    from agent.vision.yolo_data import load_split

    for split in ("train", "val"):
        per_folder = [len([x for x in load_split(d, split) if not x.ambiguous]) for d in (a, b)]
        assert min(per_folder) > 0 and s[f"{split}_images"] == sum(per_folder)
    side = json.loads((tmp_path / "run" / "detector.json").read_text())
    assert side["trained_on"].split(",") == [str(a), str(b)]


def _wrong(det: CnnDetector, sample) -> bool:
    """Independently of ``agent.vision.mine``: a true box with no detection at IoU >= 0.5, or a detection on none."""
    from agent.vision.boxes import iou

    dets = [d.box_px for d in det.detect(sample.load_rgb())]
    truth = [tuple(b) for b in sample.boxes_px]
    missed = any(all(iou(t, d) < 0.5 for d in dets) for t in truth)
    false = any(all(iou(t, d) < 0.5 for t in truth) for d in dets)
    return missed or false


def test_mine_copies_the_frames_the_detector_gets_wrong(data, tmp_path) -> None:
    from agent.vision.evaluate import load_samples
    from agent.vision.mine import MineConfig, mine
    from agent.vision.yolo_data import load_split

    det = CnnDetector()
    samples = [s for s in load_samples(data, "train") if not s.ambiguous]
    wrong = [s for s in samples if _wrong(det, s)]
    assert 0 < len(wrong) < len(samples)  # the shipped weights on GL-free frames: some right, some wrong
    counts = mine(det, samples, tmp_path / "mined", config=MineConfig(repeat=2, max_miss_distance_m=1e6))
    assert counts["mined"] == len(wrong) and counts["frames"] == len(samples)
    mined = load_split(tmp_path / "mined", "train")
    assert len(mined) == 2 * len(wrong)
    by_source = {str(s.image_path): s for s in wrong}
    for m in mined:
        src = by_source[m.meta["source"]]
        assert np.array_equal(m.boxes_px, src.boxes_px) and m.meta["mined_as"] in ("miss", "false")
    with pytest.raises(ValueError, match="kind"):
        MineConfig(kind="everything")


@pytest.mark.slow
def test_train_takes_a_mined_set_without_a_val_split(data, tmp_path) -> None:
    from agent.vision.mine import mine
    from agent.vision.evaluate import load_samples

    mine(CnnDetector(), load_samples(data, "train"), tmp_path / "mined")
    cfg = TrainConfig(data=(data, tmp_path / "mined"), out=tmp_path / "run", epochs=1, batch=8, seed=3,
                      crop=(96, 64), full_frame_p=0.2)
    assert train(cfg)["best_epoch"] == 1
    with pytest.raises(FileNotFoundError, match="val"):
        train(TrainConfig(data=(tmp_path / "mined",), out=tmp_path / "run2", epochs=1, crop=(96, 64)))


def test_mine_leaves_out_misses_beyond_the_distance_limit(data, tmp_path) -> None:
    from agent.vision.evaluate import load_samples
    from agent.vision.mine import MineConfig, mine

    det = CnnDetector()
    samples = [s for s in load_samples(data, "train") if not s.ambiguous]
    near = mine(det, samples, tmp_path / "all", config=MineConfig(repeat=1, kind="miss", max_miss_distance_m=1e6))
    none = mine(det, samples, tmp_path / "none", config=MineConfig(repeat=1, kind="miss", max_miss_distance_m=1e-3))
    assert near["mined"] > 0 and none["mined"] == 0


def test_detector_eval_writes_the_json_keys_and_takes_an_input_size(data, tmp_path) -> None:
    """`chase detector eval` on a labelled set: the issue's JSON keys, at the model's input size and
    at a larger one; a bad --input is refused with the reason."""
    from chase.cli import main

    from agent.vision.cnn_detector import DEFAULT_WEIGHTS, LARGE_INPUT_SCORE_THRESHOLD, ModelInfo
    from agent.vision.refiner import RefinerInfo

    tuned = ModelInfo.load(DEFAULT_WEIGHTS).score_threshold
    # above the model's size the first stage runs at the vision chase's threshold unless told
    large = RefinerInfo.load(DEFAULT_WEIGHTS.parent / "refiner.json").large_box_threshold
    # the long candidates' own threshold holds unless one threshold is asked for
    cases = (([], [320, 240], tuned, large), (["--input", "640x480"], [640, 480], LARGE_INPUT_SCORE_THRESHOLD, large),
             (["--input", "640x480", "--score-threshold", "0.3"], [640, 480], 0.3, None),
             (["--large-box-threshold", "0.3"], [320, 240], tuned, 0.3))
    for extra, size, threshold, large_threshold in cases:
        out = tmp_path / f"eval{size[0]}.json"
        assert main(["detector", "eval", "--data", str(data), "--fps-seconds", "0", "--json", str(out), *extra]) == 0
        report = json.loads(out.read_text())
        assert {"precision", "recall", "mean_iou", "fps", "by_distance"} <= set(report)
        assert report["input_size"] == size and report["score_threshold"] == threshold
        assert report["large_box_threshold"] == large_threshold
    with pytest.raises(SystemExit, match="multiple of 16"):
        main(["detector", "eval", "--data", str(data), "--input", "650x480"])
    with pytest.raises(SystemExit, match="needs a second stage"):
        main(["detector", "eval", "--data", str(data), "--no-refiner", "--large-box-threshold", "0.3"])
    with pytest.raises(SystemExit, match="two-stage detector's rule"):
        main(["detector", "eval", "--data", str(data), "--yolo", str(tmp_path / "any.onnx"), "--large-box-threshold", "0.3"])


@pytest.mark.slow
def test_train_writes_the_asked_threshold_and_near_input_the_agent_then_uses(data, tmp_path, capsys) -> None:
    import argparse

    from agent.vision import cli
    from agent.vision.cnn_detector import detector_pair

    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    argv = ["train", "--data", str(data), "--out", str(tmp_path / "run"), "--epochs", "1", "--batch", "8",
            "--crop", "96x64", "--threshold", "0.45", "--near-input", "160x128"]
    assert cli.run(parser.parse_args(argv)) == 0
    info = json.loads((tmp_path / "run" / "detector.json").read_text())
    assert info["score_threshold"] == 0.45 and info["near_input"] == [160, 128] and 0 < info["val_tuned_threshold"] < 1
    main, near = detector_pair(tmp_path / "run")  # the run folder, at its own 320x240
    assert (main.info.width, main.score_threshold) == (320, 0.45)
    assert (near.info.width, near.info.height, near.score_threshold) == (160, 128, 0.45)
    with pytest.raises(SystemExit):  # refused by the parser, before any training
        parser.parse_args(argv[:-1] + ["161x128"])
    assert "--near-input" in capsys.readouterr().err
